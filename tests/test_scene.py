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


def _wired(gizmo, loop: _Loop, ee_target=None) -> SimpleNamespace:
    scene = SimpleNamespace(
        dragging={}, stale_drags=set(), on_ee_edit=None, ee_target=ee_target, reverted=[],
    )  # fmt: skip
    scene.revert_gizmo = scene.reverted.append
    gate = SimpleNamespace(
        roles=SimpleNamespace(may_drive=lambda client_id: True),
        command=lambda event, fn: fn() is None,
    )
    Scene._wire(scene, gizmo, "ee", gate, loop, {})
    return scene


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


class _Gizmo:
    def __init__(self) -> None:
        self.callbacks = []
        self.position = np.array([1.0, 0.0, 0.0])
        self.wxyz = np.array([1.0, 0.0, 0.0, 0.0])

    def on_update(self, fn):
        self.callbacks.append(fn)
        return fn


class _EeTarget:
    """The router's two paths: supervisory → pending, continuous → the loop."""

    def __init__(self, loop: _Loop) -> None:
        self.loop, self.supervisory, self.pending = loop, True, []

    def move(self, p_world_ee, R_world_ee) -> None:
        if self.supervisory:
            self.pending.append(p_world_ee.copy())
        else:
            self.loop.update_targets(p_world_ee=p_world_ee)


def test_a_supervisory_drag_ending_after_the_mode_was_left_moves_nothing():
    """Unticking *Supervisory mode* discards the pending target and never moves the
    robot; viser may run the drag's end callback after the untick's, and that end must
    not send the dragged pose (it did: the continuous path took it). A drag begun in
    continuous mode afterwards sends as usual."""
    gizmo, loop = _Gizmo(), _Loop()
    target = _EeTarget(loop)
    scene = _wired(gizmo, loop, target)
    callback = gizmo.callbacks[0]
    callback(SimpleNamespace(phase="start", client_id=1))
    gizmo.position = np.array([1.2, 0.0, 0.0])
    callback(SimpleNamespace(phase="update", client_id=1))
    assert len(target.pending) == 2 and loop.submitted == []  # start, update
    target.supervisory = False  # the untick (its callback ran first), and what the
    Scene.interrupt_drags(scene, ("ee",))  # panel then calls (SupervisoryControls.on_continuous)
    gizmo.position = np.array([1.3, 0.0, 0.0])
    callback(SimpleNamespace(phase="update", client_id=1))
    callback(SimpleNamespace(phase="end", client_id=1))
    assert loop.submitted == [] and len(target.pending) == 2
    assert scene.reverted == ["ee", "ee"]  # the gizmo goes back to the commanded target
    callback(SimpleNamespace(phase="start", client_id=1))  # a continuous drag
    callback(SimpleNamespace(phase="end", client_id=1))
    assert len(loop.submitted) == 2
    np.testing.assert_array_equal(loop.submitted[-1], [1.3, 0.0, 0.0])
