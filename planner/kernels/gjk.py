"""GJK distance between two separated convex shapes (sphere, box, cylinder, capsule, and
the convex hull of a mesh given by its points).

Gilbert–Johnson–Keerthi on the Minkowski difference ``A − B`` with exact support
functions: the simplex's closest point to the origin is found by trying every face
of the (≤ 4-point) simplex and keeping the nearest whose barycentric weights are all
positive. It stops when the duality gap ``‖v‖ − v·w/‖v‖`` (the distance is between
the two) is below ``tol``. Overlapping shapes, and the rare case that does not
converge within ``MAX_ITERATIONS``, are reported as failures: the caller asks coal,
whose EPA handles penetration. Checked against coal in ``tests/test_kernels.py``.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel

# collision shapes (``RobotTables.shape_kind``): HULL is a mesh's convex hull (its points in
# ``RobotTables.hull_points``); OTHER shapes (cones, octrees, ...) always go to coal
SHAPE_SPHERE, SHAPE_BOX, SHAPE_CYLINDER, SHAPE_CAPSULE, SHAPE_OTHER, SHAPE_HULL = 0, 1, 2, 3, 4, 5

MAX_ITERATIONS = 128
_SUBSETS = (  # bit masks of the non-empty subsets of 4 points, small first
    1, 2, 4, 8, 3, 5, 9, 6, 10, 12, 7, 11, 13, 14, 15,
)  # fmt: skip


@kernel
def support(kind: int, size: np.ndarray, center: np.ndarray, R: np.ndarray, d: np.ndarray, out,
            points: np.ndarray):  # fmt: skip
    """The shape's farthest point in world direction ``d`` (written to ``out``); ``points``
    (p, 3): a hull's points in the shape frame (ignored by the primitives)."""
    lx = R[0, 0] * d[0] + R[1, 0] * d[1] + R[2, 0] * d[2]
    ly = R[0, 1] * d[0] + R[1, 1] * d[1] + R[2, 1] * d[2]
    lz = R[0, 2] * d[0] + R[1, 2] * d[1] + R[2, 2] * d[2]
    sx = sy = sz = 0.0
    if kind == SHAPE_HULL:  # the vertex farthest along d (a hull has ~100 points: a scan)
        best = -np.inf
        for i in range(points.shape[0]):
            value = points[i, 0] * lx + points[i, 1] * ly + points[i, 2] * lz
            if value > best:
                best = value
                sx, sy, sz = points[i, 0], points[i, 1], points[i, 2]
    elif kind == SHAPE_BOX:
        sx = size[0] if lx >= 0.0 else -size[0]
        sy = size[1] if ly >= 0.0 else -size[1]
        sz = size[2] if lz >= 0.0 else -size[2]
    elif kind == SHAPE_CYLINDER:
        radial = math.sqrt(lx * lx + ly * ly)
        if radial > 0.0:
            sx, sy = size[0] * lx / radial, size[0] * ly / radial
        sz = size[1] if lz >= 0.0 else -size[1]
    else:  # sphere or capsule: a point (segment) swept by a sphere
        norm = math.sqrt(lx * lx + ly * ly + lz * lz)
        if norm > 0.0:
            sx, sy, sz = size[0] * lx / norm, size[0] * ly / norm, size[0] * lz / norm
        if kind == SHAPE_CAPSULE:
            sz += size[1] if lz >= 0.0 else -size[1]
    for a in range(3):
        out[a] = center[a] + R[a, 0] * sx + R[a, 1] * sy + R[a, 2] * sz


@kernel
def _closest_on_simplex(Y: np.ndarray, n: int, lam: np.ndarray) -> int:
    """Barycentric weights ``lam`` of the point of conv(Y[:n]) nearest the origin.

    Returns the bit mask of the face it lies on (its support set), 0 if none found.
    """
    best = np.inf
    best_mask = 0
    G = np.empty((3, 3))
    rhs = np.empty(3)
    mu = np.empty(3)
    idx = np.empty(4, dtype=np.int64)
    newest = 1 << (n - 1)  # the closest face always contains the point just added
    for mask in _SUBSETS:
        if mask >= (1 << n) or not mask & newest:
            continue
        m = 0
        for i in range(n):
            if mask & (1 << i):
                idx[m] = i
                m += 1
        i0 = idx[0]
        x0, y0, z0 = Y[i0, 0], Y[i0, 1], Y[i0, 2]
        # v = y0 + Σ μ_j (y_j − y0) nearest 0: G μ = −E y0
        for a in range(m - 1):
            ia = idx[a + 1]
            ax, ay, az = Y[ia, 0] - x0, Y[ia, 1] - y0, Y[ia, 2] - z0
            rhs[a] = -(ax * x0 + ay * y0 + az * z0)
            for b in range(a, m - 1):
                ib = idx[b + 1]
                g = ax * (Y[ib, 0] - x0) + ay * (Y[ib, 1] - y0) + az * (Y[ib, 2] - z0)
                G[a, b] = g
                G[b, a] = g
        ok = _solve_small(G, rhs, m - 1, mu)
        if not ok:
            continue
        l0 = 1.0
        positive = True
        for a in range(m - 1):
            l0 -= mu[a]
            if not mu[a] > 0.0:
                positive = False
        if not (positive and l0 > 0.0):
            continue
        vx, vy, vz = l0 * x0, l0 * y0, l0 * z0
        for a in range(m - 1):
            ia = idx[a + 1]
            vx += mu[a] * Y[ia, 0]
            vy += mu[a] * Y[ia, 1]
            vz += mu[a] * Y[ia, 2]
        norm2 = vx * vx + vy * vy + vz * vz
        if norm2 < best:
            best = norm2
            best_mask = mask
            lam[:] = 0.0
            lam[idx[0]] = l0
            for a in range(m - 1):
                lam[idx[a + 1]] = mu[a]
    return best_mask


@kernel
def _solve_small(G: np.ndarray, rhs: np.ndarray, m: int, out: np.ndarray) -> bool:
    """``G[:m, :m]⁻¹ rhs[:m]`` (m ≤ 3) by Cramer's rule; False when near-singular."""
    if m == 0:
        return True
    if m == 1:
        if not G[0, 0] > 1e-30:
            return False
        out[0] = rhs[0] / G[0, 0]
        return True
    if m == 2:
        det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
        if not abs(det) > 1e-12 * G[0, 0] * G[1, 1]:
            return False
        out[0] = (rhs[0] * G[1, 1] - G[0, 1] * rhs[1]) / det
        out[1] = (G[0, 0] * rhs[1] - G[1, 0] * rhs[0]) / det
        return True
    c00 = G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1]
    c01 = G[1, 2] * G[2, 0] - G[1, 0] * G[2, 2]
    c02 = G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]
    det = G[0, 0] * c00 + G[0, 1] * c01 + G[0, 2] * c02
    if not abs(det) > 1e-12 * G[0, 0] * G[1, 1] * G[2, 2]:
        return False
    inv = np.empty((3, 3))
    inv[0, 0] = c00
    inv[1, 0] = c01
    inv[2, 0] = c02
    inv[0, 1] = G[0, 2] * G[2, 1] - G[0, 1] * G[2, 2]
    inv[1, 1] = G[0, 0] * G[2, 2] - G[0, 2] * G[2, 0]
    inv[2, 1] = G[0, 1] * G[2, 0] - G[0, 0] * G[2, 1]
    inv[0, 2] = G[0, 1] * G[1, 2] - G[0, 2] * G[1, 1]
    inv[1, 2] = G[0, 2] * G[1, 0] - G[0, 0] * G[1, 2]
    inv[2, 2] = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    for a in range(3):
        out[a] = (inv[a, 0] * rhs[0] + inv[a, 1] * rhs[1] + inv[a, 2] * rhs[2]) / det
    return True


@kernel
def gjk_distance(kA, sA, cA, RA, vA, kB, sB, cB, RB, vB, tol: float, out: np.ndarray, guess):
    """``(ok, distance)`` between separated shapes A and B (``vA``, ``vB``: hull points, see
    :func:`support`); ``out`` gets A's witness
    point, B's, and the unit normal A → B (coal's layout). ``ok`` is False for shapes
    that touch or overlap, or when GJK did not converge (ask coal then).

    ``guess`` (3,): the first search direction (e.g. last step's ``pA − pB``; zeros:
    the centres'); it is overwritten with this call's ``pA − pB`` on success. Only the
    iteration count depends on it (3–5 from a good guess, ~12 cold).
    """
    Y = np.zeros((4, 3))  # simplex points of A − B
    PA = np.zeros((4, 3))
    PB = np.zeros((4, 3))
    lam = np.zeros(4)
    a = np.empty(3)
    b = np.empty(3)
    v = np.empty(3)
    neg = np.empty(3)
    for i in range(3):
        v[i] = guess[i]
    if v[0] == 0.0 and v[1] == 0.0 and v[2] == 0.0:
        for i in range(3):
            v[i] = cA[i] - cB[i]
    if v[0] == 0.0 and v[1] == 0.0 and v[2] == 0.0:
        v[0] = 1.0
    n = 0
    converged = False
    for _ in range(MAX_ITERATIONS):
        for i in range(3):
            neg[i] = -v[i]
        support(kA, sA, cA, RA, neg, a, vA)
        support(kB, sB, cB, RB, v, b, vB)
        w0, w1, w2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        if n > 0:
            gap = vv - (v[0] * w0 + v[1] * w1 + v[2] * w2)  # ‖v‖ (‖v‖ − lower bound)
            if gap <= tol * math.sqrt(vv):
                converged = True
                break
            duplicate = False
            for j in range(n):
                if Y[j, 0] == w0 and Y[j, 1] == w1 and Y[j, 2] == w2:
                    duplicate = True
            if duplicate:  # no progress possible: v is as close as it gets
                converged = gap <= 1e3 * tol * math.sqrt(vv)
                break
        if n == 4:
            return False, 0.0
        Y[n, 0], Y[n, 1], Y[n, 2] = w0, w1, w2
        PA[n] = a
        PB[n] = b
        n += 1
        mask = _closest_on_simplex(Y, n, lam)
        if mask == 0:
            return False, 0.0
        # keep the support set only
        m = 0
        for j in range(n):
            if mask & (1 << j):
                Y[m] = Y[j]
                PA[m] = PA[j]
                PB[m] = PB[j]
                lam[m] = lam[j]
                m += 1
        n = m
        v[:] = 0.0
        for j in range(n):
            for i in range(3):
                v[i] += lam[j] * Y[j, i]
        if n == 4 or v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < 1e-24:
            return False, 0.0  # the origin is in (or on) A − B: touching or overlapping
    if not converged:
        return False, 0.0
    dist = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    for i in range(3):
        pa = 0.0
        pb = 0.0
        for j in range(n):
            pa += lam[j] * PA[j, i]
            pb += lam[j] * PB[j, i]
        out[i] = pa
        out[3 + i] = pb
        out[6 + i] = -v[i] / dist
        guess[i] = v[i]
    return True, dist
