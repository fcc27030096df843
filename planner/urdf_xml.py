"""Reading URDF and SRDF XML, checking it, and rewriting joints before pinocchio sees it."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import (
    InvalidInertia,
    MalformedSRDF,
    MalformedURDF,
    RobotFileNotFound,
    UnknownGroupState,
)
from .packages import resolve_mesh_path

#: SRDF group states tried, in this order, when an SRDF is given without ``home_state``;
#: if none exists the SRDF's first group state is used.
DEFAULT_HOME_STATES = ("ready", "home", "default")

ONE_DOF_KINDS = ("revolute", "continuous", "prismatic")
MIMIC = "JointModelMimic"  # pinocchio's short name of a mimic joint model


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


def check_masses(model: pin.Model, root: ET.Element, urdf_path: Path) -> None:
    """Refuse a massless base and a movable joint that moves nothing with mass.

    A link without ``<inertial>`` (or with a zero mass) is massless; that is fine for
    frames and fixed helpers, which pinocchio merges into their parent body, but a base
    or a whole moving subtree without mass is a modelling mistake that would silently
    change the free-floating dynamics.
    """
    base_link = root_link(root)
    if model.inertias[1].mass <= 0.0:
        raise InvalidInertia(
            f"{urdf_path}: the base (root link '{base_link}') has no mass: give it an <inertial>"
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


def root_link(root: ET.Element) -> str:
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


def parse_urdf(path: Path) -> ET.Element:
    return _read_xml(path, "URDF", MalformedURDF)


def check_structure(root: ET.Element, path: Path) -> None:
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


def resolve_meshes(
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


def joint_kinds(root: ET.Element) -> dict[str, str]:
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


def pick_state(srdf: SrdfInfo, home_state: str | None) -> str | None:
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


def xml_limits(joint: ET.Element) -> tuple[float, float]:
    if joint.get("type") == "continuous":
        return -math.inf, math.inf
    limit = joint.find("limit")
    if limit is None:
        return -math.inf, math.inf
    try:
        return float(limit.get("lower", "0")), float(limit.get("upper", "0"))
    except ValueError:
        return -math.inf, math.inf


def fix_joint(joint: ET.Element, value: float) -> None:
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


def wrap_angle(angle: float) -> float:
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
    return any(model.joints[j].shortname() == MIMIC for j in range(model.njoints))


def read_mimics(root: ET.Element) -> dict[str, tuple[str, float, float]]:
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


def plain(value: Any) -> Any:
    """Paths, mappings and sequences as str / dict / tuple (for :class:`LoadSpec`)."""
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return tuple(plain(v) for v in value)
    return value
