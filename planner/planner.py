"""The planner: tasks + constraints + a selectable solver + the hard stage, per step.

``Planner.step(q, targets, dt)`` is the whole control law: read the state, compute
the free-floating kinematics once, build the task and constraint rows, solve with the
selected law, make the command admissible, and report everything in a
:class:`~.types.StepResult`. It never integrates: the simulator does.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .compiled import COMPILED_SOLVERS, LAW_CODE, CompiledStep
from .constraints.clearance import Clearance
from .constraints.constraint import Constraint, ConstraintContext, ConstraintRows
from .constraints.joint_position import JointPositionLimit
from .constraints.joint_velocity import JointVelocityLimit
from .errors import InvalidJointRange
from .hard_stage import admissible, enforce, speed_box
from .kernels.step import targets_valid
from .kinematics import FreeFloatingKinematics, compute_kinematics, thin_svd
from .model import RobotModel
from .solvers import PRIORITISED, SOLVER_NAMES, Problem, get_solver
from .tasks.attitude import BaseAttitudeTask
from .tasks.end_effector import EndEffectorTask
from .tasks.task import TaskContext
from .types import (
    ROTATION_TOL,
    ConstraintReport,
    PlannerSettings,
    StepResult,
    Targets,
)
from .types import validate_targets as _validate_targets

__all__ = ["SOLVER_NAMES", "Planner", "TeachingInfo"]

COMPILED = COMPILED_SOLVERS

EQUATIONS = {
    "hybrid": "θ̇ = J_b^# ω̃ + P · argmin(‖J_g θ̇ − (ẋ* − J_g θ̇₁)‖² + Σ hᵢ w‖J_cᵢ θ̇ − ẋ'_cᵢ‖²"
    " + λ²‖θ̇‖²): attitude strict, end effector + constraints least squares in its null space",
    "hybrid-uncompensated": "θ̇ = J_b^# ω̃ + P · argmin(‖J_g θ̇ − ẋ*‖² + Σ hᵢ w‖J_cᵢ θ̇ − ẋ_cᵢ‖²"
    " + λ²‖θ̇‖²): as hybrid, without null-space task compensation",
    "rns-strict": "θ̇ = J_b⁺ ω̃ + (J_g P)⁺ (ẋ* − J_g J_b⁺ ω̃): strict RNS; (J_g P)⁺ blows up at"
    " algorithmic singularities",
    "chiaverini": "θ̇ = J_b⁺ ω̃ + P J_g^# ẋ*: singularity-robust, secondary solved alone",
    "extended-ls": "θ̇ = J_E* [ω̃; ẋ*; ẋ_c] (Eq. 8): one least squares, no priority; the"
    " attitude gives way whenever tasks conflict",
    "ee-only": "θ̇ = J_g^# ẋ*: end effector only, the base drifts freely",
}


class TeachingInfo(NamedTuple):
    """The DOF budget and the singular values that explain the current state."""

    n: int  # joints
    primary_dim: int  # attitude task rows (3)
    ee_dim: int  # end-effector task rows (3 position-only, 6 with orientation)
    redundancy: int  # n − primary − ee (negative: the ee task cannot be exact in the RNS)
    sigma_J_b: np.ndarray
    sigma_J_g: np.ndarray  # of the end-effector task rows
    sigma_J_gP: np.ndarray  # of the task rows restricted to the RNS
    as_distance: float  # σ_k(J_g P) / σ_min(J_g), k = min(m, n − 3): ≪ 1 near an AS
    equation: str


def _norm(x: np.ndarray) -> float:
    """‖x‖ of a small vector (math.sqrt of a dot: a fraction of np.linalg.norm's cost)."""
    return math.sqrt(float(x @ x))


def validate_targets(targets: Targets) -> None:
    """Raise :class:`InvalidTarget` naming the first malformed field of ``targets``."""
    if not targets_look_valid(targets):
        _validate_targets(targets)


def targets_look_valid(targets: Targets) -> bool:
    """Fast check (one compiled call) that every field is well formed; False means
    "look closer" (:func:`check_target_field` gives the reason), never a false yes."""
    arrays = (
        targets.p_world_ee,
        targets.R_world_ee,
        targets.R_world_base,
        targets.omega_ref_world,
        targets.v_ref_world_ee,
        targets.obstacle_center,
    )
    for arr, shape in zip(arrays, _FAST_SHAPES, strict=True):
        if type(arr) is not np.ndarray or arr.dtype != np.float64 or arr.shape != shape:
            return False
        if not arr.flags.c_contiguous:  # other layouts would compile another kernel
            return False
    radius = targets.obstacle_radius
    if type(radius) is not float:
        return False
    return targets_valid(*arrays, radius, ROTATION_TOL)


_FAST_SHAPES = ((3,), (3, 3), (3, 3), (3,), (3,), (3,))


class Planner:
    """Hybrid task-priority planner (and baselines) for one free-floating robot."""

    def __init__(
        self,
        robot: RobotModel,
        settings: PlannerSettings | None = None,
        h0: np.ndarray | None = None,
        compiled: bool = True,
        use_gjk: bool = True,
    ) -> None:
        """``compiled``: run the solvers through :mod:`.compiled` (same laws, tested
        equal; False runs the numpy reference path). ``use_gjk``: the
        compiled path computes non-sphere pair distances itself (else coal, like the
        reference path)."""
        self.robot = robot
        self.settings = settings if settings is not None else PlannerSettings()
        get_solver(self.settings.solver)  # fail early on a bad name
        self.h0 = np.zeros(6) if h0 is None else np.asarray(h0, dtype=float).copy()
        self.lower = robot.lower.copy()
        self.upper = robot.upper.copy()
        self.dtheta_prev = np.zeros(robot.n)
        self.attitude_task = BaseAttitudeTask()
        self.ee_task = EndEffectorTask()
        self.joint_position = JointPositionLimit(robot)
        self.joint_velocity = JointVelocityLimit(robot)
        self.clearance = Clearance(robot)
        self._reach = self._estimate_reach()
        self._compiled = (
            CompiledStep(robot, self.clearance, self._reach, use_gjk) if compiled else None
        )
        self._label_cache: dict[tuple[str, ...], tuple[tuple[str, ...], tuple[str, ...]]] = {}
        self._compiled_labels: dict[tuple[bool, ...], tuple[tuple[str, ...], tuple[str, ...]]] = {}

    # --- settings -------------------------------------------------------------------
    def set_solver(self, name: str) -> None:
        get_solver(name)
        self.settings.solver = name

    def set_joint_range(self, index: int, lower: float, upper: float) -> None:
        """Narrow or widen joint ``index``'s range (within its URDF limits)."""
        joint = self.robot.joints[index]
        if not joint.bounded:
            raise InvalidJointRange(f"joint '{joint.name}' is continuous: it has no range")
        lo, hi = float(lower), float(upper)
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise InvalidJointRange(f"joint '{joint.name}': range [{lo}, {hi}] is not finite")
        if lo > hi:
            raise InvalidJointRange(f"joint '{joint.name}': range [{lo}, {hi}] is reversed")
        eps = 1e-9
        if lo < joint.lower - eps or hi > joint.upper + eps:
            raise InvalidJointRange(
                f"joint '{joint.name}': range [{lo:.4f}, {hi:.4f}] is outside its URDF limits "
                f"[{joint.lower:.4f}, {joint.upper:.4f}]"
            )
        self.lower[index] = max(lo, joint.lower)
        self.upper[index] = min(hi, joint.upper)

    def reset(self) -> None:
        """Forget the previous command (after a reset of the state)."""
        self.dtheta_prev = np.zeros(self.robot.n)

    def default_targets(self, q: np.ndarray) -> Targets:
        """Targets that hold the current end-effector pose and base attitude."""
        kin = compute_kinematics(self.robot, q, self.h0)
        return Targets(
            p_world_ee=kin.T_world_ee.translation.copy(),
            R_world_ee=kin.T_world_ee.rotation.copy(),
            R_world_base=kin.T_world_base.rotation.copy(),
        )

    # --- the step -------------------------------------------------------------------
    def constraints(self) -> list[Constraint]:
        s = self.settings
        out: list[Constraint] = []
        if s.joint_limits_enabled:
            out.append(self.joint_position)
        if s.velocity_limits_enabled:
            out.append(self.joint_velocity)
        if s.clearance_enabled:
            out.append(self.clearance)
        return out

    def step(
        self,
        q: np.ndarray,
        targets: Targets,
        dt: float,
        activation_override: dict[str, float] | None = None,
    ) -> StepResult:
        """The command for the next ``dt`` [s] from configuration ``q``.

        ``activation_override`` forces chosen constraints' activations (by name) to a
        value in [0, 1]: for teaching and for the invariance tests.
        """
        robot, s = self.robot, self.settings
        if self._compiled is not None and s.solver in COMPILED and not activation_override:
            return self._step_compiled(q, targets, dt)
        solver = get_solver(s.solver)
        kin = compute_kinematics(robot, q, self.h0)
        theta = robot.theta(q)
        task_ctx = TaskContext(kin, targets, s)
        att = self.attitude_task.command(task_ctx)
        ee = self.ee_task.command(task_ctx)
        n = robot.n
        if not s.ee_enabled:
            ee = ee._replace(jacobian=np.zeros((0, n)), rate=np.zeros(0))

        ctx = ConstraintContext(
            robot, kin, theta, self.dtheta_prev, self.lower, self.upper, targets, s
        )
        position_like = [c for c in self.constraints() if c is not self.joint_velocity]
        rows = [c.evaluate(ctx) for c in position_like]
        activations: list[np.ndarray] = []
        J_c, rate_c, weight_c = self._active(rows, activation_override, ctx, activations)
        problem = Problem(
            kin=kin,
            settings=s,
            J_att=kin.J_b,
            rate_att=att.rate,
            attitude_enabled=s.attitude_enabled and s.solver != "ee-only",
            J_ee=ee.jacobian,
            rate_ee=ee.rate,
            J_c=J_c,
            rate_c=rate_c,
            weight_c=weight_c,
        )
        dtheta = np.asarray(solver(problem), dtype=float)
        if s.velocity_limits_enabled:
            # Speed margins on this step's own solution, then re-solve if any is active.
            ctx = ctx._replace(dtheta_ref=dtheta)
            rows.append(self.joint_velocity.evaluate(ctx))
            J_v, rate_v, weight_v = self._active(rows[-1:], activation_override, ctx, activations)
            if J_v.shape[0]:
                problem = problem._replace(
                    J_c=np.vstack((problem.J_c, J_v)),
                    rate_c=np.concatenate((problem.rate_c, rate_v)),
                    weight_c=np.concatenate((problem.weight_c, weight_v)),
                )
                dtheta = np.asarray(solver(problem), dtype=float)
        report = self._report(rows, activations)
        if not np.isfinite(dtheta).all():
            dtheta = np.zeros(n)  # never command NaN; reported via the residuals
        engaged, exact = False, True
        if s.hard_stage and not admissible(
            dtheta, theta, self.lower, self.upper, robot.velocity_limit, dt
        ):
            box = speed_box(
                theta, self.lower, self.upper, robot.velocity_limit, dt, s.return_speed_fraction
            )
            keep = kin.J_b if (s.solver in PRIORITISED and problem.attitude_enabled) else None
            dtheta, engaged, exact = enforce(dtheta, box, keep)
        self.dtheta_prev = dtheta

        omega = kin.J_b @ dtheta + kin.omega_base0_world
        omega_cmd = att.rate + kin.omega_base0_world
        shoulder = robot.data.oMi[2].translation
        return StepResult(
            dtheta=dtheta,
            omega_base_world=omega,
            omega_cmd_world=omega_cmd,
            attitude_error=att.error,
            attitude_residual=_norm(omega - omega_cmd),
            ee_position_error=ee.error[:3],
            ee_orientation_error=ee.error[3:],
            ee_out_of_reach=_norm(targets.p_world_ee - shoulder) > self._reach,
            constraints=report,
            hard_stage_engaged=engaged,
            hard_stage_attitude_exact=exact,
            solver=s.solver,
            p_world_ee=kin.T_world_ee.translation.copy(),
            R_world_ee=kin.T_world_ee.rotation.copy(),
            p_world_joints=np.array([robot.data.oMi[j].translation for j in range(2, n + 2)]),
        )

    def _step_compiled(self, q: np.ndarray, targets: Targets, dt: float) -> StepResult:
        """:meth:`step` through the compiled kernels (no activation override)."""
        s = self.settings
        out = self._compiled.step(self, q, targets, dt, LAW_CODE[s.solver])
        enabled = (s.joint_limits_enabled, s.clearance_enabled, s.velocity_limits_enabled)
        labels = self._compiled_labels.get(enabled)
        if labels is None:
            kinds = (self.joint_position, self.clearance, self.joint_velocity)
            labels = self._labels_for([c for c, on in zip(kinds, enabled, strict=True) if on])
            self._compiled_labels[enabled] = labels
        names, row_kinds = labels
        report = ConstraintReport(names, row_kinds, out.margin, out.activation)
        dtheta = out.dtheta
        self.dtheta_prev = dtheta
        return StepResult(
            dtheta=dtheta,
            omega_base_world=out.omega_base_world,
            omega_cmd_world=out.omega_cmd_world,
            attitude_error=out.attitude_error,
            attitude_residual=out.attitude_residual,
            ee_position_error=out.ee_position_error,
            ee_orientation_error=out.ee_orientation_error,
            ee_out_of_reach=out.ee_out_of_reach,
            constraints=report,
            hard_stage_engaged=out.hard_stage_engaged,
            hard_stage_attitude_exact=out.hard_stage_attitude_exact,
            solver=s.solver,
            p_world_ee=out.p_world_ee,
            R_world_ee=out.R_world_ee,
            p_world_joints=out.p_world_joints,
        )

    @property
    def compiled(self) -> CompiledStep | None:
        """The compiled path's tables and packed settings (None: numpy reference only)."""
        return self._compiled

    def report_labels(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Names and kinds of the rows a step reports with the current settings."""
        s = self.settings
        kinds = (
            (self.joint_position, s.joint_limits_enabled),
            (self.clearance, s.clearance_enabled),
            (self.joint_velocity, s.velocity_limits_enabled),
        )
        return self._labels_for([c for c, on in kinds if on])

    def _labels_for(self, kinds: list[Constraint]) -> tuple[tuple[str, ...], tuple[str, ...]]:
        key = tuple(c.kind for c in kinds)
        labels = self._label_cache.get(key)
        if labels is None:
            names = tuple(name for c in kinds for name in c.names())
            row_kinds = tuple(c.kind for c in kinds for _ in c.names())
            labels = self._label_cache[key] = (names, row_kinds)
        return labels

    def _active(
        self,
        rows: list[ConstraintRows],
        override: dict[str, float] | None,
        ctx: ConstraintContext,
        activations: list[np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Active rows stacked for the solver: ``(J_c, rate_c, w_c h)``.

        Appends each kind's activations (after any override) to ``activations``.
        """
        n, w = self.robot.n, self.settings.constraint_weight
        Js, rates, weights = [], [], []
        by_kind = {c.kind: c for c in self.constraints()} if override else {}
        for r in rows:
            h, active, J, rate = r.activation, r.active, r.jacobian, r.rate
            if override:
                h = h.copy()
                for i, name in enumerate(r.names):
                    if name in override:
                        h[i] = float(np.clip(override[name], 0.0, 1.0))
                active = np.flatnonzero(h > 0.0)
                constraint = by_kind[r.kind]
                J = constraint.compute_jacobian(ctx, active) if active.size else np.zeros((0, n))
                rate = constraint.compute_rate(ctx, r.margin, active)
            activations.append(h)
            if active.size:
                Js.append(J)
                rates.append(rate)
                weights.append(w * h[active])
        if not Js:
            return np.zeros((0, n)), np.zeros(0), np.zeros(0)
        if len(Js) == 1:
            return Js[0], rates[0], weights[0]
        return np.vstack(Js), np.concatenate(rates), np.concatenate(weights)

    def _report(
        self, rows: list[ConstraintRows], activations: list[np.ndarray]
    ) -> ConstraintReport:
        """Every row's name, kind, margin and activation, in the order of ``rows``."""
        names, kinds = self._labels(rows)
        if not rows:
            return ConstraintReport(names, kinds, np.zeros(0), np.zeros(0))
        margins = np.concatenate([r.margin for r in rows])
        return ConstraintReport(names, kinds, margins, np.concatenate(activations))

    def _labels(self, rows: list[ConstraintRows]) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Names and kinds of all rows, cached per combination of enabled kinds."""
        key = tuple(r.kind for r in rows)
        labels = self._label_cache.get(key)
        if labels is None:
            names = tuple(name for r in rows for name in r.names)
            kinds = tuple(r.kind for r in rows for _ in r.names)
            labels = self._label_cache[key] = (names, kinds)
        return labels

    # --- teaching -------------------------------------------------------------------
    def teaching(self, q: np.ndarray) -> TeachingInfo:
        kin = compute_kinematics(self.robot, q, self.h0)
        return teaching_info(kin, self.settings)

    def _estimate_reach(self) -> float:
        """Upper bound of the arm's reach from the first joint: sum of segment lengths."""
        import pinocchio as pin

        model, data = self.robot.model, self.robot.model.createData()
        q = self.robot.q_home()
        pin.framesForwardKinematics(model, data, q)
        points = [data.oMi[j].translation for j in range(2, model.njoints)]
        points.append(data.oMf[self.robot.ee_frame_id].translation)
        return float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False)))


def teaching_info(kin: FreeFloatingKinematics, settings: PlannerSettings) -> TeachingInfo:
    n = kin.J_b.shape[1]
    rows = 6 if settings.ee_orientation_weight > 0 else 3
    J_g = kin.J_g[:rows]
    sigma_g = thin_svd(J_g)[1]
    sigma_gp = thin_svd(J_g @ kin.P)[1]
    k = min(rows, n - 3)
    as_distance = float(sigma_gp[k - 1] / max(sigma_g[-1], 1e-300)) if k > 0 else 0.0
    return TeachingInfo(
        n=n,
        primary_dim=3,
        ee_dim=rows,
        redundancy=n - 3 - rows,
        sigma_J_b=kin.J_b_sigma.copy(),
        sigma_J_g=sigma_g,
        sigma_J_gP=sigma_gp,
        as_distance=as_distance,
        equation=EQUATIONS[settings.solver],
    )
