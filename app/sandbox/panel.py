"""The sandbox's panel: its tabs, their callbacks, and the clients' roles.

:class:`SandboxGui` builds the :class:`~.scene.Scene` and the tabs (Control, Limits,
Constraints, Plots, Teaching, Loop) on a viser server; every callback goes through the
:class:`~.gate.ClientGate` (guard, role, forward to the loop, tell the sender). The
:class:`~.publisher.Publisher` refreshes scene and panel from the loop's snapshots.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from space_teleop.planner.model import RobotModel

from ..errors import AppError
from ..loop.presets import PRESET_NAMES, check_preset
from ..loop.validation import solver_names
from .ee_target import EeTarget
from .escape import StallEscape
from .gains import build_gains
from .gate import ClientGate, finite_vector, matrix_from_rpy_deg, near_target, rpy_deg
from .jog import JogTab
from .limits_tab import LimitsTab
from .link_tab import LinkTab
from .number_field import NumberField
from .phone import add_phone_layout
from .planned import PlannedReach, real_search
from .plots import build_plots, plot_specs
from .publisher import Publisher
from .record_panel import DEFAULT_LIMIT_S, SessionRecording
from .roles import Roles
from .scene import Scene, Shown
from .teaching import TeachingTab
from .torque import TorqueMeter
from .viewport import ViewportFraming

LEGEND = (
    "Tints on the robot: <span style='color:rgb(255,140,0)'>■</span> in its buffer · "
    "<span style='color:rgb(230,30,30)'>■</span> at the limit · none: free "
    "(details: Constraints tab)"
)
LEGEND_FULL = (
    "**On the robot**: a link or joint is tinted by its most active constraint — "
    "<span style='color:rgb(255,140,0)'>■</span> amber: in its buffer zone · "
    "<span style='color:rgb(230,30,30)'>■</span> red: at the limit · no tint: free. "
    "A joint constraint tints the joint's ring and the link it moves; a clearance "
    "constraint tints both bodies, and the most active clearance pair is drawn as a "
    "line between its nearest points, labelled with their distance."
)
GHOST_OFF = "off"

log = logging.getLogger(__name__)


class SandboxGui:
    """Builds the scene and panel on ``server``; callbacks send commands to ``loop``."""

    def __init__(
        self,
        server: viser.ViserServer,
        loop: Any,
        robot: RobotModel,
        roles: Roles,
        publish_rate: float = 30.0,
        runs_dir: Any = None,
        record_limit_s: float = DEFAULT_LIMIT_S,
    ) -> None:
        self.server = server
        self.runs_dir = runs_dir  # where session recordings go (None: ./runs)
        self.record_limit_s = record_limit_s  # [s] a recording's longest
        self.loop = loop
        self.robot = robot
        self.roles = roles
        self.gate = ClientGate(server, roles)
        self.shown = Shown()  # last value written to each handle (avoid resend)
        self.last_edit: dict[str, float] = {}  # field -> wall time of a GUI edit
        self.numbers: dict[str, NumberField] = {}  # the Control tab's numeric fields
        self._role_handles: dict[int, Any] = {}
        self._connect_lock = threading.Lock()
        self._gone: set[int] = set()  # clients that left before their connect callback
        self.inbound: Any = None  # the InboundGate, once installed (its counters are shown)
        self.scene = Scene(server, robot, loop.snapshot)
        self.framing = ViewportFraming(self.scene.home_points, server.initial_camera.position)
        self.planned = PlannedReach(loop, real_search(robot, loop.rate, getattr(loop, "h0", None)))
        self.escape = StallEscape(self.planned)  # plans when the law stalls ("Escape stalls")
        self.scene.on_ee_edit = lambda: self.planned.cancel("the target was dragged")
        self.ee_target = EeTarget(loop)  # continuous or supervisory (the Link tab's switch)
        self.scene.ee_target = self.ee_target
        self.scene.wire_gizmos(self.gate, loop, self.shown, self.last_edit)
        self._build_panel()
        self.publisher = Publisher(self, publish_rate)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    def show_stopped(self) -> bool:
        """Replace the status by "Server stopped" in every page (before the server
        goes); True if it was sent."""
        try:
            self.status.content = (
                "## ⏹ Server stopped\n\nThe control loop and the server are not running; "
                "the robot is not controlled. Reload this page once the server runs again."
            )
            self.server.flush()
        except Exception as exc:  # the server is already going away
            log.debug("could not show the stop: %r", exc)
            return False
        return True

    @property
    def notifications(self):
        """(client id, title, body) of the latest notifications sent."""
        return self.gate.notifications

    # ------------------------------------------------------------------ tabs

    def _build_panel(self) -> None:
        gui, robot, snap, on = self.server.gui, self.robot, self.loop.snapshot, self.gate.on
        gui.configure_theme(control_width="large", dark_mode=True)
        tabs = gui.add_tab_group()
        self.tab_control = tabs.add_tab("Control")
        with self.tab_control:
            self.status = gui.add_markdown("starting…")
            gui.add_markdown(LEGEND)
            names = solver_names() or (snap.settings.solver,)
            self.algorithm = gui.add_dropdown(
                "Algorithm", names, initial_value=snap.settings.solver
            )
            on(self.algorithm, self._on_algorithm)
            self.pose_task = gui.add_checkbox(
                "Pose task (ee orientation)", snap.settings.ee_orientation_weight > 0.0
            )
            on(self.pose_task, self._on_pose_task)
            buttons = gui.add_button_group("Run", ("Pause", "Resume", "Step", "Reset"))
            on(buttons, self._on_run_button, "on_click")
            self.recording = SessionRecording(
                gui, self.gate, self.loop, robot, self.runs_dir, self.record_limit_s
            )
            t = snap.targets
            with gui.add_folder("End-effector target"):
                self.ee_position = self._number_field(
                    "ee_position", "Position [m]", t.p_world_ee, 4, self._on_ee_position
                )
                self.ee_rpy = self._number_field(
                    "ee_rpy", "Orientation rpy [°]", rpy_deg(t.R_world_ee), 2,
                    lambda event: self._on_rpy(event, "ee_rpy", "R_world_ee"),
                )  # fmt: skip
                # A one-button group: the panel's inputs are of the kinds the
                # inbound gate checks (no bare button, tests/test_access.py).
                self.plan_button = gui.add_button_group("Planned path", ("Plan reach",))
                on(self.plan_button, self._on_plan_reach, "on_click")
                self.plan_status = gui.add_markdown("Plan reach: idle")
                self.escape_box = gui.add_checkbox(
                    "Escape stalls",
                    False,
                    hint="Plan a reconfiguration inside the reaction null space when the arm "
                    "stops more than 5 mm short of a fixed target (once per target)",
                )
                on(self.escape_box, self._on_escape)
            with gui.add_folder("Base attitude target"):
                self.base_rpy = self._number_field(
                    "base_rpy", "Attitude rpy [°]", rpy_deg(t.R_world_base), 2,
                    lambda event: self._on_rpy(event, "base_rpy", "R_world_base"),
                )  # fmt: skip
            with gui.add_folder("Presets"):
                self.preset = gui.add_dropdown("Motion", PRESET_NAMES)
                preset_buttons = gui.add_button_group("Preset", ("Start", "Stop"))
                on(preset_buttons, self._on_preset, "on_click")
            with gui.add_folder("Obstacle"):
                self.obstacle_position = self._number_field(
                    "obstacle_position", "Centre [m]", t.obstacle_center, 4,
                    self._on_obstacle_position,
                )  # fmt: skip
                self.obstacle_radius = gui.add_slider(
                    "Radius [m]", 0.05, 1.0, 0.01, float(t.obstacle_radius)
                )
                on(self.obstacle_radius, self._on_obstacle_radius)
            with gui.add_folder("Comparison"):
                self.ghost_solver = gui.add_dropdown(
                    "Ghost solver", (GHOST_OFF, *names), initial_value=GHOST_OFF
                )
                on(self.ghost_solver, self._on_ghost)
                self.ghost_status = gui.add_markdown("Ghost robot: off")
            with gui.add_folder("View", expand_by_default=False):
                self.show_grid = gui.add_checkbox("Floor grid (lab aid)", False)
                self.show_shadows = gui.add_checkbox("Shadows (lab aid)", False)
                on(self.show_grid, self._on_view)
                on(self.show_shadows, self._on_view)
            with gui.add_folder("Gains and weights", expand_by_default=False):
                self.gain_handles = build_gains(gui, self.gate, self.loop, snap.settings)

        with tabs.add_tab("Jog"):  # ± steps of the ee target (phones, touch screens)
            self.jog = JogTab(
                gui, self.gate, self.ee_target, lambda: self.loop.snapshot.q[0:3],
                lambda: self.planned.cancel("the target was jogged"),
            )  # fmt: skip
            self.numbers.update(self.jog.numbers)  # its step field: settled, checked as these

        with tabs.add_tab("Limits"):
            self.limits = LimitsTab(gui, self.gate, self.loop, robot, self.last_edit)
            self.limit_sliders = self.limits.sliders
            self.joint_table = gui.add_markdown("")

        with tabs.add_tab("Constraints"):
            gui.add_markdown(LEGEND_FULL)
            self.plan_phase = gui.add_markdown("planned path: idle")
            self.constraint_list = gui.add_markdown("no active constraint")

        with tabs.add_tab("Plots"):
            self.torque = TorqueMeter(robot, getattr(self.loop, "h0", None))
            self.plot_specs = plot_specs(self.torque.ratio)
            self.plots = build_plots(gui, self.plot_specs)

        with tabs.add_tab("Teaching"):
            self.teaching = TeachingTab(gui, snap.settings.solver, robot.n)

        with tabs.add_tab("Loop"):
            self.loop_stats = gui.add_markdown("")
        self.phone_layout = add_phone_layout(gui)  # the compact bottom sheet on phones

        with tabs.add_tab("Link"):  # the simulated link and the phantom (issue #15)
            self.link = LinkTab(gui, self.gate, self.loop, robot, self.server, self.ee_target)
        if self.link.supervisory is not None:  # leaving the mode: an ee drag ends ignored
            self.link.supervisory.on_continuous = lambda: self.scene.interrupt_drags(("ee",))

    # ------------------------------------------------------------------ callbacks

    def _on_algorithm(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            if event.client_id is not None:
                self.algorithm.value = self.loop.snapshot.settings.solver
            return
        if not self.gate.command(event, self.loop.set_solver, self.algorithm.value):
            self.algorithm.value = self.loop.snapshot.settings.solver  # keep the last valid

    def _on_pose_task(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            self.pose_task.value = self.loop.snapshot.settings.ee_orientation_weight > 0.0
            return
        weight = 1.0 if self.pose_task.value else 0.0
        self.gate.command(event, self.loop.update_settings, ee_orientation_weight=weight)

    def _on_plan_reach(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            return
        if event.target.value != "Plan reach":
            self.gate.notify(event, "Rejected", f"unknown action {event.target.value!r}")
            return
        self.gate.command(event, self.planned.request)

    def _on_escape(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            self.escape_box.value = self.escape.enabled
            return
        self.gate.command(event, self.escape.set_enabled, bool(self.escape_box.value))

    def _on_run_button(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            return
        action = event.target.value
        if action in ("Pause", "Step", "Reset") and self.gate.roles.may_drive(event.client_id):
            self.planned.cancel(f"{action} pressed")
        actions = {
            "Pause": self.loop.pause,
            "Resume": self.loop.resume,
            "Step": self.loop.single_step,
            "Reset": self.loop.reset,
        }
        if action not in actions:
            self.gate.notify(event, "Rejected", f"unknown action {action!r}")
            return
        if self.gate.command(event, actions[action]) and action == "Reset":
            self.gate.command(event, self.limits.restore_urdf_ranges)  # as documented
            self.publisher.clear_history()
            self.last_edit.clear()
            self.scene.interrupt_drags()
            self.ee_target.forget()

    def _number_field(
        self, key: str, label: str, values: Any, decimals: int, callback: Callable[[Any], None]
    ) -> Any:
        """A :class:`NumberField` (its text handle returned) whose edits go to ``callback``."""
        size = len(np.asarray(values).reshape(-1))
        field = NumberField(
            self.server.gui, label, values, decimals,
            hint=f"{size} numbers separated by commas (a malformed text is refused)",
        )  # fmt: skip
        self.numbers[key] = field
        self.gate.on(field.handle, callback)
        return field.handle

    def settle_fields(self, now: float) -> None:
        """Refuse the numeric texts left unfinished (the publisher calls this)."""
        fields = {**self.numbers, **self.limits.numbers}
        for key, field in fields.items():
            if field.settle(now, self.gate.notify):
                self.last_edit.pop(key, None)

    def _typed(self, key: str, event: viser.GuiEvent) -> np.ndarray | None:
        """The numbers a driver typed in field ``key``, or None (a spectator's edit, the
        echo of a server write, or a text refused or not finished yet)."""
        field = self.numbers[key]
        if event.client_id is None:  # the echo of the server's own write
            return None
        if self.gate.spectator(event):
            field.forget()  # the publisher writes the target back
            return None
        now = time.monotonic()
        self.last_edit[key] = now  # the publisher leaves the field alone meanwhile
        values = field.typed(event, now, self.gate.notify)
        if values is None and not field.pending:  # refused: the field shows the target
            self.last_edit.pop(key, None)
        return values

    def _apply_typed(self, key: str, event: viser.GuiEvent, values: np.ndarray, send) -> None:
        """Send ``values`` (``send(values)``); a refused command shows the last valid
        value again."""
        field = self.numbers[key]
        if self.gate.command(event, send, values):
            self.last_edit[key] = time.monotonic()
            field.remember(values)
        else:
            field.revert()
            self.last_edit.pop(key, None)

    def _on_ee_position(self, event: viser.GuiEvent) -> None:
        typed = self._typed("ee_position", event)
        if typed is None:
            return
        self.planned.cancel("a target was typed")
        shown = self.numbers["ee_position"].shown

        def send(values: np.ndarray) -> None:
            # Components the user did not touch keep their exact value (the field rounds).
            finite_vector(values, "target 'p_world_ee' position")
            target = self.ee_target.shown().p_world_ee.copy()  # pending, or commanded
            changed = np.abs(values - shown) > 1e-9
            target[changed] = values[changed]
            near_target(target, self.loop.snapshot.q[0:3], "the end-effector target")
            self.ee_target.move(p_world_ee=target)

        self._apply_typed("ee_position", event, typed, send)

    def _on_rpy(self, event: viser.GuiEvent, key: str, field: str) -> None:
        typed = self._typed(key, event)
        if typed is None:
            return

        def send(values: np.ndarray) -> None:
            R = matrix_from_rpy_deg(finite_vector(values, "roll, pitch, yaw"))
            if field == "R_world_ee":  # continuous or supervisory
                self.ee_target.move(R_world_ee=R)
            else:
                self.loop.update_targets(**{field: R})

        self._apply_typed(key, event, typed, send)

    def _on_preset(self, event: viser.GuiEvent) -> None:
        if self.gate.spectator(event):
            return
        if event.target.value == "Stop":
            self.gate.command(event, self.loop.set_motion, None)
            return
        if event.target.value != "Start":
            self.gate.notify(event, "Rejected", f"unknown action {event.target.value!r}")
            return

        def start() -> None:
            name = check_preset(self.preset.value)
            result = self.loop.snapshot.result  # the shoulder as the planner last saw it
            if result is None or len(result.p_world_joints) == 0:
                raise AppError("no planner step yet: press Step or Resume first")
            self.loop.start_preset(name, result.p_world_joints[0])

        if not self.gate.command(event, start):
            self.preset.value = PRESET_NAMES[0]

    def _on_view(self, event: viser.GuiEvent) -> None:
        space = self.scene.space
        if self.gate.spectator(event):  # the view is everyone's: only a driver changes it
            self.show_grid.value = space.grid.visible
            self.show_shadows.value = space.sun.cast_shadow
            return
        space.show_grid(self.show_grid.value)
        space.show_shadows(self.show_shadows.value)

    def _on_obstacle_position(self, event: viser.GuiEvent) -> None:
        typed = self._typed("obstacle_position", event)
        if typed is None:
            return

        def send(values: np.ndarray) -> None:
            center = finite_vector(values, "obstacle centre")
            near_target(center, self.loop.snapshot.q[0:3], "the obstacle")
            self.loop.update_targets(obstacle_center=center)

        self._apply_typed("obstacle_position", event, typed, send)

    def _on_obstacle_radius(self, event: viser.GuiEvent) -> None:
        radius = self.loop.snapshot.targets.obstacle_radius
        if self.gate.spectator(event):
            self.obstacle_radius.value = float(radius)
            return
        if not self.gate.command(
            event, self.loop.update_targets, obstacle_radius=event.target.value
        ):
            self.obstacle_radius.value = float(radius)

    def _on_ghost(self, event: viser.GuiEvent) -> None:
        def shown_ghost() -> str:
            ghost = self.loop.snapshot.ghost
            return GHOST_OFF if ghost is None else ghost.solver

        if self.gate.spectator(event):
            self.ghost_solver.value = shown_ghost()
            return
        value = self.ghost_solver.value
        solver = None if value == GHOST_OFF else value
        if not self.gate.command(event, self.loop.set_ghost_solver, solver):
            self.ghost_solver.value = shown_ghost()

    # ------------------------------------------------------------------ clients

    def _on_connect(self, client: viser.ClientHandle) -> None:
        # viser runs connect and disconnect callbacks concurrently (thread pool): a tab
        # handle may be entered by one thread at a time, and a client may be gone before
        # its connect callback runs. Both callbacks change roles under one lock.
        with self._connect_lock:
            if client.client_id in self._gone:  # it left before this callback ran
                self._gone.discard(client.client_id)
                return
            self.roles.add(client.client_id)
            self.framing.attach(client)
            with self.tab_control:
                handle = client.gui.add_markdown(self.roles.describe(client.client_id), order=-1.0)
            self._role_handles[client.client_id] = handle
        self._refresh_roles()

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._connect_lock:
            self.roles.remove(client.client_id)
            if self._role_handles.pop(client.client_id, None) is None:
                self._gone.add(client.client_id)  # its connect callback has not run yet
        self.gate.forget_client(client.client_id)
        self.scene.forget_client(client.client_id)
        self.framing.forget(client.client_id)
        self._refresh_roles()

    def _refresh_roles(self) -> None:
        for client_id, handle in list(self._role_handles.items()):
            try:
                handle.content = self.roles.describe(client_id)
            except Exception:  # a client disconnecting concurrently
                log.debug("role update failed", exc_info=True)
