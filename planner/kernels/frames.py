"""Compiled rigid-body frames: forward kinematics and rotations.

Forward kinematics is the standard recursion ``ᵒMᵢ = ᵒMₚ · placementᵢ · exp(Sᵢ θᵢ)``
with a free-flyer root; it is checked against pinocchio's ``data.oMi`` in
``tests/test_kernels.py``. ``log3`` is the rotation vector of a rotation matrix,
accurate near 0 and π.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel

# joint kinds (``RobotTables.kind``)
ROOT, REVOLUTE, PRISMATIC, CONTINUOUS = 0, 1, 2, 3


@kernel
def rotation_about(axis: np.ndarray, c: float, s: float, R: np.ndarray) -> None:
    """Rodrigues into ``R``: the rotation (cosine ``c``, sine ``s``) about unit ``axis``."""
    x, y, z = axis[0], axis[1], axis[2]
    t = 1.0 - c
    R[0, 0] = c + t * x * x
    R[0, 1] = t * x * y - s * z
    R[0, 2] = t * x * z + s * y
    R[1, 0] = t * x * y + s * z
    R[1, 1] = c + t * y * y
    R[1, 2] = t * y * z - s * x
    R[2, 0] = t * x * z - s * y
    R[2, 1] = t * y * z + s * x
    R[2, 2] = c + t * z * z


@kernel
def quaternion_matrix(x: float, y: float, z: float, w: float, R: np.ndarray) -> None:
    """Rotation matrix of the unit quaternion ``(x, y, z, w)`` (pinocchio's order) into ``R``."""
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - z * w)
    R[0, 2] = 2.0 * (x * z + y * w)
    R[1, 0] = 2.0 * (x * y + z * w)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - x * w)
    R[2, 0] = 2.0 * (x * z - y * w)
    R[2, 1] = 2.0 * (y * z + x * w)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@kernel
def forward_kinematics(
    q: np.ndarray,
    parent: np.ndarray,
    kind: np.ndarray,
    idx_q: np.ndarray,
    axis: np.ndarray,
    R_parent_joint: np.ndarray,
    p_parent_joint: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R_world_joint, p_world_joint, θ)`` of every joint (index 0: the world).

    ``θ`` has one entry per joint (root and world: 0); continuous joints read their
    angle from ``(cos, sin)`` in ``q``.
    """
    nj = parent.shape[0]
    R_w = np.empty((nj, 3, 3))
    p_w = np.zeros((nj, 3))
    theta = np.zeros(nj)
    forward_kinematics_into(
        q, parent, kind, idx_q, axis, R_parent_joint, p_parent_joint, R_w, p_w, theta
    )
    return R_w, p_w, theta


@kernel
def forward_kinematics_into(
    q, parent, kind, idx_q, axis, R_parent_joint, p_parent_joint, R_w, p_w, theta
) -> None:
    """:func:`forward_kinematics` into preallocated ``R_w (nj, 3, 3)``, ``p_w``, ``θ``."""
    nj = parent.shape[0]
    p_w[0] = 0.0
    theta[:] = 0.0
    R_loc = np.empty((3, 3))
    p_loc = np.empty(3)
    Rj = np.empty((3, 3))
    for i in range(3):
        for k in range(3):
            R_w[0, i, k] = 1.0 if i == k else 0.0
    for j in range(1, nj):
        k = kind[j]
        iq = idx_q[j]
        p_loc[:] = 0.0
        if k == ROOT:
            p_loc[0], p_loc[1], p_loc[2] = q[iq], q[iq + 1], q[iq + 2]
            quaternion_matrix(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6], R_loc)
        elif k == REVOLUTE:
            theta[j] = q[iq]
            rotation_about(axis[j], math.cos(q[iq]), math.sin(q[iq]), R_loc)
        elif k == CONTINUOUS:
            c, s = q[iq], q[iq + 1]
            theta[j] = math.atan2(s, c)
            norm = math.sqrt(c * c + s * s)
            rotation_about(axis[j], c / norm, s / norm, R_loc)
        else:  # PRISMATIC
            theta[j] = q[iq]
            for a in range(3):
                p_loc[a] = axis[j, a] * q[iq]
            for a in range(3):
                for b in range(3):
                    R_loc[a, b] = 1.0 if a == b else 0.0
        par = parent[j]
        # R_j = R_par · R_pj;  p = p_par + R_par p_pj + R_j p_loc;  R_w[j] = R_j · R_loc
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += R_w[par, a, c] * R_parent_joint[j, c, b]
                Rj[a, b] = acc
        for a in range(3):
            acc = p_w[par, a]
            for c in range(3):
                acc += R_w[par, a, c] * p_parent_joint[j, c] + Rj[a, c] * p_loc[c]
            p_w[j, a] = acc
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += Rj[a, c] * R_loc[c, b]
                R_w[j, a, b] = acc


@kernel
def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``ω`` with ``exp(ω^) = R``, ``‖ω‖ ∈ [0, π]`` (accurate near 0 and π)."""
    w = np.empty(3)
    w[0] = R[2, 1] - R[1, 2]
    w[1] = R[0, 2] - R[2, 0]
    w[2] = R[1, 0] - R[0, 1]
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    s = 0.5 * math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    angle = math.atan2(s, c)
    if angle < 1e-4:  # θ/(2 sin θ) = ½ (1 + θ²/6 + 7θ⁴/360) + O(θ⁶)
        a2 = angle * angle
        return w * (0.5 * (1.0 + a2 / 6.0 + 7.0 * a2 * a2 / 360.0))
    if angle < math.pi - 1e-3:
        return w * (angle / (2.0 * s))
    # Near π the skew part vanishes: the axis comes from the symmetric part.
    axis = np.empty(3)
    k = 0
    for i in range(1, 3):
        if R[i, i] > R[k, k]:
            k = i
    axis[k] = math.sqrt(max(0.0, (R[k, k] - c) / (1.0 - c)))
    for i in range(3):
        if i != k:
            axis[i] = (R[i, k] + R[k, i]) / (2.0 * (1.0 - c) * axis[k])
    norm = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    if axis[0] * w[0] + axis[1] * w[1] + axis[2] * w[2] < 0.0:
        norm = -norm
    return axis * (angle / norm)
