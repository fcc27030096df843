"""Numeric fields typed as text ("0.8, 0.17, 0.66"), parsed and checked by the server.

viser's number and vector inputs drop what is not a number in the browser: typing
"abc" empties the field and sends nothing, so the user is never told and the field
stays empty (checked in Chromium with viser 1.1.1). A text input sends every edit, so
the server can answer: :class:`NumberField` parses the text and

- applies it when it is the field's count of finite numbers (as a number input did);
- refuses it at once, with a notification naming the field and the text, and shows
  the last valid value again, when it cannot become a number by typing on (a letter
  other than an exponent's ``e``, "nan", "inf", a number that overflows);
- leaves it alone while it may still be on its way to one ("", "-", "1e", "0.8, 0.1,")
  and refuses it the same way after :data:`SETTLE_S` without a further edit
  (:meth:`NumberField.settle`, called by the publisher).

Commas, semicolons or spaces separate the numbers; brackets around them and a Unicode
minus are accepted.
"""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from ..ratelog import snippet

SETTLE_S = 1.2  # [s] an unfinished text is refused after this long without an edit
NOTIFY_GAP_S = 1.0  # [s] at most one refusal notification per field in this time
NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
TYPING = re.compile(r"[0-9+\-.eE,;\s()\[\]]*\Z")  # the characters of numbers being typed
SEPARATOR = re.compile(r"[,;\s]+")
NON_FINITE = {"nan", "inf", "infinity"}

Notify = Callable[[Any, str, str], None]  # (event, title, body), as ClientGate.notify


class FieldError(ValueError):
    """Why a text is not the field's numbers; ``final``: no further typing can fix it."""

    def __init__(self, message: str, final: bool) -> None:
        super().__init__(message)
        self.final = final


def format_numbers(values: Any, decimals: int) -> str:
    """``(0.8, 0.1664, 0.6621)`` as ``"0.8, 0.1664, 0.6621"`` (rounded, no trailing 0)."""
    out = []
    for v in np.asarray(values, dtype=float).reshape(-1):
        r = round(float(v), decimals) + 0.0  # no "-0"
        out.append(np.format_float_positional(r, precision=decimals, trim="-"))
    return ", ".join(out)


def parse_numbers(text: str, size: int, label: str, example: str = "") -> np.ndarray:
    """The ``size`` finite numbers of ``text``, or :class:`FieldError` saying why not
    (naming ``label`` and the text, cut to a snippet)."""
    shown = repr(snippet(text, 40))
    how = f"type {size} numbers separated by commas" + (f", e.g. {example}" if example else "")
    body = text.replace("\u2212", "-").strip()
    tokens = [t for t in SEPARATOR.split(body.strip("()[] \t")) if t]
    if any(t.lower().lstrip("+-") in NON_FINITE for t in tokens):
        raise FieldError(f"'{label}' must be finite numbers, got {shown}", final=True)
    if not TYPING.match(body):
        raise FieldError(f"'{label}': {shown} is not a number ({how})", final=True)
    if not tokens:
        raise FieldError(f"'{label}' is empty ({how})", final=False)
    for token in tokens:
        if not NUMBER.match(token):
            raise FieldError(f"'{label}': {snippet(token, 40)!r} is not a number ({how})", False)
    if len(tokens) != size:
        raise FieldError(
            f"'{label}' needs {size} numbers, got {len(tokens)} in {shown} ({how})", final=False
        )
    values = np.array([float(t) for t in tokens])
    if not np.all(np.isfinite(values)):
        raise FieldError(f"'{label}' must be finite numbers, got {shown}", final=True)
    return values


class NumberField:
    """A text input holding ``len(values)`` numbers shown to ``decimals``.

    :attr:`shown` is what the field last showed as valid (written by the server or
    accepted from the user); the publisher keeps the field in step with the loop by
    :meth:`show`, which writes only on a change and never over an unfinished edit.
    """

    def __init__(
        self,
        gui: Any,
        label: str,
        values: Any,
        decimals: int,
        *,
        hint: str | None = None,
    ) -> None:
        self.label = label
        self.decimals = int(decimals)
        self._shown = self._rounded(values)
        self.size = int(self._shown.size)
        self._lock = threading.RLock()  # viser's callback threads and the publisher's
        self._force = False  # the next show() writes even without a change
        self._pending: tuple[float, Any, str] | None = None  # (since, event, message)
        self._notified_at = -math.inf
        self.refusals = 0  # texts refused (tests, the Loop tab)
        self.handle = gui.add_text(label, self.text_of(self._shown), hint=hint)

    # ------------------------------------------------------------------ values

    def _rounded(self, values: Any) -> np.ndarray:
        return np.round(np.asarray(values, dtype=float).reshape(-1), self.decimals)

    def text_of(self, values: Any) -> str:
        return format_numbers(values, self.decimals)

    @property
    def shown(self) -> np.ndarray:
        """The values the field last showed as valid (a copy)."""
        with self._lock:
            return self._shown.copy()

    @property
    def pending(self) -> bool:
        """An unfinished text waits (it is refused at :meth:`settle` unless completed)."""
        return self._pending is not None

    def parse(self, text: str) -> np.ndarray:
        """:func:`parse_numbers` for this field (its label, its value as the example)."""
        return parse_numbers(text, self.size, self.label, self.text_of(self.shown))

    # ------------------------------------------------------------------ user edits

    def typed(self, event: Any, now: float, notify: Notify) -> np.ndarray | None:
        """The numbers of the text ``event`` brought, or None: a text that cannot
        become numbers is refused now (``notify``, the last valid value shown again),
        an unfinished one waits for :meth:`settle`."""
        try:
            values = self.parse(str(self.handle.value))
        except FieldError as exc:
            with self._lock:
                if exc.final:
                    self._pending = None
                    self._refuse(event, str(exc), now, notify)
                else:
                    self._pending = (now, event, str(exc))
            return None
        with self._lock:
            self._pending = None
        return values

    def settle(self, now: float, notify: Notify) -> bool:
        """Refuse an unfinished text left for :data:`SETTLE_S`; True if one was."""
        with self._lock:
            if self._pending is None or now - self._pending[0] < SETTLE_S:
                return False
            _, event, message = self._pending
            self._pending = None
            self._refuse(event, message, now, notify)
            return True

    def _refuse(self, event: Any, message: str, now: float, notify: Notify) -> None:
        self.refusals += 1
        self.revert()
        if now - self._notified_at >= NOTIFY_GAP_S:  # keystrokes in flight: one message
            self._notified_at = now
            notify(event, "Rejected", message)

    # ------------------------------------------------------------------ server writes

    def write(self, values: Any) -> None:
        """Show ``values`` now (an unfinished edit is dropped)."""
        with self._lock:
            self._pending = None
            self._force = False
            self._shown = self._rounded(values)
            self.handle.value = self.text_of(self._shown)

    def revert(self) -> None:
        """Show the last valid values again."""
        with self._lock:
            self.write(self._shown)

    def remember(self, values: Any) -> None:
        """The user's accepted ``values`` are what the field shows (no write: its text
        stays as typed)."""
        with self._lock:
            self._shown = np.asarray(values, dtype=float).reshape(-1).copy()
            self._force = False

    def forget(self) -> None:
        """Make the next :meth:`show` write (e.g. after a spectator's edit)."""
        with self._lock:
            self._force = True

    def show(self, values: Any, tol: float = 1e-3) -> None:
        """Show ``values`` if they differ from the shown ones by more than ``tol``
        (or after :meth:`forget`), unless an unfinished edit waits."""
        with self._lock:
            if self._pending is not None:
                return
            rounded = self._rounded(values)
            same = rounded.shape == self._shown.shape and (
                np.max(np.abs(rounded - self._shown), initial=0.0) <= tol
            )
            if self._force or not same:
                self.write(rounded)
