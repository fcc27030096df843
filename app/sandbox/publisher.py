"""The 30 Hz refresh: read the loop's latest snapshot, update scene and panel, format text.

:class:`Publisher` runs in its own thread at ``publish_rate`` (frames are skipped, never
queued, when publishing is slow). Every frame poses the robot; plots, trail and the
constraint markers refresh at 10 Hz, the panel's text at 4 Hz. Everything shown comes
from the snapshot (the planner's :class:`StepResult`); the figures computed here are
the joint torques and link loads of two plots (inverse dynamics of the snapshot's
state, :mod:`.torque`, once per plot sample: never in the control loop).

Only the publisher thread touches the plot history and the trail: another thread
asks for them to be cleared (:meth:`Publisher.clear_history`) and the next frame does
it; a snapshot whose time runs backwards (a reset) clears them too, so the plots
are always time-consistent.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from typing import Any, Protocol

import numpy as np

from ..errors import AppError
from ..loop.messages import Snapshot
from ..loop.statistics import LoopStats
from ..ratelog import ThrottledLog, snippet
from ..why import ActiveConstraint, Why, closing_rate, explain
from .gate import rpy_deg
from .plots import publish_plots
from .torque import TorqueMeter

log = logging.getLogger(__name__)
_failures = ThrottledLog(log, interval=5.0)

PLOT_SECONDS = 10.0  # [s] of history in the live plots
NOTICE_SECONDS = 10.0  # [s] a loop notice stays in the status panel
TRAIL_POINTS = 300
UNITS = {"joint_position": "rad", "joint_velocity": "rad/s", "clearance": "m"}


class PanelView(Protocol):
    """What the publisher reads and writes of the panel (:class:`~.panel.SandboxGui`
    satisfies it); a protocol, so this module does not import the panel's."""

    server: Any  # viser.ViserServer
    loop: Any  # the control loop (snapshot, stats)
    robot: Any  # RobotModel
    roles: Any  # Roles
    gate: Any  # ClientGate
    scene: Any  # Scene
    shown: Any  # Shown
    planned: Any  # PlannedReach
    escape: Any  # StallEscape
    limits: Any  # LimitsTab
    inbound: Any  # InboundGate or None
    link: Any  # LinkTab: the simulated link's tab and the phantom
    jog: Any  # JogTab: the jog buttons' target line
    ee_target: Any  # EeTarget: the commanded (or supervisory pending) ee target
    last_edit: dict[str, float]
    plots: dict[str, Any]
    plot_specs: dict[str, Any]  # key -> PlotSpec of each plot
    torque: TorqueMeter  # the torque plot's inverse dynamics
    # markdown handles
    status: Any
    plan_status: Any
    plan_phase: Any
    constraint_list: Any
    joint_table: Any
    ghost_status: Any
    teaching: Any  # TeachingTab
    loop_stats: Any
    # inputs the publisher keeps in step with the loop
    algorithm: Any
    numbers: dict[str, Any]  # key -> NumberField: ee_position, obstacle_position, ee_rpy, …

    def settle_fields(self, now: float) -> None: ...  # refuse unfinished numeric texts


class Publisher:
    """Refreshes a panel (:class:`PanelView`: scene and panel) from its loop."""

    def __init__(self, gui: PanelView, publish_rate: float = 30.0) -> None:
        self.gui = gui
        self.loop = gui.loop
        self.publish_rate = float(publish_rate)
        self.count = 0  # frames published
        self._history: collections.deque[tuple[float, ...]] = collections.deque(
            maxlen=int(PLOT_SECONDS * 10)
        )
        self._trail: collections.deque[np.ndarray] = collections.deque(maxlen=TRAIL_POINTS)
        self._last_slow = 0.0
        self._last_plot = 0.0
        self._clear = threading.Event()  # set by any thread, served by the publisher's
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.errors = 0  # frames that failed (logged once, then counted)
        self.why: Why | None = None  # why the ee is not at its target (last panel refresh)

    # ------------------------------------------------------------------ thread

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="publisher", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None

    def _run(self) -> None:
        period = 1.0 / self.publish_rate
        t0 = time.perf_counter()
        k = 0
        while not self._stop.is_set():
            k += 1
            try:
                self.publish()
            except Exception as exc:  # keep publishing; a client may have left mid-update
                self.errors += 1
                _failures.error(type(exc).__name__, "publishing failed: %r", exc)
            now = time.perf_counter()
            deadline = t0 + k * period
            if deadline < now:  # publishing is slow: skip frames, never queue them
                k = int((now - t0) / period) + 1
                deadline = t0 + k * period
            self._stop.wait(deadline - now)

    # ------------------------------------------------------------------ frames

    def clear_history(self) -> None:
        """Forget the plotted history and the trail at the next frame (any thread)."""
        self._clear.set()

    def publish(self) -> None:
        """Refresh the scene and panel from the loop's latest snapshot."""
        gui = self.gui
        snap = self.loop.snapshot
        now = time.monotonic()
        self.count += 1
        if self._clear.is_set() or (self._history and snap.t < self._history[-1][0]):
            self._clear.clear()
            self._trail.clear()
            self._history.clear()
            gui.torque.reset()
        gui.planned.tick(snap)  # a running plan's next command (cheap, never blocks)
        self._watch_stall(snap)
        with gui.server.atomic():
            gui.scene.update(snap, gui.shown)
        gui.link.frame(gui.shown)  # the predictive display's phantom (app/link)
        if snap.result is not None:
            self._trail.append(snap.result.p_world_ee)
        if now - self._last_plot >= 0.1:
            self._last_plot = now
            self._publish_plots(snap)
            gui.scene.draw_trail(np.array(self._trail))
            self._publish_constraints(snap)
        gui.gate.show_notice(snap, now)
        gui.gate.show_loop_event(getattr(self.loop, "event", None))
        gui.settle_fields(now)
        if now - self._last_slow >= 0.25:
            self._last_slow = now
            self._publish_panel(snap, now)

    def _publish_constraints(self, snap: Snapshot) -> None:
        self.gui.scene.color_constraints(snap, self.gui.shown)
        rows = []
        if snap.result is not None:
            c = snap.result.constraints
            for name, kind, margin, h in zip(c.names, c.kinds, c.margin, c.activation, strict=True):
                if h > 0.0:
                    rows.append((h, name, kind, margin))
        self.gui.shown.set(
            "constraints", self.gui.constraint_list, "content", constraint_text(rows)
        )

    def _watch_stall(self, snap: Snapshot) -> None:
        """Let the stall escape see this frame (it may request a planned reach)."""
        result = snap.result
        error = None if result is None else float(np.linalg.norm(result.ee_position_error))
        reach = result is not None and bool(result.ee_out_of_reach)
        try:
            self.gui.escape.tick(
                snap.t, snap.targets.p_world_ee, error, paused=bool(snap.paused), out_of_reach=reach
            )
        except AppError as exc:  # a search started from the panel meanwhile
            self.gui.escape.status = f"not started: {exc}"

    def _publish_plots(self, snap: Snapshot) -> None:
        result, ghost = snap.result, snap.ghost
        if result is not None:
            gr = ghost.result if ghost is not None else None
            c = result.constraints
            act = {"joint_position": 0.0, "joint_velocity": 0.0, "clearance": 0.0}
            for kind, h in zip(c.kinds, c.activation, strict=True):
                if kind in act:
                    act[kind] = max(act[kind], float(h))
            self._history.append(
                (
                    snap.t,
                    attitude_rad(result),
                    attitude_rad(gr),
                    1e-3 * ee_mm(result),
                    1e-3 * ee_mm(gr),
                    *act.values(),
                    float(np.linalg.norm(snap.dtheta)),
                    float(np.linalg.norm(ghost.dtheta)) if ghost is not None else 0.0,
                    snap.momentum_residual,
                    self.gui.torque.sample(snap.t, snap.q, snap.dtheta),
                    self.gui.torque.link_force,  # [N] from the same RNEA pass
                )
            )
        if len(self._history) >= 2:
            # Row copies: viser sends the arrays' buffers, so they must be contiguous.
            h = np.ascontiguousarray(np.array(self._history, dtype=np.float64).T)
            gui = self.gui
            publish_plots(gui.plots, h, ghost is not None, gui.shown, gui.plot_specs)

    def _publish_panel(self, snap: Snapshot, now: float) -> None:
        gui, shown = self.gui, self.gui.shown
        stats = self.loop.stats()
        notice_fresh = now - gui.gate.notice_shown_at < NOTICE_SECONDS
        running = getattr(self.loop, "running", True)
        self.why = why_of(snap, gui.robot, self._history)
        status = status_text(snap, stats, running, notice_fresh, gui.gate.last_message, self.why)
        planner_status = getattr(self.loop, "planner_status", None)
        if planner_status is not None:
            status += "\n\n" + planner_status()
        phase = gui.planned.phase_text(snap.t)
        if gui.planned.phase != "idle":
            status += "\n\n" + phase
        shown.set("status", gui.status, "content", status)
        plan_message = gui.planned.message or "idle"
        if gui.escape.enabled:
            plan_message += f"\n\nEscape stalls: {gui.escape.status}"
        shown.set("plan_status", gui.plan_status, "content", f"Plan reach: {plan_message}")
        plan_block = plan_text(phase, gui.planned, gui.escape)
        shown.set("plan_phase", gui.plan_phase, "content", plan_block)

        # Numeric target fields follow the targets unless the user just typed in them;
        # the ee target's are the commanded one (in flight on a link) or the pending one.
        t, ee = snap.targets, gui.ee_target.shown()
        recent = {k for k, v in gui.last_edit.items() if now - v < 1.5}
        for key, value in (
            ("ee_position", ee.p_world_ee),
            ("obstacle_position", t.obstacle_center),
            ("ee_rpy", rpy_deg(ee.R_world_ee)),
            ("base_rpy", rpy_deg(t.R_world_base)),
        ):
            if key not in recent:
                gui.numbers[key].show(value, 1e-3)
        gui.limits.refresh(snap, shown, recent)
        gui.jog.refresh(shown)
        shown.set("algorithm", gui.algorithm, "value", snap.settings.solver)
        shown.set("joint_table", gui.joint_table, "content", joint_text(gui.robot, snap))
        shown.set("ghost", gui.ghost_status, "content", ghost_text(snap))
        gui.teaching.refresh(snap, shown, posture_text(gui.planned.posture_active))
        clients = len(gui.roles.clients)
        text = loop_text(stats, self.publish_rate, clients)
        if gui.inbound is not None:
            text += "\n\n" + gui.inbound.summary()
        shown.set("loop", gui.loop_stats, "content", text)


# ----------------------------------------------------------------------------- formatting


def attitude_rad(result: Any) -> float:
    return float(np.linalg.norm(result.attitude_error)) if result else 0.0


def attitude_deg(result: Any) -> float:
    return float(np.rad2deg(np.linalg.norm(result.attitude_error))) if result else 0.0


def ee_mm(result: Any) -> float:
    return float(1e3 * np.linalg.norm(result.ee_position_error)) if result else 0.0


def why_of(snap: Snapshot, robot: Any, history: Any) -> Why | None:
    """Why the end effector is not at its target (see :mod:`..why`), from the snapshot
    and the plotted history (``(t, att, att_ghost, ee [m], ...)`` rows)."""
    result = snap.result
    if result is None:
        return None
    c = result.constraints
    active = [
        ActiveConstraint(name, float(h), bool(h >= 1.0 or margin <= 0.0))
        for name, margin, h in zip(c.names, c.margin, c.activation, strict=True)
        if h > 0.0
    ]
    narrowed = {
        joint.name
        for i, joint in enumerate(robot.joints)
        if snap.lower[i] > robot.lower[i] + 1e-6 or snap.upper[i] < robot.upper[i] - 1e-6
    }
    rows = list(history)
    rate = closing_rate([r[0] for r in rows], [1e3 * r[3] for r in rows]) if rows else None
    teaching = snap.teaching
    return explain(
        ee_mm(result),
        out_of_reach=bool(result.ee_out_of_reach),
        active=active,
        narrowed=narrowed,
        as_distance=None if teaching is None else float(teaching.as_distance),
        rate_mm_s=rate,
        ee_max_speed=float(snap.settings.ee_max_speed),
        hard_stage=bool(result.hard_stage_engaged),
        paused=bool(snap.paused),
    )


def status_text(
    snap: Snapshot,
    stats: LoopStats,
    running: bool,
    notice_fresh: bool,
    message: str,
    why: Why | None = None,
) -> str:
    result, s = snap.result, snap.settings
    lines = [
        f"**t = {snap.t:.3f} s** · solver **{s.solver}** · "
        + ("⏸ paused" if snap.paused else "▶ running")
    ]
    if result is not None:
        lines.append(
            f"attitude error {attitude_deg(result):.3f}° · ee error {ee_mm(result):.1f} mm"
        )
        if why is not None:
            mark = "" if why.kind in ("closing", "speed_limited") else "⚠ "
            lines.append(f"{mark}**Why not at the target:** {why.text}")
        if result.hard_stage_engaged:
            lines.append("hard stage engaged (command clipped to the bounds)")
    if not running:
        lines.append("⚠ **the control loop is not running** (see the server log)")
    if stats.behind:
        lines.append(f"⚠ **control loop behind** ({stats.overruns} overruns)")
    if snap.error:
        lines.append(f"⚠ planner: {snap.error} (arm held)")
    if snap.notice is not None and notice_fresh:
        lines.append(f"⚠ {snap.notice.text}")
    if message:
        lines.append(snippet(message, 200))
    return "\n\n".join(lines)


def constraint_text(rows: list[tuple[float, str, str, float]]) -> str:
    """The active constraints ``(h, name, kind, margin)`` as a table, most active first."""
    if not rows:
        return "no active constraint"
    rows = sorted(rows, key=lambda r: -r[0])
    lines = ["| constraint | kind | margin | activation |", "|---|---|---|---|"]
    for h, name, kind, margin in rows[:20]:
        state = "at limit" if (h >= 1.0 or margin <= 0.0) else "in buffer"
        lines.append(
            f"| {name} | {kind} | {margin:+.4f} {UNITS.get(kind, '')} | {h:.2f} ({state}) |"
        )
    return f"**Active constraints ({len(rows)})**\n\n" + "\n".join(lines)


def joint_text(robot: Any, snap: Snapshot) -> str:
    theta = robot.theta(snap.q)
    rows = ["| joint | θ | range |", "|---|---|---|"]
    for i, joint in enumerate(robot.joints):
        degrees = joint.kind != "prismatic"
        scale, unit = (np.rad2deg(1.0), "°") if degrees else (1.0, " m")
        rows.append(
            f"| {joint.name} | {theta[i] * scale:+.1f}{unit} | "
            f"[{snap.lower[i] * scale:.1f}, {snap.upper[i] * scale:.1f}]{unit} |"
        )
    return "\n".join(rows)


def ghost_text(snap: Snapshot) -> str:
    ghost = snap.ghost
    if ghost is None:
        return "Ghost robot: off"
    text = f"Ghost robot (translucent blue): **{ghost.solver}**, same targets"
    if ghost.result is not None:
        text += (
            f"\n\nattitude error {attitude_deg(ghost.result):.3f}° · "
            f"ee error {ee_mm(ghost.result):.1f} mm"
        )
    if ghost.error:
        text += f"\n\n⚠ {ghost.error}"
    return text


def loop_text(st: LoopStats, publish_rate: float, clients: int) -> str:
    pct = 100.0 * st.achieved_rate / st.target_rate if st.target_rate else 0.0
    lines = [
        f"target rate **{st.target_rate:.0f} Hz** · achieved **{st.achieved_rate:.1f} Hz** "
        f"({pct:.1f} %)",
        f"step time median **{st.step_median_us:.0f} µs** · p99 **{st.step_p99_us:.0f} µs**"
        f" · max {st.step_max_us:.0f} µs",
        f"overruns {st.overruns} · skipped deadlines {st.skipped} · late ticks "
        f"{st.late_ticks} · longest gap {st.max_stall_ms:.1f} ms",
        f"simulated time lags wall time by {st.lag_s * 1e3:.1f} ms · planner errors {st.errors}",
        f"publishing at {publish_rate:.0f} Hz to {clients} client(s)",
    ]
    if st.behind:
        lines.insert(0, "⚠ **the control loop is behind real time**")
    return "\n\n".join(lines)


def posture_text(active: bool) -> str:
    """The posture task's line (Teaching and Constraints tabs)."""
    if active:
        return (
            "**Posture task: active** (θ_ref of the planned path, secondary stage; "
            "end-effector task off, base attitude still the strict primary task)"
        )
    return "Posture task: off"


def plan_text(phase: str, planned: Any, escape: Any = None) -> str:
    """The Constraints tab's planned-path block: what acts, the posture task and the
    stall escape (when it is on)."""
    text = f"**{phase}**\n\n{posture_text(planned.posture_active)}"
    if escape is not None and escape.enabled:
        text += f"\n\nstall escape: {escape.status}"
    return text
