"""The planner: tasks + constraints + a selectable solver + the hard stage, per step.

``Planner.step(q, targets, dt)`` is the whole control law: measure the state, run the
compiled step (:mod:`.step`) and report everything in a :class:`~.types.StepResult`.
It never integrates: the simulator does. The law itself is written once, in the
concept modules (:mod:`.tasks`, :mod:`.constraints`, :mod:`.solvers`,
:mod:`.hard_stage`); this class holds the robot's tables and the planner's state,
packs the settings, and asks coal for the few distances the compiled code cannot take.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba
import numpy as np
import pinocchio as pin

from .constraints import joint_position, joint_velocity
from .constraints.clearance import ClearancePairs
from .errors import InvalidSetting
from .kernels import INTERPRETED
from .kernels.linalg import singular_values
from .kinematics import compute_kinematics
from .model import RobotModel
from .solvers import PRIORITISED, SOLVER_NAMES, law_code
from .step import OUTPUT_FIELDS, measure, measure_and_plan_into, output_sizes
from .tables import robot_tables, settings_record, workspace
from .types import (
    ROTATION_TOL,
    ConstraintReport,
    PlannerSettings,
    StepResult,
    Targets,
    check_joint_range,
    check_target_field,
)
from .types import validate_targets as _validate_targets

__all__ = [
    "PRIORITISED",
    "ROTATION_TOL",
    "SOLVER_NAMES",
    "Planner",
    "TeachingInfo",
    "check_target_field",
    "validate_targets",
]

BROAD_PHASE_SLACK = 1e-9  # [m] a pair this close to its buffer's edge gets the exact distance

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


def validate_targets(targets: Targets) -> None:
    """Raise :class:`~.errors.InvalidTarget` naming the first malformed field."""
    _validate_targets(targets)


def _compiled_entry(dispatcher: Any, args: tuple) -> Any:
    """The compiled code ``dispatcher`` runs for ``args``' types (the dispatcher itself
    if it has none).

    A call through numba's dispatcher types every argument first; a struct argument
    (``tables``, ``work``) takes Python's generic ``typeof`` (~0.7 µs each), about 2 µs of
    a step in all. :meth:`Planner.step` calls the code directly when the arguments have
    the types looked up here: its own arrays and structs always do, and ``q`` and the
    targets are checked (``Targets.kernel_typed``) before each call.
    """
    signature = tuple(numba.typeof(a) for a in args)  # as the dispatcher types arguments
    compiled = dispatcher.overloads.get(signature)
    return dispatcher if compiled is None else compiled.entry_point


def _c(x: object) -> np.ndarray:
    """``x`` as C-contiguous float64 (no copy when it already is): the kernels are
    compiled for that layout; another would compile a second version."""
    return np.ascontiguousarray(x, dtype=np.float64)


class _StepSetup(NamedTuple):
    """A step's inputs that depend on the settings only (:meth:`Planner._step_setup`)."""

    settings: PlannerSettings  # the object and revision they were made for
    revision: int
    solver: str
    record: np.recarray  # :func:`.tables.settings_record`
    names: tuple[str, ...]  # the reported constraint rows
    kinds: tuple[str, ...]
    override: np.ndarray  # NaN per row: no activation forced
    slices: tuple[slice, ...]  # the outputs in the step's buffer (:meth:`Planner._layout`)
    size: int  # the buffer's length
    threshold: float  # [m] the broad phase's (:meth:`Planner.broad_phase_threshold`)


class Planner:
    """Hybrid task-priority planner (and baselines) for one free-floating robot."""

    def __init__(
        self,
        robot: RobotModel,
        settings: PlannerSettings | None = None,
        h0: np.ndarray | None = None,
        use_gjk: bool = True,
    ) -> None:
        """``use_gjk``: the compiled code computes non-sphere primitive pair distances
        itself (else coal does, as in interpreted mode)."""
        self.robot = robot
        self.settings = settings if settings is not None else PlannerSettings()
        law_code(self.settings.solver)  # fail early on a bad name
        self.pairs = ClearancePairs(robot)
        self.tables, self.table_arrays = robot_tables(robot, self.pairs, use_gjk)
        h = np.zeros(6) if h0 is None else np.asarray(h0, dtype=float)
        self.work, self._arrays = workspace(robot, len(self.pairs.pairs), {"h0": h})
        self._data = robot.model.createData()
        self.tables_bounded = self._arrays_bounded()  # arm joints with finite limits
        self._joint_names = joint_position.names(robot.joint_names, self.tables_bounded)
        self._labels: dict[tuple[bool, bool, bool], tuple[tuple[str, ...], tuple[str, ...]]] = {}
        self._packed: tuple[PlannerSettings, int] | None = None
        self._a_max_set = np.full(robot.n, np.nan)  # per-joint overrides (NaN: default)
        self._record = self.settings_record()
        self._setup: _StepSetup | None = None
        self._entry: Any = None  # the step's compiled code for its argument types

    def _arrays_bounded(self) -> np.ndarray:
        return np.array([i for i, j in enumerate(self.robot.joints) if j.bounded], dtype=int)

    # --- state ----------------------------------------------------------------------
    @property
    def h0(self) -> np.ndarray:
        """(6,) conserved centroidal momentum [N s; N m s]."""
        return self._arrays["h0"]

    @property
    def lower(self) -> np.ndarray:
        """(n,) current lower joint bounds (the planner's own array)."""
        return self._arrays["lower"]

    @property
    def upper(self) -> np.ndarray:
        return self._arrays["upper"]

    @property
    def dtheta_prev(self) -> np.ndarray:
        """(n,) the last command."""
        return self._arrays["dtheta_prev"]

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        """The workspace's arrays by name (:data:`planner.tables.WORKSPACE_FIELDS`),
        shared with the compiled step: after :meth:`measure`, the measured state."""
        return self._arrays

    # --- settings -------------------------------------------------------------------
    def set_solver(self, name: str) -> None:
        law_code(name)
        self.settings.solver = name

    def set_joint_range(self, index: int, lower: float, upper: float) -> None:
        """Narrow or widen joint ``index``'s range (within its URDF limits)."""
        lo, hi = check_joint_range(self.robot, index, lower, upper)
        self.lower[index], self.upper[index] = lo, hi

    def reset(self) -> None:
        """Forget the previous command (after a reset of the state)."""
        self.dtheta_prev[:] = 0.0

    def default_targets(self, q: np.ndarray) -> Targets:
        """Targets that hold the current end-effector pose and base attitude."""
        model, data = self.robot.model, self._data
        pin.framesForwardKinematics(model, data, _c(q))
        T_ee = data.oMf[self.robot.ee_frame_id]
        return Targets(
            p_world_ee=T_ee.translation.copy(),
            R_world_ee=T_ee.rotation.copy(),
            R_world_base=data.oMi[1].rotation.copy(),
        )

    def settings_record(self) -> np.recarray:
        """The settings record, re-packed only when the settings changed (the joints'
        acceleration limits follow ``acceleration_time`` unless set per joint)."""
        s = self.settings
        if self._packed is None or self._packed[0] is not s or self._packed[1] != s.revision:
            self._record = settings_record(s)
            self._packed = (s, s.revision)
            default = self.robot.velocity_limit / s.acceleration_time
            a_max = np.where(np.isnan(self._a_max_set), default, self._a_max_set)
            self.arrays["a_max"][:] = a_max
        return self._record

    def set_acceleration_limit(self, index: int, a_max: float | None) -> None:
        """Joint ``index``'s acceleration limit [rad/s² or m/s²] (None: back to
        ``v_max / acceleration_time``)."""
        value = math.nan if a_max is None else float(a_max)
        if a_max is not None and not (math.isfinite(value) and value > 0.0):
            raise InvalidSetting(f"acceleration limit must be a number > 0, got {a_max!r}")
        self._a_max_set[index] = value
        self._packed = self._setup = None

    @property
    def acceleration_limits(self) -> np.ndarray:
        """(n,) the joints' acceleration limits in use [rad/s² or m/s²]."""
        self.settings_record()
        return self.arrays["a_max"]

    # --- the step -------------------------------------------------------------------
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
        setup = self._step_setup()
        names, override = setup.names, setup.override
        if activation_override:
            override = override.copy()
            index = {name: i for i, name in enumerate(names)}
            for name, value in activation_override.items():
                if name in index:
                    override[index[name]] = float(value)
        q, center, radius = _c(q), targets.obstacle_center, float(targets.obstacle_radius)
        buffer = np.empty(setup.size)
        # the targets' arrays as they are: Targets keeps them C-contiguous float64
        args = (
            q, center, radius, setup.threshold, buffer, self.tables, self.work, setup.record,
            targets.p_world_ee, targets.R_world_ee, targets.R_world_base,
            targets.omega_ref_world, targets.v_ref_world_ee, targets.theta_ref,
            targets.dtheta_ref, override, float(dt),
        )  # fmt: skip
        # one compiled call measures and plans, unless pairs need coal (or interpreted)
        typed = q.ndim == 1 and getattr(targets, "kernel_typed", False)
        call = self._entry if typed and self._entry is not None else measure_and_plan_into
        pending, scalars = (1, None) if INTERPRETED else call(False, *args)
        if pending:
            self._complete_measure(q, center, radius)
            _, scalars = call(True, *args)
        if typed and self._entry is None and not INTERPRETED:
            self._entry = _compiled_entry(measure_and_plan_into, (False, *args))
        residual, engaged, exact, out_of_reach = scalars
        # positional: a NamedTuple built from 16 keywords costs 2 µs, positionally 0.5 µs
        (dtheta, omega, omega_cmd, att_error, p_error, r_error, margin, activation, p_ee, R_ee,
         dtheta_law, p_joints) = [buffer[part] for part in setup.slices]  # fmt: skip
        report = ConstraintReport(names, setup.kinds, margin, activation)
        return StepResult(
            dtheta, omega, omega_cmd, att_error, residual, p_error, r_error, out_of_reach,
            report, engaged, exact, setup.solver, p_ee, R_ee.reshape(3, 3),
            p_joints.reshape(-1, 3), dtheta_law,
        )  # fmt: skip

    def _step_setup(self) -> _StepSetup:
        """What a step reads of the settings, made again only when they change."""
        s, setup = self.settings, self._setup
        if setup is None or setup.settings is not s or setup.revision != s.revision:
            names, kinds = self.report_labels()
            override, slices = self._layout(len(names))
            self._entry = None  # the settings record is new: its type is looked up again
            setup = self._setup = _StepSetup(
                s, s.revision, s.solver, self.settings_record(), names, kinds, override,
                slices, slices[-1].stop, self.broad_phase_threshold(),
            )  # fmt: skip
        return setup

    def _layout(self, rows: int) -> tuple[np.ndarray, tuple[slice, ...]]:
        """For ``rows`` reported constraint rows: the no-override row (NaN: no activation
        forced; the step only reads it, and it is not flagged read-only, which would
        compile the kernels a second time) and where each of
        :data:`.step.OUTPUT_FIELDS` lies in a step's buffer (``ee_error`` as its position
        and orientation halves). Kept in :meth:`_step_setup`'s result."""
        ends = np.cumsum(output_sizes(self.robot.n, rows)).tolist()
        slices = list(map(slice, [0, *ends[:-1]], ends))
        e = OUTPUT_FIELDS.index("ee_error")  # as its position and orientation halves
        ee = slices[e]
        slices[e : e + 1] = [slice(ee.start, ee.start + 3), slice(ee.start + 3, ee.stop)]
        return np.full(rows, np.nan), tuple(slices)

    def broad_phase_threshold(self) -> float:
        """[m] Pairs nearer than this get an exact distance: a clearance row may act."""
        s = self.settings
        return s.clearance_min + s.clearance_buffer + BROAD_PHASE_SLACK

    def measure(self, q: np.ndarray, targets: Targets) -> None:
        """Fill the workspace from ``q``: compiled, with coal for the pairs it flags (or,
        interpreted, everything from pinocchio and coal)."""
        s = self.settings
        center, radius = _c(targets.obstacle_center), float(targets.obstacle_radius)
        q = _c(q)
        count = 1
        if not INTERPRETED:
            threshold, on = self.broad_phase_threshold(), s.clearance_enabled
            count = measure(self.tables, self.work, q, center, radius, threshold, on)
        if count:
            self._complete_measure(q, center, radius)

    def _complete_measure(self, q: np.ndarray, center: np.ndarray, radius: float) -> None:
        """The pair distances compiled measuring left to coal or, interpreted, everything."""
        if INTERPRETED:
            self._measure_with_pinocchio(q, center, radius)
            return
        a = self._arrays
        pin.forwardKinematics(self.robot.model, self._data, q)
        flagged = np.flatnonzero(a["needs_exact"])
        self.pairs.exact(self._data, center, radius, a["distance"], a["witness"], flagged)

    def _measure_with_pinocchio(self, q: np.ndarray, center: np.ndarray, radius: float) -> None:
        model, data, a = self.robot.model, self._data, self._arrays
        a["A_G"][:] = pin.computeCentroidalMap(model, data, q)
        pin.computeJointJacobians(model, data, q)  # also data.oMi
        a["S"][:] = data.J
        for j in range(model.njoints):
            a["R_w"][j] = data.oMi[j].rotation
            a["p_w"][j] = data.oMi[j].translation
        a["theta_joint"][2:] = self.robot.theta(q)
        if self.settings.clearance_enabled:
            self.pairs.exact(data, center, radius, a["distance"], a["witness"])

    def constraint_names(self) -> tuple[str, ...]:
        """Every constraint row the planner can report (all kinds enabled), in order."""
        speeds = joint_velocity.names(self.robot.joint_names)
        return self._joint_names + self.pairs.names + speeds

    def report_labels(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Names and kinds of the rows a step reports with the current settings."""
        s = self.settings
        key = (s.joint_limits_enabled, s.clearance_enabled, s.velocity_limits_enabled)
        labels = self._labels.get(key)
        if labels is None:
            groups = (
                (self._joint_names, joint_position.KIND),
                (self.pairs.names, "clearance"),
                (joint_velocity.names(self.robot.joint_names), joint_velocity.KIND),
            )
            chosen = [g for g, on in zip(groups, key, strict=True) if on]
            names = tuple(name for names_, _ in chosen for name in names_)
            kinds = tuple(kind for names_, kind in chosen for _ in names_)
            labels = self._labels[key] = (names, kinds)
        return labels

    # --- teaching -------------------------------------------------------------------
    def teaching(self, q: np.ndarray) -> TeachingInfo:
        kin = compute_kinematics(self.robot, q, self.h0)
        return teaching_info(kin.free_floating, self.settings)


def teaching_info(ff, settings: PlannerSettings) -> TeachingInfo:
    """The DOF budget and singular values at the kinematics ``ff``."""
    n = ff.J_b.shape[1]
    rows = 6 if settings.ee_orientation_weight > 0 else 3
    J_g = np.ascontiguousarray(ff.J_g[:rows])
    sigma_g = singular_values(J_g)
    sigma_gp = singular_values(np.ascontiguousarray(J_g @ ff.P))
    k = min(rows, n - 3)
    as_distance = float(sigma_gp[k - 1] / max(sigma_g[-1], 1e-300)) if k > 0 else 0.0
    return TeachingInfo(
        n=n,
        primary_dim=3,
        ee_dim=rows,
        redundancy=n - 3 - rows,
        sigma_J_b=ff.J_b_sigma.copy(),
        sigma_J_g=sigma_g,
        sigma_J_gP=sigma_gp,
        as_distance=as_distance,
        equation=EQUATIONS[settings.solver],
    )
