"""Many planner + simulator steps in one compiled call, for headless runs.

Each step is exactly :meth:`Planner.step` on the compiled path followed by
:meth:`Simulator.step` (held joint velocity), with the centroidal map and the joint
twists computed here (they equal pinocchio's ``computeCentroidalMap`` and ``data.J``,
see ``tests/test_kernels.py``) so that no Python runs between steps. A step that needs
coal (a non-sphere pair inside its buffer) stops the batch: the caller runs that step
through the Python path and resumes.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel
from .dynamics import base_twist_from_map, centroidal_map_into, rkmk4_step, workspace
from .geometry import clearance_distances, forward_kinematics_into
from .step import F_CLEAR, plan_step


@kernel
def momentum_residual(A: np.ndarray, dtheta: np.ndarray, h0: np.ndarray) -> float:
    """‖A_G v − h0‖ with ``v = (v_b, θ̇)``, ``v_b`` the base twist the balance gives θ̇."""
    x = base_twist_from_map(A, dtheta, h0)
    nv = A.shape[1]
    r2 = 0.0
    for a in range(6):
        h = -h0[a]
        for k in range(6):
            h += A[a, k] * x[k]
        for k in range(nv - 6):
            h += A[a, 6 + k] * dtheta[k]
        r2 += h * h
    return math.sqrt(r2)


@kernel
def run_steps(
    q0,
    k0,
    k1,
    p_target,
    R_target_base,
    omega_ref,
    v_ref,
    R_target_ee,
    obstacle_center,
    obstacle_radius,
    h0,
    lower,
    upper,
    settings,
    flags,
    law,
    dt,
    threshold,
    gjk_guess,
    out_q,
    out_dtheta,
    out_att,
    out_ee,
    out_act,
    out_flags,
    out_momentum,
    joints,
    shapes,
    step_static,
):
    """Steps ``k0 .. k1 − 1`` from ``q0``; row ``k`` of the ``out_*`` arrays gets the state
    before step ``k`` and what the step commanded. Returns ``(k, q)``: the first step not
    run (``k1``, or a step that needs coal) and the state there.

    ``joints``: (parent, kind, idx_q, idx_v, axis, R_pj, p_pj, support, mass, com,
    inertia); ``shapes``: the clearance tables after the joint tables in
    :func:`~.geometry.forward`; ``step_static``: :func:`~.step.plan_step`'s.
    ``out_flags[k]``: hard stage engaged, attitude exact, out of reach.
    """
    parent, kind, idx_q, idx_v, axis, R_pj, p_pj, support, mass, com, inertia = joints
    nj, nv = support.shape
    W = workspace(nj, nv)
    R_w, p_w, theta, S = W[0], W[1], W[2], W[3]
    A = np.empty((6, nv))
    q = q0.copy()
    clearance_on = flags[F_CLEAR] != 0
    for k in range(k0, k1):
        forward_kinematics_into(q, parent, kind, idx_q, axis, R_pj, p_pj, R_w, p_w, theta)
        distance, witness, needs = clearance_distances(
            R_w, p_w, *shapes, obstacle_center, obstacle_radius, threshold, gjk_guess
        )
        if clearance_on and needs.any():
            return k, q
        centroidal_map_into(
            q, parent, kind, idx_q, idx_v, axis, R_pj, p_pj, support, mass, com, inertia, A, W
        )
        out = plan_step(
            A,
            S,
            R_w,
            p_w,
            theta,
            h0,
            lower,
            upper,
            p_target[k],
            R_target_ee,
            R_target_base[k],
            omega_ref[k],
            v_ref[k],
            distance,
            witness,
            settings,
            flags,
            law,
            dt,
            *step_static,
        )
        dtheta = out[0]
        out_q[k] = q
        out_dtheta[k] = dtheta
        out_att[k] = out[4]
        out_ee[k] = out[5]
        out_act[k] = out[8]
        out_flags[k, 0] = out[9]
        out_flags[k, 1] = out[10]
        out_flags[k, 2] = out[11]
        q = rkmk4_step(
            q, dtheta, dt, h0, parent, kind, idx_q, idx_v, axis, R_pj, p_pj, support, mass,
            com, inertia,
        )  # fmt: skip
        centroidal_map_into(
            q, parent, kind, idx_q, idx_v, axis, R_pj, p_pj, support, mass, com, inertia, A, W
        )
        out_momentum[k] = momentum_residual(A, dtheta, h0)
    return k1, q
