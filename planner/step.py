"""One control step, compiled: measure → kinematics → tasks → constraints → solve → hard stage.

:func:`measure` fills the workspace from the configuration (joint poses and twists,
the centroidal map, pair distances); :func:`plan_step` is the law, a short
orchestrator over the concept modules:

1. free-floating kinematics (:mod:`.kinematics`);
2. the attitude and end-effector rows (:mod:`.tasks`);
3. the joint-position and clearance rows with their activations (:mod:`.constraints`);
4. the selected law (:mod:`.solvers`), then the joint-speed rows measured on its
   solution and, if any is active, a second solve from the same task part;
5. the hard stage (:mod:`.hard_stage`).

:func:`measure_and_plan_into` is ``Planner.step``'s one compiled call (both, the
arrays written into a buffer); :func:`.batch.run_steps` calls the two in its loop.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import hard_stage, kinematics
from .constraints import clearance, joint_position, joint_velocity
from .constraints.rows import (
    Activations,
    ConstraintRows,
    activate,
    position_rows,
    speed_rows,
    stack,
)
from .kernels import inline_kernel, kernel
from .kernels.distance import clearance_distances
from .kernels.dynamics import centroidal_map_into
from .kernels.linalg import matmul, matvec
from .solvers import (
    finish,
    holds_attitude,
    is_prioritised,
    make_problem,
    prepare,
    takes_rows,
    with_rows,
)
from .tasks import attitude, end_effector, posture


class StepOutputs(NamedTuple):
    """What one step returns (arrays are fresh)."""

    dtheta: np.ndarray  # (n,) the command [rad/s or m/s]
    omega_base_world: np.ndarray  # (3,) base angular velocity it causes [rad/s]
    omega_cmd_world: np.ndarray  # (3,) primary-task command ω̃ [rad/s]
    attitude_residual: float  # ‖ω_base − ω̃‖ [rad/s]
    attitude_error: np.ndarray  # (3,) [rad]
    ee_error: np.ndarray  # (6,) position [m], orientation [rad]
    margin: np.ndarray  # rows of the enabled kinds: joint position, clearance, joint speed
    activation: np.ndarray
    hard_stage_engaged: bool
    hard_stage_attitude_exact: bool
    ee_out_of_reach: bool
    p_world_ee: np.ndarray  # (3,) [m]
    R_world_ee: np.ndarray  # (3, 3)
    finite: bool  # False: the law gave NaN/inf (or a singular A_b) and θ̇ = 0 was sent
    dtheta_law: np.ndarray  # (n,) what the law asked for, before the hard stage


@kernel
def measure(t, w, q, obstacle_center, obstacle_radius, threshold, clearance_on) -> int:
    """Fill ``w`` from ``q``: poses, twists, centroidal map and (``clearance_on``) pair
    distances. Returns the number of pairs that need coal's exact distance."""
    W = (w.R_w, w.p_w, w.theta_joint, w.S, w.c_w, w.M)
    centroidal_map_into(q, t, w.A_G, W)
    if not clearance_on:
        return 0
    return clearance_distances(
        t, w.R_w, w.p_w, obstacle_center, obstacle_radius, threshold, w.gjk_guess,
        w.distance, w.witness, w.needs_exact,
    )  # fmt: skip


@inline_kernel
def plan_step(
    t, w, settings, p_target, R_target_ee, R_target_base, omega_ref, v_ref, theta_ref,
    dtheta_ref, override, dt,
):  # fmt: skip
    """The command for the next ``dt`` [s] from the state measured into ``w``.

    ``settings``: the one-element record (:func:`planner.tables.settings_record`);
    ``theta_ref``, ``dtheta_ref``: a joint posture to follow (empty: none);
    ``override`` (report length, NaN: none) forces constraint activations.
    """
    s = settings[0]
    law = s.law
    theta = w.theta_joint[2:]
    n = theta.shape[0]
    R_world_base = w.R_w[1]
    R_j, p_j = w.R_w[t.ee_joint], w.p_w[t.ee_joint]
    R_ee = matmul(R_j, t.R_joint_ee)
    p_ee = p_j + matvec(R_j, t.p_joint_ee)
    J_ee = kinematics.frame_jacobian(w.S, t.support[t.ee_joint], p_ee)
    ff = kinematics.compute(w.A_G, J_ee, R_world_base, w.h0, t.rank_tol)
    att_on = holds_attitude(law, s.attitude_enabled)

    # tasks
    att = attitude.command(ff, R_world_base, R_target_base, omega_ref, s)
    ee = end_effector.command(ff, p_ee, R_ee, p_target, R_target_ee, v_ref, s, s.ee_enabled)

    # constraints: joint position and clearance (report order), then the rows
    nb2 = 2 * t.bounded.shape[0]
    mc = t.pair_first.shape[0] if s.clearance_enabled else 0
    o_joint = override[:nb2] if s.joint_limits_enabled else override[:0]
    at = o_joint.shape[0]
    o_clear = override[at : at + mc]
    o_speed = override[at + mc :]
    joints = activate(
        joint_position.compute_margin(theta, w.lower, w.upper, t.bounded),
        np.full(nb2, s.joint_limit_buffer),
        s.joint_limits_enabled,
        o_joint if s.joint_limits_enabled else np.full(nb2, np.nan),
    )
    if not s.joint_limits_enabled:  # not reported, and no rows
        joints = Activations(joints.margin[:0], joints.h[:0])
    pairs = activate(
        clearance.compute_margin(w.distance[:mc], s.clearance_min),
        np.full(mc, s.clearance_buffer),
        s.clearance_enabled,
        o_clear,
    )
    post = posture.command(theta, theta_ref, dtheta_ref, s)
    base_rows = ConstraintRows(post.J, post.rate, np.ones(post.J.shape[0]))  # weights inside
    forced = np.concatenate((~np.isnan(o_joint), ~np.isnan(o_clear)))
    if not s.joint_limits_enabled:
        forced = ~np.isnan(o_clear)

    # solve: without the position rows first when they are dampers (they act on what
    # this step's motion would do), then with the rows that act, and the speed rows
    # measured on the solution
    first = base_rows
    if not s.damper_rows:
        no_motion = np.zeros(n)
        first = stack(position_rows(t, w.S, ff.K, joints, pairs, w.witness, s, no_motion, forced),
                      base_rows)  # fmt: skip
    problem = make_problem(ff, att, ee, first, att_on, s)
    normal = prepare(law, problem, s)
    dtheta = finish(law, problem, normal, s)
    rows = first
    if s.damper_rows:
        rows = stack(position_rows(t, w.S, ff.K, joints, pairs, w.witness, s, dtheta, forced),
                     base_rows)  # fmt: skip
    speeds = activate(
        joint_velocity.compute_margin(dtheta, t.v_max),
        s.velocity_limit_buffer * t.v_max,
        s.velocity_limits_enabled,
        o_speed if s.velocity_limits_enabled else np.full(n, np.nan),
    )
    if s.velocity_limits_enabled:
        rows = stack(rows, speed_rows(dtheta, t.v_max, speeds, s))
    else:
        speeds = Activations(speeds.margin[:0], speeds.h[:0])
    if takes_rows(law) and rows.J.shape[0] > first.J.shape[0]:
        dtheta = finish(law, with_rows(problem, rows), normal, s)
    finite = ff.ok
    for i in range(n):
        if not math.isfinite(dtheta[i]):
            finite = False
    if not finite:
        dtheta = np.zeros(n)

    # hard stage: bounds, speed and acceleration limits
    dtheta_law = dtheta.copy()
    engaged, exact = False, True
    if s.hard_stage or s.acceleration_limits_enabled:
        box = hard_stage.speed_box(theta, w.lower, w.upper, t.v_max, w.a_max, w.dtheta_prev, dt, s)
        keep = att_on and is_prioritised(law)
        result = hard_stage.enforce(dtheta, box, ff.J_b, ee.J, keep)
        dtheta, engaged, exact = result.dtheta, result.engaged, result.attitude_exact
    w.dtheta_prev[:] = dtheta

    omega = matvec(ff.J_b, dtheta) + ff.omega_base0_world
    omega_cmd = att.rate + ff.omega_base0_world
    e = omega - omega_cmd
    reach_error = p_target - w.p_w[t.shoulder_joint]
    return StepOutputs(
        dtheta,
        omega,
        omega_cmd,
        math.sqrt(np.sum(e * e)),
        att.error,
        ee.error,
        np.concatenate((joints.margin, pairs.margin, speeds.margin)),
        np.concatenate((joints.h, pairs.h, speeds.h)),
        engaged,
        exact,
        math.sqrt(np.sum(reach_error * reach_error)) > t.reach,
        p_ee,
        R_ee,
        finite,
        dtheta_law,
    )


OUTPUT_FIELDS = (
    "dtheta", "omega_base_world", "omega_cmd_world", "attitude_error", "ee_error",
    "margin", "activation", "p_world_ee", "R_world_ee", "dtheta_law", "p_world_joints",
)  # fmt: skip
"""The arrays :func:`measure_and_plan_into` writes, in its buffer's order."""


def output_sizes(n: int, rows: int) -> tuple[int, ...]:
    """Lengths of :data:`OUTPUT_FIELDS` in the buffer, for ``n`` joints and ``rows``
    reported constraint rows (``p_world_joints``: the arm's joint origins, ``(n, 3)``)."""
    return (n, 3, 3, 3, 6, rows, rows, 3, 9, n, 3 * n)


@inline_kernel
def _put(buffer, at, values) -> int:
    for i in range(values.shape[0]):
        buffer[at + i] = values[i]
    return at + values.shape[0]


@kernel
def measure_and_plan_into(
    measured, q, obstacle_center, obstacle_radius, threshold, buffer, t, w, settings,
    p_target, R_target_ee, R_target_base, omega_ref, v_ref, theta_ref, dtheta_ref, override,
    dt,
):  # fmt: skip
    """:func:`measure` (unless ``measured``) then :func:`plan_step`, its arrays written into
    ``buffer`` (:data:`OUTPUT_FIELDS`, :func:`output_sizes`): the step's one call from
    Python.

    Returns ``(pairs, (attitude_residual, hard_stage_engaged, hard_stage_attitude_exact,
    ee_out_of_reach))``. ``pairs`` > 0: that many pair distances need coal and nothing
    was planned; the caller completes them and calls again with ``measured`` set.

    Why a buffer: turning :class:`StepOutputs`' eleven fresh arrays into numpy objects
    cost about as much as the law (13–16 µs of a 35 µs call on the bench scene). Why one
    entry point: each compiled caller of a kernel re-optimises its callee's code, so every
    caller of the law adds to the first compile (and :func:`plan_step` is inlined, see
    :data:`.kernels.inline_kernel`).
    """
    s = settings[0]
    if not measured:
        pairs = measure(t, w, q, obstacle_center, obstacle_radius, threshold, s.clearance_enabled)
        if pairs > 0:
            return pairs, (math.nan, False, False, False)
    out = plan_step(
        t, w, settings, p_target, R_target_ee, R_target_base, omega_ref, v_ref, theta_ref,
        dtheta_ref, override, dt,
    )  # fmt: skip
    at = _put(buffer, 0, out.dtheta)
    at = _put(buffer, at, out.omega_base_world)
    at = _put(buffer, at, out.omega_cmd_world)
    at = _put(buffer, at, out.attitude_error)
    at = _put(buffer, at, out.ee_error)
    at = _put(buffer, at, out.margin)
    at = _put(buffer, at, out.activation)
    at = _put(buffer, at, out.p_world_ee)
    for i in range(3):
        at = _put(buffer, at, out.R_world_ee[i])
    at = _put(buffer, at, out.dtheta_law)
    for j in range(2, w.p_w.shape[0]):
        at = _put(buffer, at, w.p_w[j])
    scalars = (
        out.attitude_residual, out.hard_stage_engaged, out.hard_stage_attitude_exact,
        out.ee_out_of_reach,
    )  # fmt: skip
    return 0, scalars
