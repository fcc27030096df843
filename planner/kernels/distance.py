"""Compiled clearance distances: a conservative broad phase and closed forms.

The broad phase bounds each collision pair's distance from below with simple proxies
(a capsule around a cylinder, a capsule, or a mesh's every vertex (:mod:`planner.proxies`),
the exact box for boxes, a sphere for spheres and anything else), so only pairs that may
be inside their buffer get an exact distance: closed form for sphere pairs, GJK
(:mod:`.gjk`) for other primitives and for meshes' convex hulls, coal for touching
shapes and other geometry. No pair that could be active is skipped (tested).
"""

from __future__ import annotations

import math

import numpy as np

from . import inline_kernel, kernel
from .gjk import SHAPE_BOX, SHAPE_CAPSULE, SHAPE_CYLINDER, SHAPE_OTHER, SHAPE_SPHERE, gjk_distance

GJK_TOLERANCE = 1e-10  # [m] duality gap at which GJK stops (coal's is set to the same)
GOLDEN_BRACKET = 1e-4  # [m] golden-section search stops at this bracket (bound loosened by it)

# The broad phase's side-b proxy of a pair (side a is always a capsule or a sphere).
PROXY_SPHERE = 0
PROXY_BOX = 1
PROXY_CAPSULE = 2


@kernel
def point_box_distance(
    x: float, y: float, z: float, center: np.ndarray, R: np.ndarray, half: np.ndarray
) -> float:
    """Distance from the point ``(x, y, z)`` to the solid box (0 inside)."""
    dx, dy, dz = x - center[0], y - center[1], z - center[2]
    d2 = 0.0
    for i in range(3):
        excess = abs(R[0, i] * dx + R[1, i] * dy + R[2, i] * dz) - half[i]
        if excess > 0.0:
            d2 += excess * excess
    return math.sqrt(d2)


@kernel
def _segment_point(a: np.ndarray, R_a: np.ndarray, half_length: float, x: np.ndarray) -> float:
    """Distance from ``x`` to the segment ``a ± half_length · z_a`` (``z_a = R_a[:, 2]``)."""
    ux, uy, uz = R_a[0, 2], R_a[1, 2], R_a[2, 2]
    t = (x[0] - a[0]) * ux + (x[1] - a[1]) * uy + (x[2] - a[2]) * uz
    t = min(max(t, -half_length), half_length)
    ex, ey, ez = x[0] - a[0] - t * ux, x[1] - a[1] - t * uy, x[2] - a[2] - t * uz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@kernel
def segment_segment(
    a: np.ndarray, R_a: np.ndarray, ha: float, b: np.ndarray, R_b: np.ndarray, hb: float
) -> float:
    """Distance between the segments ``a ± ha · z_a`` and ``b ± hb · z_b`` (``z = R[:, 2]``).

    The closed form of Ericson (*Real-Time Collision Detection*, 5.1.9): the closest
    points of the two lines, clamped to the segments (each clamp re-solved once).
    """
    ux, uy, uz = R_a[0, 2], R_a[1, 2], R_a[2, 2]
    vx, vy, vz = R_b[0, 2], R_b[1, 2], R_b[2, 2]
    # segment starts p1 = a − ha u, p2 = b − hb v; directions d1 = 2 ha u, d2 = 2 hb v
    p1x, p1y, p1z = a[0] - ha * ux, a[1] - ha * uy, a[2] - ha * uz
    p2x, p2y, p2z = b[0] - hb * vx, b[1] - hb * vy, b[2] - hb * vz
    d1x, d1y, d1z = 2.0 * ha * ux, 2.0 * ha * uy, 2.0 * ha * uz
    d2x, d2y, d2z = 2.0 * hb * vx, 2.0 * hb * vy, 2.0 * hb * vz
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    aa = d1x * d1x + d1y * d1y + d1z * d1z
    ee = d2x * d2x + d2y * d2y + d2z * d2z
    ff = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-300
    if aa <= eps and ee <= eps:  # two points
        s = t = 0.0
    elif aa <= eps:  # the first segment is a point
        s = 0.0
        t = min(max(ff / ee, 0.0), 1.0)
    else:
        cc = d1x * rx + d1y * ry + d1z * rz
        if ee <= eps:  # the second segment is a point
            t = 0.0
            s = min(max(-cc / aa, 0.0), 1.0)
        else:
            bb = d1x * d2x + d1y * d2y + d1z * d2z
            denom = aa * ee - bb * bb
            s = min(max((bb * ff - cc * ee) / denom, 0.0), 1.0) if denom > 0.0 else 0.0
            t = (bb * s + ff) / ee
            if t < 0.0:
                t = 0.0
                s = min(max(-cc / aa, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((bb - cc) / aa, 0.0), 1.0)
    ex = p1x + s * d1x - p2x - t * d2x
    ey = p1y + s * d1y - p2y - t * d2y
    ez = p1z + s * d1z - p2z - t * d2z
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@kernel
def _segment_box(
    a: np.ndarray,
    R_a: np.ndarray,
    half_length: float,
    center: np.ndarray,
    R: np.ndarray,
    half: np.ndarray,
) -> float:
    """Lower bound of the distance from the segment ``a ± half_length · z_a`` to a box.

    ``f(t) = dist(a + t z_a, box)`` is convex and 1-Lipschitz: golden-section search.
    """
    u = (R_a[0, 2], R_a[1, 2], R_a[2, 2])
    lo, hi = -half_length, half_length
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    x1 = hi - g * (hi - lo)
    x2 = lo + g * (hi - lo)
    f1 = point_box_distance(a[0] + x1 * u[0], a[1] + x1 * u[1], a[2] + x1 * u[2], center, R, half)
    f2 = point_box_distance(a[0] + x2 * u[0], a[1] + x2 * u[1], a[2] + x2 * u[2], center, R, half)
    while hi - lo > GOLDEN_BRACKET:
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = point_box_distance(
                a[0] + x1 * u[0], a[1] + x1 * u[1], a[2] + x1 * u[2], center, R, half
            )
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = point_box_distance(
                a[0] + x2 * u[0], a[1] + x2 * u[1], a[2] + x2 * u[2], center, R, half
            )
        if f1 == 0.0 or f2 == 0.0:  # the segment enters the box: the distance is 0
            return 0.0
    best = min(f1, f2)
    # f is 1-Lipschitz in t and the minimiser is inside [lo, hi]: subtract the bracket.
    return best - (hi - lo)


@inline_kernel
def sphere_distance(
    c: np.ndarray,
    radius: float,
    center: np.ndarray,
    R: np.ndarray,
    kind: int,
    size: np.ndarray,
    out: np.ndarray,
) -> float:
    """Signed distance from a sphere ``(c, radius)`` to a sphere/box/cylinder/capsule.

    ``size``: sphere ``(r, ·, ·)``, box half sides, cylinder/capsule ``(r, half length, ·)``
    along the shape's local z. Writes the shape's witness point to ``out[0:3]``, the
    sphere's to ``out[3:6]`` and the unit normal shape → sphere to ``out[6:9]``. With
    the sphere's centre inside the shape the distance is minus the penetration depth
    along the shallowest direction (what an exact penetration query returns).
    """
    # centre in the shape's frame
    d0, d1, d2 = c[0] - center[0], c[1] - center[1], c[2] - center[2]
    x = R[0, 0] * d0 + R[1, 0] * d1 + R[2, 0] * d2
    y = R[0, 1] * d0 + R[1, 1] * d1 + R[2, 1] * d2
    z = R[0, 2] * d0 + R[1, 2] * d1 + R[2, 2] * d2
    # closest local point (px, py, pz) and, if inside, the escape normal (ex, ey, ez)
    inside = False
    ex = ey = ez = 0.0
    depth = 0.0
    if kind == SHAPE_SPHERE:
        rho = math.sqrt(x * x + y * y + z * z)
        r = size[0]
        if rho > r:
            px, py, pz = x * r / rho, y * r / rho, z * r / rho
        else:
            inside = True
            depth = r - rho
            if rho > 0.0:
                ex, ey, ez = x / rho, y / rho, z / rho
            else:
                ex, ey, ez = 0.0, 0.0, 1.0
    elif kind == SHAPE_BOX:
        hx, hy, hz = size[0], size[1], size[2]
        px, py, pz = min(max(x, -hx), hx), min(max(y, -hy), hy), min(max(z, -hz), hz)
        if px == x and py == y and pz == z:
            inside = True
            depth = hx - abs(x)
            ex = 1.0 if x >= 0.0 else -1.0
            if hy - abs(y) < depth:
                depth = hy - abs(y)
                ex, ey = 0.0, (1.0 if y >= 0.0 else -1.0)
            if hz - abs(z) < depth:
                depth = hz - abs(z)
                ex, ey, ez = 0.0, 0.0, (1.0 if z >= 0.0 else -1.0)
    elif kind == SHAPE_CYLINDER:
        r, h = size[0], size[1]
        rho = math.sqrt(x * x + y * y)
        scale = r / rho if rho > r else 1.0
        px, py, pz = x * scale, y * scale, min(max(z, -h), h)
        if rho <= r and abs(z) <= h:
            inside = True
            if r - rho < h - abs(z):
                depth = r - rho
                if rho > 0.0:
                    ex, ey = x / rho, y / rho
                else:
                    ex = 1.0
            else:
                depth = h - abs(z)
                ez = 1.0 if z >= 0.0 else -1.0
    else:  # capsule: the segment's closest point, then a sphere around it
        r, h = size[0], size[1]
        t = min(max(z, -h), h)
        rho = math.sqrt(x * x + y * y + (z - t) * (z - t))
        if rho > r:
            px, py, pz = x * r / rho, y * r / rho, t + (z - t) * r / rho
        else:
            inside = True
            depth = r - rho
            if rho > 0.0:
                ex, ey, ez = x / rho, y / rho, (z - t) / rho
            else:
                ex = 1.0
    if inside:
        dist = -depth - radius
        nx, ny, nz = ex, ey, ez
        px, py, pz = x + depth * ex, y + depth * ey, z + depth * ez  # on the surface
    else:
        gx, gy, gz = x - px, y - py, z - pz
        norm = math.sqrt(gx * gx + gy * gy + gz * gz)
        dist = norm - radius
        nx, ny, nz = gx / norm, gy / norm, gz / norm
    for a in range(3):
        n_w = R[a, 0] * nx + R[a, 1] * ny + R[a, 2] * nz
        p_w = center[a] + R[a, 0] * px + R[a, 1] * py + R[a, 2] * pz
        out[a] = p_w
        out[6 + a] = n_w
        out[3 + a] = c[a] - radius * n_w
    return dist


@kernel
def clearance_distances(
    t,
    R_w: np.ndarray,
    p_w: np.ndarray,
    obstacle_center: np.ndarray,
    obstacle_radius: float,
    threshold: float,
    gjk_guess: np.ndarray,
    distance: np.ndarray,
    witness: np.ndarray,
    needs_exact: np.ndarray,
) -> int:
    """Pair distances [m], witnesses and which pairs still need an exact query (coal).

    Pairs with a sphere on one side and a sphere, box, cylinder or capsule on the other
    are computed exactly here (:func:`sphere_distance`). Every other pair gets a lower
    bound from its proxies: side ``a`` a capsule (radius ``a_size[k, 0]``, half length
    ``a_size[k, 1]``, 0: a sphere), side ``b`` (``b_kind[k]``) a box (half sides
    ``b_size[k]``), a capsule (radius, half length) or a sphere (radius
    ``b_size[k, 0]``); if the bound is below
    ``threshold`` the pair's exact distance comes from GJK (``use_gjk``: primitives and
    the convex hulls of meshes, warm-started from ``gjk_guess[k]``) or, failing that
    (touching shapes, other geometry), is flagged for coal.
    Fills ``distance (m,)``, ``witness (m, 9)`` and ``needs_exact (m,)`` and returns how
    many pairs need coal; witness rows hold the first body's point, the second's, and
    the unit normal first → second (coal's convention). ``t``: the robot's tables
    (:class:`planner.tables.RobotTables`).
    """
    shape_joint, shape_R, shape_p, shape_kind = t.shape_joint, t.shape_R, t.shape_p, t.shape_kind
    shape_size, pair_first, pair_second = t.shape_size, t.pair_first, t.pair_second
    proxy_a, proxy_b, a_size, b_kind, b_size = t.proxy_a, t.proxy_b, t.a_size, t.b_kind, t.b_size
    obstacle, use_gjk = t.obstacle, t.use_gjk
    m = proxy_a.shape[0]
    witness[:] = 0.0
    needs_exact[:] = False
    ng = shape_joint.shape[0]
    centers = np.empty((ng, 3))  # proxy centres
    rotations = np.empty((ng, 3, 3))
    for g in range(ng):
        if g == obstacle:
            for a in range(3):
                centers[g, a] = obstacle_center[a]
                for b in range(3):
                    rotations[g, a, b] = 1.0 if a == b else 0.0
            continue
        j = shape_joint[g]
        for a in range(3):
            acc = p_w[j, a]
            for c in range(3):
                acc += R_w[j, a, c] * shape_p[g, c]
            centers[g, a] = acc
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += R_w[j, a, c] * shape_R[g, c, b]
                rotations[g, a, b] = acc
    tmp = np.empty(9)
    obstacle_size = np.array([obstacle_radius, 0.0, 0.0])  # sized by the targets
    for k in range(m):
        g1, g2 = pair_first[k], pair_second[k]
        k1 = SHAPE_SPHERE if g1 == obstacle else shape_kind[g1]
        k2 = SHAPE_SPHERE if g2 == obstacle else shape_kind[g2]
        if k2 == SHAPE_SPHERE and k1 <= SHAPE_CAPSULE:  # sphere second: shape → sphere
            r2 = obstacle_radius if g2 == obstacle else shape_size[g2, 0]
            size1 = obstacle_size if g1 == obstacle else shape_size[g1]
            distance[k] = sphere_distance(
                centers[g2], r2, centers[g1], rotations[g1], k1, size1, witness[k]
            )
            continue
        if k1 == SHAPE_SPHERE and k2 <= SHAPE_CAPSULE:  # sphere first: swap, flip the normal
            r1 = obstacle_radius if g1 == obstacle else shape_size[g1, 0]
            distance[k] = sphere_distance(
                centers[g1], r1, centers[g2], rotations[g2], k2, shape_size[g2], tmp
            )
            for a in range(3):
                witness[k, a] = tmp[3 + a]
                witness[k, 3 + a] = tmp[a]
                witness[k, 6 + a] = -tmp[6 + a]
            continue
        a, b = proxy_a[k], proxy_b[k]
        ra = obstacle_radius if a == obstacle else a_size[k, 0]
        hl = a_size[k, 1]
        ca = centers[a]
        if b_kind[k] == PROXY_BOX:
            # The capsule's bounding sphere first (1 evaluation); the segment search only
            # when that bound is not enough to rule the pair out.
            d = point_box_distance(ca[0], ca[1], ca[2], centers[b], rotations[b], b_size[k]) - hl
            if hl > 0.0 and d - ra < threshold:
                d = _segment_box(ca, rotations[a], hl, centers[b], rotations[b], b_size[k])
            distance[k] = d - ra
        elif b_kind[k] == PROXY_CAPSULE:
            d = segment_segment(ca, rotations[a], hl, centers[b], rotations[b], b_size[k, 1])
            distance[k] = d - ra - b_size[k, 0]
        else:
            rb = obstacle_radius if b == obstacle else b_size[k, 0]
            distance[k] = _segment_point(ca, rotations[a], hl, centers[b]) - ra - rb
        if distance[k] < threshold:
            if use_gjk and shape_kind[g1] != SHAPE_OTHER and shape_kind[g2] != SHAPE_OTHER:
                # (a hull's pair with the obstacle lands here)
                size1 = obstacle_size if g1 == obstacle else shape_size[g1]
                size2 = obstacle_size if g2 == obstacle else shape_size[g2]
                h1, h2 = t.hull_start, t.hull_points
                ok, d = gjk_distance(
                    k1, size1, centers[g1], rotations[g1], h2[h1[g1] : h1[g1 + 1]],
                    k2, size2, centers[g2], rotations[g2], h2[h1[g2] : h1[g2 + 1]],
                    GJK_TOLERANCE, witness[k], gjk_guess[k],
                )  # fmt: skip
                if ok:
                    distance[k] = d
                    continue
            needs_exact[k] = True
    count = 0
    for k in range(m):
        if needs_exact[k]:
            count += 1
    return count
