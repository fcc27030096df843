"""Gizmo drags become loop commands in the order the gizmo moved (app/sandbox/scene.py)."""

from __future__ import annotations

import asyncio
import inspect
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace

import numpy as np

from space_teleop.app.sandbox.scene import QueuedUpdates, Scene


class _Gizmo:
    def __init__(self) -> None:
        self.callbacks = []
        self.position = np.array([1.0, 0.0, 0.0])
        self.wxyz = np.array([1.0, 0.0, 0.0, 0.0])

    def on_update(self, fn):
        self.callbacks.append(fn)
        return fn


class _Loop:
    def __init__(self) -> None:
        self.snapshot = SimpleNamespace(q=np.zeros(7))
        self.submitted: list[np.ndarray] = []

    def update_targets(self, **kwargs) -> None:
        self.submitted.append(kwargs["p_world_ee"].copy())


def _wired(gizmo, loop: _Loop, ee_target=None, on_ee_edit=None, connected=None) -> SimpleNamespace:
    connected = {1: None} if connected is None else connected  # viser's get_clients()
    scene = SimpleNamespace(
        dragging={}, stale_drags=set(), on_ee_edit=on_ee_edit, ee_target=ee_target, reverted=[],
        _events=ThreadPoolExecutor(max_workers=1), _connected=lambda: connected,
        _updates=QueuedUpdates(),
    )  # fmt: skip
    scene.revert_gizmo = scene.reverted.append
    gate = SimpleNamespace(
        roles=SimpleNamespace(may_drive=lambda client_id: True),
        command=lambda event, fn: fn() is None,
    )
    Scene._wire(scene, gizmo, "ee", gate, loop, {})
    return scene


def _dispatch(pool: ThreadPoolExecutor, callback, event) -> None:
    """What viser does with a gizmo event's callback (viser/_scene_api.py,
    _dispatch_callback): an ``async def`` is awaited in the event loop, a plain one
    is run in its thread pool."""
    if inspect.iscoroutinefunction(callback):
        asyncio.run(callback(event))
    else:
        pool.submit(callback, event)


def _drained(scene: SimpleNamespace) -> None:
    """Wait until the scene has handled every event queued so far."""
    scene._events.submit(lambda: None).result(5.0)


class _SlowDragging(dict):
    """``Scene.dragging`` whose first write is slow: the thread handling a drag's start
    preempted (a busy machine) before it records the drag."""

    def __init__(self) -> None:
        super().__init__()
        self.entered = threading.Event()

    def __setitem__(self, key, value) -> None:
        if not getattr(self, "slowed", False):
            self.slowed = True
            self.entered.set()
            time.sleep(0.2)
        super().__setitem__(key, value)


def test_a_drags_events_are_handled_in_the_order_they_came():
    """viser runs a plain callback in its thread pool, where a drag's events can be
    handled out of order: a start overtaken by its update and its end left the drag in
    ``dragging`` after it ended (so the gizmo no longer followed the target; seen in CI
    as a supervisory drag whose end was handled after the mode was left, sending the
    dragged pose). Dispatched as viser does, the events are handled as they came."""
    gizmo, loop = _Gizmo(), _Loop()
    scene = _wired(gizmo, loop)
    scene.dragging = _SlowDragging()
    callback = gizmo.callbacks[0]
    with ThreadPoolExecutor(max_workers=4) as viser_pool:
        _dispatch(viser_pool, callback, SimpleNamespace(phase="start", client_id=1))
        gizmo.position = np.array([1.5, 0.0, 0.0])  # viser applies the update's pose first
        _dispatch(viser_pool, callback, SimpleNamespace(phase="update", client_id=1))
        gizmo.position = np.array([2.0, 0.0, 0.0])
        _dispatch(viser_pool, callback, SimpleNamespace(phase="update", client_id=1))
        _dispatch(viser_pool, callback, SimpleNamespace(phase="end", client_id=1))
    _drained(scene)
    assert scene.dragging.slowed
    assert "ee" not in scene.dragging  # the end was handled after the start
    # start, the second update, end: the first update was still queued behind the slow
    # start when the second came, and would have sent the same (newest) gizmo pose
    assert len(loop.submitted) == 3
    np.testing.assert_array_equal(loop.submitted[-1], [2.0, 0.0, 0.0])


def test_a_flood_of_updates_sends_the_newest_pose_once_per_batch():
    """A client sending updates faster than they are handled: each update reads the
    gizmo's pose as viser last set it, so one with a newer update of the same drag
    queued behind it is skipped (5 000 updates/s from one client had the scene's thread
    submit every one, 10 ms each, and starved every watcher's frames). Another client's
    updates and a drag's start and end are never skipped."""
    gizmo, loop = _Gizmo(), _Loop()
    scene = _wired(gizmo, loop)
    gate = threading.Event()
    scene._events.submit(gate.wait, 5.0)  # the scene's thread busy: events queue up
    callback = gizmo.callbacks[0]
    asyncio.run(callback(SimpleNamespace(phase="start", client_id=1)))
    for k in range(200):
        gizmo.position = np.array([1.0 + 1e-3 * k, 0.0, 0.0])
        asyncio.run(callback(SimpleNamespace(phase="update", client_id=1)))
    asyncio.run(callback(SimpleNamespace(phase="update", client_id=2)))  # another client
    asyncio.run(callback(SimpleNamespace(phase="end", client_id=1)))
    gate.set()
    _drained(scene)
    # start, client 1's newest update, client 2's update, end (each reads the pose then)
    assert len(loop.submitted) == 4
    for submitted in loop.submitted:
        np.testing.assert_array_equal(submitted, [1.199, 0.0, 0.0])
    # nothing left counted: the next update is handled at once
    gizmo.position = np.array([1.3, 0.0, 0.0])
    asyncio.run(callback(SimpleNamespace(phase="update", client_id=1)))
    _drained(scene)
    assert len(loop.submitted) == 5
    np.testing.assert_array_equal(loop.submitted[-1], [1.3, 0.0, 0.0])


def test_a_client_that_left_mid_drag_leaves_no_drag_behind():
    """viser calls the disconnect callbacks from its thread pool while the client's last
    messages may still be queued: a start handled after ``forget_client`` re-added the
    drag (seen in CI: 50 clients left, one drag survived). Now a start queued before the
    forget is cleared by it, and one handled after the client left is ignored."""
    gizmo, loop = _Gizmo(), _Loop()
    connected = {1: None}
    scene = _wired(gizmo, loop, connected=connected)
    scene.dragging = _SlowDragging()  # the start's handling is slow: the forget comes next
    callback = gizmo.callbacks[0]
    asyncio.run(callback(SimpleNamespace(phase="start", client_id=1)))
    assert scene.dragging.entered.wait(5.0)  # the start is being recorded ...
    del connected[1]  # ... when viser drops the client and calls the disconnect callbacks
    Scene.forget_client(scene, 1)
    _drained(scene)
    assert scene.dragging.slowed and "ee" not in scene.dragging
    asyncio.run(callback(SimpleNamespace(phase="start", client_id=1)))  # late: ignored
    _drained(scene)
    assert "ee" not in scene.dragging
    connected[2] = None
    asyncio.run(callback(SimpleNamespace(phase="start", client_id=2)))  # a present client
    _drained(scene)
    assert scene.dragging["ee"] == 2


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

    def callback(event: SimpleNamespace) -> None:  # as viser calls it, then handled
        asyncio.run(gizmo.callbacks[0](event))
        _drained(scene)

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
