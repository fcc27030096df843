"""The viser scene and panel of the sandbox, and the publisher that refreshes them.

Callbacks only validate input and hand commands to the :class:`~.loop.ControlLoop`
(they never call the planner); :meth:`SandboxGui.publish` reads the loop's latest
immutable snapshot and updates the scene and panel at 30–60 Hz in its own thread.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
import viser
import yourdfpy
from viser.extras import ViserUrdf

from space_teleop.planner.errors import InvalidTarget, SpaceTeleopError
from space_teleop.planner.lie import quat_wxyz_from_matrix
from space_teleop.planner.model import RobotModel

from .loop import ControlLoop, Snapshot, solver_names
from .presets import PRESET_NAMES

log = logging.getLogger(__name__)

GREEN = (60, 180, 75)  # inactive
AMBER = (255, 170, 0)  # in its buffer zone
RED = (220, 40, 40)  # at (or past) the limit
LEGEND = (
    "**Constraint markers** (spheres on joints and links): "
    "<span style='color:rgb(60,180,75)'>●</span> inactive · "
    "<span style='color:rgb(255,170,0)'>●</span> in buffer · "
    "<span style='color:rgb(220,40,40)'>●</span> at the limit"
)
PLOT_SECONDS = 10.0  # [s] of history in the live plots
NOTICE_SECONDS = 10.0  # [s] a loop notice stays in the status panel
TRAIL_POINTS = 300
GHOST_OFF = "off"

# PlannerSettings fields exposed as sliders: (field, label, min, max, step)
GAIN_SLIDERS = (
    ("attitude_gain", "K_b attitude gain [1/s]", 0.0, 10.0, 0.1),
    ("attitude_max_rate", "max ‖ω̃‖ [rad/s]", 0.0, 0.3, 0.005),
    ("ee_gain", "K_e end-effector gain [1/s]", 0.0, 10.0, 0.1),
    ("ee_max_speed", "max ee speed [m/s]", 0.0, 0.5, 0.01),
    ("constraint_weight", "constraint weight w_c", 0.0, 100.0, 0.5),
    ("constraint_gain", "constraint gain k_c [1/s]", 0.0, 10.0, 0.1),
    ("joint_limit_buffer", "joint-limit buffer [rad]", 0.01, 0.5, 0.01),
    ("clearance_buffer", "clearance buffer [m]", 0.01, 0.5, 0.01),
    ("damping_max", "damping λ_max", 0.0, 0.2, 0.005),
)
SWITCHES = (
    ("attitude_enabled", "attitude task"),
    ("joint_limits_enabled", "joint-limit constraints"),
    ("velocity_limits_enabled", "joint-speed constraints"),
    ("clearance_enabled", "clearance constraints"),
    ("hard_stage", "hard stage (final bound enforcement)"),
)


class Roles:
    """Who may drive: everyone (default) or, with ``view_only``, one driver at a time.

    Rule with ``view_only``: the earliest-connected client still present drives; every
    other client is a spectator whose inputs are rejected (and reverted). When the
    driver leaves, the next-oldest client becomes the driver.
    """

    def __init__(self, view_only: bool = False) -> None:
        self.view_only = view_only
        self._clients: list[int] = []
        self._lock = threading.Lock()

    def add(self, client_id: int) -> None:
        with self._lock:
            if client_id not in self._clients:
                self._clients.append(client_id)

    def remove(self, client_id: int) -> None:
        with self._lock:
            if client_id in self._clients:
                self._clients.remove(client_id)

    @property
    def clients(self) -> tuple[int, ...]:
        with self._lock:
            return tuple(self._clients)

    def may_drive(self, client_id: int | None) -> bool:
        if client_id is None or not self.view_only:
            return True  # server-side changes, or everybody drives
        with self._lock:
            return bool(self._clients) and self._clients[0] == client_id

    def describe(self, client_id: int) -> str:
        n = len(self.clients)
        others = f"{n} client{'s' if n != 1 else ''} connected"
        if not self.view_only:
            return f"**Role: driver** (all clients may drive; {others})"
        if self.may_drive(client_id):
            return f"**Role: driver** (view-only mode: you are the only driver; {others})"
        return (
            f"**Role: spectator** (view-only mode: the first connected client drives; "
            f"you take over when it leaves; {others})"
        )


def _same_kind(value: Any, reference: Any) -> bool:
    """``value`` has the GUI element's value type (numbers interchangeable, tuples alike)."""
    if isinstance(reference, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(reference, bool)
    if isinstance(reference, int | float):
        return isinstance(value, int | float)
    if isinstance(reference, tuple):
        return (
            isinstance(value, tuple)
            and len(value) == len(reference)
            and all(_same_kind(v, r) for v, r in zip(value, reference, strict=True))
        )
    return type(value) is type(reference)


def _restore(handle: Any, value: Any) -> None:
    """Put ``value`` back into a GUI handle whose stored value a client corrupted."""
    handle._impl.value = value  # viser already replaced it: its setter would fail
    handle.value = value  # and send the valid value back to the browsers


def _rpy_deg(R: np.ndarray) -> tuple[float, float, float]:
    r = np.rad2deg(pin.rpy.matrixToRpy(np.asarray(R)))
    return (float(r[0]), float(r[1]), float(r[2]))


def _matrix_from_rpy_deg(rpy: tuple[float, float, float]) -> np.ndarray:
    return pin.rpy.rpyToMatrix(*np.deg2rad(np.asarray(rpy, dtype=float)))


def _is_degrees(kind: str) -> bool:
    return kind != "prismatic"


class SandboxGui:
    """Builds the scene and panel on ``server`` and refreshes them from ``loop``."""

    def __init__(
        self,
        server: viser.ViserServer,
        loop: ControlLoop,
        robot: RobotModel,
        roles: Roles,
        publish_rate: float = 30.0,
    ) -> None:
        self.server = server
        self.loop = loop
        self.robot = robot
        self.roles = roles
        self.publish_rate = publish_rate
        self._data = robot.model.createData()  # own data: the loop's planner uses robot.data
        self._joint_ids = [robot.model.getJointId(name) for name in robot.joint_names]
        self._dragging: dict[str, int | None] = {}  # gizmo name -> client id
        self._last_gui_edit: dict[str, float] = {}  # field -> wall time of a GUI edit
        self._role_handles: dict[int, Any] = {}
        self._shown: dict[str, Any] = {}  # last value written to each handle (avoid resend)
        self._publish_count = 0
        self._history: collections.deque[tuple[float, ...]] = collections.deque(
            maxlen=int(PLOT_SECONDS * 10)
        )
        self._trail: collections.deque[np.ndarray] = collections.deque(maxlen=TRAIL_POINTS)
        self._last_slow = 0.0
        self._last_plot = 0.0
        self.last_message = ""
        self._last_client: Any = None  # the client whose command the loop applies next
        self._notice_seen = 0  # seq of the last loop notice shown
        self._notice_shown_at = -np.inf
        self._connect_lock = threading.Lock()
        self._gone: set[int] = set()  # clients that left before their connect callback
        self._stale_drags: set[str] = set()  # gizmos dragged across a reset: ignored
        self.notifications: collections.deque[tuple[int | None, str, str]] = collections.deque(
            maxlen=50
        )  # (client id or None for all, title, body) of the latest notifications sent
        self._build_scene()
        self._build_gui()
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    # ------------------------------------------------------------------ scene

    def _build_scene(self) -> None:
        s, robot = self.server.scene, self.robot
        snap = self.loop.snapshot
        self.server.initial_camera.position = (1.2, -5.6, 3.0)
        self.server.initial_camera.look_at = (1.9, 0.0, 0.3)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        s.set_up_direction("+z")
        s.add_grid("/grid", width=8.0, height=8.0, position=(1.0, 0.0, -1.0))
        s.add_frame("/world_axes", axes_length=0.3, axes_radius=0.01)
        self.base_frame = s.add_frame("/base", axes_length=0.5, axes_radius=0.012)
        urdf = _load_urdf(robot)
        self.urdf_vis = ViserUrdf(self.server, urdf, root_node_name="/base")
        ghost_urdf = _load_urdf(robot)
        self.ghost_frame = s.add_frame("/ghost_base", show_axes=False, visible=False)
        self.ghost_vis = ViserUrdf(
            self.server,
            ghost_urdf,
            root_node_name="/ghost_base",
            mesh_color_override=(0.35, 0.6, 1.0, 0.35),
        )

        targets = snap.targets
        self.ee_gizmo = s.add_transform_controls(
            "/targets/ee",
            scale=0.35,
            position=targets.p_world_ee,
            wxyz=quat_wxyz_from_matrix(targets.R_world_ee),
            depth_test=False,
        )
        T_base = self._base_pose(snap.q)
        self.desired_base = s.add_frame(
            "/targets/base_desired",
            axes_length=0.7,
            axes_radius=0.006,
            origin_radius=0.02,
            position=T_base.translation,
            wxyz=quat_wxyz_from_matrix(targets.R_world_base),
        )
        self.base_gizmo = s.add_transform_controls(
            "/targets/base_attitude",
            scale=1.3,
            disable_axes=True,
            disable_sliders=True,
            position=T_base.translation,
            wxyz=quat_wxyz_from_matrix(targets.R_world_base),
            depth_test=False,
        )
        self.obstacle_gizmo = s.add_transform_controls(
            "/obstacle",
            scale=0.3,
            disable_rotations=True,
            position=targets.obstacle_center,
        )
        self.obstacle_sphere = s.add_icosphere(
            "/obstacle/sphere", radius=targets.obstacle_radius, color=(200, 60, 200), opacity=0.35
        )
        self.trail = s.add_line_segments(
            "/trail", points=np.zeros((1, 2, 3)), colors=(255, 200, 0), thickness=0.008
        )
        # Constraint markers: one sphere per joint and per arm link, children of the
        # URDF's link frames so they move with the arm at no publishing cost.
        self.poser = _UrdfPoser(self.urdf_vis, robot)
        self.ghost_poser = _UrdfPoser(self.ghost_vis, robot)
        self.joint_markers = {}
        self.link_markers = {}
        for name, (frame_name, child_offset, link) in self.poser.frames.items():
            self.joint_markers[name] = s.add_icosphere(
                f"{frame_name}/marker_joint", radius=0.055, color=GREEN, opacity=0.8
            )
            self.link_markers[link] = s.add_icosphere(
                f"{frame_name}/marker_link",
                radius=0.04,
                color=GREEN,
                opacity=0.8,
                position=0.5 * child_offset,
            )
        for gizmo, key in (
            (self.ee_gizmo, "ee"),
            (self.base_gizmo, "base"),
            (self.obstacle_gizmo, "obstacle"),
        ):
            self._wire_gizmo(gizmo, key)

    def _base_pose(self, q: np.ndarray) -> pin.SE3:
        quat = pin.Quaternion(q[6], q[3], q[4], q[5])  # (w, x, y, z)
        return pin.SE3(quat.toRotationMatrix(), q[0:3].copy())

    def _wire_gizmo(self, gizmo: viser.TransformControlsHandle, key: str) -> None:
        @gizmo.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            phase = getattr(event, "phase", "update")
            if phase == "start":
                self._dragging[key] = event.client_id
                self._stale_drags.discard(key)
            elif phase == "end":
                self._dragging.pop(key, None)
                if key in self._stale_drags:  # the drag that a reset interrupted ends
                    self._stale_drags.discard(key)
                    self._revert_gizmo(key)
                    return
            if event.client_id is None:
                return  # a server-side pose write
            if not self.roles.may_drive(event.client_id):
                self._dragging.pop(key, None)
                self._revert_gizmo(key)  # publisher puts it back
                return
            if key in self._stale_drags:
                return  # a drag started before a reset: its updates are stale

            def send() -> None:
                position = _finite_vector(gizmo.position, f"{key} gizmo position")
                R = pin.Quaternion(*_wxyz_normalized(gizmo.wxyz)).toRotationMatrix()
                if key == "ee":
                    self.loop.update_targets(p_world_ee=position, R_world_ee=R)
                elif key == "base":
                    self.loop.update_targets(R_world_base=R)
                else:
                    self.loop.update_targets(obstacle_center=position)

            if self._command(event, send):
                if key == "ee":
                    self._last_gui_edit["ee_gizmo"] = time.monotonic()
            else:
                self._revert_gizmo(key)

    def _revert_gizmo(self, key: str) -> None:
        """Forget what the gizmo shows: the publisher writes the loop's targets back."""
        for suffix in ("", "_wxyz"):
            self._shown.pop(f"gizmo:{key}{suffix}", None)

    # ------------------------------------------------------------------ panel

    def _build_gui(self) -> None:
        gui, robot, snap = self.server.gui, self.robot, self.loop.snapshot
        gui.configure_theme(control_width="large")
        tabs = gui.add_tab_group()
        self.tab_control = tabs.add_tab("Control")
        with self.tab_control:
            self.status = gui.add_markdown("starting…")
            names = solver_names() or (snap.settings.solver,)
            self.algorithm = gui.add_dropdown(
                "Algorithm", names, initial_value=snap.settings.solver
            )
            self._on(self.algorithm, self._on_algorithm)
            self.pose_task = gui.add_checkbox(
                "Pose task (ee orientation)", snap.settings.ee_orientation_weight > 0.0
            )
            self._on(self.pose_task, self._on_pose_task)
            buttons = gui.add_button_group("Run", ("Pause", "Resume", "Step", "Reset"))
            self._on(buttons, self._on_run_button, "on_click")
            with gui.add_folder("End-effector target"):
                t = snap.targets
                self.ee_position = gui.add_vector3(
                    "Position [m]", tuple(np.round(t.p_world_ee, 4)), step=0.01
                )
                self.ee_rpy = gui.add_vector3(
                    "Orientation rpy [°]", tuple(np.round(_rpy_deg(t.R_world_ee), 2)), step=1.0
                )
                self._on(self.ee_position, self._on_ee_position)
                self._on(self.ee_rpy, self._on_ee_rpy)
            with gui.add_folder("Base attitude target"):
                self.base_rpy = gui.add_vector3(
                    "Attitude rpy [°]", tuple(np.round(_rpy_deg(t.R_world_base), 2)), step=1.0
                )
                self._on(self.base_rpy, self._on_base_rpy)
            with gui.add_folder("Presets"):
                self.preset = gui.add_dropdown("Motion", PRESET_NAMES)
                preset_buttons = gui.add_button_group("Preset", ("Start", "Stop"))
                self._on(preset_buttons, self._on_preset, "on_click")
            with gui.add_folder("Obstacle"):
                self.obstacle_radius = gui.add_slider(
                    "Radius [m]", 0.05, 1.0, 0.01, float(t.obstacle_radius)
                )
                self._on(self.obstacle_radius, self._on_obstacle_radius)
            with gui.add_folder("Comparison"):
                self.ghost_solver = gui.add_dropdown(
                    "Ghost solver", (GHOST_OFF, *names), initial_value=GHOST_OFF
                )
                self._on(self.ghost_solver, self._on_ghost)
                self.ghost_status = gui.add_markdown("Ghost robot: off")
            with gui.add_folder("Gains and weights", expand_by_default=False):
                self.gain_handles = {}
                for field, label, lo, hi, step in GAIN_SLIDERS:
                    value = float(np.clip(getattr(snap.settings, field), lo, hi))
                    handle = gui.add_slider(label, lo, hi, step, value)
                    self._on(handle, self._setting_callback(field, handle))
                    self.gain_handles[field] = handle
                for field, label in SWITCHES:
                    handle = gui.add_checkbox(label, bool(getattr(snap.settings, field)))
                    self._on(handle, self._setting_callback(field, handle))
                    self.gain_handles[field] = handle

        with tabs.add_tab("Limits"):
            gui.add_markdown(
                "Narrow or widen each joint's range (bounded by the URDF limits); the "
                "planner uses the new bounds at the next step."
            )
            self.limit_sliders: dict[int, viser.GuiMultiSliderHandle] = {}
            for i, joint in enumerate(robot.joints):
                if not joint.bounded:
                    gui.add_markdown(f"{joint.name}: continuous (no range)")
                    continue
                scale = np.rad2deg(1.0) if _is_degrees(joint.kind) else 1.0
                unit = "°" if _is_degrees(joint.kind) else "m"
                lo, hi = float(joint.lower * scale), float(joint.upper * scale)
                step = 0.5 if _is_degrees(joint.kind) else 0.005
                slider = gui.add_multi_slider(
                    f"{joint.name} [{unit}]", lo, hi, step, (lo, hi), min_range=step
                )
                self._on(slider, self._limit_callback(i, slider, scale))
                self.limit_sliders[i] = slider
            self.joint_table = gui.add_markdown("")

        with tabs.add_tab("Constraints"):
            gui.add_markdown(LEGEND)
            self.constraint_list = gui.add_markdown("no active constraint")

        with tabs.add_tab("Plots"):
            self.plots = self._build_plots()

        with tabs.add_tab("Teaching"):
            self.teaching = gui.add_markdown("waiting for the first step…")

        with tabs.add_tab("Loop"):
            self.loop_stats = gui.add_markdown("")

    def _build_plots(self) -> dict[str, viser.GuiUplotHandle]:
        gui = self.server.gui
        x = np.zeros(2)
        specs = {
            "attitude": ("Base attitude error [deg]", ("main", "ghost")),
            "ee": ("End-effector error [mm]", ("main", "ghost")),
            "activation": ("Max activation", ("joint position", "joint speed", "clearance")),
            "speed": ("‖θ̇‖ [rad/s]", ("main", "ghost")),
            "momentum": ("Momentum residual ‖h − h0‖", ("main",)),
        }
        colors = ("#d62728", "#1f77b4", "#2ca02c")
        plots = {}
        for key, (title, labels) in specs.items():
            series = [{"label": "t [s]"}] + [
                {"label": label, "stroke": colors[i], "width": 2} for i, label in enumerate(labels)
            ]
            plots[key] = gui.add_uplot(
                data=(x, *[np.zeros(2) for _ in labels]),
                series=tuple(series),
                title=title,
                scales={"x": {"time": False}},
                aspect=2.0,
            )
        return plots

    # ------------------------------------------------------------------ callbacks

    def _on(self, handle: Any, callback: Callable[[Any], None], kind: str = "on_update") -> None:
        """Register ``callback`` on ``handle``, guarded against malformed client messages.

        viser stores whatever value a client sends before our callback runs; a value
        of another type than the element's own (e.g. a file upload sent to a slider)
        is put back to the last valid value and the sender told. Anything a callback
        still raises is logged in one line: the loop and the other clients go on.
        """
        last_valid = {"value": handle.value}

        def guarded(event: Any) -> None:
            value = handle.value
            if not _same_kind(value, last_valid["value"]):
                _restore(handle, last_valid["value"])
                self._notify(event, "Rejected", f"malformed value for '{handle.label}'")
                return
            try:
                callback(event)
            except Exception as exc:  # a bad message must not reach the log as a traceback
                log.error("GUI callback for '%s' failed: %r", handle.label, exc)
                _restore(handle, last_valid["value"])
                self._notify(event, "Rejected", f"could not apply '{handle.label}'")
                return
            last_valid["value"] = handle.value

        getattr(handle, kind)(guarded)

    def _command(self, event: Any, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> bool:
        """Forward a command to the loop; show a rejection to the client that sent it."""
        client_id = getattr(event, "client_id", None)
        if not self.roles.may_drive(client_id):
            self._notify(event, "Spectator", "Only the driver may change the robot's targets.")
            return False
        try:
            fn(*args, **kwargs)
        except SpaceTeleopError as exc:
            self.last_message = f"rejected: {exc}"
            self._notify(event, "Rejected", str(exc))
            return False
        client = getattr(event, "client", None)
        if client is not None:
            self._last_client = client
        return True

    def _notify(self, event: Any, title: str, body: str) -> None:
        self._notify_client(getattr(event, "client", None), title, body)

    def _notify_client(self, client: Any, title: str, body: str) -> None:
        """A red notification in ``client``'s browser (``None``: nobody to tell)."""
        if client is None:
            return
        self.notifications.append((client.client_id, title, body))
        try:
            client.add_notification(title, body, auto_close_seconds=5.0, color="red")
        except Exception:  # the client may have just left
            log.debug("notification to a leaving client failed", exc_info=True)

    def _show_notice(self, snap: Snapshot, now: float) -> None:
        """Tell the user about a new loop notice: a command rejected in the loop or a
        failed motion goes to the client that sent the last command (everyone if it
        left); a planner failure goes to every client."""
        notice = snap.notice
        if notice is None or notice.seq <= self._notice_seen:
            return
        self._notice_seen = notice.seq
        self._notice_shown_at = now
        title = {"planner": "Planner error", "motion": "Motion stopped"}.get(
            notice.source, "Command rejected"
        )
        clients = dict(self.server.get_clients())
        last = self._last_client
        caused = notice.source in ("command", "motion")
        if caused and last is not None and last.client_id in clients:
            clients = {last.client_id: last}
        for client in clients.values():
            self._notify_client(client, title, notice.text)

    def _spectator(self, event: Any) -> bool:
        """True if this event must be ignored: a spectator's input (the client is told)
        or the echo of a server-side write (viser calls callbacks with no client then)."""
        client_id = getattr(event, "client_id", None)
        if client_id is None:
            return True
        if self.roles.may_drive(client_id):
            return False
        self._notify(event, "Spectator", "Only the driver may change the sandbox.")
        return True

    def _on_algorithm(self, event: viser.GuiEvent) -> None:
        if self._spectator(event):
            if event.client_id is not None:
                self.algorithm.value = self.loop.snapshot.settings.solver
            return
        if not self._command(event, self.loop.set_solver, self.algorithm.value):
            self.algorithm.value = self.loop.snapshot.settings.solver  # keep the last valid

    def _on_pose_task(self, event: viser.GuiEvent) -> None:
        if self._spectator(event):
            self.pose_task.value = self.loop.snapshot.settings.ee_orientation_weight > 0.0
            return
        weight = 1.0 if self.pose_task.value else 0.0
        self._command(event, self.loop.update_settings, ee_orientation_weight=weight)

    def _on_run_button(self, event: viser.GuiEvent) -> None:
        if self._spectator(event):
            return
        action = event.target.value
        actions = {
            "Pause": self.loop.pause,
            "Resume": self.loop.resume,
            "Step": self.loop.single_step,
            "Reset": self.loop.reset,
        }
        if action not in actions:
            self._notify(event, "Rejected", f"unknown action {action!r}")
            return
        if self._command(event, actions[action]) and action == "Reset":
            self._trail.clear()
            self._history.clear()
            self._last_gui_edit.clear()
            # A drag in progress started from the old targets: ignore it until it ends.
            self._stale_drags.update(self._dragging)
            for key in list(self._dragging):
                self._revert_gizmo(key)

    def _on_ee_position(self, event: viser.GuiEvent) -> None:
        if self._spectator(event):
            self._shown.pop("ee_position", None)
            return
        typed = np.array(event.target.value, dtype=float)

        def send() -> None:
            # Components the user did not touch keep their exact value (the field rounds).
            _finite_vector(typed, "target 'p_world_ee' position")
            shown = self._shown.get("ee_position")
            target = self.loop.snapshot.targets.p_world_ee.copy()
            if shown is not None:
                changed = np.abs(typed - np.asarray(shown, dtype=float)) > 1e-9
                target[changed] = typed[changed]
            else:
                target = typed
            self.loop.update_targets(p_world_ee=target)

        if self._command(event, send):
            self._last_gui_edit["ee_position"] = time.monotonic()
            self._shown["ee_position"] = tuple(typed)
        else:
            self._revert_field("ee_position")

    def _on_ee_rpy(self, event: viser.GuiEvent) -> None:
        self._on_rpy(event, "ee_rpy", "R_world_ee")

    def _on_base_rpy(self, event: viser.GuiEvent) -> None:
        self._on_rpy(event, "base_rpy", "R_world_base")

    def _on_rpy(self, event: viser.GuiEvent, key: str, field: str) -> None:
        if self._spectator(event):
            self._shown.pop(key, None)
            return

        def send() -> None:
            rpy = _finite_vector(event.target.value, "roll, pitch, yaw")
            self.loop.update_targets(**{field: _matrix_from_rpy_deg(rpy)})

        if self._command(event, send):
            self._last_gui_edit[key] = time.monotonic()
        else:
            self._revert_field(key)

    def _revert_field(self, key: str) -> None:
        """After a rejected edit: the publisher writes the last valid value back."""
        self._shown.pop(key, None)
        self._last_gui_edit.pop(key, None)

    def _on_preset(self, event: viser.GuiEvent) -> None:
        if self._spectator(event):
            return
        if event.target.value == "Stop":
            self._command(event, self.loop.set_motion, None)
            return
        if event.target.value != "Start":
            self._notify(event, "Rejected", f"unknown action {event.target.value!r}")
            return
        shoulder = self._joint_positions(self.loop.snapshot.q)[0]
        if not self._command(event, self.loop.start_preset, self.preset.value, shoulder):
            self.preset.value = PRESET_NAMES[0]

    def _on_obstacle_radius(self, event: viser.GuiEvent) -> None:
        if self._spectator(event):
            self.obstacle_radius.value = float(self.loop.snapshot.targets.obstacle_radius)
            return
        if not self._command(event, self.loop.update_targets, obstacle_radius=event.target.value):
            self.obstacle_radius.value = float(self.loop.snapshot.targets.obstacle_radius)

    def _on_ghost(self, event: viser.GuiEvent) -> None:
        if self._spectator(event):
            ghost = self.loop.snapshot.ghost
            self.ghost_solver.value = GHOST_OFF if ghost is None else ghost.solver
            return
        value = self.ghost_solver.value
        if not self._command(
            event, self.loop.set_ghost_solver, None if value == GHOST_OFF else value
        ):
            ghost = self.loop.snapshot.ghost
            self.ghost_solver.value = GHOST_OFF if ghost is None else ghost.solver

    def _setting_callback(self, field: str, handle: Any) -> Callable[[viser.GuiEvent], None]:
        def callback(event: viser.GuiEvent) -> None:
            if self._spectator(event):
                handle.value = type(handle.value)(getattr(self.loop.snapshot.settings, field))
                return
            if not self._command(event, self.loop.update_settings, **{field: handle.value}):
                # Keep the last valid value (the loop kept it too).
                handle.value = type(handle.value)(getattr(self.loop.snapshot.settings, field))

        return callback

    def _limit_callback(
        self, i: int, slider: viser.GuiMultiSliderHandle, scale: float
    ) -> Callable[[viser.GuiEvent], None]:
        def callback(event: viser.GuiEvent) -> None:
            snap = self.loop.snapshot
            if self._spectator(event):
                slider.value = (snap.lower[i] * scale, snap.upper[i] * scale)
                return
            lo, hi = (float(v) / scale for v in slider.value)
            # The slider rounds to its step: clamp into the URDF range before sending
            # (only a rounding's worth: a client sending far-out values is rejected).
            step = 1.0 / scale
            if self.robot.lower[i] - step <= lo < self.robot.lower[i]:
                lo = float(self.robot.lower[i])
            if self.robot.upper[i] < hi <= self.robot.upper[i] + step:
                hi = float(self.robot.upper[i])
            if not self._command(event, self.loop.set_joint_range, i, lo, hi):
                slider.value = (snap.lower[i] * scale, snap.upper[i] * scale)
                self._shown.pop(f"limit:{i}", None)

        return callback

    def _on_connect(self, client: viser.ClientHandle) -> None:
        # viser runs connect and disconnect callbacks concurrently (thread pool): a tab
        # handle may be entered by one thread at a time, and a client may be gone before
        # its connect callback runs. Both callbacks change roles under one lock.
        with self._connect_lock:
            if client.client_id in self._gone:  # it left before this callback ran
                self._gone.discard(client.client_id)
                return
            self.roles.add(client.client_id)
            with self.tab_control:
                handle = client.gui.add_markdown(self.roles.describe(client.client_id), order=-1.0)
            self._role_handles[client.client_id] = handle
        self._refresh_roles()

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._connect_lock:
            self.roles.remove(client.client_id)
            if self._role_handles.pop(client.client_id, None) is None:
                self._gone.add(client.client_id)  # its connect callback has not run yet
        if self._last_client is not None and self._last_client.client_id == client.client_id:
            self._last_client = None
        # A client leaving mid-drag: its targets stay where they were; forget the drag.
        for key, owner in list(self._dragging.items()):
            if owner == client.client_id:
                self._dragging.pop(key, None)
        self._refresh_roles()

    def _refresh_roles(self) -> None:
        for client_id, handle in list(self._role_handles.items()):
            try:
                handle.content = self.roles.describe(client_id)
            except Exception:  # a client disconnecting concurrently
                log.debug("role update failed", exc_info=True)

    # ------------------------------------------------------------------ publishing

    def _joint_positions(self, q: np.ndarray) -> np.ndarray:
        """(n, 3) world positions of the joints (own pinocchio data)."""
        pin.forwardKinematics(self.robot.model, self._data, q)
        return np.array([self._data.oMi[j].translation for j in self._joint_ids])

    def _set(self, key: str, handle: Any, attr: str, value: Any, tol: float = 1e-6) -> None:
        """Write ``handle.attr = value`` only when it changed (saves websocket traffic)."""
        old = self._shown.get(key)
        if old is not None:
            if isinstance(value, str | bool):
                if old == value:
                    return
            elif np.shape(old) == np.shape(value) and (
                np.max(np.abs(np.subtract(old, value)), initial=0.0) <= tol
            ):
                return
        setattr(handle, attr, value)
        self._shown[key] = value.copy() if isinstance(value, np.ndarray) else value

    def publish(self) -> None:
        """Refresh the scene and panel from the loop's latest snapshot."""
        snap = self.loop.snapshot
        now = time.monotonic()
        self._publish_count += 1
        with self.server.atomic():
            self._publish_robot(snap, now)
        if now - self._last_plot >= 0.1:
            self._last_plot = now
            self._publish_plots_and_trail(snap)
            self._publish_constraints(snap)
        self._show_notice(snap, now)
        if now - self._last_slow >= 0.25:
            self._last_slow = now
            self._publish_panel(snap, now)

    def _publish_robot(self, snap: Snapshot, now: float) -> None:
        q, t = snap.q, snap.targets
        T_base = self._base_pose(q)
        self.base_frame.position = T_base.translation
        self.base_frame.wxyz = quat_wxyz_from_matrix(T_base.rotation)
        self.poser.update(self.robot.theta(q))
        if snap.ghost is not None:
            Tg = self._base_pose(snap.ghost.q)
            self.ghost_frame.position = Tg.translation
            self.ghost_frame.wxyz = quat_wxyz_from_matrix(Tg.rotation)
            self.ghost_poser.update(self.robot.theta(snap.ghost.q))
        self._set("ghost_visible", self.ghost_frame, "visible", snap.ghost is not None)

        wxyz_base_target = quat_wxyz_from_matrix(t.R_world_base)
        self._set("desired_pos", self.desired_base, "position", T_base.translation, 1e-4)
        self._set("desired_wxyz", self.desired_base, "wxyz", wxyz_base_target, 1e-5)
        if "base" not in self._dragging:
            self._set("gizmo:base", self.base_gizmo, "position", T_base.translation, 1e-4)
            self._set("gizmo:base_wxyz", self.base_gizmo, "wxyz", wxyz_base_target, 1e-5)
        if "ee" not in self._dragging:
            self._set("gizmo:ee", self.ee_gizmo, "position", t.p_world_ee, 1e-5)
            self._set(
                "gizmo:ee_wxyz", self.ee_gizmo, "wxyz", quat_wxyz_from_matrix(t.R_world_ee), 1e-5
            )
        if "obstacle" not in self._dragging:
            self._set("gizmo:obstacle", self.obstacle_gizmo, "position", t.obstacle_center, 1e-5)
        self._set("obstacle_r", self.obstacle_sphere, "radius", float(t.obstacle_radius), 1e-4)

        pin.forwardKinematics(self.robot.model, self._data, q)
        pin.updateFramePlacement(self.robot.model, self._data, self.robot.ee_frame_id)
        self._trail.append(self._data.oMf[self.robot.ee_frame_id].translation.copy())

    def _publish_constraints(self, snap: Snapshot) -> None:
        levels: dict[str, float] = {}
        result = snap.result
        rows = []
        if result is not None:
            c = result.constraints
            for name, kind, margin, h in zip(c.names, c.kinds, c.margin, c.activation, strict=True):
                token = name.split(" ")[0].split("–")[0]
                level = 2.0 if (h >= 1.0 or margin <= 0.0) else (1.0 if h > 0.0 else 0.0)
                levels[token] = max(levels.get(token, 0.0), level)
                if h > 0.0:
                    rows.append((h, name, kind, margin))
        colors = {0.0: GREEN, 1.0: AMBER, 2.0: RED}
        for name, handle in (*self.joint_markers.items(), *self.link_markers.items()):
            self._set(f"marker:{name}", handle, "color", colors[levels.get(name, 0.0)])
        if rows:
            rows.sort(key=lambda r: -r[0])
            unit = {"joint_position": "rad", "joint_velocity": "rad/s", "clearance": "m"}
            lines = ["| constraint | kind | margin | activation |", "|---|---|---|---|"]
            for h, name, kind, margin in rows[:20]:
                state = "at limit" if (h >= 1.0 or margin <= 0.0) else "in buffer"
                lines.append(
                    f"| {name} | {kind} | {margin:+.4f} {unit.get(kind, '')} | {h:.2f} ({state}) |"
                )
            text = f"**Active constraints ({len(rows)})**\n\n" + "\n".join(lines)
        else:
            text = "no active constraint"
        self._set("constraints", self.constraint_list, "content", text)

    def _publish_plots_and_trail(self, snap: Snapshot) -> None:
        result, ghost = snap.result, snap.ghost
        if result is not None:
            gr = ghost.result if ghost is not None else None

            def att(r: Any) -> float:
                return float(np.rad2deg(np.linalg.norm(r.attitude_error))) if r else 0.0

            def ee(r: Any) -> float:
                return float(1e3 * np.linalg.norm(r.ee_position_error)) if r else 0.0

            c = result.constraints
            act = {"joint_position": 0.0, "joint_velocity": 0.0, "clearance": 0.0}
            for kind, h in zip(c.kinds, c.activation, strict=True):
                if kind in act:
                    act[kind] = max(act[kind], float(h))
            self._history.append(
                (
                    snap.t,
                    att(result),
                    att(gr),
                    ee(result),
                    ee(gr),
                    *act.values(),
                    float(np.linalg.norm(snap.dtheta)),
                    float(np.linalg.norm(ghost.dtheta)) if ghost is not None else 0.0,
                    snap.momentum_residual,
                )
            )
        if len(self._history) >= 2:
            # Row copies: viser sends the arrays' buffers, so they must be contiguous.
            h = np.ascontiguousarray(np.array(self._history, dtype=np.float64).T)
            t = h[0]
            self.plots["attitude"].data = (t, h[1], h[2])
            self.plots["ee"].data = (t, h[3], h[4])
            self.plots["activation"].data = (t, h[5], h[6], h[7])
            self.plots["speed"].data = (t, h[8], h[9])
            self.plots["momentum"].data = (t, h[10])
        if len(self._trail) >= 2:
            pts = np.array(self._trail)
            self.trail.points = np.stack((pts[:-1], pts[1:]), axis=1)

    def _publish_panel(self, snap: Snapshot, now: float) -> None:
        result, s = snap.result, snap.settings
        lines = [
            f"**t = {snap.t:.2f} s** · solver **{s.solver}** · "
            + ("⏸ paused" if snap.paused else "▶ running")
        ]
        if result is not None:
            att = np.rad2deg(np.linalg.norm(result.attitude_error))
            ee = 1e3 * np.linalg.norm(result.ee_position_error)
            lines.append(f"attitude error {att:.3f}° · ee error {ee:.1f} mm")
            if result.ee_out_of_reach:
                lines.append(
                    "⚠ **target out of reach**: the arm stretches toward it as far as it can"
                )
            if result.hard_stage_engaged:
                lines.append("hard stage engaged (command clipped to the bounds)")
        stats = self.loop.stats()
        if not getattr(self.loop, "running", True):
            lines.append("⚠ **the control loop is not running** (see the server log)")
        if stats.behind:
            lines.append(f"⚠ **control loop behind** ({stats.overruns} overruns)")
        if snap.error:
            lines.append(f"⚠ planner: {snap.error} (arm held)")
        if snap.notice is not None and now - self._notice_shown_at < NOTICE_SECONDS:
            lines.append(f"⚠ {snap.notice.text}")
        if self.last_message:
            lines.append(self.last_message)
        self._set("status", self.status, "content", "\n\n".join(lines))

        # Numeric target fields follow the targets unless the user just typed in them.
        t = snap.targets
        recent = {k for k, v in self._last_gui_edit.items() if now - v < 1.5}
        for key, handle, value in (
            ("ee_position", self.ee_position, tuple(np.round(t.p_world_ee, 4))),
            ("ee_rpy", self.ee_rpy, tuple(np.round(_rpy_deg(t.R_world_ee), 2))),
            ("base_rpy", self.base_rpy, tuple(np.round(_rpy_deg(t.R_world_base), 2))),
        ):
            if key not in recent:
                self._set(key, handle, "value", value, 1e-3)
        for key, handle in self.limit_sliders.items():
            scale = np.rad2deg(1.0) if _is_degrees(self.robot.joints[key].kind) else 1.0
            value = (float(snap.lower[key] * scale), float(snap.upper[key] * scale))
            if abs(handle.value[0] - value[0]) > 0.3 or abs(handle.value[1] - value[1]) > 0.3:
                self._set(f"limit:{key}", handle, "value", value, 1e-3)
        self._set("algorithm", self.algorithm, "value", s.solver)

        theta = self.robot.theta(snap.q)
        rows = ["| joint | θ | range |", "|---|---|---|"]
        for i, joint in enumerate(self.robot.joints):
            scale, unit = (np.rad2deg(1.0), "°") if _is_degrees(joint.kind) else (1.0, " m")
            rows.append(
                f"| {joint.name} | {theta[i] * scale:+.1f}{unit} | "
                f"[{snap.lower[i] * scale:.1f}, {snap.upper[i] * scale:.1f}]{unit} |"
            )
        self._set("joint_table", self.joint_table, "content", "\n".join(rows))

        ghost = snap.ghost
        if ghost is None:
            gtext = "Ghost robot: off"
        else:
            gtext = f"Ghost robot (translucent blue): **{ghost.solver}**, same targets"
            if ghost.result is not None:
                gatt = np.rad2deg(np.linalg.norm(ghost.result.attitude_error))
                gee = 1e3 * np.linalg.norm(ghost.result.ee_position_error)
                gtext += f"\n\nattitude error {gatt:.3f}° · ee error {gee:.1f} mm"
            if ghost.error:
                gtext += f"\n\n⚠ {ghost.error}"
        self._set("ghost", self.ghost_status, "content", gtext)

        self._set("teaching", self.teaching, "content", _teaching_text(snap))
        self._set("loop", self.loop_stats, "content", self._loop_text(stats))

    def _loop_text(self, st: Any) -> str:
        pct = 100.0 * st.achieved_rate / st.target_rate if st.target_rate else 0.0
        lines = [
            f"target rate **{st.target_rate:.0f} Hz** · achieved **{st.achieved_rate:.1f} Hz** "
            f"({pct:.1f} %)",
            f"step time median **{st.step_median_us:.0f} µs** · p99 **{st.step_p99_us:.0f} µs**"
            f" · max {st.step_max_us:.0f} µs",
            f"overruns {st.overruns} · skipped deadlines {st.skipped} · late ticks "
            f"{st.late_ticks} · longest gap {st.max_stall_ms:.1f} ms",
            f"simulated time lags wall time by {st.lag_s * 1e3:.1f} ms · planner errors "
            f"{st.errors}",
            f"publishing at {self.publish_rate:.0f} Hz to {len(self.roles.clients)} client(s)",
        ]
        if st.behind:
            lines.insert(0, "⚠ **the control loop is behind real time**")
        return "\n\n".join(lines)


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


class _UrdfPoser:
    """Sets only the actuated joint frames of a :class:`ViserUrdf` (fast path).

    ``ViserUrdf.update_cfg`` recomputes every frame through yourdfpy; at 30–60 Hz that
    costs the control loop GIL time, so this writes the few moving frames directly.
    Falls back to ``update_cfg`` if viser's internals differ.
    """

    def __init__(self, vis: ViserUrdf, robot: RobotModel) -> None:
        self.vis = vis
        self.robot = robot
        self.frames: dict[str, tuple[str, np.ndarray, str]] = {}  # joint -> (node, offset, link)
        self._items: list[tuple[Any, int, str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        joints = list(getattr(vis, "_joint_map_values", []))
        frames = list(getattr(vis, "_joint_frames", []))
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
        self._urdf_names = list(getattr(vis._urdf, "actuated_joint_names", []))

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


def _load_urdf(robot: RobotModel) -> yourdfpy.URDF:
    """The robot's URDF with meshes, resolved by the robot's own (safe) mesh resolver."""

    def handler(fname: str) -> str:  # yourdfpy passes the name as keyword ``fname``
        return robot.resolve_mesh(fname)

    return yourdfpy.URDF.load(str(robot.urdf_path), filename_handler=handler)


def _wxyz_normalized(wxyz: Any) -> tuple[float, float, float, float]:
    """viser's (w, x, y, z) as pinocchio.Quaternion's constructor order (w, x, y, z).

    Raises :class:`InvalidTarget` for a non-finite or (near-)zero quaternion.
    """
    w, x, y, z = _finite_vector(wxyz, "orientation quaternion", 4)
    norm = float(np.sqrt(w * w + x * x + y * y + z * z))
    if norm < 1e-6:
        raise InvalidTarget(f"orientation quaternion {(w, x, y, z)} has no direction")
    return (w / norm, x / norm, y / norm, z / norm)


def _finite_vector(value: Any, what: str, size: int = 3) -> np.ndarray:
    """``value`` as a finite float vector of ``size`` (raises :class:`InvalidTarget`)."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidTarget(f"{what} needs {size} numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise InvalidTarget(f"{what} must be {size} finite numbers, got {value!r}")
    return arr


def _teaching_text(snap: Snapshot) -> str:
    info = snap.teaching
    if info is None:
        return "teaching information not available yet"

    def fmt(a: np.ndarray) -> str:
        return ", ".join(f"{v:.3g}" for v in np.asarray(a))

    near = info.as_distance < 0.1
    return "\n\n".join(
        [
            "**DOF budget**",
            f"n = {info.n} joints · primary (base attitude) {info.primary_dim} · "
            f"end effector {info.ee_dim} · remaining redundancy **{info.redundancy}**",
            "**Singular values**",
            f"J_b: [{fmt(info.sigma_J_b)}]",
            f"J_g: [{fmt(info.sigma_J_g)}]",
            f"J_g P: [{fmt(info.sigma_J_gP)}]",
            f"**Algorithmic-singularity distance** σ(J_g P)/σ_min(J_g) = {info.as_distance:.3f}"
            + (" — ⚠ close to an algorithmic singularity" if near else ""),
            f"**Running law** ({snap.settings.solver})",
            info.equation,
        ]
    )
