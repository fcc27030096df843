"""The sandbox's 3-D scene: the robot (and its ghost) posed from ``q``, the target gizmos,
the obstacle, the trail and the constraint markers.

Scene posing reads only the snapshot: the base pose and joint angles from ``q``, the
end-effector positions for the trail from the planner's :class:`StepResult`; the
gizmos' drags become loop commands through the :class:`~.gate.ClientGate`.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

from space_teleop.planner.lie import matrix_from_quat_wxyz, quat_wxyz_from_matrix
from space_teleop.planner.model import RobotModel

from ..loop.messages import Snapshot
from .gate import ClientGate, finite_vector, near_target, rotation_from_wxyz
from .overlay import Activity, ConstraintOverlay
from .space import SpaceDressing
from .viser_internals import urdf_joint_frames

log = logging.getLogger(__name__)

CAMERA = {"position": (1.2, -5.6, 3.0), "look_at": (1.9, 0.0, 0.3), "up": (0.0, 0.0, 1.0)}


class Shown:
    """The last value written to each handle attribute: write only on change (saves
    websocket traffic); forgetting a key makes the next publish write it again."""

    def __init__(self) -> None:
        self._values: dict[str, Any] = {}

    def set(self, key: str, handle: Any, attr: str, value: Any, tol: float = 1e-6) -> None:
        """Write ``handle.attr = value`` only when it changed."""
        old = self._values.get(key)
        if old is not None:
            if isinstance(value, str | bool):
                if old == value:
                    return
            elif np.shape(old) == np.shape(value) and (
                np.max(np.abs(np.subtract(old, value)), initial=0.0) <= tol
            ):
                return
        setattr(handle, attr, value)
        self.remember(key, value)

    def get(self, key: str) -> Any:
        return self._values.get(key)

    def remember(self, key: str, value: Any) -> None:
        self._values[key] = value.copy() if isinstance(value, np.ndarray) else value

    def forget(self, key: str) -> None:
        self._values.pop(key, None)


GIZMO_EE = 0.17  # end-effector gizmo size per metre of arm length
GIZMO_OBSTACLE = 0.13  # obstacle gizmo size per metre of arm length


def arm_length(urdf: yourdfpy.URDF) -> float:
    """[m] sum of the moving joints' offsets: the arm's size, to scale the gizmos by."""
    total = 0.0
    for joint in urdf.robot.joints:
        if joint.type in ("revolute", "continuous", "prismatic") and joint.origin is not None:
            total += float(np.linalg.norm(np.asarray(joint.origin)[:3, 3]))
    return max(total, 0.5)


def load_urdf(robot: RobotModel) -> yourdfpy.URDF:
    """The robot's URDF with meshes, resolved by the robot's own (safe) mesh resolver."""

    def handler(fname: str) -> str:  # yourdfpy passes the name as keyword ``fname``
        return robot.resolve_mesh(fname)

    return yourdfpy.URDF.load(str(robot.urdf_path), filename_handler=handler)


def arm_only_urdf(robot: RobotModel) -> yourdfpy.URDF:
    """The robot's URDF without the satellite body's visuals (the base link and what is
    fixed to it): the ghost's bus would sit on the real one and flicker (z-fighting)."""
    urdf = load_urdf(robot)
    body, grown = {urdf.base_link}, True
    while grown:
        fixed = {j.child for j in urdf.robot.joints if j.type == "fixed" and j.parent in body}
        grown = not fixed <= body
        body |= fixed
    for link in urdf.robot.links:
        if link.name in body:
            link.visuals = []

    def handler(fname: str) -> str:
        return robot.resolve_mesh(fname)

    return yourdfpy.URDF(robot=urdf.robot, filename_handler=handler)


def visual_points(urdf: yourdfpy.URDF, robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(k, 3) [m, world] every vertex of the robot's visual meshes at configuration ``q``
    (what a camera must keep in view to show the whole robot)."""
    order = [robot.joint_names.index(name) for name in urdf.actuated_joint_names]
    urdf.update_cfg(robot.theta(q)[order])
    scene = urdf.scene
    chunks = []
    for node in scene.graph.nodes_geometry:
        T, geometry = scene.graph[node]
        vertices = np.asarray(getattr(scene.geometry[geometry], "vertices", np.zeros((0, 3))))
        if len(vertices):
            chunks.append(vertices @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3])
    if not chunks:
        return np.zeros((0, 3))
    R = matrix_from_quat_wxyz(base_wxyz(q))
    return np.vstack(chunks) @ R.T + q[0:3]


def sphere_points(center: np.ndarray, radius: float, count: int = 64) -> np.ndarray:
    """(count, 3) points spread over a sphere (a Fibonacci lattice)."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = np.pi * (1.0 + 5.0**0.5) * k
    r = np.sqrt(1.0 - z * z)
    unit = np.column_stack((r * np.cos(phi), r * np.sin(phi), z))
    return np.asarray(center, dtype=float) + radius * unit


def base_wxyz(q: np.ndarray) -> np.ndarray:
    """The base orientation of configuration ``q`` as viser's (w, x, y, z)."""
    return np.array([q[6], q[3], q[4], q[5]])  # pinocchio stores (x, y, z, w)


def _phase(event: Any) -> str:
    """A gizmo event's phase: ``start``, ``update`` or ``end`` (a plain pose: update)."""
    return getattr(event, "phase", "update")


class QueuedUpdates:
    """Counts the gizmo update events queued and not yet handled, per gizmo and client:
    an update with a newer one of the same drag behind it is superseded. Only updates
    are counted (a drag's start and end are each needed for its bookkeeping)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._waiting: dict[tuple[str, int | None], int] = {}

    def queued(self, key: str, client_id: int | None) -> None:
        """An update was queued (viser's event loop)."""
        token = (key, client_id)
        with self._lock:
            self._waiting[token] = self._waiting.get(token, 0) + 1

    def superseded(self, key: str, client_id: int | None) -> bool:
        """An update is being handled (the worker): True if a newer update of the same
        gizmo from the same client is still queued."""
        token = (key, client_id)
        with self._lock:
            left = self._waiting.get(token, 1) - 1
            if left > 0:
                self._waiting[token] = left
            else:
                self._waiting.pop(token, None)
        return left > 0


def _log_failure(future: Future) -> None:
    if not future.cancelled() and future.exception() is not None:
        exc = future.exception()
        log.error("a gizmo event failed", exc_info=(type(exc), exc, exc.__traceback__))


class Scene:
    """Builds the scene on ``server``; :meth:`update` poses it from a snapshot."""

    def __init__(self, server: viser.ViserServer, robot: RobotModel, snap: Snapshot) -> None:
        s = server.scene
        self.robot = robot
        self._connected = server.get_clients  # viser drops a client here before its callbacks
        self.dragging: dict[str, int | None] = {}  # gizmo key -> client id
        self.stale_drags: set[str] = set()  # gizmos dragged across a reset: ignored
        self.on_ee_edit: Callable[[], None] | None = None  # called before a driver's ee drag
        # The gizmos' events, handled one at a time in the order they arrived (_wire).
        self._events = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gizmo-events")
        self._updates = QueuedUpdates()
        # The end-effector target's router (.ee_target.EeTarget): drags go to its move(),
        # the gizmo shows its shown() pose; None: straight to the loop, the loop's targets.
        self.ee_target: Any = None
        server.initial_camera.position = CAMERA["position"]
        server.initial_camera.look_at = CAMERA["look_at"]
        server.initial_camera.up = CAMERA["up"]
        s.set_up_direction("+z")
        self.space = SpaceDressing(server, robot, "/base")
        s.add_frame("/world_axes", axes_length=0.3, axes_radius=0.01)
        self.base_frame = s.add_frame("/base", axes_length=0.5, axes_radius=0.012)
        urdf = load_urdf(robot)
        reach = arm_length(urdf)
        self.urdf_vis = ViserUrdf(server, urdf, root_node_name="/base")
        t = snap.targets
        # What a first view shows: the robot, the end-effector gizmo and the obstacle.
        self.home_points = np.vstack(
            (
                visual_points(urdf, robot, snap.q),
                sphere_points(t.p_world_ee, GIZMO_EE * reach),
                sphere_points(t.obstacle_center, float(t.obstacle_radius)),
            )
        )
        self.ghost_frame = s.add_frame("/ghost_base", show_axes=False, visible=False)
        self.ghost_vis = ViserUrdf(
            server,
            arm_only_urdf(robot),
            root_node_name="/ghost_base",
            mesh_color_override=(0.35, 0.6, 1.0, 0.35),
        )
        self.ee_gizmo = s.add_transform_controls(
            "/targets/ee",
            scale=GIZMO_EE * reach,
            position=t.p_world_ee,
            wxyz=quat_wxyz_from_matrix(t.R_world_ee),
            depth_test=False,
        )
        base_position = snap.q[0:3].copy()
        self.desired_base = s.add_frame(
            "/targets/base_desired",
            axes_length=0.7,
            axes_radius=0.006,
            origin_radius=0.02,
            position=base_position,
            wxyz=quat_wxyz_from_matrix(t.R_world_base),
        )
        self.base_gizmo = s.add_transform_controls(
            "/targets/base_attitude",
            scale=1.3,
            disable_axes=True,
            disable_sliders=True,
            position=base_position,
            wxyz=quat_wxyz_from_matrix(t.R_world_base),
            depth_test=False,
        )
        self.obstacle_gizmo = s.add_transform_controls(
            "/obstacle", scale=GIZMO_OBSTACLE * reach, disable_rotations=True,
            position=t.obstacle_center,
        )  # fmt: skip
        self.obstacle_sphere = s.add_icosphere(
            "/obstacle/sphere", radius=t.obstacle_radius, color=(200, 60, 200), opacity=0.35
        )
        # Depth cue: the obstacle's distance from the end effector, on the obstacle.
        self.obstacle_label = s.add_label(
            "/obstacle/distance", "", anchor="bottom-center", font_screen_scale=0.7,
            position=(0.0, 0.0, t.obstacle_radius + 0.05),
        )  # fmt: skip
        self.trail = s.add_line_segments(
            "/trail", points=np.zeros((1, 2, 3)), colors=(255, 200, 0), thickness=0.008
        )
        # Constraint tints on the arm's links and joints (children of the URDF's frames).
        self.poser = UrdfPoser(self.urdf_vis, robot)
        self.ghost_poser = UrdfPoser(self.ghost_vis, robot)
        self.overlay = ConstraintOverlay(server, robot, self.poser.frames, self.poser.axes)
        self.gizmos = {
            "ee": self.ee_gizmo,
            "base": self.base_gizmo,
            "obstacle": self.obstacle_gizmo,
        }

    # ------------------------------------------------------------------ drags

    def wire_gizmos(
        self, gate: ClientGate, loop: Any, shown: Shown, last_edit: dict[str, float]
    ) -> None:
        """Drags become target commands (from a driver; a spectator's are reverted)."""
        self._shown = shown
        for key, gizmo in self.gizmos.items():
            self._wire(gizmo, key, gate, loop, last_edit)

    def _wire(self, gizmo: Any, key: str, gate: ClientGate, loop: Any, last_edit: dict) -> None:
        # viser runs a plain callback in its thread pool, where the callbacks of one drag's
        # events can run in any order (its start after its update, its end before it: a
        # drag left in `dragging`, or an older pose submitted last). An async callback runs
        # in viser's event loop, in the order the messages came; it only queues the event
        # on the scene's one worker thread, which handles them in that order.
        # An update reads the gizmo's pose when it is handled (viser has set it from the
        # newest message by then), so one behind a newer update of the same client's drag
        # would submit the same pose again: it is skipped. A flood of updates then costs
        # one submit per handled batch, not one per message (5 000/s starved the watchers).
        @gizmo.on_update
        async def _(event: viser.TransformControlsEvent) -> None:
            if _phase(event) == "update":
                self._updates.queued(key, event.client_id)
            self._events.submit(handle, event).add_done_callback(_log_failure)

        def handle(event: viser.TransformControlsEvent) -> None:
            phase = _phase(event)
            if phase == "update" and self._updates.superseded(key, event.client_id):
                return
            if phase == "start":
                if event.client_id is not None and event.client_id not in self._connected():
                    return  # it left before its drag's start was handled (forget_client)
                self.dragging[key] = event.client_id
                self.stale_drags.discard(key)
            elif phase == "end":
                self.dragging.pop(key, None)
                if key in self.stale_drags:  # the drag that a reset interrupted ends
                    self.stale_drags.discard(key)
                    self.revert_gizmo(key)
                    return
            if event.client_id is None:
                return  # a server-side pose write
            if not gate.roles.may_drive(event.client_id):
                self.dragging.pop(key, None)
                self.revert_gizmo(key)  # publisher puts it back
                return
            if key in self.stale_drags:
                return  # a drag started before a reset: its updates are stale

            def submit() -> None:
                position = finite_vector(gizmo.position, f"{key} gizmo position")
                if key != "base":
                    near_target(position, loop.snapshot.q[0:3], f"the {key} position")
                R = rotation_from_wxyz(gizmo.wxyz)
                if key == "ee":
                    if self.on_ee_edit is not None:
                        self.on_ee_edit()
                    if self.ee_target is not None:  # supervisory: the pending target
                        self.ee_target.move(p_world_ee=position, R_world_ee=R)
                    else:
                        loop.update_targets(p_world_ee=position, R_world_ee=R)
                elif key == "base":
                    loop.update_targets(R_world_base=R)
                else:
                    loop.update_targets(obstacle_center=position)

            if gate.command(event, submit):
                if key == "ee":
                    last_edit["ee_gizmo"] = time.monotonic()
            else:
                self.revert_gizmo(key)

    def close(self) -> None:
        """Stop handling gizmo events (the server has stopped): queued ones are dropped."""
        self._events.shutdown(wait=True, cancel_futures=True)

    def revert_gizmo(self, key: str) -> None:
        """Forget what the gizmo shows: the publisher writes the loop's targets back."""
        for suffix in ("", "_wxyz"):
            self._shown.forget(f"gizmo:{key}{suffix}")

    def interrupt_drags(self, keys: tuple[str, ...] | None = None) -> None:
        """Ignore a drag in progress (of the gizmos ``keys``, None: all) until it ends:
        after a reset it started from the old targets; after leaving supervisory mode
        ("ee") it edited a pending target that was discarded, and its end, which comes
        after the untick, must not move the robot."""
        dragged = [key for key in self.dragging if keys is None or key in keys]
        self.stale_drags.update(dragged)
        for key in dragged:
            self.revert_gizmo(key)

    def forget_client(self, client_id: int) -> None:
        """A client left mid-drag: its targets stay where they were; forget the drag.

        Queued behind the gizmo events already waiting, on the one thread that writes
        ``dragging``: a start of this client still queued is handled first, and one
        handled later sees the client gone (viser drops it from its clients before it
        calls the disconnect callbacks) and is ignored. Done directly, from the
        disconnect callback's thread, a queued start re-added the drag afterwards."""

        def forget() -> None:
            for key, owner in list(self.dragging.items()):
                if owner == client_id:
                    self.dragging.pop(key, None)

        try:
            self._events.submit(forget).add_done_callback(_log_failure)
        except RuntimeError:  # the server has stopped: nothing handles drags any more
            forget()

    def drain_events(self, timeout: float = 10.0) -> None:
        """Wait until the gizmo events (and forgotten clients) queued so far are handled."""
        self._events.submit(lambda: None).result(timeout)

    # ------------------------------------------------------------------ posing

    def update(self, snap: Snapshot, shown: Shown) -> None:
        """Pose the robot, the ghost, the desired base frame, the gizmos and the obstacle."""
        q, t = snap.q, snap.targets
        self.base_frame.position = q[0:3]
        self.base_frame.wxyz = base_wxyz(q)
        self.poser.update(self.robot.theta(q))
        if snap.ghost is not None:
            self.ghost_frame.position = snap.ghost.q[0:3]
            self.ghost_frame.wxyz = base_wxyz(snap.ghost.q)
            self.ghost_poser.update(self.robot.theta(snap.ghost.q))
        shown.set("ghost_visible", self.ghost_frame, "visible", snap.ghost is not None)

        wxyz_base_target = quat_wxyz_from_matrix(t.R_world_base)
        shown.set("desired_pos", self.desired_base, "position", q[0:3], 1e-4)
        shown.set("desired_wxyz", self.desired_base, "wxyz", wxyz_base_target, 1e-5)
        if "base" not in self.dragging:
            shown.set("gizmo:base", self.base_gizmo, "position", q[0:3], 1e-4)
            shown.set("gizmo:base_wxyz", self.base_gizmo, "wxyz", wxyz_base_target, 1e-5)
        if "ee" not in self.dragging:
            p_ee, R_ee = (
                (t.p_world_ee, t.R_world_ee) if self.ee_target is None else self.ee_target.shown()
            )
            shown.set("gizmo:ee", self.ee_gizmo, "position", p_ee, 1e-5)
            wxyz_ee = quat_wxyz_from_matrix(R_ee)
            shown.set("gizmo:ee_wxyz", self.ee_gizmo, "wxyz", wxyz_ee, 1e-5)
        if "obstacle" not in self.dragging:
            shown.set("gizmo:obstacle", self.obstacle_gizmo, "position", t.obstacle_center, 1e-5)
        shown.set("obstacle_r", self.obstacle_sphere, "radius", float(t.obstacle_radius), 1e-4)
        if snap.result is not None:
            gap = np.linalg.norm(t.obstacle_center - snap.result.p_world_ee) - t.obstacle_radius
            text = f"obstacle {gap:.2f} m from the ee"
            shown.set("obstacle_label", self.obstacle_label, "text", text)
            top = np.array([0.0, 0.0, float(t.obstacle_radius) + 0.05])
            shown.set("obstacle_label_z", self.obstacle_label, "position", top, 1e-3)

    def color_constraints(self, snap: Snapshot, shown: Shown) -> dict[str, Activity]:
        """Tint the links and joints by their most active constraint (see :mod:`.overlay`)."""
        return self.overlay.update(snap, shown)

    def draw_trail(self, points: np.ndarray) -> None:
        """The end effector's recent positions (k, 3) as line segments."""
        if len(points) >= 2:
            self.trail.points = np.stack((points[:-1], points[1:]), axis=1)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


class UrdfPoser:
    """Sets only the actuated joint frames of a :class:`ViserUrdf` (fast path).

    ``ViserUrdf.update_cfg`` recomputes every frame through yourdfpy; at 30–60 Hz that
    costs the control loop GIL time, so this writes the few moving frames directly.
    Falls back to ``update_cfg`` if viser's internals differ.
    """

    def __init__(self, vis: ViserUrdf, robot: RobotModel) -> None:
        self.vis = vis
        self.robot = robot
        self.frames: dict[str, tuple[str, np.ndarray, str]] = {}  # joint -> (node, offset, link)
        self.axes: dict[str, np.ndarray] = {}  # joint -> its axis in its child link's frame
        self._items: list[tuple[Any, int, str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        joints, frames, self._urdf_names = urdf_joint_frames(vis)
        by_name = {j.name: (j, f) for j, f in zip(joints, frames, strict=False)}
        for i, name in enumerate(robot.joint_names):
            if name not in by_name:
                self._items = []
                break
            joint, frame = by_name[name]
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin)
            axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), float)
            q_origin = quat_wxyz_from_matrix(origin[:3, :3])
            self._items.append(
                (frame, i, joint.type, q_origin, origin[:3, :3], origin[:3, 3].copy(), axis)
            )
            children = [j for j in joints if j.parent == joint.child]
            offset = (
                np.asarray(children[0].origin)[:3, 3].copy()
                if children and children[0].origin is not None
                else np.zeros(3)
            )
            self.frames[name] = (frame.name, offset, joint.child)
            self.axes[name] = axis
        # Once through update_cfg: the fixed joints' frames (an arm's mount on its bus, a
        # hand on its flange) are placed there only; the fast path moves the actuated ones.
        if self._urdf_names:
            order = [robot.joint_names.index(n) for n in self._urdf_names]
            vis.update_cfg(np.asarray(robot.q_home_theta)[order])

    def update(self, theta: np.ndarray) -> None:
        if not self._items:
            order = [self.robot.joint_names.index(n) for n in self._urdf_names]
            self.vis.update_cfg(theta[order])
            return
        for frame, i, kind, q_origin, R_origin, t_origin, axis in self._items:
            angle = float(theta[i])
            if kind == "prismatic":
                frame.wxyz = q_origin
                frame.position = t_origin + R_origin @ (axis * angle)
            else:
                half = 0.5 * angle
                q_joint = np.concatenate(([np.cos(half)], np.sin(half) * axis))
                frame.wxyz = _quat_mul(q_origin, q_joint)
                frame.position = t_origin
