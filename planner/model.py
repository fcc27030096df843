"""Load a robot from URDF as a free-floating pinocchio model.

The root link becomes the base, attached to the world by a free-flyer joint, so the
configuration is ``q = (p_world_base, quat_world_base [x y z w], θ)`` and the velocity
``v = (v_base, ω_base, θ̇)`` with the base twist in the base frame (pinocchio's
convention). Only 1-DOF joints are handled (revolute, continuous, prismatic); fixed
joints are merged by pinocchio. A continuous joint has ``nq = 2, nv = 1``, so code
never indexes ``q`` by joint number: use :attr:`RobotModel.idx_q` and
``pin.integrate`` / ``pin.difference``.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import (
    InvalidInertia,
    MalformedURDF,
    MeshNotFound,
    NoMovableJoint,
    RobotFileNotFound,
    UnknownFrame,
    UnsafeMeshPath,
    UnsupportedJoint,
)

DEFAULT_VELOCITY_LIMIT = 1.0  # [rad/s] or [m/s], used when the URDF gives none

_ONE_DOF_KINDS = ("revolute", "continuous", "prismatic")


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
        return str(resolve_mesh_path(filename, self.urdf_path.parent, self.package_dirs))


def _frozen(values: list[float]) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.flags.writeable = False
    return arr


def resolve_mesh_path(filename: str, urdf_dir: Path, package_dirs: tuple[Path, ...] = ()) -> Path:
    """Resolve a URDF mesh reference, refusing anything outside the robot's folders.

    ``package://pkg/rest`` is looked up as ``<d>/pkg/rest`` for ``d`` in ``package_dirs``
    and the URDF folder's ancestors (and as ``<urdf_dir>/rest`` when the URDF folder is
    named ``pkg``); a relative path is relative to the URDF folder. Absolute paths,
    ``file://`` and paths that leave the allowed folders are refused.
    """
    urdf_dir = urdf_dir.resolve()
    if filename.startswith("file://") or Path(filename).is_absolute():
        raise UnsafeMeshPath(
            f"mesh '{filename}' is an absolute path; meshes must live in the robot's folder"
        )
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        pkg, _, sub = rest.partition("/")
        roots: list[Path] = []
        if urdf_dir.name == pkg:
            roots.append(urdf_dir)
        for d in (*package_dirs, *urdf_dir.parents):
            roots.append(Path(d).resolve() / pkg)
        candidates = [(root, root / sub) for root in roots]
    else:
        candidates = [(urdf_dir, urdf_dir / filename)]
    for root, path in candidates:
        resolved = path.resolve()
        if not resolved.is_relative_to(root):
            raise UnsafeMeshPath(f"mesh '{filename}' points outside the robot's folder {root}")
        if resolved.is_file():
            return resolved
    tried = ", ".join(str(p) for _, p in candidates[:4])
    raise MeshNotFound(f"mesh '{filename}' not found (looked for: {tried})")


def _check_inertial(link: ET.Element) -> None:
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
    if not np.isfinite(mass) or mass <= 0.0:
        raise InvalidInertia(f"link '{name}': mass must be positive, got {mass}")
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if not np.all(np.isfinite(inertia)):
        raise InvalidInertia(f"link '{name}': inertia has missing or non-finite entries")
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

    A link without ``<inertial>`` is massless in pinocchio; that is fine for frames
    and fixed helpers, but a base or a whole moving subtree without mass is a
    modelling mistake that would silently change the free-floating dynamics.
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
                "<inertial>): give them their mass properties"
            )


def _root_link(root: ET.Element) -> str:
    children = {c.get("link") for c in root.iter("child")}
    links = [link.get("name", "") for link in root.findall("link")]
    return next((name for name in links if name not in children), "?")


def _parse_urdf(path: Path) -> ET.Element:
    if not path.exists():
        raise RobotFileNotFound(f"URDF file not found: {path}")
    if not path.is_file():  # a directory, FIFO or device would block or fail oddly
        raise RobotFileNotFound(f"cannot read URDF {path}: not a regular file")
    if path.stat().st_size > MAX_URDF_BYTES:
        raise MalformedURDF(f"{path}: {path.stat().st_size} bytes is too large for a URDF")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotFileNotFound(f"cannot read URDF file {path}: {exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise MalformedURDF(f"{path}: malformed XML ({exc})") from None
    if root.tag != "robot":
        raise MalformedURDF(f"{path}: root element is <{root.tag}>, expected <robot>")
    return root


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


def _resolve_meshes(root: ET.Element, urdf_dir: Path, package_dirs: tuple[Path, ...]) -> None:
    """Replace every mesh filename by its resolved absolute path (in place)."""
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename")
        if filename is None:
            raise MalformedURDF("a <mesh> element has no filename")
        mesh.set("filename", str(resolve_mesh_path(filename, urdf_dir, package_dirs)))


def _joint_kinds(root: ET.Element) -> dict[str, str]:
    return {j.get("name", ""): j.get("type", "") for j in root.findall("joint")}


def _read_home(urdf_path: Path, joints: tuple[JointInfo, ...]) -> np.ndarray:
    """Home θ from ``home.json`` beside the URDF if present, else 0 clipped to the limits."""
    theta = np.array([np.clip(0.0, j.lower, j.upper) for j in joints])
    home_file = urdf_path.parent / "home.json"
    if home_file.is_file():
        values = json.loads(home_file.read_text())
        for i, j in enumerate(joints):
            if j.name in values:
                theta[i] = float(values[j.name])
    return theta


def from_urdf(
    path: str | Path,
    ee_frame: str,
    package_dirs: list[str | Path] | tuple[str | Path, ...] = (),
) -> RobotModel:
    """Load a URDF as a free-floating robot whose end effector is frame ``ee_frame``.

    Raises a :class:`~.errors.RobotModelError` subclass naming the problem for a missing
    file, malformed XML, a kinematic loop, a bad inertia, a mesh that cannot be found
    or points outside the robot's folder, an unknown frame, or no movable joint.
    """
    urdf_path = Path(path).expanduser().resolve()
    pkg_dirs = tuple(Path(d).expanduser().resolve() for d in package_dirs)
    root = _parse_urdf(urdf_path)
    _check_structure(root, urdf_path)
    _resolve_meshes(root, urdf_path.parent, pkg_dirs)
    kinds = _joint_kinds(root)
    xml = ET.tostring(root, encoding="unicode")

    try:
        model = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
    except (RuntimeError, ValueError) as exc:
        raise MalformedURDF(f"{urdf_path}: pinocchio cannot build the model ({exc})") from None
    if model.nv <= 6:
        raise NoMovableJoint(f"{urdf_path}: the URDF has no movable joint")

    joints: list[JointInfo] = []
    for jid in range(2, model.njoints):  # 0 = universe, 1 = free-flyer root
        name = model.names[jid]
        jm = model.joints[jid]
        kind = kinds.get(name, "")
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
    return RobotModel(
        model=model,
        data=data,
        urdf_path=urdf_path,
        ee_frame=ee_frame,
        ee_frame_id=ee_frame_id,
        joints=joints_t,
        collision_model=collision_model,
        mesh_root=urdf_path.parent,
        q_home_theta=_read_home(urdf_path, joints_t),
        total_mass=total_mass,
        package_dirs=pkg_dirs,
    )


def default_robot() -> RobotModel:
    """The embedded default robot: a satellite with a 7-DOF arm (``urdf/space_robot``)."""
    from space_teleop.urdf import DEFAULT_EE_FRAME, DEFAULT_URDF

    return from_urdf(DEFAULT_URDF, DEFAULT_EE_FRAME)
