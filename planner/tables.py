"""What the compiled law reads: a robot's static tables, a planner's workspace, settings.

- :class:`RobotTables` (built once per robot by :func:`robot_tables`): the joint tree
  (kinds, axes, placements, inertias), the end-effector frame, the arm's bounded
  joints and speed limits, and the clearance pairs with their broad-phase proxies
  (:func:`proxy_table`: the robot's fitted capsules, :mod:`.proxies`).
- :class:`Workspace` (one per planner, mutable): the editable joint ranges and
  acceleration limits, the last command, and the buffers a step measures into (joint
  poses, twists, centroidal map, pair distances).
- the settings record (:func:`settings_record`): :class:`~.types.PlannerSettings` as a
  one-element numpy record array whose fields are the settings' own names, so kernels
  read ``s.attitude_gain``. Its layout is derived from the dataclass: one definition.

Axes and joint kinds are found numerically (``placement⁻¹ · liMi`` at a unit joint
value), so any 1-DOF joint pinocchio builds from a URDF is handled alike.
"""

from __future__ import annotations

import dataclasses

import coal
import numpy as np
import pinocchio as pin
from numba.experimental import structref

from .constraints.clearance import ClearancePairs
from .errors import UnsupportedJoint
from .kernels import INTERPRETED, kernel
from .kernels.distance import PROXY_BOX, PROXY_CAPSULE, PROXY_SPHERE
from .kernels.frames import CONTINUOUS, PRISMATIC, REVOLUTE, ROOT
from .kernels.gjk import (
    SHAPE_BOX,
    SHAPE_CAPSULE,
    SHAPE_CYLINDER,
    SHAPE_HULL,
    SHAPE_OTHER,
    SHAPE_SPHERE,
)
from .kernels.structs import B1, B2, BOOL, F1, F2, F3, FLOAT, I1, I2, INT, define_struct
from .kinematics import RANK_TOL
from .model import RobotModel
from .solvers import law_code
from .types import PlannerSettings

SHOULDER_JOINT = 2  # the arm's first joint (pinocchio index): reach is measured from it

ROBOT_TABLE_FIELDS = (
    # joint tree, one entry per pinocchio joint (0: the world, 1: the free-flyer root)
    ("parent", I1),
    ("kind", I1),  # ROOT | REVOLUTE | PRISMATIC | CONTINUOUS
    ("idx_q", I1),
    ("idx_v", I1),
    ("axis", F2),  # (nj, 3) unit axis in the joint frame
    ("R_parent_joint", F3),  # (nj, 3, 3) joint placement in its parent
    ("p_parent_joint", F2),  # (nj, 3)
    ("support", B2),  # (nj, nv) velocity columns that move joint j's body
    ("mass", F1),  # (nj,) [kg]
    ("com", F2),  # (nj, 3) [m] centre of mass in the joint frame
    ("inertia", F3),  # (nj, 3, 3) [kg m²] about the centre of mass, joint axes
    # the arm and its end effector
    ("bounded", I1),  # (nb,) arm joints with finite limits
    ("v_max", F1),  # (n,) URDF speed limits [rad/s or m/s]
    ("ee_joint", INT),
    ("R_joint_ee", F2),  # (3, 3) end-effector frame in its joint's frame
    ("p_joint_ee", F1),  # (3,)
    ("shoulder_joint", INT),
    ("reach", FLOAT),  # [m] sum of segment lengths from the shoulder
    ("rank_tol", FLOAT),
    # clearance: shapes (collision objects + the obstacle) and pairs
    ("shape_joint", I1),  # (ng,)
    ("shape_R", F3),  # (ng, 3, 3) shape frame in its joint frame
    ("shape_p", F2),  # (ng, 3) proxy centre in its joint frame
    ("shape_kind", I1),  # exact kind: SHAPE_SPHERE | _BOX | _CYLINDER | _CAPSULE | _HULL | _OTHER
    ("shape_size", F2),  # (ng, 3) radius / half sides / (radius, half length); 0: _HULL, _OTHER
    ("hull_points", F2),  # (p, 3) hull points of every _HULL shape, in its proxy's frame [m]
    ("hull_start", I1),  # (ng + 1,) shape g's points are rows hull_start[g] .. hull_start[g+1]
    ("pair_first", I1),  # (m,) coal's first geometry of each pair
    ("pair_second", I1),
    ("pair_joints", I2),  # (m, 2) joints of the pair's first and second body
    ("proxy_a", I1),  # (m,) shape on the capsule/sphere side
    ("proxy_b", I1),  # (m,) shape on the box/capsule/sphere side
    ("a_size", F2),  # (m, 2) radius, half length (0: a sphere) [m]
    ("b_kind", I1),  # (m,) PROXY_SPHERE | PROXY_BOX | PROXY_CAPSULE
    ("b_size", F2),  # (m, 3) half sides, (radius, half length, 0) or (radius, 0, 0) [m]
    ("obstacle", INT),  # index of the obstacle among the shapes
    ("use_gjk", BOOL),  # exact distances of non-sphere primitive pairs by the compiled GJK
)

WORKSPACE_FIELDS = (
    # the planner's state, edited between steps
    ("lower", F1),  # (n,) current joint bounds
    ("upper", F1),
    ("a_max", F1),  # (n,) acceleration limits [rad/s² or m/s²]
    ("dtheta_prev", F1),  # (n,) the last command
    ("h0", F1),  # (6,) conserved centroidal momentum
    # what a step measures (compiled: from q; interpreted: pinocchio and coal)
    ("R_w", F3),  # (nj, 3, 3) joint rotations, world
    ("p_w", F2),  # (nj, 3) joint origins, world
    ("theta_joint", F1),  # (nj,) joint coordinates per pinocchio joint
    ("S", F2),  # (6, nv) world twists at the origin of every velocity column
    ("A_G", F2),  # (6, nv) centroidal momentum map
    ("c_w", F2),  # (nj, 3) scratch: body CoMs
    ("M", F3),  # (12, 3, 3) scratch
    ("distance", F1),  # (m,) pair distances [m] (exact where a row may be active)
    ("witness", F2),  # (m, 9) nearest points on body 1, body 2, unit normal 1 → 2
    ("needs_exact", B1),  # (m,) pairs the compiled distances could not take
    ("gjk_guess", F2),  # (m, 3) GJK warm starts
)

RobotTables, _ROBOT_TABLES_TYPE = define_struct("RobotTables", ROBOT_TABLE_FIELDS, __name__)
Workspace, _WORKSPACE_TYPE = define_struct("Workspace", WORKSPACE_FIELDS, __name__)


@kernel
def _new_robot_tables(
    parent, kind, idx_q, idx_v, axis, R_parent_joint, p_parent_joint, support, mass, com,
    inertia, bounded, v_max, ee_joint, R_joint_ee, p_joint_ee, shoulder_joint, reach, rank_tol,
    shape_joint, shape_R, shape_p, shape_kind, shape_size, hull_points, hull_start, pair_first,
    pair_second, pair_joints, proxy_a, proxy_b, a_size, b_kind, b_size, obstacle, use_gjk,
):  # fmt: skip
    t = structref.new(_ROBOT_TABLES_TYPE)
    t.parent, t.kind, t.idx_q, t.idx_v, t.axis = parent, kind, idx_q, idx_v, axis
    t.R_parent_joint, t.p_parent_joint, t.support = R_parent_joint, p_parent_joint, support
    t.mass, t.com, t.inertia = mass, com, inertia
    t.bounded, t.v_max, t.ee_joint, t.R_joint_ee, t.p_joint_ee = (
        bounded, v_max, ee_joint, R_joint_ee, p_joint_ee,
    )  # fmt: skip
    t.shoulder_joint, t.reach, t.rank_tol = shoulder_joint, reach, rank_tol
    t.shape_joint, t.shape_R, t.shape_p, t.shape_kind = shape_joint, shape_R, shape_p, shape_kind
    t.shape_size, t.pair_first, t.pair_second = shape_size, pair_first, pair_second
    t.hull_points, t.hull_start = hull_points, hull_start
    t.pair_joints, t.proxy_a, t.proxy_b, t.a_size = pair_joints, proxy_a, proxy_b, a_size
    t.b_kind, t.b_size, t.obstacle, t.use_gjk = b_kind, b_size, obstacle, use_gjk
    return t


@kernel
def _new_workspace(
    lower, upper, a_max, dtheta_prev, h0, R_w, p_w, theta_joint, S, A_G, c_w, M, distance,
    witness, needs_exact, gjk_guess,
):  # fmt: skip
    w = structref.new(_WORKSPACE_TYPE)
    w.lower, w.upper, w.a_max, w.dtheta_prev, w.h0 = lower, upper, a_max, dtheta_prev, h0
    w.R_w, w.p_w, w.theta_joint, w.S, w.A_G = R_w, p_w, theta_joint, S, A_G
    w.c_w, w.M, w.distance, w.witness = c_w, M, distance, witness
    w.needs_exact, w.gjk_guess = needs_exact, gjk_guess
    return w


def _make(proxy: type, builder, fields, values: dict[str, object]):
    missing = [name for name, _ in fields if name not in values]
    if missing or len(values) != len(fields):
        raise TypeError(f"{proxy.__name__}: fields {missing} missing or extra given")
    if INTERPRETED:
        return proxy(**values)
    return builder(*(values[name] for name, _ in fields))


def _c(x: object, dtype: type = np.float64) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=dtype)


def joint_table(robot: RobotModel) -> dict[str, np.ndarray]:
    """The joint-tree fields of :class:`RobotTables` from the pinocchio model."""
    followed = [m.name for m in getattr(robot, "mimic_joints", ()) if m.followed]
    if followed:
        raise UnsupportedJoint(
            f"mimic joints {followed} follow their primary joints: the planner's kinematics "
            "have no mimic joints; load the robot with mimic='fix' (the default)"
        )
    model = robot.model
    data = model.createData()
    nj = model.njoints
    kind = np.zeros(nj, dtype=np.int64)
    axis = np.zeros((nj, 3))
    kind[1] = ROOT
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
            kind[j] = CONTINUOUS if jm.nq == 2 else REVOLUTE
            axis[j] = rotvec / np.linalg.norm(rotvec)
        else:
            kind[j] = PRISMATIC
            axis[j] = motion.translation / np.linalg.norm(motion.translation)
    support = np.zeros((nj, model.nv), dtype=np.bool_)
    for j in range(1, nj):
        for a in model.supports[j]:
            if a > 0:
                jm = model.joints[a]
                support[j, jm.idx_v : jm.idx_v + jm.nv] = True
    return {
        "parent": _c(model.parents, np.int64),
        "kind": kind,
        "idx_q": _c([max(j.idx_q, 0) for j in model.joints], np.int64),
        "idx_v": _c([max(j.idx_v, 0) for j in model.joints], np.int64),
        "axis": axis,
        "R_parent_joint": _c([model.jointPlacements[j].rotation for j in range(nj)]),
        "p_parent_joint": _c([model.jointPlacements[j].translation for j in range(nj)]),
        "support": support,
        "mass": _c([inertia.mass for inertia in model.inertias]),
        "com": _c([inertia.lever for inertia in model.inertias]),
        "inertia": _c([inertia.inertia for inertia in model.inertias]),
    }


def _as_sphere(kind: str, size: np.ndarray) -> float:
    """Radius of a sphere around the proxy (centred on it)."""
    if kind == "box":
        return float(np.linalg.norm(size))
    if kind == "capsule":
        return float(size[0] + size[1])
    return float(size[0])


_SHAPE_CODES = {
    coal.Sphere: SHAPE_SPHERE,
    coal.Box: SHAPE_BOX,
    coal.Cylinder: SHAPE_CYLINDER,
    coal.Capsule: SHAPE_CAPSULE,
}
_PROXY_CODES = {"sphere": PROXY_SPHERE, "box": PROXY_BOX, "capsule": PROXY_CAPSULE}


def _pair_sides(
    g1: int, g2: int, proxies: list[tuple[str, np.ndarray]]
) -> tuple[int, int, str, str]:
    """``(a, b, kind of a, kind of b)``: which geometry of a pair is on side ``a`` (a
    capsule or a sphere) and which on side ``b`` (a box, a capsule or a sphere).

    A box goes to side b (the larger if both are; the other box is then bounded by its
    sphere on side a); two capsules keep their order; a capsule goes to side a of a sphere.
    """
    (k1, s1), (k2, s2) = proxies[g1], proxies[g2]
    if k2 == "box" and (k1 != "box" or _as_sphere(k2, s2) >= _as_sphere(k1, s1)):
        a, b = g1, g2
    elif k1 == "box":
        a, b = g2, g1
    elif k1 == "capsule":
        a, b = g1, g2
    else:
        a, b = g2, g1
    ka, kb = proxies[a][0], proxies[b][0]
    if ka == "box":  # box–box: side a's box bounded by its sphere
        ka = "sphere"
    return a, b, ka, kb


def proxy_table(pairs: ClearancePairs, use_gjk: bool) -> dict[str, object]:
    """The clearance fields of :class:`RobotTables`: shapes, pairs and their proxies.

    Each robot geometry's proxy is :attr:`.model.RobotModel.collision_proxies` (exact for
    spheres, boxes and capsules, the capsule around a cylinder, the fitted capsule that
    bounds a mesh's every vertex, :mod:`.proxies`); ``shape_R``/``shape_p`` are the
    proxy's frame in its joint's frame (a primitive's own frame). ``shape_kind`` is the
    geometry's exact kind: a mesh is its convex hull (:class:`.constraints.clearance.
    ClearancePairs` measures hulls), ``SHAPE_HULL`` with its points in ``hull_points``,
    so that GJK runs on it compiled; only other geometry (``SHAPE_OTHER``) and touching
    shapes go to coal.
    """
    objects = pairs.geometry.geometryObjects
    robot_proxies = pairs.robot.collision_proxies
    ng = len(objects)
    shape_R = np.empty((ng, 3, 3))
    shape_p = np.empty((ng, 3))
    shape_kind = np.empty(ng, dtype=np.int64)
    shape_size = np.zeros((ng, 3))
    hull: list[np.ndarray] = [np.zeros((0, 3))]
    hull_start = [0]
    proxies: list[tuple[str, np.ndarray]] = []
    for g, obj in enumerate(objects):
        shape_kind[g] = _SHAPE_CODES.get(type(obj.geometry), SHAPE_OTHER)
        hull_start.append(hull_start[-1])
        if g == pairs.obstacle_id:  # placed and sized by the targets at every step
            kind, size, placement = "sphere", np.zeros(3), obj.placement
        else:
            proxy = robot_proxies[g]
            if proxy.name != obj.name:
                raise AssertionError(f"proxy {g} is {proxy.name!r}, geometry {obj.name!r}")
            kind, size, placement = proxy.kind, proxy.size, proxy.placement
        if isinstance(obj.geometry, coal.ConvexBase) and g != pairs.obstacle_id:
            shape_kind[g] = SHAPE_HULL  # points: geometry frame → the proxy's frame
            points = np.array(obj.geometry.points(), dtype=float)
            hull.append((points - proxy.offset.translation) @ proxy.offset.rotation)
            hull_start[-1] += len(points)
        elif shape_kind[g] != SHAPE_OTHER:
            shape_size[g] = size
        shape_R[g] = placement.rotation
        shape_p[g] = placement.translation
        proxies.append((kind, np.asarray(size, dtype=float)))
    m = len(pairs.pairs)
    proxy_a = np.empty(m, dtype=np.int64)
    proxy_b = np.empty(m, dtype=np.int64)
    a_size = np.zeros((m, 2))
    b_kind = np.zeros(m, dtype=np.int64)
    b_size = np.zeros((m, 3))
    for k, (g1, g2) in enumerate(pairs.pairs):
        a, b, ka, kb = _pair_sides(g1, g2, proxies)
        (_, sa), (_, sb) = proxies[a], proxies[b]
        proxy_a[k], proxy_b[k], b_kind[k] = a, b, _PROXY_CODES[kb]
        if ka == "capsule":
            a_size[k] = sa[:2]
        else:
            a_size[k, 0] = _as_sphere(proxies[a][0], sa)
        if kb == "sphere":
            b_size[k, 0] = sb[0]
        else:
            b_size[k] = sb
    return {
        "shape_joint": _c([g.parentJoint for g in objects], np.int64),
        "shape_R": shape_R,
        "shape_p": shape_p,
        "shape_kind": shape_kind,
        "shape_size": shape_size,
        "hull_points": _c(np.concatenate(hull)),
        "hull_start": _c(hull_start, np.int64),
        "pair_first": _c([a for a, _ in pairs.pairs], np.int64),
        "pair_second": _c([b for _, b in pairs.pairs], np.int64),
        "pair_joints": pairs.pair_joints,
        "proxy_a": proxy_a,
        "proxy_b": proxy_b,
        "a_size": a_size,
        "b_kind": b_kind,
        "b_size": b_size,
        "obstacle": int(pairs.obstacle_id),
        "use_gjk": bool(use_gjk),
    }


def arm_reach(robot: RobotModel) -> float:
    """Upper bound of the arm's reach from the first joint: sum of segment lengths [m]."""
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q_home())
    points = [data.oMi[j].translation for j in range(SHOULDER_JOINT, model.njoints)]
    points.append(data.oMf[robot.ee_frame_id].translation)
    return float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False)))


def robot_tables(robot: RobotModel, pairs: ClearancePairs, use_gjk: bool = True):
    """``(RobotTables, its fields by name)`` of ``robot`` with clearance ``pairs`` (the dict
    shares the arrays: Python reads them there, the struct has no Python attributes)."""
    frame = robot.model.frames[robot.ee_frame_id]
    values: dict[str, object] = {
        **joint_table(robot),
        "bounded": _c([i for i, j in enumerate(robot.joints) if j.bounded], np.int64),
        "v_max": _c(robot.velocity_limit),
        "ee_joint": int(frame.parentJoint),
        "R_joint_ee": _c(frame.placement.rotation),
        "p_joint_ee": _c(frame.placement.translation),
        "shoulder_joint": SHOULDER_JOINT,
        "reach": arm_reach(robot),
        "rank_tol": RANK_TOL,
        **proxy_table(pairs, use_gjk),
    }
    return _make(RobotTables, _new_robot_tables, ROBOT_TABLE_FIELDS, values), values


def workspace(robot: RobotModel, n_pairs: int, arrays: dict[str, np.ndarray] | None = None):
    """A fresh :class:`Workspace` and the dict of its arrays (shared with Python).

    ``arrays`` may give some of the state arrays (``lower``, ``upper``, ``a_max``,
    ``dtheta_prev``, ``h0``); the rest start at the URDF's values, zero and empty.
    """
    nj, nv, n = robot.model.njoints, robot.nv, robot.n
    values: dict[str, np.ndarray] = {
        "lower": _c(robot.lower).copy(),
        "upper": _c(robot.upper).copy(),
        "a_max": _c(robot.velocity_limit).copy() / 0.25,
        "dtheta_prev": np.zeros(n),
        "h0": np.zeros(6),
        "R_w": np.zeros((nj, 3, 3)),
        "p_w": np.zeros((nj, 3)),
        "theta_joint": np.zeros(nj),
        "S": np.zeros((6, nv)),
        "A_G": np.zeros((6, nv)),
        "c_w": np.zeros((nj, 3)),
        "M": np.zeros((12, 3, 3)),
        "distance": np.zeros(n_pairs),
        "witness": np.zeros((n_pairs, 9)),
        "needs_exact": np.zeros(n_pairs, dtype=np.bool_),
        "gjk_guess": np.zeros((n_pairs, 3)),
    }
    for name, value in (arrays or {}).items():
        values[name] = _c(value)
    return _make(Workspace, _new_workspace, WORKSPACE_FIELDS, values), values


# --- settings ------------------------------------------------------------------------

_SETTING_FIELDS = [f for f in dataclasses.fields(PlannerSettings) if f.name != "solver"]
SETTINGS_DTYPE = np.dtype(
    [(f.name, np.bool_ if f.type in ("bool", bool) else np.float64) for f in _SETTING_FIELDS]
    + [("law", np.int64)]
)
"""The record the kernels read: every PlannerSettings field by name, and ``law`` (the
solver's code, :func:`planner.solvers.law_code`)."""


def settings_record(settings: PlannerSettings) -> np.ndarray:
    """``settings`` as a one-element structured array (kernels take it and read ``[0]``).

    Compiled, a plain array: a ``np.recarray``'s Python attribute lookup costs each
    compiled call ~7 µs. Interpreted, a ``np.recarray``, so that ``record[0].law`` reads
    a field as the compiled code does.
    """
    record = np.zeros(1, dtype=SETTINGS_DTYPE)
    if INTERPRETED:
        record = record.view(np.recarray)
    for f in _SETTING_FIELDS:
        record[f.name][0] = getattr(settings, f.name)
    record["law"][0] = law_code(settings.solver)
    return record
