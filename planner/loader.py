"""Load a URDF as a free-floating robot (:func:`from_urdf`) and the default robot.

Real URDFs load unchanged:

- a massless link (``<mass value="0"/>`` with a zero inertia, or no ``<inertial>``:
  tool flanges, sensor and TCP frames) is merged into its parent body; only a base, or a
  movable joint whose whole subtree is massless, is refused;
- ``package://pkg/...`` is found through the given package folders, the URDF's own
  folders, ``ROS_PACKAGE_PATH``, ``AMENT_PREFIX_PATH`` and the ``share`` folders of
  installed robot-description packages (e.g. ``example-robot-data``), see
  :mod:`.packages`;
- mimic joints are followed (pinocchio's ``JointModelMimic``: no coordinate of their
  own) when the installed pinocchio can, else fixed at the value their primary's home
  gives them, with a notice in :attr:`.model.RobotModel.notices`;
- the home pose comes from an SRDF group state when an SRDF is given.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import (
    InvalidHome,
    MalformedURDF,
    NoMovableJoint,
    UnknownFrame,
    UnknownGroupState,
    UnknownJoint,
    UnsupportedJoint,
)
from .model import JointInfo, LoadSpec, MimicJoint, RobotModel
from .packages import package_search_dirs
from .urdf_xml import (
    MIMIC,
    ONE_DOF_KINDS,
    SrdfInfo,
    check_masses,
    check_structure,
    fix_joint,
    joint_kinds,
    parse_urdf,
    pick_state,
    pinocchio_follows_mimic,
    plain,
    read_mimics,
    read_srdf,
    resolve_meshes,
    wrap_angle,
    xml_limits,
)

DEFAULT_VELOCITY_LIMIT = 1.0  # [rad/s] or [m/s], used when the URDF gives none


def from_urdf(
    path: str | Path,
    ee_frame: str | None = None,
    package_dirs: Iterable[str | Path] = (),
    *,
    srdf: str | Path | None = None,
    home_state: str | None = None,
    home: Mapping[str, float] | None = None,
    lock: Mapping[str, float | None] | Iterable[str] = (),
    mimic: str = "fix",
    search_packages: bool = True,
) -> RobotModel:
    """Load a URDF as a free-floating robot whose end effector is frame ``ee_frame``.

    - ``package_dirs``: folders holding ROS packages (or package folders themselves)
      for ``package://`` meshes; with ``search_packages`` the URDF's folders,
      ``ROS_PACKAGE_PATH``, ``AMENT_PREFIX_PATH`` and installed share folders follow
      (:func:`.packages.resolve_mesh_path`).
    - ``srdf``: an SRDF whose group state ``home_state`` (default: the first of
      :data:`DEFAULT_HOME_STATES` present, else its first state) gives the home pose,
      and whose first ``<end_effector>`` gives ``ee_frame`` when it is None.
    - ``home``: joint values overriding the home pose (must be inside the limits).
      Without SRDF or override, ``home.json`` beside the URDF, else 0 clamped into
      the limits. SRDF values outside the limits are clamped, with a notice.
    - ``lock``: joints fixed (made part of their parent body) at the given value, or at
      their home value for a bare name (e.g. a gripper's fingers). Mimic joints of a
      locked joint are locked with it.
    - ``mimic``: ``"fix"`` (the default) fixes mimic joints at the value their primary's
      home gives, with a notice; ``"auto"`` follows them if pinocchio can (pinocchio's
      own algorithms and ``Simulator(compiled=False)`` then model them; the planner
      refuses such a model: its compiled kinematics have no mimic joints).

    Raises a :class:`~.errors.RobotModelError` subclass naming the problem for a missing
    file, malformed XML, a kinematic loop, a bad inertia, a mesh that cannot be found
    or points outside the robot's folder, an unknown frame, joint or group state, or no
    movable joint.
    """
    if mimic not in ("auto", "fix"):
        raise ValueError(f"mimic must be 'auto' or 'fix', got {mimic!r}")
    urdf_path = Path(path).expanduser().resolve()
    pkg_dirs = tuple(Path(d).expanduser().resolve() for d in package_dirs)
    search_dirs = package_search_dirs() if search_packages else ()
    root = parse_urdf(urdf_path)
    check_structure(root, urdf_path)
    notices: list[str] = []

    if home_state is not None and srdf is None:
        raise UnknownGroupState(f"home_state '{home_state}' needs an SRDF (srdf=...)")
    srdf_info = read_srdf(srdf) if srdf is not None else None
    state = pick_state(srdf_info, home_state) if srdf_info is not None else None
    if srdf_info is not None and state is None:
        notices.append(f"{srdf_info.path.name} has no group state: home is the URDF's zero")

    joint_els = {j.get("name", ""): j for j in root.findall("joint")}
    wanted = home_values(urdf_path, srdf_info, state, home, joint_els, notices)

    locked = lock_joints(root, joint_els, lock, wanted, mimic, notices)
    resolve_meshes(root, urdf_path.parent, pkg_dirs, search_dirs)
    kinds = joint_kinds(root)
    remaining_mimics = read_mimics(root)
    xml = ET.tostring(root, encoding="unicode")

    try:
        model = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer(), **_mimic_kwarg(root))
    except (RuntimeError, ValueError) as exc:
        raise MalformedURDF(f"{urdf_path}: pinocchio cannot build the model ({exc})") from None
    if model.nv <= 6:
        raise NoMovableJoint(f"{urdf_path}: the URDF has no movable joint")

    joints: list[JointInfo] = []
    mimic_joints = list(locked.mimics)
    for jid in range(2, model.njoints):  # 0 = universe, 1 = free-flyer root
        name = model.names[jid]
        jm = model.joints[jid]
        kind = kinds.get(name, "")
        if jm.shortname() == MIMIC:
            primary, multiplier, offset = remaining_mimics[name]
            mimic_joints.append(MimicJoint(name, primary, multiplier, offset, followed=True))
            continue
        if jm.nv != 1 or kind not in ONE_DOF_KINDS:
            raise UnsupportedJoint(
                f"joint '{name}' ({kind or jm.shortname()}) is not supported: "
                "only revolute, continuous and prismatic joints are"
            )
        iq, iv = jm.idx_q, jm.idx_v
        if kind == "continuous":
            lower, upper = -np.inf, np.inf
        else:
            lower, upper = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
            if not (np.isfinite(lower) and np.isfinite(upper)) or lower > upper:
                raise MalformedURDF(f"joint '{name}': invalid limits [{lower}, {upper}]")
        vmax = float(model.velocityLimit[iv])
        if not np.isfinite(vmax) or vmax <= 0.0:
            vmax = DEFAULT_VELOCITY_LIMIT
        joints.append(JointInfo(name, kind, iq, iv, lower, upper, vmax))

    followed = [m.name for m in mimic_joints if m.followed]
    if followed:
        notices.append(
            f"mimic joints {followed} follow their primary joints (pinocchio JointModelMimic); "
            "the planner and the compiled simulator do not model mimic joints: load with "
            "mimic='fix' to use them"
        )
    if ee_frame is None:
        if srdf_info is None or not srdf_info.end_effectors:
            frames = sorted({f.name for f in model.frames if f.name != "universe"})
            raise UnknownFrame(
                f"{urdf_path.name}: no end-effector frame given (and no SRDF <end_effector>); "
                f"available: {frames}"
            )
        ee_frame = srdf_info.end_effectors[0]
    if not model.existFrame(ee_frame):
        frames = sorted({f.name for f in model.frames if f.name != "universe"})
        raise UnknownFrame(
            f"end-effector frame '{ee_frame}' is not in {urdf_path.name}; available: {frames}"
        )
    ee_frame_id = model.getFrameId(ee_frame)

    try:
        collision_model = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
    except (RuntimeError, ValueError) as exc:
        raise MalformedURDF(f"{urdf_path}: cannot build collision geometry ({exc})") from None

    data = model.createData()
    total_mass = float(sum(inertia.mass for inertia in model.inertias))
    check_masses(model, root, urdf_path)
    joints_t = tuple(joints)
    theta_home = np.array([wanted.get(j.name, 0.0) for j in joints_t])
    spec = LoadSpec(
        "urdf",
        tuple(
            (k, plain(v))
            for k, v in (
                ("path", urdf_path),
                ("ee_frame", ee_frame),
                ("package_dirs", pkg_dirs),
                ("srdf", srdf_info.path if srdf_info else None),
                ("home_state", state),
                ("home", dict(home or {})),
                ("lock", dict(locked.values)),
                ("mimic", mimic),
                ("search_packages", search_packages),
            )
        ),
    )
    return RobotModel(
        model=model,
        data=data,
        urdf_path=urdf_path,
        ee_frame=ee_frame,
        ee_frame_id=ee_frame_id,
        joints=joints_t,
        collision_model=collision_model,
        mesh_root=urdf_path.parent,
        q_home_theta=theta_home,
        total_mass=total_mass,
        package_dirs=pkg_dirs,
        search_dirs=search_dirs,
        notices=tuple(notices),
        srdf_path=srdf_info.path if srdf_info else None,
        home_state=state,
        mimic_joints=tuple(mimic_joints),
        locked_joints=tuple(locked.values.items()),
        spec=spec,
    )


def _mimic_kwarg(root: ET.Element) -> dict[str, bool]:
    """``{"mimic": True}`` when mimic joints remain (pinocchio follows them), else ``{}``."""
    return {"mimic": True} if read_mimics(root) else {}


def home_values(
    urdf_path: Path,
    srdf_info: SrdfInfo | None,
    state: str | None,
    home: Mapping[str, float] | None,
    joint_els: dict[str, ET.Element],
    notices: list[str],
) -> dict[str, float]:
    """Home value of every 1-DOF joint: override > SRDF state > home.json > 0, in limits."""
    movable = {n: j for n, j in joint_els.items() if j.get("type") in ONE_DOF_KINDS}
    values: dict[str, float] = {}
    source: dict[str, str] = {}
    if srdf_info is None:
        home_file = urdf_path.parent / "home.json"
        if home_file.is_file():
            for name, value in json.loads(home_file.read_text()).items():
                values[name], source[name] = float(value), "home.json"
    elif state is not None:
        unknown = sorted(n for n in srdf_info.group_states[state] if n not in joint_els)
        if unknown:
            notices.append(f"group state '{state}' names joints not in the URDF: {unknown}")
        for name, value in srdf_info.group_states[state].items():
            if name in movable:
                values[name], source[name] = value, f"group state '{state}'"
    for name, value in (home or {}).items():
        if name not in movable:
            raise UnknownJoint(
                f"home value for unknown joint '{name}'; movable joints: {sorted(movable)}"
            )
        value = float(value)
        lo, hi = xml_limits(movable[name])
        if not math.isfinite(value) or not lo <= value <= hi:
            raise InvalidHome(f"home value {value} of joint '{name}' is outside [{lo}, {hi}]")
        values[name], source[name] = value, "override"
    out: dict[str, float] = {}
    for name, joint in movable.items():
        lo, hi = xml_limits(joint)
        value = values.get(name, 0.0)
        if joint.get("type") == "continuous":
            value = wrap_angle(value)
        clamped = min(max(value, lo), hi)
        if clamped != value and name in source:
            notices.append(
                f"home value {value:.6g} of joint '{name}' ({source[name]}) is outside "
                f"[{lo:.6g}, {hi:.6g}]: clamped to {clamped:.6g}"
            )
        out[name] = clamped
    return out


@dataclass
class _Locked:
    values: dict[str, float]
    mimics: list[MimicJoint]


def lock_joints(
    root: ET.Element,
    joint_els: dict[str, ET.Element],
    lock: Mapping[str, float | None] | Iterable[str],
    home: dict[str, float],
    mimic: str,
    notices: list[str],
) -> _Locked:
    """Fix the locked joints (and mimic joints pinocchio will not follow) in the XML."""
    if isinstance(lock, str):  # one joint name, not its characters
        lock = (lock,)
    requested = dict(lock) if isinstance(lock, Mapping) else dict.fromkeys(lock)
    values: dict[str, float] = {}
    for name, value in requested.items():
        joint = joint_els.get(name)
        if joint is None or joint.get("type") not in ONE_DOF_KINDS:
            movable = sorted(n for n, j in joint_els.items() if j.get("type") in ONE_DOF_KINDS)
            raise UnknownJoint(f"cannot lock joint '{name}': movable joints are {movable}")
        if value is None:
            values[name] = home[name]
            continue
        value = float(value)
        lo, hi = xml_limits(joint)
        if not math.isfinite(value) or not lo <= value <= hi:
            raise InvalidHome(f"lock value {value} of joint '{name}' is outside [{lo}, {hi}]")
        values[name] = value
    by_mimic = read_mimics(root)
    follow = mimic == "auto" and pinocchio_follows_mimic()
    fixed_mimics: list[MimicJoint] = []
    for name, (primary, multiplier, offset) in by_mimic.items():
        primary_locked = primary in values
        if follow and not primary_locked:
            continue
        base = values[primary] if primary_locked else home.get(primary, 0.0)
        value = multiplier * base + offset
        values.setdefault(name, value)
        fixed_mimics.append(MimicJoint(name, primary, multiplier, offset, False, values[name]))
        if not primary_locked:
            why = "asked to" if mimic == "fix" else f"pinocchio {pin.__version__} cannot follow it"
            notices.append(f"mimic joint '{name}' (of '{primary}') fixed at {value:.6g} ({why})")
    for name, value in values.items():
        if name in by_mimic:  # a mimic of a locked joint: keep ``value`` consistent
            primary, multiplier, offset = by_mimic[name]
            if primary in values:
                value = values[name] = multiplier * values[primary] + offset
        fix_joint(joint_els[name], value)
    return _Locked({k: v for k, v in values.items() if k in requested}, fixed_mimics)


def default_robot() -> RobotModel:
    """The embedded default robot: a satellite with a 7-DOF arm (``urdf/space_robot``)."""
    from space_teleop.urdf import DEFAULT_EE_FRAME, DEFAULT_URDF

    return from_urdf(DEFAULT_URDF, DEFAULT_EE_FRAME)
