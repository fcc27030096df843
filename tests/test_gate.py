"""GUI callbacks submit values in the order the element took them (app/sandbox/gate.py)."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

from space_teleop.app.sandbox.gate import ClientGate


class _SlowSlider:
    """A slider whose first value read inside a callback is slow (the GIL lost there)."""

    label = "slider"

    def __init__(self) -> None:
        self._value = 1.0
        self.callbacks = []
        self.first_read_started = threading.Event()
        self.slow_reads = False
        self._reads = 0

    def on_update(self, fn):
        self.callbacks.append(fn)
        return fn

    @property
    def value(self) -> float:
        value = self._value
        if self.slow_reads:
            self._reads += 1
            if self._reads == 2:  # the first callback's own read (the guard read first)
                self.first_read_started.set()
                time.sleep(0.2)
        return value

    @value.setter
    def value(self, value: float) -> None:  # a server-side write: callbacks at once
        self._value = value
        for cb in self.callbacks:
            cb(SimpleNamespace(client_id=None, client=None))


def _gate() -> ClientGate:
    return ClientGate(SimpleNamespace(), SimpleNamespace(may_drive=lambda client_id: True))


def test_overlapping_callbacks_submit_the_value_the_element_ended_at():
    slider, submitted = _SlowSlider(), []
    _gate().on(slider, lambda event: submitted.append(slider.value))
    slider.slow_reads = True
    event = SimpleNamespace(client_id=1, client=None)
    older = threading.Thread(target=slider.callbacks[0], args=(event,))
    older.start()
    assert slider.first_read_started.wait(5.0)
    slider._value = 2.0  # the newer update, stored by viser before its callback runs
    newer = threading.Thread(target=slider.callbacks[0], args=(event,))
    newer.start()
    older.join(5.0)
    newer.join(5.0)
    assert submitted[-1] == 2.0, submitted


def test_a_callback_writing_its_own_value_does_not_deadlock():
    """viser runs the callbacks of a server-side write at once, in the writing thread."""
    slider, seen = _SlowSlider(), []

    def callback(event) -> None:
        seen.append(event.client_id)
        if event.client_id is not None:
            slider.value = 0.5  # e.g. a refused value put back

    _gate().on(slider, callback)
    worker = threading.Thread(target=slider.callbacks[0], args=(SimpleNamespace(client_id=1),))
    worker.start()
    worker.join(5.0)
    assert not worker.is_alive(), "the nested write deadlocked"
    assert seen == [1, None]
