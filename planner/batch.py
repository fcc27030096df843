"""Many planner + simulator steps in one compiled call, for headless runs.

Each step is exactly :meth:`Planner.step` (:func:`planner.step.measure` then
:func:`planner.step.plan_step`) followed by :meth:`Simulator.step` (held joint
velocity, RKMK4), so no Python runs between steps. A step that needs coal (a pair the
compiled distances cannot take) stops the batch: the caller runs that step through
:meth:`Planner.step` and resumes (:func:`run_chunk` is the Python side).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .kernels import kernel
from .kernels.dynamics import centroidal_map_into, momentum_residual, rkmk4_step_from, workspace
from .planner import Planner
from .step import measure, plan_step


@kernel
def run_steps(
    t, w, settings, q0, k0, k1, p_target, R_target_base, omega_ref, v_ref, theta_ref,
    dtheta_ref, R_target_ee, obstacle_center, obstacle_radius, threshold, dt, override,
    out_q, out_dtheta, out_att, out_ee, out_act, out_flags, out_momentum,
):  # fmt: skip
    """Steps ``k0 .. k1 − 1`` from ``q0``; row ``k − k0`` of the ``out_*`` arrays gets the
    state before step ``k`` and what the step commanded (targets: row ``k − k0`` of
    the tables; ``theta_ref``/``dtheta_ref`` (k, n) or (k, 0) for no posture). Returns
    ``(k, q)``: the first step not run (``k1``, or a step that needs coal) and the
    state there. ``out_flags[r]``: hard stage engaged, attitude
    exact, out of reach.
    """
    s = settings[0]
    nj, nv = t.support.shape
    A = np.empty((6, nv))
    W = workspace(nj, nv)
    q = q0.copy()
    for k in range(k0, k1):
        r = k - k0
        needs = measure(t, w, q, obstacle_center, obstacle_radius, threshold, s.clearance_enabled)
        if r > 0:  # the previous step's residual, from the map measure just computed at q
            out_momentum[r - 1] = momentum_residual(w.A_G, out_dtheta[r - 1], w.h0)
        if needs > 0:
            return k, q
        out = plan_step(
            t, w, settings, p_target[r], R_target_ee, R_target_base[r], omega_ref[r], v_ref[r],
            theta_ref[r], dtheta_ref[r], override, dt,
        )  # fmt: skip
        out_q[r] = q
        out_dtheta[r] = out.dtheta
        out_att[r] = out.attitude_error
        out_ee[r] = out.ee_error[:3]
        out_act[r] = out.activation
        out_flags[r, 0] = out.hard_stage_engaged
        out_flags[r, 1] = out.hard_stage_attitude_exact
        out_flags[r, 2] = out.ee_out_of_reach
        q = rkmk4_step_from(q, w.A_G, out.dtheta, dt, w.h0, t)
    if k1 > k0:  # the last step's residual
        centroidal_map_into(q, t, A, W)
        out_momentum[k1 - k0 - 1] = momentum_residual(A, out_dtheta[k1 - k0 - 1], w.h0)
    return k1, q


class Buffers(NamedTuple):
    """Per-step outputs of a chunk (row r: step k0 + r)."""

    q: np.ndarray  # (size, nq) state before the step
    dtheta: np.ndarray  # (size, n)
    attitude_error: np.ndarray  # (size, 3) [rad]
    ee_error: np.ndarray  # (size, 3) [m]
    activation: np.ndarray  # (size, rows)
    flags: np.ndarray  # (size, 3) bool: hard stage engaged, attitude exact, out of reach
    momentum: np.ndarray  # (size,) ‖A_G v − h0‖ after the step [SI]

    @staticmethod
    def allocate(size: int, nq: int, n: int, rows: int) -> Buffers:
        return Buffers(
            np.empty((size, nq)),
            np.empty((size, n)),
            np.empty((size, 3)),
            np.empty((size, 3)),
            np.empty((size, rows)),
            np.zeros((size, 3), dtype=np.bool_),
            np.empty(size),
        )


def run_chunk(
    planner: Planner,
    q: np.ndarray,
    k0: int,
    k1: int,
    p_target: np.ndarray,
    R_target_base: np.ndarray,
    omega_ref: np.ndarray,
    v_ref: np.ndarray,
    R_target_ee: np.ndarray,
    obstacle_center: np.ndarray,
    obstacle_radius: float,
    dt: float,
    out: Buffers,
    theta_ref: np.ndarray | None = None,
    dtheta_ref: np.ndarray | None = None,
) -> tuple[int, np.ndarray]:
    """Steps ``k0 .. k1 − 1`` compiled (targets: rows ``0 .. k1 − k0 − 1`` of the tables).

    Returns ``(k, q)``: the first step not run and the state there (``k < k1`` when a
    step needs coal: run it with :meth:`Planner.step`, then call again). ``theta_ref``,
    ``dtheta_ref``: a posture reference per step (None: none).
    """
    threshold = planner.broad_phase_threshold()
    override = np.full(len(planner.report_labels()[0]), np.nan)
    c = np.ascontiguousarray
    rows = p_target.shape[0]
    no_ref = np.zeros((rows, 0))
    theta_ref = no_ref if theta_ref is None else c(theta_ref, dtype=float)
    dtheta_ref = no_ref if dtheta_ref is None else c(dtheta_ref, dtype=float)
    return run_steps(
        planner.tables, planner.work, planner.settings_record(), c(q, dtype=float), k0, k1,
        c(p_target), c(R_target_base), c(omega_ref), c(v_ref), theta_ref, dtheta_ref,
        c(R_target_ee),
        c(obstacle_center, dtype=float), float(obstacle_radius), threshold, float(dt), override,
        *out,
    )  # fmt: skip
