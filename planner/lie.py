"""Small rotation helpers: quaternion order conversion and attitude errors.

Pinocchio stores a free-flyer configuration as ``[x, y, z, qx, qy, qz, qw]``; traces
and the GUI use ``(w, x, y, z)``. Functions here say which order they take.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix, with ``w >= 0``."""
    q = pin.Quaternion(R).normalized()
    out = np.array([q.w, q.x, q.y, q.z])
    return -out if out[0] < 0.0 else out


def matrix_from_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (not necessarily normalised) quaternion ``(w, x, y, z)``."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float)
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError("quaternion must be finite and non-zero")
    return pin.Quaternion(w / norm, x / norm, y / norm, z / norm).toRotationMatrix()


def rotation_error_world(R_world_des: np.ndarray, R_world_cur: np.ndarray) -> np.ndarray:
    """Rotation vector ``e`` (world frame, [rad]) with ``exp(e) R_cur = R_des``.

    ``ω = K e`` drives ``R_cur`` toward ``R_des``; ``‖e‖`` is the attitude error angle.
    """
    return pin.log3(R_world_des @ R_world_cur.T)


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle [rad] of ``R_a⁻¹ R_b`` (geodesic distance on SO(3))."""
    return float(np.linalg.norm(pin.log3(R_a.T @ R_b)))  # accurate for small angles too
