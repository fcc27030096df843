"""Gizmo drags become loop commands in the order the gizmo moved (app/sandbox/scene.py)."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np

from space_teleop.app.sandbox.scene import Scene


class _SlowGizmo:
    """A gizmo whose first position read is slow: the GIL lost in the middle of a read."""

    def __init__(self) -> None:
        self.callbacks = []
        self._position = np.array([1.0, 0.0, 0.0])
        self.wxyz = np.array([1.0, 0.0, 0.0, 0.0])
        self.first_read_started = threading.Event()
        self._reads = 0

    def on_update(self, fn):
        self.callbacks.append(fn)
        return fn

    @property
    def position(self) -> np.ndarray:
        value = self._position.copy()
        self._reads += 1
        if self._reads == 1:
            self.first_read_started.set()
            time.sleep(0.2)  # holds the value read before the newer update arrives
        return value


class _Loop:
    def __init__(self) -> None:
        self.snapshot = SimpleNamespace(q=np.zeros(7))
        self.submitted: list[np.ndarray] = []

    def update_targets(self, **kwargs) -> None:
        self.submitted.append(kwargs["p_world_ee"].copy())


def _wired(gizmo: _SlowGizmo, loop: _Loop) -> None:
    scene = SimpleNamespace(dragging={}, stale_drags=set(), on_ee_edit=None, ee_target=None)
    scene.revert_gizmo = lambda key: None
    gate = SimpleNamespace(
        roles=SimpleNamespace(may_drive=lambda client_id: True),
        command=lambda event, fn: fn() is None,
    )
    Scene._wire(scene, gizmo, "ee", gate, loop, {})


def test_overlapping_drag_callbacks_submit_the_pose_the_gizmo_ended_at():
    """viser runs the two updates' callbacks in its thread pool, so they may overlap: the
    older one reads the pose, the newer update lands and its callback submits at once;
    the last command must still be the gizmo's final pose (it was lost without the
    submit lock: the flood test's rare 'last target never applied')."""
    gizmo, loop = _SlowGizmo(), _Loop()
    _wired(gizmo, loop)
    callback = gizmo.callbacks[0]
    event = SimpleNamespace(phase="update", client_id=1)
    older = threading.Thread(target=callback, args=(event,))
    older.start()
    assert gizmo.first_read_started.wait(5.0)
    gizmo._position = np.array([2.0, 0.0, 0.0])  # the newer update, applied by viser
    newer = threading.Thread(target=callback, args=(event,))
    newer.start()
    older.join(5.0)
    newer.join(5.0)
    assert len(loop.submitted) == 2
    np.testing.assert_array_equal(loop.submitted[-1], [2.0, 0.0, 0.0])
