"""Convex proxies of collision geometry, fitted once at load, for a fast broad phase.

A mesh's exact distance (coal on its BVH, or even GJK on its convex hull, which the
clearance measures: :class:`.constraints.clearance.ClearancePairs`) costs far more than
a capsule's; a proxy that *contains* the mesh gives a lower bound on every distance to
it, so a pair whose proxy distance is outside the clearance buffer needs no exact
distance at all. For each mesh we fit:

- a **capsule** (segment + radius) that bounds every vertex: its axis starts at the
  mesh's principal axis and the axis, the segment and the radius are then refined to
  the smallest capsule volume found (:func:`fit_capsule`);
- its **convex hull** (trimesh), for an exact convex distance or a tighter test.

Primitives map to themselves (sphere, box, capsule) or to the capsule around them
(cylinder). :func:`geometry_proxies` returns one :class:`GeometryProxy` per geometry
of a pinocchio ``GeometryModel``, in its order, with the proxy's frame in the
geometry's frame (``offset``) and in its parent joint's frame (``placement``).
Fits are cached per process by the vertices' bytes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import trimesh
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError

from .cache import cache_dir

#: Slack added to a fitted radius [m] on top of the exact bound: round-off in the
#: caller's own distance computation must not put a vertex outside.
RADIUS_SLACK = 1e-9

_RADIUS_SAMPLES = 48  # radii tried per axis (then refined around the best)


def capsule_volume(radius: float, half_length: float) -> float:
    """[m³] of a capsule: cylinder of length ``2 half_length`` plus a sphere."""
    return math.pi * radius**2 * (2.0 * half_length) + 4.0 / 3.0 * math.pi * radius**3


def capsule_distances(
    points: np.ndarray, center: np.ndarray, R: np.ndarray, half_length: float
) -> np.ndarray:
    """(n,) distances of ``points`` to the capsule's segment (axis ``R[:, 2]``)."""
    local = (np.asarray(points, dtype=float) - center) @ R
    t = np.clip(local[:, 2], -half_length, half_length)
    return np.sqrt(local[:, 0] ** 2 + local[:, 1] ** 2 + (local[:, 2] - t) ** 2)


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is ``axis`` (unit)."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))


def _axis(angles: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Unit axis tilted from ``frame``'s z by the two small angles (a chart around it)."""
    a, b = angles
    return frame @ np.array([math.sin(a) * math.cos(b), math.sin(b), math.cos(a) * math.cos(b)])


def _best_for_line(
    points: np.ndarray, axis: np.ndarray, origin: np.ndarray, refine: bool = True
) -> tuple[float, float, float, float]:
    """Smallest capsule with its segment on the line ``origin + t axis``.

    Returns ``(volume, radius, t_lo, t_hi)``. A point at axial ``t_i`` and distance
    ``ρ_i`` from the line is inside for radius ``r ≥ ρ_i`` iff the segment reaches
    within ``w_i = sqrt(r² − ρ_i²)`` of ``t_i``, so the shortest segment is
    ``[max_i(t_i − w_i) … min_i(t_i + w_i)]`` reversed (empty: a sphere will do).
    """
    rel = points - origin
    t = rel @ axis
    rho2 = np.maximum(np.einsum("ij,ij->i", rel, rel) - t * t, 0.0)
    r_min = math.sqrt(float(rho2.max()))
    half_span = 0.5 * float(t.max() - t.min())
    r_max = math.sqrt(r_min * r_min + half_span * half_span)  # a sphere always fits
    if r_max - r_min <= 1e-15 * max(r_max, 1.0):
        mid = 0.5 * float(t.max() + t.min())
        return capsule_volume(r_max, 0.0), r_max, mid, mid

    def evaluate(radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = np.sqrt(np.maximum(radii[:, None] ** 2 - rho2[None, :], 0.0))
        hi = (t[None, :] - w).max(axis=1)
        lo = (t[None, :] + w).min(axis=1)
        half = np.maximum(0.5 * (hi - lo), 0.0)
        return 2.0 * math.pi * radii**2 * half + 4.0 / 3.0 * math.pi * radii**3, lo, hi

    radii = np.linspace(r_min, r_max, _RADIUS_SAMPLES)
    volume, lo, hi = evaluate(radii)
    k = int(np.argmin(volume))
    if refine:
        step = radii[1] - radii[0]
        fine = np.linspace(max(r_min, radii[k] - step), min(r_max, radii[k] + step), 33)
        volume_f, lo_f, hi_f = evaluate(fine)
        j = int(np.argmin(volume_f))
        if volume_f[j] < volume[k]:
            radii, volume, lo, hi, k = fine, volume_f, lo_f, hi_f, j
    # The segment is [lo, hi]; lo > hi: a sphere, centred anywhere in [hi, lo].
    t_lo, t_hi = float(lo[k]), float(hi[k])
    if t_lo > t_hi:
        t_lo = t_hi = 0.5 * (t_lo + t_hi)
    return float(volume[k]), float(radii[k]), t_lo, t_hi


def _support_points(vertices: np.ndarray) -> np.ndarray:
    """The hull's vertices (a capsule is convex: bounding them bounds all)."""
    if len(vertices) <= 8:
        return vertices
    try:
        return vertices[ConvexHull(vertices).vertices]
    except (QhullError, ValueError):  # flat or degenerate: keep them all
        return vertices


def fit_capsule(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A small capsule containing every vertex: ``(center, R, radius, half_length)``.

    The capsule's segment runs from ``center − h R[:, 2]`` to ``center + h R[:, 2]``
    (``h = half_length``) in the vertices' frame; every vertex is within ``radius`` of
    it (by construction, checked on every vertex, plus :data:`RADIUS_SLACK`). The axis
    starts at the principal axis of the hull's vertices; axis direction and line
    position are then refined by Nelder–Mead, with the best radius and the shortest
    segment for each line, to the smallest capsule volume found (a local minimum, not
    guaranteed global). Deterministic; ~50 ms for a 150-vertex hull.
    """
    points = np.asarray(vertices, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"expected (n, 3) vertices with n ≥ 1, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("vertices must be finite")
    support = _support_points(np.unique(points, axis=0))
    centroid = support.mean(axis=0)
    spread = support - centroid
    scale = float(np.abs(spread).max())
    if scale == 0.0:  # a single point
        return centroid, np.eye(3), RADIUS_SLACK, 0.0
    _, vecs = np.linalg.eigh(spread.T @ spread)

    def line(x: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        axis = _axis(x[:2], frame)
        return axis, centroid + scale * (x[2] * frame[:, 0] + x[3] * frame[:, 1])

    frame = _frame_with_z(vecs[:, 2])  # the principal axis

    def cost(x: np.ndarray) -> float:
        axis, origin = line(x, frame)
        return _best_for_line(support, axis, origin, refine=False)[0]

    result = minimize(
        cost,
        np.zeros(4),
        method="Nelder-Mead",
        options={"xatol": 1e-6, "fatol": 1e-12 * scale**3, "maxiter": 800},
    )
    x = result.x if result.fun <= cost(np.zeros(4)) else np.zeros(4)
    axis, origin = line(x, frame)
    _, radius, t_lo, t_hi = _best_for_line(support, axis, origin)
    R = _frame_with_z(axis)
    center = origin + 0.5 * (t_lo + t_hi) * axis
    half_length = 0.5 * (t_hi - t_lo)
    # The exact bound over every vertex (not only the hull's), then the slack.
    reach = float(capsule_distances(points, center, R, half_length).max())
    return center, R, max(radius, reach) + RADIUS_SLACK, half_length


# --------------------------------------------------------------------------------------
# proxies of a pinocchio GeometryModel
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MeshFit:
    """What is fitted once per mesh (in the mesh's own frame)."""

    center: np.ndarray  # (3,)
    R: np.ndarray  # (3, 3), capsule axis = R[:, 2]
    radius: float  # [m]
    half_length: float  # [m]
    hull: trimesh.Trimesh  # convex hull of the vertices

    @property
    def capsule_volume(self) -> float:
        return capsule_volume(self.radius, self.half_length)


@dataclass(frozen=True, eq=False)
class GeometryProxy:
    """The broad-phase stand-in of one collision geometry.

    ``kind`` and ``size`` follow ``planner.compiled``'s proxy convention: ``"sphere"``
    ``(radius, 0, 0)``, ``"box"`` (half sides), ``"capsule"`` ``(radius, half length,
    0)`` along the proxy frame's z. ``exact``: the proxy is the geometry itself.
    """

    index: int
    name: str
    parent_joint: int
    kind: str
    size: np.ndarray  # (3,)
    offset: pin.SE3  # proxy frame in the geometry's frame
    placement: pin.SE3  # proxy frame in the parent joint's frame (= placement · offset)
    exact: bool
    fit: MeshFit | None = None  # meshes and convex geometries


_FITS: dict[str, MeshFit] = {}
_MAX_FITS = 512
FIT_VERSION = 1  # bump when fit_capsule changes: older cached fits are then ignored


def _cache_file(key: str) -> Path:
    return cache_dir() / "proxies" / f"capsule-{key}.json"


def _read_fit(key: str, vertices: np.ndarray) -> tuple | None:
    """A cached capsule, used only if it is well formed and bounds every vertex."""
    try:
        raw = json.loads(_cache_file(key).read_text())
        center = np.array(raw["center"], dtype=float).reshape(3)
        R = np.array(raw["R"], dtype=float).reshape(3, 3)
        radius, half_length = float(raw["radius"]), float(raw["half_length"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    finite = np.all(np.isfinite(center)) and np.all(np.isfinite(R))
    if not (finite and np.allclose(R.T @ R, np.eye(3), atol=1e-12) and half_length >= 0):
        return None
    if capsule_distances(vertices, center, R, half_length).max() > radius:
        return None
    return center, R, radius, half_length


def _write_fit(key: str, center, R, radius: float, half_length: float) -> None:
    path = _cache_file(key)
    text = json.dumps(
        {"center": center.tolist(), "R": R.tolist(), "radius": radius, "half_length": half_length}
    )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".capsule-", suffix=".json")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache only costs the fit next time


def fit_mesh(vertices: np.ndarray, disk_cache: bool = True) -> MeshFit:
    """:func:`fit_capsule` and the convex hull of a mesh, cached by the vertices' bytes.

    In this process, and (``disk_cache``) as a small JSON file per mesh under
    :func:`.model.cache_dir` ``/proxies``, verified against the vertices when read.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    key = hashlib.sha256(FIT_VERSION.to_bytes(4, "little") + v.tobytes()).hexdigest()[:32]
    fit = _FITS.get(key)
    if fit is not None:
        return fit
    capsule = _read_fit(key, v) if disk_cache else None
    if capsule is None:
        capsule = fit_capsule(v)
        if disk_cache:
            _write_fit(key, *capsule)
    fit = MeshFit(*capsule, trimesh.convex.convex_hull(v))
    if len(_FITS) >= _MAX_FITS:
        _FITS.clear()
    _FITS[key] = fit
    return fit


def geometry_vertices(geometry: coal.CollisionGeometry) -> np.ndarray | None:
    """(n, 3) vertices of a mesh or convex geometry (as coal holds them: scaled), else None."""
    if isinstance(geometry, coal.BVHModelBase):
        return np.array(geometry.vertices(), dtype=float)
    if isinstance(geometry, coal.ConvexBase):
        return np.array(geometry.points(), dtype=float)
    return None


def geometry_proxy(index: int, obj: pin.GeometryObject) -> GeometryProxy:
    """The proxy of one geometry object (see :class:`GeometryProxy`)."""
    geometry = obj.geometry
    identity = pin.SE3.Identity()
    fit = None
    if isinstance(geometry, coal.Sphere):
        kind, size, offset, exact = "sphere", [geometry.radius, 0.0, 0.0], identity, True
    elif isinstance(geometry, coal.Box):
        kind, size, offset, exact = "box", list(geometry.halfSide), identity, True
    elif isinstance(geometry, coal.Capsule | coal.Cylinder):
        exact = isinstance(geometry, coal.Capsule)
        kind, size, offset = "capsule", [geometry.radius, geometry.halfLength, 0.0], identity
    else:
        vertices = geometry_vertices(geometry)
        if vertices is not None and len(vertices):
            fit = fit_mesh(vertices)
            kind, size, exact = "capsule", [fit.radius, fit.half_length, 0.0], False
            offset = pin.SE3(fit.R, fit.center)
        else:  # cones, planes, octrees…: the sphere around the local AABB
            geometry.computeLocalAABB()
            kind, size, exact = "sphere", [float(geometry.aabb_radius), 0.0, 0.0], False
            offset = pin.SE3(np.eye(3), np.array(geometry.aabb_center, dtype=float))
    return GeometryProxy(
        index=index,
        name=obj.name,
        parent_joint=int(obj.parentJoint),
        kind=kind,
        size=np.array(size, dtype=float),
        offset=offset,
        placement=obj.placement * offset,
        exact=exact,
        fit=fit,
    )


def geometry_proxies(geometry_model: pin.GeometryModel) -> tuple[GeometryProxy, ...]:
    """One :class:`GeometryProxy` per geometry object, in the model's order."""
    return tuple(geometry_proxy(i, obj) for i, obj in enumerate(geometry_model.geometryObjects))
