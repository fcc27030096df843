"""Clearance between arm links and the satellite body, and a movable spherical obstacle.

Distances and nearest points come from pinocchio's geometry model with coal (the
URDF's collision primitives). For a pair with nearest points ``p1`` (on body 1),
``p2`` (on body 2) and unit normal ``n`` from 1 to 2, ``ḋ = nᵀ (v_p2 − v_p1)`` with
``v_p = v_o + ω × (p − o)`` from each body's joint Jacobian; the base twist is then
eliminated with ``K`` like every other free-floating Jacobian.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from ..model import RobotModel
from ..types import Targets
from .constraint import (
    Constraint,
    ConstraintContext,
    ConstraintRows,
    push_back_rate,
    rows_from_margins,
)

GJK_TOLERANCE = 1e-10  # [m] coal's default 1e-6 makes distance noise visible in Jacobian checks
BASE_JOINT = 1  # the free-flyer joint carries the satellite body
ADJACENT_DEPTH = 2  # arm bodies this many joints from the base are skipped vs the body


def _link_name(geometry_name: str) -> str:
    stem, _, suffix = geometry_name.rpartition("_")
    return stem if suffix.isdigit() else geometry_name


class Clearance(Constraint):
    """Rows ``d(arm link, body) − d_min ≥ 0`` for the satellite body and the obstacle.

    Arm links within ``ADJACENT_DEPTH`` joints of the base are mounted on it and are
    not checked against it (they are always in contact there). [ours]
    """

    kind = "clearance"

    def __init__(self, robot: RobotModel, obstacle_radius: float = 0.25) -> None:
        self.robot = robot
        model = robot.model
        self.geometry = robot.collision_model.copy()
        self._radius = float(obstacle_radius)
        self._center: tuple[float, ...] = (0.0, 0.0, 0.0)  # obstacle placement starts at 0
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
        self._joint = [(objects[a].parentJoint, objects[b].parentJoint) for a, b in pairs]
        self._names = tuple(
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

    def names(self) -> tuple[str, ...]:
        return self._names

    def update_obstacle(self, targets: Targets) -> None:
        """Move/resize the obstacle only when the targets changed it (cheap otherwise)."""
        radius = float(targets.obstacle_radius)
        center = tuple(np.asarray(targets.obstacle_center, dtype=float).tolist())
        if radius == self._radius and center == self._center:
            return
        obstacle = self.geometry.geometryObjects[self.obstacle_id]
        if radius != self._radius:
            obstacle.geometry = coal.Sphere(radius)
            self.geometry_data = self._make_geometry_data()
            self._radius = radius
        obstacle.placement = pin.SE3(np.eye(3), np.array(center))
        self._center = center

    def distances(self, ctx: ConstraintContext) -> np.ndarray:
        """(m,) signed distances [m] of all pairs at the configuration in ``robot.data``."""
        self.update_obstacle(ctx.targets)
        model, data = self.robot.model, self.robot.data
        pin.updateGeometryPlacements(model, data, self.geometry, self.geometry_data)
        pin.computeDistances(self.geometry, self.geometry_data)
        return np.array([r.min_distance for r in self.geometry_data.distanceResults])

    def compute_error(self, ctx: ConstraintContext) -> np.ndarray:
        return self.distances(ctx) - ctx.settings.clearance_min

    def compute_jacobian(self, ctx: ConstraintContext, rows: np.ndarray) -> np.ndarray:
        """Rows ``∂ḋ/∂θ̇``; needs :meth:`distances` at this configuration first.

        For a witness point ``p`` on the body of joint ``j`` (origin ``o``), ``nᵀ v_p =
        [n; (p − o) × n]ᵀ J_j v`` with ``J_j`` the joint's LOCAL_WORLD_ALIGNED Jacobian.
        """
        model, data = self.robot.model, self.robot.data
        out = np.zeros((rows.size, model.nv))
        jacobians: dict[int, np.ndarray] = {}
        origins: dict[int, np.ndarray] = {}

        def add(k: int, joint_id: int, point: np.ndarray, n: np.ndarray, sign: float) -> None:
            if joint_id == 0:  # the world (the obstacle) does not move
                return
            if joint_id not in jacobians:
                jacobians[joint_id] = pin.getJointJacobian(
                    model, data, joint_id, pin.LOCAL_WORLD_ALIGNED
                )
                origins[joint_id] = data.oMi[joint_id].translation
            rx, ry, rz = point - origins[joint_id]
            nx, ny, nz = n
            w = (nx, ny, nz, ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx)
            out[k] += sign * (np.array(w) @ jacobians[joint_id])

        for k, i in enumerate(rows.tolist()):
            result = self.geometry_data.distanceResults[i]
            normal = result.normal
            j1, j2 = self._joint[i]
            add(k, j2, result.getNearestPoint2(), normal, 1.0)
            add(k, j1, result.getNearestPoint1(), normal, -1.0)
        return out[:, :6] @ ctx.kin.K + out[:, 6:]

    def compute_rate(
        self, ctx: ConstraintContext, margin: np.ndarray, rows: np.ndarray
    ) -> np.ndarray:
        return push_back_rate(ctx, margin[rows], ctx.settings.clearance_buffer)

    def evaluate(self, ctx: ConstraintContext) -> ConstraintRows:
        margin = self.compute_error(ctx)
        return rows_from_margins(self, ctx, margin, ctx.settings.clearance_buffer)
