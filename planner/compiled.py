"""The compiled path of :meth:`Planner.step` (every solver).

Per step: pinocchio's centroidal map and joint Jacobians (C++), one compiled call for
forward kinematics and the clearance distances (broad phase, then closed forms and GJK
for the pairs that may be inside their buffer), coal only for the pairs those cannot
take (overlaps, meshes; every non-sphere pair with ``use_gjk=False``), and one
compiled call for the rest of the law (:mod:`planner.kernels.step`). The static
tables it needs (joint axes and placements, supports, inertias, collision proxies) are
extracted once here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import coal
import numpy as np
import pinocchio as pin

from .constraints.clearance import Clearance
from .kernels import geometry as kgeo
from .kernels.step import FLAG_FIELDS, LAWS, SETTING_FIELDS, plan_step
from .kinematics import RANK_TOL
from .model import RobotModel
from .types import PlannerSettings, Targets

if TYPE_CHECKING:
    from .planner import Planner
    from .simulator import Simulator

BROAD_PHASE_SLACK = 1e-9  # [m] a pair this close to its buffer's edge gets the exact distance


class JointTable(NamedTuple):
    """Forward-kinematics tables, one entry per pinocchio joint (0: the world)."""

    parent: np.ndarray  # (nj,) int
    kind: np.ndarray  # (nj,) ROOT | REVOLUTE | PRISMATIC | CONTINUOUS
    idx_q: np.ndarray  # (nj,) int
    idx_v: np.ndarray  # (nj,) int
    axis: np.ndarray  # (nj, 3) unit axis in the joint frame
    R_parent_joint: np.ndarray  # (nj, 3, 3) joint placement in its parent
    p_parent_joint: np.ndarray  # (nj, 3)
    support: np.ndarray  # (nj, nv) bool: velocity columns that move joint j's body
    mass: np.ndarray  # (nj,) [kg] of each joint's body
    com: np.ndarray  # (nj, 3) [m] its centre of mass in the joint frame
    inertia: np.ndarray  # (nj, 3, 3) [kg m²] about the centre of mass, joint axes


class ProxyTable(NamedTuple):
    """Clearance broad phase: one proxy pair per collision pair (see kernels.geometry)."""

    shape_joint: np.ndarray  # (ng,) int
    shape_R: np.ndarray  # (ng, 3, 3) shape frame in its joint frame
    shape_p: np.ndarray  # (ng, 3) proxy centre in its joint frame
    shape_kind: np.ndarray  # (ng,) SHAPE_SPHERE | _BOX | _CYLINDER | _CAPSULE | _OTHER
    shape_size: np.ndarray  # (ng, 3) radius / half sides / (radius, half length)
    pair_first: np.ndarray  # (m,) coal's first geometry of each pair
    pair_second: np.ndarray  # (m,)
    proxy_a: np.ndarray  # (m,) shape on the capsule/sphere side
    proxy_b: np.ndarray  # (m,) shape on the box/sphere side
    a_size: np.ndarray  # (m, 2) radius, half length
    b_box: np.ndarray  # (m,) bool
    b_size: np.ndarray  # (m, 3) half sides, or radius in column 0
    pair_joints: np.ndarray  # (m, 2) joints of the pair's first and second body (coal order)


def joint_table(robot: RobotModel) -> JointTable:
    """Axes and kinds found numerically: ``placement⁻¹ · liMi`` at a unit joint value."""
    model = robot.model
    data = model.createData()
    nj = model.njoints
    parent = np.array(model.parents, dtype=np.int64)
    kind = np.zeros(nj, dtype=np.int64)
    idx_q = np.array([max(j.idx_q, 0) for j in model.joints], dtype=np.int64)
    idx_v = np.array([max(j.idx_v, 0) for j in model.joints], dtype=np.int64)
    axis = np.zeros((nj, 3))
    R_pj = np.empty((nj, 3, 3))
    p_pj = np.empty((nj, 3))
    for j in range(nj):
        R_pj[j] = model.jointPlacements[j].rotation
        p_pj[j] = model.jointPlacements[j].translation
    kind[1] = kgeo.ROOT
    for j in range(2, nj):
        jm = model.joints[j]
        q = pin.neutral(model)
        if jm.nq == 2:
            q[jm.idx_q], q[jm.idx_q + 1] = np.cos(1.0), np.sin(1.0)
        else:
            q[jm.idx_q] = 1.0
        pin.forwardKinematics(model, data, q)
        motion = model.jointPlacements[j].inverse() * data.liMi[j]
        rotvec = pin.log3(motion.rotation)
        if np.linalg.norm(rotvec) > 0.5:
            kind[j] = kgeo.CONTINUOUS if jm.nq == 2 else kgeo.REVOLUTE
            axis[j] = rotvec / np.linalg.norm(rotvec)
        else:
            kind[j] = kgeo.PRISMATIC
            axis[j] = motion.translation / np.linalg.norm(motion.translation)
    support = np.zeros((nj, model.nv), dtype=np.bool_)
    for j in range(1, nj):
        for a in model.supports[j]:
            if a > 0:
                jm = model.joints[a]
                support[j, jm.idx_v : jm.idx_v + jm.nv] = True
    mass = np.array([inertia.mass for inertia in model.inertias])
    com = np.array([inertia.lever for inertia in model.inertias])
    inertia = np.array([inertia.inertia for inertia in model.inertias])
    return JointTable(parent, kind, idx_q, idx_v, axis, R_pj, p_pj, support, mass, com, inertia)


def _proxy(geometry: coal.CollisionGeometry) -> tuple[str, np.ndarray, np.ndarray]:
    """``(kind, size, local centre)``: exact sphere/box, capsule around a cylinder/capsule,
    else the sphere around the local AABB."""
    if isinstance(geometry, coal.Sphere):
        return "sphere", np.array([geometry.radius, 0.0, 0.0]), np.zeros(3)
    if isinstance(geometry, coal.Box):
        return "box", np.array(geometry.halfSide, dtype=float), np.zeros(3)
    if isinstance(geometry, coal.Cylinder | coal.Capsule):
        return "capsule", np.array([geometry.radius, geometry.halfLength, 0.0]), np.zeros(3)
    geometry.computeLocalAABB()
    radius = float(geometry.aabb_radius)
    return "sphere", np.array([radius, 0.0, 0.0]), np.array(geometry.aabb_center, dtype=float)


def _as_sphere(kind: str, size: np.ndarray) -> float:
    """Radius of a sphere around the proxy (centred on it)."""
    if kind == "box":
        return float(np.linalg.norm(size))
    if kind == "capsule":
        return float(size[0] + size[1])
    return float(size[0])


def proxy_table(clearance: Clearance) -> ProxyTable:
    objects = clearance.geometry.geometryObjects
    ng = len(objects)
    shape_joint = np.array([g.parentJoint for g in objects], dtype=np.int64)
    shape_R = np.empty((ng, 3, 3))
    shape_p = np.empty((ng, 3))
    proxies = []
    shape_kind = np.empty(ng, dtype=np.int64)
    shape_size = np.zeros((ng, 3))
    for g, obj in enumerate(objects):
        geom = obj.geometry
        kind, size, centre = _proxy(geom)
        if isinstance(geom, coal.Sphere | coal.Box):
            shape_kind[g] = kgeo.SHAPE_SPHERE if kind == "sphere" else kgeo.SHAPE_BOX
            shape_size[g] = size
        elif isinstance(geom, coal.Cylinder | coal.Capsule):
            cylinder = isinstance(geom, coal.Cylinder)
            shape_kind[g] = kgeo.SHAPE_CYLINDER if cylinder else kgeo.SHAPE_CAPSULE
            shape_size[g] = size
        else:
            shape_kind[g] = kgeo.SHAPE_OTHER
        shape_R[g] = obj.placement.rotation
        shape_p[g] = obj.placement.translation + obj.placement.rotation @ centre
        proxies.append((kind, size))
    m = len(clearance.pairs)
    proxy_a = np.empty(m, dtype=np.int64)
    proxy_b = np.empty(m, dtype=np.int64)
    a_size = np.zeros((m, 2))
    b_box = np.zeros(m, dtype=np.bool_)
    b_size = np.zeros((m, 3))
    for k, (g1, g2) in enumerate(clearance.pairs):
        (k1, s1), (k2, s2) = proxies[g1], proxies[g2]
        # Side b: the box (the larger if both are), else a sphere; side a: the other.
        if k2 == "box" and (k1 != "box" or _as_sphere(k2, s2) >= _as_sphere(k1, s1)):
            a, b = g1, g2
        elif k1 == "box":
            a, b = g2, g1
        elif k1 == "capsule":
            a, b = g1, g2
        else:
            a, b = g2, g1
        (ka, sa), (kb, sb) = proxies[a], proxies[b]
        proxy_a[k], proxy_b[k] = a, b
        if ka == "capsule":
            a_size[k] = sa[:2]
        else:
            a_size[k, 0] = _as_sphere(ka, sa)
        if kb == "box":
            b_box[k] = True
            b_size[k] = sb
        else:
            b_size[k, 0] = _as_sphere(kb, sb)
    pair_joints = np.array(clearance._joint, dtype=np.int64).reshape(m, 2)
    pair_first = np.array([a for a, _ in clearance.pairs], dtype=np.int64)
    pair_second = np.array([b for _, b in clearance.pairs], dtype=np.int64)
    return ProxyTable(
        shape_joint,
        shape_R,
        shape_p,
        shape_kind,
        shape_size,
        pair_first,
        pair_second,
        proxy_a,
        proxy_b,
        a_size,
        b_box,
        b_size,
        pair_joints,
    )


def _c(x: object) -> np.ndarray:
    """``x`` as a C-contiguous float64 array (no copy when it already is one): the
    kernels are compiled for that layout; another would compile a second version."""
    return np.ascontiguousarray(x, dtype=np.float64)


class StepOutputs(NamedTuple):
    """What one compiled step returns (see kernels.step.plan_step)."""

    dtheta: np.ndarray
    omega_base_world: np.ndarray
    omega_cmd_world: np.ndarray
    attitude_residual: float
    attitude_error: np.ndarray
    ee_position_error: np.ndarray  # [m]
    ee_orientation_error: np.ndarray  # [rad]
    margin: np.ndarray  # rows of the enabled constraint kinds, in report order
    activation: np.ndarray
    hard_stage_engaged: bool
    hard_stage_attitude_exact: bool
    ee_out_of_reach: bool
    p_world_ee: np.ndarray  # (3,) [m]
    R_world_ee: np.ndarray  # (3, 3)
    p_world_joints: np.ndarray  # (n, 3) arm joint origins [m]


SHOULDER_JOINT = 2  # the arm's first joint: reach is measured from it
COMPILED_SOLVERS = LAWS  # every solver has a compiled path
LAW_CODE = {name: code for code, name in enumerate(LAWS)}


class CompiledStep:
    """Static tables plus the per-step sequence of pinocchio, coal and compiled calls.

    ``reach`` [m] is the arm's reach from the shoulder (``ee_out_of_reach``).
    ``use_gjk``: exact distances of non-sphere primitive pairs by the compiled GJK
    (:mod:`.kernels.gjk`); False sends them all to coal, as the reference path does.
    """

    def __init__(
        self, robot: RobotModel, clearance: Clearance, reach: float, use_gjk: bool = True
    ) -> None:
        self.robot = robot
        self.clearance = clearance
        self.joints = jt = joint_table(robot)
        self.proxies = pt = proxy_table(clearance)
        frame = robot.model.frames[robot.ee_frame_id]
        self.ee_joint = int(frame.parentJoint)
        self.R_joint_ee = np.array(frame.placement.rotation)
        self.p_joint_ee = np.array(frame.placement.translation)
        bounded = [i for i, j in enumerate(robot.joints) if j.bounded]
        self.bounded = np.array(bounded, dtype=np.int64)
        self.v_max = np.array(robot.velocity_limit, dtype=float)  # writable copy
        # The kernels' trailing (static) arguments, in their order.
        self.forward_static = (
            *(jt.parent, jt.kind, jt.idx_q, jt.axis, jt.R_parent_joint, jt.p_parent_joint),
            *(pt.shape_joint, pt.shape_R, pt.shape_p, pt.shape_kind, pt.shape_size),
            *(pt.pair_first, pt.pair_second, pt.proxy_a, pt.proxy_b, pt.a_size, pt.b_box),
            *(pt.b_size, clearance.obstacle_id, bool(use_gjk)),
        )
        self.gjk_guess = np.zeros((len(clearance.pairs), 3))  # warm starts, per pair
        self.step_static = (
            *(jt.support, self.ee_joint, self.R_joint_ee, self.p_joint_ee, self.v_max),
            *(self.bounded, pt.pair_joints, SHOULDER_JOINT, float(reach), RANK_TOL),
        )
        self._packed_for: tuple[PlannerSettings, int] | None = None
        self.values = np.zeros(len(SETTING_FIELDS))
        self.flags = np.zeros(len(FLAG_FIELDS), dtype=np.int64)
        self.threshold = 0.0

    def pack(self, s: PlannerSettings) -> None:
        """Settings as the kernels read them, re-packed only when ``s`` changed."""
        packed = self._packed_for
        if packed is not None and packed[0] is s and packed[1] == s.revision:
            return
        self.values = np.array([float(getattr(s, f)) for f in SETTING_FIELDS])
        self.flags = np.array([int(bool(getattr(s, f))) for f in FLAG_FIELDS], dtype=np.int64)
        self.threshold = s.clearance_min + s.clearance_buffer + BROAD_PHASE_SLACK
        self._packed_for = (s, s.revision)

    def exact_distances(
        self,
        targets: Targets,
        distance: np.ndarray,
        witness: np.ndarray,
        needs_exact: np.ndarray,
    ) -> None:
        """coal's exact distance and witnesses, in place, for the flagged pairs."""
        c = self.clearance
        c.update_obstacle(targets)
        model, data = self.robot.model, self.robot.data
        pin.updateGeometryPlacements(model, data, c.geometry, c.geometry_data)
        for i in np.flatnonzero(needs_exact).tolist():
            result = pin.computeDistance(c.geometry, c.geometry_data, i)
            distance[i] = result.min_distance
            witness[i, 0:3] = result.getNearestPoint1()
            witness[i, 3:6] = result.getNearestPoint2()
            witness[i, 6:9] = result.normal

    def step(
        self, planner: Planner, q: np.ndarray, targets: Targets, dt: float, law: int
    ) -> StepOutputs:
        """Read → kinematics → distances → solve: one planner step (no integration)."""
        s = planner.settings
        self.pack(s)
        model, data = self.robot.model, self.robot.data
        q = _c(q)
        A_G = pin.computeCentroidalMap(model, data, q)
        pin.computeJointJacobians(model, data, q)  # also data.oMi, which coal reads
        R_w, p_w, theta, distance, witness, needs_exact, n_exact = kgeo.forward(
            q,
            _c(targets.obstacle_center),
            float(targets.obstacle_radius),
            self.threshold,
            self.gjk_guess,
            *self.forward_static,
        )
        if n_exact and s.clearance_enabled:
            self.exact_distances(targets, distance, witness, needs_exact)
        out = plan_step(
            A_G,
            data.J,
            R_w,
            p_w,
            theta,
            planner.h0,
            planner.lower,
            planner.upper,
            _c(targets.p_world_ee),
            _c(targets.R_world_ee),
            _c(targets.R_world_base),
            _c(targets.omega_ref_world),
            _c(targets.v_ref_world_ee),
            distance,
            witness,
            self.values,
            self.flags,
            law,
            float(dt),
            *self.step_static,
        )
        R_j, p_j = R_w[self.ee_joint], p_w[self.ee_joint]
        return StepOutputs(
            *out,
            p_j + R_j @ self.p_joint_ee,
            R_j @ self.R_joint_ee,
            p_w[2:].copy(),
        )


def momentum_residual(sim: Simulator, q: np.ndarray, dtheta: np.ndarray) -> float:
    """‖A_G(q) v − h0‖ [SI] for the base twist the momentum balance gives θ̇ (kernels)."""
    from .kernels.batch import momentum_residual as residual
    from .kernels.dynamics import centroidal_map

    A = centroidal_map(np.ascontiguousarray(q, dtype=float), *sim.tables)
    return residual(A, np.ascontiguousarray(dtheta, dtype=float), sim.h0)


def warm_up() -> float:
    """Compile the kernels, or load them from numba's on-disk cache; returns the seconds.

    One step of the default robot with every constraint kind near its limit exercises
    every kernel; the compiled code serves any robot (the types do not depend on it).
    The first run after installing takes about half a minute, later ones a fraction of
    a second.
    """
    import time

    from .model import default_robot
    from .planner import Planner, validate_targets
    from .simulator import Simulator

    t0 = time.perf_counter()
    robot = default_robot()
    planner = Planner(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.obstacle_center = targets.p_world_ee.copy()
    validate_targets(targets)
    result = planner.step(q, targets, 1e-3)
    sim = Simulator(robot)
    sim.velocity(sim.step(q, result.dtheta, 1e-3), result.dtheta)
    return time.perf_counter() - t0
