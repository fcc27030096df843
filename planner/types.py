"""The planner's inputs and outputs: targets, settings and the per-step result.

One :class:`StepResult` is what the planner returns and what the GUI, the trace
writer and the tests all read; nothing recomputes it. The validators of the inputs
live here, next to the types they check: the planner, the loop, the GUI and the
scenario loader all call them (:func:`check_target_field`, :func:`validate_targets`,
:func:`check_setting`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .errors import InvalidJointRange, InvalidSetting, InvalidTarget

ROTATION_TOL = 1e-6  # |RᵗR − I| accepted for a rotation target
MAX_TARGET_DISTANCE = 100.0  # [m] from the world origin: farther is a typo, not a target
MAX_JOINTS = 64  # a posture reference longer than this is refused unread
RANGE_TOL = 1e-9  # [rad or m] a bound this far outside the URDF's is rounding, not an error


def _as_float_array(value: object) -> object:
    """``value`` as a writable C-contiguous float64 array if it holds real numbers (no
    copy when it already is one); else as given (for :func:`validate_targets` to refuse
    by name)."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # e.g. ragged
        return value
    if array.dtype.kind not in "fiub":
        return value
    array = np.ascontiguousarray(array, dtype=np.float64)
    return array if array.flags.writeable and array.flags.aligned else array.copy()


_TARGET_NDIM = {  # Targets' array fields and their dimensions in the compiled step
    "p_world_ee": 1, "R_world_ee": 2, "R_world_base": 2, "omega_ref_world": 1,
    "v_ref_world_ee": 1, "obstacle_center": 1, "theta_ref": 1, "dtheta_ref": 1,
}  # fmt: skip


@dataclass
class Targets:
    """What the user asks for (world frame)."""

    p_world_ee: np.ndarray  # (3,) end-effector position target [m]
    R_world_ee: np.ndarray  # (3, 3) end-effector orientation target (used if weight > 0)
    R_world_base: np.ndarray  # (3, 3) desired base attitude
    omega_ref_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [rad/s]
    v_ref_world_ee: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m/s] feed-forward
    obstacle_center: np.ndarray = field(default_factory=lambda: np.array([3.0, 1.5, 0.5]))  # [m]
    obstacle_radius: float = 0.25  # [m]
    # A joint posture to follow (a planned path's sample): empty, or (n,) each [ours]
    theta_ref: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [rad]
    dtheta_ref: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [rad/s]

    def __setattr__(self, name: str, value: object) -> None:
        """The arrays are kept writable C-contiguous float64 (no copy when they are
        already): the step hands them to compiled code as they are, and another layout
        would compile it a second time. Fields that are not such an array of their
        field's dimension (left for :func:`validate_targets` to refuse) are noted: see
        :attr:`kernel_typed`."""
        if name != "obstacle_radius":
            value = _as_float_array(value)
        if name in _TARGET_NDIM:
            untyped: frozenset[str] = self.__dict__.get("_untyped", frozenset())
            if isinstance(value, np.ndarray) and value.ndim == _TARGET_NDIM[name]:
                untyped = untyped - {name}
            else:
                untyped = untyped | {name}
            object.__setattr__(self, "_untyped", untyped)  # replaced, not changed: a copy's own
        object.__setattr__(self, name, value)

    @property
    def kernel_typed(self) -> bool:
        """Every array field is a float64 array of its dimension (C-contiguous, writable):
        the types the compiled step was compiled for, whatever the shapes."""
        return self.__dict__.get("_untyped") == frozenset()

    def copy(self) -> Targets:
        return Targets(
            p_world_ee=self.p_world_ee.copy(),
            R_world_ee=self.R_world_ee.copy(),
            R_world_base=self.R_world_base.copy(),
            omega_ref_world=self.omega_ref_world.copy(),
            v_ref_world_ee=self.v_ref_world_ee.copy(),
            obstacle_center=self.obstacle_center.copy(),
            obstacle_radius=float(self.obstacle_radius),
            theta_ref=self.theta_ref.copy(),
            dtheta_ref=self.dtheta_ref.copy(),
        )


TARGET_SHAPES: dict[str, tuple[int, ...]] = {
    "p_world_ee": (3,),
    "R_world_ee": (3, 3),
    "R_world_base": (3, 3),
    "omega_ref_world": (3,),
    "v_ref_world_ee": (3,),
    "obstacle_center": (3,),
}
_POSITIONS = ("p_world_ee", "obstacle_center")


def check_target_field(name: str, value: object) -> float | np.ndarray:
    """The validated value of one :class:`Targets` field; :class:`InvalidTarget` otherwise.

    Arrays must have the field's shape and be finite; positions within
    :data:`MAX_TARGET_DISTANCE` of the origin; rotations must be rotation matrices; the
    obstacle radius a finite number in [0, 10] m (0: a point obstacle). The result is a
    fresh C-contiguous float64 array (what the kernels take).
    """
    if name == "obstacle_radius":
        try:
            radius = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise InvalidTarget(f"obstacle radius needs a number, got {_snippet(value)}") from None
        if not (math.isfinite(radius) and 0.0 <= radius <= 10.0):
            raise InvalidTarget(f"obstacle radius must be in [0, 10] m, got {_snippet(value)}")
        return radius
    if name in ("theta_ref", "dtheta_ref"):
        try:
            ref = np.array(value, dtype=float, order="C")
        except (TypeError, ValueError):
            raise InvalidTarget(f"target '{name}' needs numbers, got {_snippet(value)}") from None
        if ref.ndim != 1 or ref.size > MAX_JOINTS or not np.all(np.isfinite(ref)):
            raise InvalidTarget(f"target '{name}' must be empty or one finite value per joint")
        return ref
    if name not in TARGET_SHAPES:
        raise InvalidTarget(f"unknown target field '{_snippet(name)}'")
    try:
        arr = np.array(value, dtype=float, order="C")
    except (TypeError, ValueError):
        raise InvalidTarget(f"target '{name}' needs numbers, got {_snippet(value)}") from None
    shape = TARGET_SHAPES[name]
    if arr.shape != shape:
        raise InvalidTarget(f"target '{name}' must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidTarget(f"target '{name}' contains NaN or inf")
    if name in _POSITIONS and float(np.linalg.norm(arr)) > MAX_TARGET_DISTANCE:
        raise InvalidTarget(
            f"target '{name}' is {np.linalg.norm(arr):.4g} m from the origin "
            f"(at most {MAX_TARGET_DISTANCE:g} m)"
        )
    if name.startswith("R_") and (
        np.abs(arr.T @ arr - np.eye(3)).max() > ROTATION_TOL or np.linalg.det(arr) < 0.0
    ):
        raise InvalidTarget(f"target '{name}' is not a rotation matrix")
    return arr


def validate_targets(targets: Targets) -> Targets:
    """A validated copy of ``targets``; :class:`InvalidTarget` names the first bad field."""
    checked = {f.name: check_target_field(f.name, getattr(targets, f.name)) for f in _TARGET_FIELDS}
    return Targets(**checked)


_TARGET_FIELDS = dataclasses.fields(Targets)


def _snippet(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters: nothing a client sends is echoed whole."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def setting(default: Any, lo: float, hi: float, unit: str, help: str, *, lo_open: bool = False):
    """A numeric :class:`PlannerSettings` field with its accepted range ``[lo, hi]``
    (``(lo, hi]`` when ``lo_open``), unit and one-line help."""
    meta = {"range": (float(lo), float(hi), not lo_open), "unit": unit, "help": help}
    return field(default=default, metadata=meta)


def switch(default: bool, help: str):
    """A boolean :class:`PlannerSettings` field."""
    return field(default=default, metadata={"help": help})


@dataclass
class PlannerSettings:
    """Gains, weights and switches; every value is ours (the paper gives none).

    Each numeric field carries its accepted range, unit and help in its metadata
    (:func:`setting_fields`), so the GUI, the scenario loader and :func:`check_setting`
    read one definition. Gains and weights may be 0 (a term switched off); buffers and
    thresholds divide, so they must be > 0. Upper ends are sane maxima (10–100× the
    defaults), not physics.
    """

    solver: str = "hybrid"
    attitude_gain: float = setting(2.0, 0, 100, "1/s", "K_b: attitude error feedback")
    attitude_max_rate: float = setting(0.05, 0, 10, "rad/s", "cap on the commanded ‖ω̃‖")
    attitude_enabled: bool = switch(True, "off: the base is left to drift (ee-only scenarios)")
    ee_gain: float = setting(1.5, 0, 100, "1/s", "K_e: end-effector position feedback")
    ee_max_speed: float = setting(0.10, 0, 10, "m/s", "cap on the commanded ‖ẋ*‖")
    ee_orientation_weight: float = setting(
        0.0, 0, 1000, "", "0: position-only task; > 0 weights the orientation rows"
    )
    ee_orientation_gain: float = setting(1.0, 0, 100, "1/s", "orientation error feedback")
    ee_max_angular_speed: float = setting(0.2, 0, 10, "rad/s", "cap on the orientation rate")
    ee_enabled: bool = switch(True, "end-effector task on")
    constraint_weight: float = setting(10.0, 0, 10_000, "", "w_c relative to the ee rows")
    constraint_gain: float = setting(
        10.0, 0, 100, "1/s", "k_c: a damper row lets a margin c close at k_c·c at most"
    )
    joint_limit_buffer: float = setting(
        0.15, 0, 1, "rad", "joint-limit buffer width (m for prismatic joints)", lo_open=True
    )
    velocity_limit_buffer: float = setting(
        0.2, 0, 1, "", "speed buffer, fraction of the speed limit", lo_open=True
    )
    clearance_min: float = setting(0.05, 0, 1, "m", "distance at which a clearance row is full")
    clearance_buffer: float = setting(0.20, 0, 1, "m", "clearance buffer width", lo_open=True)
    joint_limits_enabled: bool = switch(True, "joint-position rows on")
    damper_rows: bool = switch(
        True,
        "joint-limit and clearance rows act only on motions closing a margin faster than "
        "k_c·c (off: they push back to the buffer edge)",
    )
    velocity_limits_enabled: bool = switch(True, "joint-speed rows on")
    clearance_enabled: bool = switch(True, "clearance rows on")
    damping_epsilon: float = setting(
        0.02, 0, 10, "", "σ_min(J_b) below which the primary is damped", lo_open=True
    )
    damping_max: float = setting(0.02, 0, 1, "", "λ_max of the primary")
    damping_epsilon_ee: float = setting(
        0.05, 0, 10, "m", "σ_min(J_g) below which the ee rows are damped", lo_open=True
    )
    damping_max_ee: float = setting(0.05, 0, 1, "", "λ_max of the ee rows")
    reaction_penalty: float = setting(
        100.0, 0, 10_000, "", "μ: hybrid penalises μ‖(I − P) θ̇‖² (motions the RNS would lose)"
    )
    as_epsilon: float = setting(
        0.05, 0, 10, "m", "σ_k(J_g P) below which hybrid's secondary is damped", lo_open=True
    )
    as_damping_max: float = setting(
        0.05, 0, 1, "", "λ_max of that damping (near an algorithmic singularity)"
    )
    damping_min: float = setting(0.002, 0, 1, "", "λ floor of the secondary least squares")
    posture_weight: float = setting(
        0.5, 0, 1000, "", "w_p of a joint posture reference (a planned path) in the secondary"
    )
    posture_gain: float = setting(2.0, 0, 100, "1/s", "k_p: posture error feedback")
    hard_stage: bool = switch(True, "final stage enforcing bounds and speed limits")
    acceleration_limits_enabled: bool = switch(
        True, "the command changes by at most a_max·dt per step (every solver)"
    )
    acceleration_time: float = setting(
        0.25, 0, 10, "s", "a_max = v_max / this: the time to reach the speed limit", lo_open=True
    )
    return_speed_fraction: float = setting(
        0.5, 0, 1, "", "a joint outside its range returns at this × v_max", lo_open=True
    )

    def __setattr__(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)
        object.__setattr__(self, "_revision", self.__dict__.get("_revision", 0) + 1)

    @property
    def revision(self) -> int:
        """Counts assignments to any field: lets the compiled path re-pack only on change."""
        return self.__dict__.get("_revision", 0)


class SettingInfo(NamedTuple):
    """What the GUI and validators know of one numeric setting."""

    name: str
    lo: float
    hi: float
    lo_inclusive: bool
    unit: str
    help: str


def setting_fields() -> dict[str, SettingInfo]:
    """Every numeric :class:`PlannerSettings` field with its range, unit and help."""
    return dict(_SETTING_INFO)


def switch_fields() -> tuple[str, ...]:
    """Names of the boolean :class:`PlannerSettings` fields."""
    return _SWITCHES


_FIELDS = {f.name: f for f in dataclasses.fields(PlannerSettings)}
_SETTING_INFO = {
    f.name: SettingInfo(f.name, *f.metadata["range"], f.metadata["unit"], f.metadata["help"])
    for f in _FIELDS.values()
    if "range" in f.metadata
}
_SWITCHES = tuple(n for n, f in _FIELDS.items() if f.type in ("bool", bool))


def check_setting(name: str, value: Any) -> Any:
    """The validated value of :class:`PlannerSettings` field ``name``.

    Raises :class:`InvalidSetting` naming the field and its accepted range. ``solver``
    is checked by the planner (:func:`~.solvers.get_solver`), not here.
    """
    if name in _SWITCHES:
        if not isinstance(value, bool | np.bool_ | int) or value not in (0, 1):
            raise InvalidSetting(f"setting '{name}' needs true or false, got {_snippet(value)}")
        return bool(value)
    info = _SETTING_INFO.get(name)
    if info is None:
        raise InvalidSetting(f"unknown planner setting '{_snippet(name)}'")
    if isinstance(value, bool):
        raise InvalidSetting(f"setting '{name}' needs a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvalidSetting(f"setting '{name}' needs a number, got {_snippet(value)}") from None
    inside = (number >= info.lo if info.lo_inclusive else number > info.lo) and number <= info.hi
    if not (math.isfinite(number) and inside):
        bracket = "[" if info.lo_inclusive else "("
        raise InvalidSetting(
            f"setting '{name}' must be in {bracket}{info.lo:g}, {info.hi:g}], got {_snippet(value)}"
        )
    return number


def validate_settings(settings: PlannerSettings) -> PlannerSettings:
    """A checked copy of ``settings`` (every field through :func:`check_setting`)."""
    values = {n: check_setting(n, getattr(settings, n)) for n in (*_SETTING_INFO, *_SWITCHES)}
    return PlannerSettings(solver=settings.solver, **values)


class ConstraintReport(NamedTuple):
    """Every scalar constraint at one step (arrays aligned with ``names``)."""

    names: tuple[str, ...]
    kinds: tuple[str, ...]  # "joint_position" | "joint_velocity" | "clearance"
    margin: np.ndarray  # (m,) distance to the limit: c − c_limit [rad, rad/s or m]
    activation: np.ndarray  # (m,) h ∈ [0, 1]

    def active(self) -> tuple[str, ...]:
        """Names of the constraints with h > 0 (in their buffer zone or at the limit)."""
        return tuple(n for n, h in zip(self.names, self.activation, strict=True) if h > 0.0)


class StepResult(NamedTuple):
    """One planner step: the command and everything the GUI, traces and tests show."""

    dtheta: np.ndarray  # (n,) commanded joint velocity [rad/s or m/s]
    omega_base_world: np.ndarray  # (3,) base angular velocity this command causes [rad/s]
    omega_cmd_world: np.ndarray  # (3,) primary-task command ω̃ [rad/s]
    attitude_error: np.ndarray  # (3,) rotation vector base → desired, world [rad]
    attitude_residual: float  # ‖J_b θ̇ + ω0 − ω̃‖ [rad/s]
    ee_position_error: np.ndarray  # (3,) target − current [m]
    ee_orientation_error: np.ndarray  # (3,) rotation vector, world [rad]
    ee_out_of_reach: bool  # target beyond the arm's reach from the shoulder
    constraints: ConstraintReport
    hard_stage_engaged: bool  # the final stage changed the command
    hard_stage_attitude_exact: bool  # ... and kept the attitude task exact
    solver: str
    p_world_ee: np.ndarray = np.zeros(3)  # (3,) end-effector position at the step's state [m]
    R_world_ee: np.ndarray = np.eye(3)  # (3, 3) its orientation
    p_world_joints: np.ndarray = np.zeros((0, 3))  # (n, 3) arm joint origins [m]
    dtheta_law: np.ndarray = np.zeros(0)  # (n,) the law's command before the hard stage

    @property
    def active_constraints(self) -> tuple[str, ...]:
        return self.constraints.active()


def check_joint_range(robot: Any, i: Any, lower: Any, upper: Any) -> tuple[float, float]:
    """Joint ``i``'s new bounds ``(lo, hi)``, clipped to the URDF limits by rounding only.

    A zero-width range (``lower == upper``) is allowed: it locks the joint. A range
    excluding the current angle is allowed too: the planner brings the joint back.
    Raises :class:`InvalidJointRange` for a bad index, non-numbers, a continuous joint,
    non-finite, reversed or out-of-URDF bounds.
    """
    if not isinstance(i, int | np.integer) or not 0 <= i < robot.n:
        raise InvalidJointRange(f"joint index {i!r} out of range 0..{robot.n - 1}")
    try:
        lo, hi = float(lower), float(upper)
    except (TypeError, ValueError):
        raise InvalidJointRange(
            f"joint range needs two numbers, got {lower!r}, {upper!r}"
        ) from None
    i = int(i)
    joint = robot.joints[i]
    lo_urdf, hi_urdf = float(robot.lower[i]), float(robot.upper[i])
    if not joint.bounded:
        raise InvalidJointRange(f"{joint.name}: continuous joint, it has no range")
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise InvalidJointRange(f"{joint.name}: range must be finite, got [{lo}, {hi}]")
    if lo > hi:
        raise InvalidJointRange(f"{joint.name}: lower {lo:.4f} > upper {hi:.4f}")
    if lo < lo_urdf - RANGE_TOL or hi > hi_urdf + RANGE_TOL:
        raise InvalidJointRange(
            f"{joint.name}: [{lo:.4f}, {hi:.4f}] is outside the URDF limits "
            f"[{lo_urdf:.4f}, {hi_urdf:.4f}]"
        )
    return max(lo, lo_urdf), min(hi, hi_urdf)
