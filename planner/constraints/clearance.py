"""Clearance between arm links and the satellite body, and a movable spherical obstacle.

Rows ``c = d(arm link, body) − d_min ≥ 0``. For a pair with nearest points ``p1`` (on
body 1), ``p2`` (on body 2) and unit normal ``n`` from 1 to 2,
``ḋ = nᵀ (v_p2 − v_p1)`` with ``v_p = v + ω × p`` from each body's world twist; the
base twist is then eliminated with ``K`` like every other free-floating Jacobian.
Arm links within ``ADJACENT_DEPTH`` joints of the base are mounted on it and are not
checked against it (they are always in contact there). [ours]

:class:`ClearancePairs` sets the pairs up once (Python, pinocchio's geometry model);
the distances themselves come from :func:`planner.kernels.distance.clearance_distances`
(compiled) or coal (:meth:`ClearancePairs.exact`).
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from ..kernels import kernel
from ..model import RobotModel
from .activation import push_back_rate

KIND = "clearance"
GJK_TOLERANCE = 1e-10  # [m] coal's default 1e-6 makes distance noise visible in Jacobian checks
BASE_JOINT = 1  # the free-flyer joint carries the satellite body
ADJACENT_DEPTH = 2  # arm bodies this many joints from the base are skipped vs the body


@kernel
def compute_margin(distance: np.ndarray, clearance_min: float) -> np.ndarray:
    """(m,) margins ``d − d_min`` [m]."""
    return distance - clearance_min


@kernel
def compute_jacobian(t, S: np.ndarray, K: np.ndarray, witness: np.ndarray, k: int) -> np.ndarray:
    """(n,) row ``∂ċ_k/∂θ̇`` of pair ``k`` from its witness points and normal.

    For a witness point ``p`` on the body of joint ``j``, ``nᵀ v_p = nᵀ v + (p × n)ᵀ ω``
    summed over the world twists ``S`` of the columns that move body ``j``; the base
    columns are then eliminated with ``K``.
    """
    nv = S.shape[1]
    row = np.zeros(nv)
    nx, ny, nz = witness[k, 6], witness[k, 7], witness[k, 8]
    for side in range(2):
        j = t.pair_joints[k, side]
        if j == 0:  # the world (the obstacle) does not move
            continue
        sign = 1.0 if side == 1 else -1.0
        px, py, pz = witness[k, 3 * side], witness[k, 3 * side + 1], witness[k, 3 * side + 2]
        cx, cy, cz = py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx  # p × n
        for c in range(nv):
            if t.support[j, c]:
                row[c] += sign * (
                    nx * S[0, c] + ny * S[1, c] + nz * S[2, c]
                    + cx * S[3, c] + cy * S[4, c] + cz * S[5, c]
                )  # fmt: skip
    n = nv - 6
    out = row[6:].copy()
    for c in range(n):
        for i in range(6):
            out[c] += row[i] * K[i, c]
    return out


@kernel
def compute_rate(margin: float, s) -> float:
    """Desired ``ċ``: back toward the buffer's edge (:func:`.activation.push_back_rate`)."""
    return push_back_rate(margin, s.clearance_buffer, s.constraint_gain)


def _link_name(geometry_name: str) -> str:
    stem, _, suffix = geometry_name.rpartition("_")
    return stem if suffix.isdigit() else geometry_name


def convex_hull(mesh: coal.BVHModelBase) -> coal.ConvexBase:
    """The convex hull of a mesh's vertices (coal's qhull), in the mesh's frame; built once
    per mesh (the mesh keeps it: every planner of the robot shares it)."""
    if mesh.convex is None:
        mesh.buildConvexHull(False, "Qt")
    return mesh.convex


class ClearancePairs:
    """The collision pairs a robot is checked for, their names and coal's exact queries.

    The geometry model is the robot's collision model, each mesh replaced by its convex
    hull (distances are to the hull: at most the mesh's, equal for a convex mesh such as
    example-robot-data's collision meshes; coal's GJK on a hull costs microseconds where
    a mesh's BVH costs a hundred), plus a sphere for the obstacle (its placement and
    radius follow the targets).
    """

    def __init__(self, robot: RobotModel, obstacle_radius: float = 0.25) -> None:
        self.robot = robot
        model = robot.model
        self.geometry = robot.collision_model.copy()
        for obj in self.geometry.geometryObjects:
            if isinstance(obj.geometry, coal.BVHModelBase) and obj.geometry.num_vertices >= 4:
                obj.geometry = convex_hull(obj.geometry)
        self._radius = float(obstacle_radius)
        self._center: tuple[float, ...] = (0.0, 0.0, 0.0)
        obstacle = pin.GeometryObject("obstacle", 0, pin.SE3.Identity(), coal.Sphere(self._radius))
        self.obstacle_id = self.geometry.addGeometryObject(obstacle)

        def depth(joint_id: int) -> int:
            d = 0
            while joint_id > BASE_JOINT:
                joint_id = model.parents[joint_id]
                d += 1
            return d

        objects = self.geometry.geometryObjects
        body_ids = [i for i, g in enumerate(objects) if g.parentJoint == BASE_JOINT]
        arm_ids = [i for i, g in enumerate(objects) if g.parentJoint > BASE_JOINT]
        pairs: list[tuple[int, int]] = []
        for a in arm_ids:
            if depth(objects[a].parentJoint) > ADJACENT_DEPTH:
                pairs.extend((a, b) for b in body_ids)
            pairs.append((a, self.obstacle_id))
        for a, b in pairs:
            self.geometry.addCollisionPair(pin.CollisionPair(a, b))
        self.pairs = pairs
        self.pair_joints = np.array(
            [(objects[a].parentJoint, objects[b].parentJoint) for a, b in pairs], dtype=np.int64
        ).reshape(len(pairs), 2)
        self.names = tuple(
            f"{_link_name(objects[a].name)}–{_link_name(objects[b].name)} clearance"
            for a, b in pairs
        )
        self.geometry_data = self._make_geometry_data()

    def _make_geometry_data(self) -> pin.GeometryData:
        geometry_data = pin.GeometryData(self.geometry)
        for request in geometry_data.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE
            request.epa_tolerance = GJK_TOLERANCE
        return geometry_data

    def update_obstacle(self, center: np.ndarray, radius: float) -> None:
        """Move/resize the obstacle only when it changed (cheap otherwise)."""
        radius = float(radius)
        key = tuple(np.asarray(center, dtype=float).tolist())
        if radius == self._radius and key == self._center:
            return
        obstacle = self.geometry.geometryObjects[self.obstacle_id]
        if radius != self._radius:
            obstacle.geometry = coal.Sphere(radius)
            self.geometry_data = self._make_geometry_data()
            self._radius = radius
        obstacle.placement = pin.SE3(np.eye(3), np.array(key))
        self._center = key

    def exact(
        self,
        data: pin.Data,
        center: np.ndarray,
        radius: float,
        distance: np.ndarray,
        witness: np.ndarray,
        pairs: np.ndarray | None = None,
    ) -> None:
        """coal's exact distances and witnesses, in place, for ``pairs`` (default: all).

        ``data`` must hold the joint placements (``oMi``) of the configuration.
        """
        self.update_obstacle(center, radius)
        pin.updateGeometryPlacements(self.robot.model, data, self.geometry, self.geometry_data)
        which = range(len(self.pairs)) if pairs is None else pairs.tolist()
        for i in which:
            result = pin.computeDistance(self.geometry, self.geometry_data, i)
            distance[i] = result.min_distance
            witness[i, 0:3] = result.getNearestPoint1()
            witness[i, 3:6] = result.getNearestPoint2()
            witness[i, 6:9] = result.normal
