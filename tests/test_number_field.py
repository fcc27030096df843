"""Numeric text fields (app/sandbox/number_field.py): what is accepted, what is refused
at once, what waits for the typing to finish, and what the field shows afterwards."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from space_teleop.app.sandbox.number_field import (
    SETTLE_S,
    FieldError,
    NumberField,
    format_numbers,
    parse_numbers,
)


@pytest.mark.parametrize(
    ("text", "values"),
    [
        ("0.8, 0.1664, 0.6621", (0.8, 0.1664, 0.6621)),
        ("0.8 0.1664 0.6621", (0.8, 0.1664, 0.6621)),
        ("(1, -2, 3e-2)", (1.0, -2.0, 0.03)),
        ("[1; 2; 3]", (1.0, 2.0, 3.0)),
        ("\u22121, +2., .5", (-1.0, 2.0, 0.5)),  # a Unicode minus
    ],
)
def test_numbers_are_parsed(text: str, values: tuple) -> None:
    assert parse_numbers(text, 3, "Position [m]").tolist() == pytest.approx(values)


@pytest.mark.parametrize(
    ("text", "final", "message"),
    [
        ("abc", True, "'Position [m]': 'abc' is not a number"),
        ("0.8, 0.1x, 0.6", True, "is not a number"),
        ("0x10, 1, 2", True, "is not a number"),
        ("nan, 0, 0", True, "'Position [m]' must be finite numbers, got 'nan, 0, 0'"),
        ("1, -inf, 0", True, "must be finite numbers"),
        ("1e999, 0, 0", True, "must be finite numbers"),
        ("", False, "'Position [m]' is empty"),
        ("-", False, "'-' is not a number"),
        ("1e", False, "'1e' is not a number"),
        ("0.8, 0.1,", False, "needs 3 numbers, got 2"),
        ("1, 2, 3, 4", False, "needs 3 numbers, got 4"),
    ],
)
def test_malformed_text_is_refused_by_name(text: str, final: bool, message: str) -> None:
    with pytest.raises(FieldError, match=None) as info:
        parse_numbers(text, 3, "Position [m]", "0.8, 0.17, 0.66")
    assert info.value.final is final
    assert message in str(info.value)
    assert "e.g. 0.8, 0.17, 0.66" in str(info.value) or "finite" in str(info.value)


def test_a_long_text_comes_back_as_a_snippet() -> None:
    with pytest.raises(FieldError) as info:
        parse_numbers("x" * 500, 3, "Position [m]")
    assert len(str(info.value)) < 200


def test_format_rounds_and_trims() -> None:
    assert format_numbers((0.8, -0.00001, 170.0, -2.5), 4) == "0.8, 0, 170, -2.5"


class _Text:
    """A stand-in for viser's text handle: a value and the writes made to it."""

    def __init__(self, value: str) -> None:
        self.value = value
        self.writes: list[str] = []

    def __setattr__(self, name: str, value) -> None:
        if name == "value" and "writes" in self.__dict__:
            self.writes.append(value)
        super().__setattr__(name, value)


class _Gui:
    def add_text(self, label: str, value: str, hint=None) -> _Text:
        return _Text(value)


def _field(values=(0.8, 0.1664, 0.6621)) -> tuple[NumberField, list]:
    told: list = []
    field = NumberField(_Gui(), "Position [m]", values, 4)
    return field, told


def _notify(told: list):
    return lambda event, title, body: told.append((event, title, body))


def test_a_letter_is_refused_at_once_and_the_value_shown_again() -> None:
    field, told = _field()
    event = SimpleNamespace(client_id=1)
    field.handle.value = "abc"
    assert field.typed(event, 10.0, _notify(told)) is None
    assert field.handle.value == "0.8, 0.1664, 0.6621" and not field.pending
    assert told == [(event, "Rejected", told[0][2])] and "'abc' is not a number" in told[0][2]
    field.handle.value = "abcd"  # the next keystroke in flight: refused, one message
    field.typed(event, 10.2, _notify(told))
    assert len(told) == 1 and field.refusals == 2


def test_an_unfinished_text_waits_then_is_refused() -> None:
    field, told = _field()
    event = SimpleNamespace(client_id=1)
    field.handle.value = "0.8, 0.1"
    assert field.typed(event, 10.0, _notify(told)) is None
    assert field.pending and field.handle.value == "0.8, 0.1"  # left as typed
    field.show((5.0, 5.0, 5.0))  # the publisher does not write over it
    assert field.handle.value == "0.8, 0.1"
    assert not field.settle(10.0 + SETTLE_S / 2, _notify(told)) and not told
    field.handle.value = "0.8, 0.1, 0.5"  # finished in time: accepted
    assert field.typed(event, 10.0 + SETTLE_S * 0.9, _notify(told)).tolist() == [0.8, 0.1, 0.5]
    assert not field.pending and not field.settle(20.0, _notify(told)) and not told
    field.handle.value = "0.8, 0.1,"
    field.typed(event, 30.0, _notify(told))
    assert field.settle(30.0 + SETTLE_S + 0.01, _notify(told))
    assert "needs 3 numbers, got 2" in told[0][2]
    assert field.handle.value == "0.8, 0.1664, 0.6621"


def test_show_writes_only_a_change_and_keeps_the_typed_text() -> None:
    field, _ = _field()
    writes = field.handle.writes
    field.show((0.8, 0.1664, 0.6621))
    field.show((0.8004, 0.1664, 0.6621))  # within 1 mm
    assert writes == []
    field.show((0.9, 0.1664, 0.6621))
    assert writes == ["0.9, 0.1664, 0.6621"]
    field.handle.value = "0.9,0.1664,0.5"  # accepted as typed: not rewritten
    field.remember(np.array([0.9, 0.1664, 0.5]))
    field.show((0.9, 0.1664, 0.5))
    assert field.handle.value == "0.9,0.1664,0.5"
    field.forget()  # a spectator's edit: written again
    field.show((0.9, 0.1664, 0.5))
    assert field.handle.value == "0.9, 0.1664, 0.5"
