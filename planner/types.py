"""The planner's inputs and outputs: targets, settings and the per-step result.

One :class:`StepResult` is what the planner returns and what the GUI, the trace
writer and the tests all read; nothing recomputes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np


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

    def copy(self) -> Targets:
        return Targets(
            p_world_ee=self.p_world_ee.copy(),
            R_world_ee=self.R_world_ee.copy(),
            R_world_base=self.R_world_base.copy(),
            omega_ref_world=self.omega_ref_world.copy(),
            v_ref_world_ee=self.v_ref_world_ee.copy(),
            obstacle_center=self.obstacle_center.copy(),
            obstacle_radius=float(self.obstacle_radius),
        )


@dataclass
class PlannerSettings:
    """Gains, weights and switches. Units in brackets; all values are ours (method §5)."""

    solver: str = "hybrid"
    attitude_gain: float = 2.0  # K_b [1/s]
    attitude_max_rate: float = 0.05  # ‖ω̃‖ cap [rad/s]
    attitude_enabled: bool = True  # off: the base is left to drift (ee-only scenarios)
    ee_gain: float = 1.5  # K_e [1/s]
    ee_max_speed: float = 0.10  # ‖ẋ*‖ cap [m/s]
    ee_orientation_weight: float = 0.0  # 0: position-only task; > 0 weights orientation
    ee_orientation_gain: float = 1.0  # [1/s]
    ee_max_angular_speed: float = 0.2  # [rad/s]
    ee_enabled: bool = True
    constraint_weight: float = 10.0  # w_c relative to the end-effector rows
    constraint_gain: float = 2.0  # k_c [1/s]
    joint_limit_buffer: float = 0.15  # [rad] (or [m] for prismatic joints)
    velocity_limit_buffer: float = 0.2  # fraction of the speed limit
    clearance_min: float = 0.05  # [m] distance at which a clearance row is fully active
    clearance_buffer: float = 0.20  # [m]
    joint_limits_enabled: bool = True
    velocity_limits_enabled: bool = True
    clearance_enabled: bool = True
    damping_epsilon: float = 0.02  # σ below which damping starts (ratio units of J_b)
    damping_max: float = 0.02  # λ_max
    damping_epsilon_ee: float = 0.05  # for J_g [m]
    damping_max_ee: float = 0.05
    reaction_penalty: float = 0.3  # μ: hybrid's secondary penalises μ‖(I − P) θ̇‖² [ours]
    as_epsilon: float = 0.1  # σ_k(J_g P) below which μ fades out (algorithmic singularity)
    damping_min: float = 0.02  # λ floor of the secondary least squares: prices speed [ours]
    hard_stage: bool = True  # final stage enforcing bounds and speed limits
    return_speed_fraction: float = 0.5  # a joint outside its range returns at this × v_max

    def __setattr__(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)
        object.__setattr__(self, "_revision", self.__dict__.get("_revision", 0) + 1)

    @property
    def revision(self) -> int:
        """Counts assignments to any field: lets the compiled path re-pack only on change."""
        return self.__dict__.get("_revision", 0)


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

    @property
    def active_constraints(self) -> tuple[str, ...]:
        return self.constraints.active()
