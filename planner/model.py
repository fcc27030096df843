"""Load a robot from URDF as a free-floating pinocchio model.

The root link becomes the base, attached to the world by a free-flyer joint, so the
configuration is ``q = (p_world_base, quat_world_base [x y z w], θ)`` and the velocity
``v = (v_base, ω_base, θ̇)`` with the base twist in the base frame (pinocchio's
convention). Only 1-DOF joints are handled (revolute, continuous, prismatic); fixed
joints are merged by pinocchio. A continuous joint has ``nq = 2, nv = 1``, so code
never indexes ``q`` by joint number: use :attr:`RobotModel.idx_q` and
``pin.integrate`` / ``pin.difference``.

Real URDFs load unchanged (see :func:`from_urdf`):

- a massless link (``<mass value="0"/>`` with a zero inertia, or no ``<inertial>``:
  tool flanges, sensor and TCP frames) is merged into its parent body; only a base, or a
  movable joint whose whole subtree is massless, is refused;
- ``package://pkg/...`` is found through the given package folders, the URDF's own
  folders, ``ROS_PACKAGE_PATH``, ``AMENT_PREFIX_PATH`` and the ``share`` folders of
  installed robot-description packages (e.g. ``example-robot-data``);
- mimic joints are followed (pinocchio's ``JointModelMimic``: no coordinate of their
  own) when the installed pinocchio can, else fixed at the value their primary's home
  gives them, with a notice in :attr:`RobotModel.notices`;
- the home pose comes from an SRDF group state when an SRDF is given.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import site
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .errors import (
    InvalidHome,
    InvalidInertia,
    MalformedSRDF,
    MalformedURDF,
    MeshNotFound,
    NoMovableJoint,
    RobotFileNotFound,
    UnknownFrame,
    UnknownGroupState,
    UnknownJoint,
    UnsafeMeshPath,
    UnsupportedJoint,
)

if TYPE_CHECKING:
    from .proxies import GeometryProxy

DEFAULT_VELOCITY_LIMIT = 1.0  # [rad/s] or [m/s], used when the URDF gives none

#: SRDF group states tried, in this order, when an SRDF is given without ``home_state``;
#: if none exists the SRDF's first group state is used.
DEFAULT_HOME_STATES = ("ready", "home", "default")

_ONE_DOF_KINDS = ("revolute", "continuous", "prismatic")
_MIMIC = "JointModelMimic"


@dataclass(frozen=True)
class JointInfo:
    """One actuated degree of freedom of the arm."""

    name: str
    kind: str  # "revolute" | "continuous" | "prismatic"
    idx_q: int  # first index in q (continuous joints use idx_q, idx_q + 1 = cos, sin)
    idx_v: int  # index in v
    lower: float  # [rad] or [m]; -inf for continuous joints
    upper: float  # [rad] or [m]; +inf for continuous joints
    velocity_limit: float  # [rad/s] or [m/s]

    @property
    def bounded(self) -> bool:
        return bool(np.isfinite(self.lower) and np.isfinite(self.upper))


@dataclass(frozen=True)
class MimicJoint:
    """A URDF ``<mimic>`` joint: ``value = multiplier · value(primary) + offset``.

    ``followed``: the model carries it as pinocchio's ``JointModelMimic`` (no coordinate
    of its own, moved by its primary); else it was fixed at ``fixed_value``.
    """

    name: str
    primary: str
    multiplier: float
    offset: float
    followed: bool
    fixed_value: float | None = None


@dataclass(frozen=True)
class LoadSpec:
    """How a :class:`RobotModel` was built, to build the same one again (picklable).

    ``loader`` is ``"urdf"`` (:func:`from_urdf`) or ``"arm"``
    (:func:`.robots.mount_arm`); ``args`` its keyword arguments as plain values
    (strings, numbers, tuples, dicts). Send it to another process and call :meth:`load`.
    """

    loader: str
    args: tuple[tuple[str, Any], ...]

    def load(self) -> RobotModel:
        kwargs = dict(self.args)
        if self.loader == "urdf":
            return from_urdf(**kwargs)
        if self.loader == "arm":
            from .robots import mount_arm

            return mount_arm(**kwargs)
        raise ValueError(f"unknown robot loader {self.loader!r}")


@dataclass
class RobotModel:
    """A free-floating robot: pinocchio model, data, collision geometry and arm joints."""

    model: pin.Model
    data: pin.Data
    urdf_path: Path
    ee_frame: str
    ee_frame_id: int
    joints: tuple[JointInfo, ...]
    collision_model: pin.GeometryModel
    mesh_root: Path
    q_home_theta: np.ndarray  # (n,) joint coordinates θ of the home configuration
    total_mass: float  # [kg]
    package_dirs: tuple[Path, ...] = field(default_factory=tuple)
    #: Further folders ``package://`` was looked up in at load time (ROS_PACKAGE_PATH,
    #: AMENT_PREFIX_PATH/share, installed share folders), so :meth:`resolve_mesh` finds
    #: what the loader found.
    search_dirs: tuple[Path, ...] = field(default_factory=tuple)
    #: Warnings about what the loader changed or could not honour (one sentence each).
    notices: tuple[str, ...] = field(default_factory=tuple)
    srdf_path: Path | None = None
    home_state: str | None = None  # the SRDF group state the home pose came from
    mimic_joints: tuple[MimicJoint, ...] = field(default_factory=tuple)
    locked_joints: tuple[tuple[str, float], ...] = field(default_factory=tuple)
    spec: LoadSpec | None = None  # how to load this robot again (another process)

    def __post_init__(self) -> None:
        self.eye_n = np.eye(len(self.joints))  # (n, n), reused in hot loops
        # Joint arrays are read every control step: build them once, read-only.
        self._lower = _frozen([j.lower for j in self.joints])
        self._upper = _frozen([j.upper for j in self.joints])
        self._velocity_limit = _frozen([j.velocity_limit for j in self.joints])
        self._idx_q = np.array([j.idx_q for j in self.joints], dtype=int)
        self._continuous = np.array(
            [i for i, j in enumerate(self.joints) if j.kind == "continuous"], dtype=int
        )
        self._proxies: tuple[GeometryProxy, ...] | None = None

    @property
    def n(self) -> int:
        """Number of actuated joints (= nv − 6)."""
        return len(self.joints)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def lower(self) -> np.ndarray:
        """(n,) URDF lower bounds of θ (−inf for continuous joints), read-only."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """(n,) URDF upper bounds of θ (+inf for continuous joints), read-only."""
        return self._upper

    @property
    def velocity_limit(self) -> np.ndarray:
        """(n,) joint speed limits [rad/s or m/s], read-only."""
        return self._velocity_limit

    @property
    def collision_proxies(self) -> tuple[GeometryProxy, ...]:
        """Convex proxy of every collision geometry (capsules around meshes), fitted once.

        Indexed like ``collision_model.geometryObjects``; see :mod:`.proxies`.
        """
        if self._proxies is None:
            from .proxies import geometry_proxies

            self._proxies = geometry_proxies(self.collision_model)
        return self._proxies

    def theta(self, q: np.ndarray) -> np.ndarray:
        """(n,) joint coordinates θ of a configuration (angle for continuous joints)."""
        out = q[self._idx_q]
        if self._continuous.size:
            iq = self._idx_q[self._continuous]
            out[self._continuous] = np.arctan2(q[iq + 1], q[iq])
        return out

    def configuration(
        self,
        theta: np.ndarray,
        p_world_base: np.ndarray | None = None,
        quat_world_base_xyzw: np.ndarray | None = None,
    ) -> np.ndarray:
        """(nq,) configuration from joint coordinates θ and a base pose (default identity)."""
        q = pin.neutral(self.model)
        if p_world_base is not None:
            q[0:3] = p_world_base
        if quat_world_base_xyzw is not None:
            quat = np.asarray(quat_world_base_xyzw, dtype=float)
            q[3:7] = quat / np.linalg.norm(quat)
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n,):
            raise ValueError(f"expected {self.n} joint values, got shape {theta.shape}")
        for i, j in enumerate(self.joints):
            if j.kind == "continuous":
                q[j.idx_q] = np.cos(theta[i])
                q[j.idx_q + 1] = np.sin(theta[i])
            else:
                q[j.idx_q] = theta[i]
        return q

    def q_home(self) -> np.ndarray:
        """(nq,) home configuration: base at the origin, arm in its home pose."""
        return self.configuration(self.q_home_theta)

    def resolve_mesh(self, filename: str) -> str:
        """Absolute path of a mesh referenced by the URDF (``package://`` or relative)."""
        return str(
            resolve_mesh_path(filename, self.urdf_path.parent, self.package_dirs, self.search_dirs)
        )


def _frozen(values: list[float]) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.flags.writeable = False
    return arr


# --------------------------------------------------------------------------------------
# package:// and mesh paths
# --------------------------------------------------------------------------------------
@lru_cache(maxsize=1)
def installed_share_dirs() -> tuple[Path, ...]:
    """``share`` folders of this Python's installation prefixes.

    Robot-description wheels (example-robot-data, via cmeel) install their package
    folders under ``<site-packages>/cmeel.prefix/share/<pkg>``; conda and system-style
    installs under ``<sys.prefix>/share/<pkg>``.
    """
    site_dirs: list[str] = []
    with contextlib.suppress(AttributeError):  # some embedded interpreters lack it
        site_dirs.extend(site.getsitepackages())
    user_site = site.getusersitepackages()
    if isinstance(user_site, str):
        site_dirs.append(user_site)
    site_dirs.extend(p for p in sys.path if p.endswith("site-packages"))
    candidates = [Path(d) / "cmeel.prefix" / "share" for d in site_dirs]
    candidates.append(Path(sys.prefix) / "share")
    return _existing_unique(candidates)


def _existing_unique(paths: Iterable[Path]) -> tuple[Path, ...]:
    out: list[Path] = []
    for p in paths:
        p = Path(os.path.abspath(p))
        if p not in out and p.is_dir():
            out.append(p)
    return tuple(out)


def package_search_dirs(environ: Mapping[str, str] | None = None) -> tuple[Path, ...]:
    """Folders ``package://`` is looked up in after the explicit and the URDF's own.

    In order: each ``ROS_PACKAGE_PATH`` entry (a package folder or a folder of
    packages), ``<prefix>/share`` for each ``AMENT_PREFIX_PATH`` entry, then
    :func:`installed_share_dirs`. Only existing folders are kept.
    """
    env = os.environ if environ is None else environ
    dirs: list[Path] = []
    for entry in env.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry.strip():
            dirs.append(Path(entry.strip()).expanduser())
    for entry in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry.strip():
            dirs.append(Path(entry.strip()).expanduser() / "share")
    dirs.extend(installed_share_dirs())
    return _existing_unique(dirs)


def _package_roots(pkg: str, dirs: Iterable[Path]) -> list[Path]:
    """Candidate folders of package ``pkg``: ``d`` itself when named ``pkg``, and ``d/pkg``."""
    roots: list[Path] = []
    for d in dirs:
        d = Path(os.path.abspath(d))
        for root in ((d,) if d.name == pkg else ()) + (d / pkg,):
            if root not in roots:
                roots.append(root)
    return roots


def _inside(root: Path, rest: str, filename: str) -> Path:
    """``root/rest`` normalised, refused if the URDF's text makes it leave ``root``.

    The check is on the path as written (``..`` segments), not on symlink targets: an
    installed package (or ``colcon --symlink-install``) may link its files elsewhere.
    """
    path = Path(os.path.normpath(root / rest))
    if not path.is_relative_to(root):
        raise UnsafeMeshPath(f"mesh '{filename}' points outside the robot's folder {root}")
    return path


def resolve_mesh_path(
    filename: str,
    urdf_dir: Path,
    package_dirs: Iterable[Path] = (),
    search_dirs: Iterable[Path] = (),
) -> Path:
    """Resolve a URDF mesh reference, refusing anything outside the robot's folders.

    ``package://pkg/rest`` is looked up as ``<root>/rest`` for each package folder
    ``root`` of ``pkg`` (a folder ``d`` named ``pkg``, or ``d/pkg``) with ``d`` taken
    from, in order: ``package_dirs``, the URDF folder and its ancestors, ``search_dirs``
    (see :func:`package_search_dirs`). A relative path is relative to the URDF folder.
    Absolute paths, ``file://`` and paths whose ``..`` leave the folder are refused.
    """
    urdf_dir = Path(urdf_dir).resolve()
    if filename.startswith("file://") or Path(filename).is_absolute():
        raise UnsafeMeshPath(
            f"mesh '{filename}' is an absolute path; meshes must live in the robot's folder"
        )
    if not filename.startswith("package://"):
        path = _inside(urdf_dir, filename, filename)
        if path.is_file():
            return path.resolve()
        raise MeshNotFound(f"mesh '{filename}' not found (looked for: {path})")
    rest = filename[len("package://") :]
    pkg, _, sub = rest.partition("/")
    dirs = [*package_dirs, urdf_dir, *urdf_dir.parents, *search_dirs]
    roots = _package_roots(pkg, dirs)
    tried: list[Path] = []
    for root in roots:
        path = _inside(root, sub, filename)
        if path.is_file():
            return path.resolve()
        if root.is_dir():
            tried.append(path)
    if tried:
        looked = ", ".join(str(p) for p in tried[:4])
        raise MeshNotFound(f"mesh '{filename}' not found in package '{pkg}' (looked for: {looked})")
    searched = ", ".join(str(Path(d)) for d in [*package_dirs, *search_dirs][:6]) or "none"
    raise MeshNotFound(
        f"mesh '{filename}': package '{pkg}' not found beside the URDF nor in the package "
        f"folders ({searched}); pass its parent folder as a package dir (--package-dir), "
        "set ROS_PACKAGE_PATH or AMENT_PREFIX_PATH, or install the robot-description package"
    )


# --------------------------------------------------------------------------------------
# URDF checks
# --------------------------------------------------------------------------------------
def _check_inertial(link: ET.Element) -> None:
    """Refuse unphysical inertials; a zero mass with a zero inertia is a massless link."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    name = link.get("name", "?")
    mass_el = inertial.find("mass")
    inertia_el = inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        raise InvalidInertia(f"link '{name}': <inertial> needs both <mass> and <inertia>")
    try:
        mass = float(mass_el.get("value", "nan"))
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        ixx, ixy, ixz, iyy, iyz, izz = (float(inertia_el.get(k, "nan")) for k in keys)
    except ValueError as exc:
        raise InvalidInertia(f"link '{name}': non-numeric inertial value ({exc})") from None
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if not np.isfinite(mass) or mass < 0.0:
        raise InvalidInertia(f"link '{name}': mass must be positive, got {mass}")
    if not np.all(np.isfinite(inertia)):
        raise InvalidInertia(f"link '{name}': inertia has missing or non-finite entries")
    if mass == 0.0:
        if np.any(inertia != 0.0):
            raise InvalidInertia(
                f"link '{name}': mass must be positive, got 0.0 with a non-zero inertia "
                "(a massless link needs a zero inertia too)"
            )
        return  # a massless frame: pinocchio merges it into its parent body
    eig = np.linalg.eigvalsh(inertia)
    scale = max(float(eig.max()), 1e-300)
    tol = 1e-9 * scale
    if eig.min() <= 0.0:
        raise InvalidInertia(
            f"link '{name}': inertia is not positive definite (eigenvalues {eig.round(12)})"
        )
    a, b, c = eig
    if a + b < c - tol:
        raise InvalidInertia(
            f"link '{name}': principal moments {eig.round(12)} break the triangle inequality"
        )


MAX_URDF_BYTES = 50_000_000  # a URDF is text; anything larger is not one


def _check_masses(model: pin.Model, root: ET.Element, urdf_path: Path) -> None:
    """Refuse a massless base and a movable joint that moves nothing with mass.

    A link without ``<inertial>`` (or with a zero mass) is massless; that is fine for
    frames and fixed helpers, which pinocchio merges into their parent body, but a base
    or a whole moving subtree without mass is a modelling mistake that would silently
    change the free-floating dynamics.
    """
    root_link = _root_link(root)
    if model.inertias[1].mass <= 0.0:
        raise InvalidInertia(
            f"{urdf_path}: the base (root link '{root_link}') has no mass: give it an <inertial>"
        )
    subtree_mass = [inertia.mass for inertia in model.inertias]
    for jid in range(model.njoints - 1, 1, -1):  # children before parents
        subtree_mass[model.parents[jid]] += subtree_mass[jid]
    for jid in range(2, model.njoints):
        if subtree_mass[jid] <= 0.0:
            raise InvalidInertia(
                f"{urdf_path}: joint '{model.names[jid]}' moves no mass (its links have no "
                "<inertial> or a zero mass): give them their mass properties"
            )


def _root_link(root: ET.Element) -> str:
    children = {c.get("link") for c in root.iter("child")}
    links = [link.get("name", "") for link in root.findall("link")]
    return next((name for name in links if name not in children), "?")


def _read_xml(path: Path, what: str, error: type[Exception]) -> ET.Element:
    if not path.exists():
        raise RobotFileNotFound(f"{what} file not found: {path}")
    if not path.is_file():  # a directory, FIFO or device would block or fail oddly
        raise RobotFileNotFound(f"cannot read {what} {path}: not a regular file")
    if path.stat().st_size > MAX_URDF_BYTES:
        raise error(f"{path}: {path.stat().st_size} bytes is too large for a {what}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotFileNotFound(f"cannot read {what} file {path}: {exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise error(f"{path}: malformed XML ({exc})") from None
    if root.tag != "robot":
        raise error(f"{path}: root element is <{root.tag}>, expected <robot>")
    return root


def _parse_urdf(path: Path) -> ET.Element:
    return _read_xml(path, "URDF", MalformedURDF)


def _check_structure(root: ET.Element, path: Path) -> None:
    links = [link.get("name") for link in root.findall("link")]
    if not links:
        raise MalformedURDF(f"{path}: no <link> element")
    if len(set(links)) != len(links):
        raise MalformedURDF(f"{path}: duplicate link names")
    parent_of: dict[str, str] = {}
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        parent = joint.find("parent")
        child = joint.find("child")
        if parent is None or child is None:
            raise MalformedURDF(f"{path}: joint '{name}' needs <parent> and <child>")
        p, c = parent.get("link"), child.get("link")
        for link_name in (p, c):
            if link_name not in links:
                raise MalformedURDF(f"{path}: joint '{name}' refers to unknown link '{link_name}'")
        if c in parent_of:
            raise MalformedURDF(f"{path}: link '{c}' has two parent joints (a kinematic loop)")
        parent_of[c] = p
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        raise MalformedURDF(
            f"{path}: the links must form one tree with one root, found roots {roots} "
            "(a kinematic loop or a disconnected link)"
        )
    for link in root.findall("link"):
        _check_inertial(link)


def _resolve_meshes(
    root: ET.Element,
    urdf_dir: Path,
    package_dirs: tuple[Path, ...],
    search_dirs: tuple[Path, ...] = (),
) -> None:
    """Replace every mesh filename by its resolved absolute path (in place)."""
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename")
        if filename is None:
            raise MalformedURDF("a <mesh> element has no filename")
        mesh.set("filename", str(resolve_mesh_path(filename, urdf_dir, package_dirs, search_dirs)))


def _joint_kinds(root: ET.Element) -> dict[str, str]:
    return {j.get("name", ""): j.get("type", "") for j in root.findall("joint")}


# --------------------------------------------------------------------------------------
# SRDF
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SrdfInfo:
    """What the loader reads from an SRDF: group states and end effectors."""

    path: Path
    group_states: dict[str, dict[str, float]]  # name -> {joint: value}, file order
    end_effectors: tuple[str, ...]  # parent links of <end_effector>, file order
    groups: dict[str, tuple[str, ...]]  # name -> joints listed directly in the group


def read_srdf(path: str | Path) -> SrdfInfo:
    """Parse the parts of an SRDF the loader uses (multi-valued joints are skipped)."""
    path = Path(path).expanduser().resolve()
    root = _read_xml(path, "SRDF", MalformedSRDF)
    states: dict[str, dict[str, float]] = {}
    for state in root.findall("group_state"):
        values: dict[str, float] = {}
        for joint in state.findall("joint"):
            try:
                values[joint.get("name", "")] = float(joint.get("value", "nan"))
            except ValueError:
                continue  # e.g. a floating joint's 7 numbers: not a 1-DOF value
        states.setdefault(state.get("name", ""), values)
    effectors = tuple(
        e.get("parent_link", "") for e in root.findall("end_effector") if e.get("parent_link")
    )
    groups = {
        g.get("name", ""): tuple(j.get("name", "") for j in g.findall("joint"))
        for g in root.findall("group")
    }
    return SrdfInfo(path, states, effectors, groups)


def _pick_state(srdf: SrdfInfo, home_state: str | None) -> str | None:
    if home_state is not None:
        if home_state not in srdf.group_states:
            raise UnknownGroupState(
                f"{srdf.path}: no group state '{home_state}'; available: "
                f"{sorted(srdf.group_states) or 'none'}"
            )
        return home_state
    for name in DEFAULT_HOME_STATES:
        if name in srdf.group_states:
            return name
    return next(iter(srdf.group_states), None)


# --------------------------------------------------------------------------------------
# locked and mimic joints: rewritten as fixed joints before pinocchio sees the URDF
# --------------------------------------------------------------------------------------
def _floats(text: str | None, default: tuple[float, ...]) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        values = []
    if len(values) != len(default) or not np.all(np.isfinite(values)):
        raise MalformedURDF(f"expected {len(default)} numbers, got {text!r}")
    return np.array(values)


def _xml_limits(joint: ET.Element) -> tuple[float, float]:
    if joint.get("type") == "continuous":
        return -math.inf, math.inf
    limit = joint.find("limit")
    if limit is None:
        return -math.inf, math.inf
    try:
        return float(limit.get("lower", "0")), float(limit.get("upper", "0"))
    except ValueError:
        return -math.inf, math.inf


def _fix_joint(joint: ET.Element, value: float) -> None:
    """Turn a 1-DOF joint into a fixed one at ``value`` (its origin absorbs the motion)."""
    origin = joint.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, (0.0, 0.0, 0.0))
    rpy = _floats(origin.get("rpy") if origin is not None else None, (0.0, 0.0, 0.0))
    axis_el = joint.find("axis")
    axis = _floats(axis_el.get("xyz") if axis_el is not None else None, (1.0, 0.0, 0.0))
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        raise MalformedURDF(f"joint '{joint.get('name')}': zero axis")
    axis = axis / norm
    placement = pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
    if joint.get("type") == "prismatic":
        motion = pin.SE3(np.eye(3), axis * value)
    else:
        motion = pin.SE3(pin.exp3(axis * value), np.zeros(3))
    fixed = placement * motion
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", " ".join(repr(float(x)) for x in fixed.translation))
    origin.set("rpy", " ".join(repr(float(x)) for x in pin.rpy.matrixToRpy(fixed.rotation)))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "mimic", "dynamics", "calibration", "safety_controller"):
        for el in joint.findall(tag):
            joint.remove(el)


def _wrap(angle: float) -> float:
    """Angle in (−π, π]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@lru_cache(maxsize=1)
def pinocchio_follows_mimic() -> bool:
    """Whether the installed pinocchio builds mimic joints (``mimic=True``, pinocchio ≥ 3.4)."""
    xml = (
        '<robot name="m"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
        '<joint name="k" type="revolute"><parent link="b"/><child link="c"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/><mimic joint="j"/></joint></robot>'
    )
    try:
        model = pin.buildModelFromXML(xml, mimic=True)
    except (TypeError, RuntimeError, ValueError):  # Boost.Python's ArgumentError: TypeError
        return False
    return any(model.joints[j].shortname() == _MIMIC for j in range(model.njoints))


def _mimics(root: ET.Element) -> dict[str, tuple[str, float, float]]:
    """``{mimic joint: (primary, multiplier, offset)}`` from the URDF."""
    out: dict[str, tuple[str, float, float]] = {}
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is None or joint.get("type") == "fixed":
            continue
        try:
            multiplier = float(mimic.get("multiplier", "1"))
            offset = float(mimic.get("offset", "0"))
        except ValueError:
            raise MalformedURDF(f"joint '{joint.get('name')}': non-numeric <mimic>") from None
        out[joint.get("name", "")] = (mimic.get("joint", ""), multiplier, offset)
    return out


def _plain(value: Any) -> Any:
    """Paths, mappings and sequences as str / dict / tuple (for :class:`LoadSpec`)."""
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return tuple(_plain(v) for v in value)
    return value


# --------------------------------------------------------------------------------------
# the loader
# --------------------------------------------------------------------------------------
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
      (:func:`resolve_mesh_path`).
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
    root = _parse_urdf(urdf_path)
    _check_structure(root, urdf_path)
    notices: list[str] = []

    if home_state is not None and srdf is None:
        raise UnknownGroupState(f"home_state '{home_state}' needs an SRDF (srdf=...)")
    srdf_info = read_srdf(srdf) if srdf is not None else None
    state = _pick_state(srdf_info, home_state) if srdf_info is not None else None
    if srdf_info is not None and state is None:
        notices.append(f"{srdf_info.path.name} has no group state: home is the URDF's zero")

    joint_els = {j.get("name", ""): j for j in root.findall("joint")}
    wanted = _home_values(urdf_path, srdf_info, state, home, joint_els, notices)

    locked = _lock_joints(root, joint_els, lock, wanted, mimic, notices)
    _resolve_meshes(root, urdf_path.parent, pkg_dirs, search_dirs)
    kinds = _joint_kinds(root)
    remaining_mimics = _mimics(root)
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
        if jm.shortname() == _MIMIC:
            primary, multiplier, offset = remaining_mimics[name]
            mimic_joints.append(MimicJoint(name, primary, multiplier, offset, followed=True))
            continue
        if jm.nv != 1 or kind not in _ONE_DOF_KINDS:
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
    _check_masses(model, root, urdf_path)
    joints_t = tuple(joints)
    theta_home = np.array([wanted.get(j.name, 0.0) for j in joints_t])
    spec = LoadSpec(
        "urdf",
        tuple(
            (k, _plain(v))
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
    return {"mimic": True} if _mimics(root) else {}


def _home_values(
    urdf_path: Path,
    srdf_info: SrdfInfo | None,
    state: str | None,
    home: Mapping[str, float] | None,
    joint_els: dict[str, ET.Element],
    notices: list[str],
) -> dict[str, float]:
    """Home value of every 1-DOF joint: override > SRDF state > home.json > 0, in limits."""
    movable = {n: j for n, j in joint_els.items() if j.get("type") in _ONE_DOF_KINDS}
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
        lo, hi = _xml_limits(movable[name])
        if not math.isfinite(value) or not lo <= value <= hi:
            raise InvalidHome(f"home value {value} of joint '{name}' is outside [{lo}, {hi}]")
        values[name], source[name] = value, "override"
    out: dict[str, float] = {}
    for name, joint in movable.items():
        lo, hi = _xml_limits(joint)
        value = values.get(name, 0.0)
        if joint.get("type") == "continuous":
            value = _wrap(value)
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


def _lock_joints(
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
        if joint is None or joint.get("type") not in _ONE_DOF_KINDS:
            movable = sorted(n for n, j in joint_els.items() if j.get("type") in _ONE_DOF_KINDS)
            raise UnknownJoint(f"cannot lock joint '{name}': movable joints are {movable}")
        if value is None:
            values[name] = home[name]
            continue
        value = float(value)
        lo, hi = _xml_limits(joint)
        if not math.isfinite(value) or not lo <= value <= hi:
            raise InvalidHome(f"lock value {value} of joint '{name}' is outside [{lo}, {hi}]")
        values[name] = value
    mimics = _mimics(root)
    follow = mimic == "auto" and pinocchio_follows_mimic()
    fixed_mimics: list[MimicJoint] = []
    for name, (primary, multiplier, offset) in mimics.items():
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
        if name in mimics:  # a mimic of a locked joint: keep ``value`` consistent
            primary, multiplier, offset = mimics[name]
            if primary in values:
                value = values[name] = multiplier * values[primary] + offset
        _fix_joint(joint_els[name], value)
    return _Locked({k: v for k, v in values.items() if k in requested}, fixed_mimics)


def default_robot() -> RobotModel:
    """The embedded default robot: a satellite with a 7-DOF arm (``urdf/space_robot``)."""
    from space_teleop.urdf import DEFAULT_EE_FRAME, DEFAULT_URDF

    return from_urdf(DEFAULT_URDF, DEFAULT_EE_FRAME)
