"""Real arms on a satellite: :func:`mount_arm` puts an arm on a generated satellite bus.

The arms come from the ``example-robot-data`` package (``pip install
"space-teleop[robots]"``), loaded from its stock URDFs; their end-effector frame and
home pose come from the package's SRDF where it has a usable one, else from the table
below (ours). :func:`available_arms` lists what the installed package ships.

The generated satellite (our parameters, scaled with ``bus_size``; the default robot,
``urdf/space_robot``, stays the default everywhere else):

============  ==========================================================================
bus           link ``bus``: a cube of side ``bus_size`` [m] (1.5) and mass ``bus_mass``
              [kg] (400), uniform density, so ``I = m s² / 6`` about each axis
panels        links ``bus_panel_left`` / ``bus_panel_right`` on the ±Y faces: plates
              0.75 s (X) × 1.875 s (Y) × 0.03 m, ``panel_density`` 3 kg/m² (the default
              robot's), starting 0.1875 s from the face (a yoke rod, visual only, bridges
              the gap); 9.5 kg each for s = 1.5 m
mount         the arm's root link is fixed (joint ``bus_arm_mount``) at ``mount_point``
              (default: the centre of the +X face, ``(s/2, 0, 0)``) with ``mount_rpy``
              (default ``(0, π/2, 0)``: the arm's base +z along the bus's +X, like the
              default robot's arm)
============  ==========================================================================

Grippers are locked (fixed at their home value, part of the last link's body): the
planner moves the arm's joints only. The assembled URDF is written once to a cache
folder (``$SPACE_TELEOP_CACHE``, else ``$XDG_CACHE_HOME/space-teleop``, else
``~/.cache/space-teleop``; ``robots/<arm>-<hash>.urdf``), so the viewer and other
processes read the same file; :attr:`RobotModel.spec` rebuilds it anywhere.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .cache import cache_dir
from .errors import InvalidMount, RobotDescriptionNotInstalled, UnknownArm
from .loader import from_urdf, home_values, lock_joints
from .model import LoadSpec, RobotModel
from .packages import package_search_dirs
from .urdf_xml import check_structure, parse_urdf, pick_state, plain, read_srdf, root_link

ROBOT_DATA_PACKAGE = "example-robot-data"  # folder name in share/ and in package:// URIs
INSTALL_HINT = 'pip install "space-teleop[robots]"  (or: pip install example-robot-data)'

BUS_SIZE = 1.5  # [m] cube side
BUS_MASS = 400.0  # [kg]
PANEL_DENSITY = 3.0  # [kg/m²] areal density of the solar panels
PANEL_WIDTH = 0.75  # × bus_size, along X
PANEL_SPAN = 1.875  # × bus_size, along Y
PANEL_GAP = 0.1875  # × bus_size, from the bus face to the panel's inner edge
PANEL_THICKNESS = 0.03  # [m]
YOKE_RADIUS = 0.02  # [m], visual only
MOUNT_RPY = (0.0, math.pi / 2.0, 0.0)  # arm +z along the bus's +X

BUS_LINK = "bus"
MOUNT_JOINT = "bus_arm_mount"

_UR_HOME = {  # elbow up, wrist down: away from the UR's shoulder, elbow and wrist singularities
    "shoulder_pan_joint": 0.0,
    "shoulder_lift_joint": -math.pi / 2,
    "elbow_joint": math.pi / 2,
    "wrist_1_joint": -math.pi / 2,
    "wrist_2_joint": -math.pi / 2,
    "wrist_3_joint": 0.0,
}


@dataclass(frozen=True)
class ArmEntry:
    """Where an arm lives in example-robot-data and what we add to its description."""

    package: str  # folder under robots/
    urdf: str  # relative to the package folder
    srdf: str | None = None
    ee_frame: str | None = None  # None: the SRDF's first <end_effector>
    home_state: str | None = None  # None: the loader's default choice
    home: Mapping[str, float] = field(default_factory=dict)  # ours, over the SRDF state
    lock: tuple[str, ...] = ()  # gripper joints, fixed at their home value
    note: str = ""


#: The arms we know how to mount (those present in the installed package are usable).
ARMS: dict[str, ArmEntry] = {
    "panda": ArmEntry(
        "panda_description",
        "urdf/panda.urdf",
        "srdf/panda.srdf",
        home_state="default",  # the Panda's usual "ready" pose
        lock=("panda_finger_joint1",),
        note="Franka Emika Panda, 7 DOF; SRDF state 'default', end effector panda_hand_tcp",
    ),
    "ur3": ArmEntry(
        "ur_description", "urdf/ur3_robot.urdf", ee_frame="tool0", home=_UR_HOME,
        note="Universal Robots UR3, 6 DOF; no SRDF state: home ours",
    ),
    "ur5": ArmEntry(
        "ur_description", "urdf/ur5_robot.urdf", ee_frame="tool0", home=_UR_HOME,
        note="Universal Robots UR5, 6 DOF; no SRDF state: home ours",
    ),
    "ur10": ArmEntry(
        "ur_description", "urdf/ur10_robot.urdf", ee_frame="tool0", home=_UR_HOME,
        note="Universal Robots UR10, 6 DOF; no SRDF state: home ours",
    ),
    "xarm7": ArmEntry(
        "xarm_description",
        "urdf/xarm7.urdf",
        ee_frame="link_eef",
        home={"joint2": -0.5, "joint4": 1.0, "joint6": 1.5},
        note="UFactory xArm7, 7 DOF; its SRDF 'home' is the stretched (singular) zero: home ours",
    ),
    "kinova": ArmEntry(
        "kinova_description",
        "robots/kinova.urdf",
        "srdf/kinova.srdf",
        home=dict(
            zip(
                [f"j2s6s200_joint_{i}" for i in range(1, 7)],
                [4.80, 2.92, 1.00, 4.20, 1.44, 1.32],
                strict=True,
            )
        ),
        note="Kinova Jaco2 j2s6s200, 6 DOF; SRDF 'arm_up' breaks the URDF limits: home ours",
    ),
    "z1": ArmEntry(
        "z1_description",
        "urdf/z1.urdf",
        "srdf/z1.srdf",
        home={"joint2": 1.5, "joint3": -1.0, "joint4": -0.5},
        lock=("jointGripper",),
        note="Unitree Z1, 6 DOF; SRDF states are near singular: home ours",
    ),
}  # fmt: skip


def robot_data_dir() -> Path:
    """The ``robots`` folder of the installed example-robot-data, or a clear error."""
    dirs = package_search_dirs()  # ROS variables, then the installed share folders
    for d in dirs:
        for root in (d, d / ROBOT_DATA_PACKAGE):
            if root.name == ROBOT_DATA_PACKAGE and (root / "robots").is_dir():
                return root / "robots"
    looked = ", ".join(str(d) for d in dirs) or "no share folder"
    raise RobotDescriptionNotInstalled(
        f"the arms come from the {ROBOT_DATA_PACKAGE} package, which is not installed "
        f"(looked in {looked}): {INSTALL_HINT}"
    )


def available_arms() -> list[str]:
    """Names of the catalogued arms whose files the installed package ships (sorted)."""
    robots = robot_data_dir()
    return sorted(name for name, e in ARMS.items() if (robots / e.package / e.urdf).is_file())


def arm_files(name: str) -> tuple[Path, Path | None]:
    """``(urdf, srdf or None)`` of a catalogued arm, or :class:`UnknownArm` naming the others."""
    robots = robot_data_dir()
    entry = ARMS.get(name)
    if entry is None or not (robots / entry.package / entry.urdf).is_file():
        raise UnknownArm(
            f"no arm '{name}' in {ROBOT_DATA_PACKAGE} ({robots}); available: "
            f"{', '.join(available_arms())}"
        )
    srdf = robots / entry.package / entry.srdf if entry.srdf else None
    return robots / entry.package / entry.urdf, srdf


# --------------------------------------------------------------------------------------
# the bus
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BusSpec:
    """The generated satellite body (see the module docstring for the defaults)."""

    size: float = BUS_SIZE
    mass: float = BUS_MASS
    panels: bool = True
    panel_density: float = PANEL_DENSITY

    def __post_init__(self) -> None:
        for name in ("size", "mass"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InvalidMount(f"bus {name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.panel_density) and self.panel_density >= 0):
            raise InvalidMount(f"panel density must be ≥ 0, got {self.panel_density!r}")

    @property
    def panel_size(self) -> tuple[float, float, float]:
        return (PANEL_WIDTH * self.size, PANEL_SPAN * self.size, PANEL_THICKNESS)

    @property
    def panel_mass(self) -> float:
        """[kg] each (0 without panels)."""
        if not self.panels:
            return 0.0
        x, y, _ = self.panel_size
        return self.panel_density * x * y

    @property
    def total_mass(self) -> float:
        """[kg] bus and both panels."""
        return self.mass + 2.0 * self.panel_mass


def _fmt(values: Iterable[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _box_inertia(mass: float, size: Sequence[float]) -> tuple[float, float, float]:
    x, y, z = size
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


def _add_inertial(link: ET.Element, mass: float, com: Sequence[float], diag: Sequence[float]):
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(mass)))
    ixx, iyy, izz = diag
    ET.SubElement(
        inertial, "inertia", ixx=repr(ixx), ixy="0", ixz="0", iyy=repr(iyy), iyz="0", izz=repr(izz)
    )


def _add_shape(link: ET.Element, tag: str, xyz, rpy, shape: str, material: str | None, **attrs):
    el = ET.SubElement(link, tag)
    ET.SubElement(el, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))
    geometry = ET.SubElement(el, "geometry")
    ET.SubElement(geometry, shape, **attrs)
    if material is not None:
        ET.SubElement(el, "material", name=material)


def bus_elements(bus: BusSpec) -> list[ET.Element]:
    """URDF ``<material>``, ``<link>`` and ``<joint>`` elements of the satellite body."""
    s = bus.size
    out: list[ET.Element] = []
    for name, rgba in (("bus_foil", "0.85 0.68 0.25 1"), ("bus_panel_blue", "0.08 0.12 0.35 1")):
        material = ET.Element("material", name=name)
        ET.SubElement(material, "color", rgba=rgba)
        out.append(material)
    link = ET.Element("link", name=BUS_LINK)
    for tag in ("visual", "collision"):
        material = "bus_foil" if tag == "visual" else None
        _add_shape(link, tag, (0, 0, 0), (0, 0, 0), "box", material, size=_fmt((s, s, s)))
    _add_inertial(link, bus.mass, (0, 0, 0), _box_inertia(bus.mass, (s, s, s)))
    out.append(link)
    if not bus.panels:
        return out
    size = bus.panel_size
    gap = PANEL_GAP * s
    for side, sign in (("left", 1.0), ("right", -1.0)):
        name = f"{BUS_LINK}_panel_{side}"
        link = ET.Element("link", name=name)
        centre = (0.0, sign * (gap + 0.5 * size[1]), 0.0)
        for tag in ("visual", "collision"):
            material = "bus_panel_blue" if tag == "visual" else None
            _add_shape(link, tag, centre, (0, 0, 0), "box", material, size=_fmt(size))
        yoke = (0.0, sign * 0.5 * gap, 0.0)
        _add_shape(
            link, "visual", yoke, (math.pi / 2, 0, 0), "cylinder", "bus_foil",
            radius=repr(YOKE_RADIUS), length=repr(gap),
        )  # fmt: skip
        _add_inertial(link, bus.panel_mass, centre, _box_inertia(bus.panel_mass, size))
        out.append(link)
        joint = ET.Element("joint", name=f"{name}_joint", type="fixed")
        ET.SubElement(joint, "parent", link=BUS_LINK)
        ET.SubElement(joint, "child", link=name)
        ET.SubElement(joint, "origin", xyz=_fmt((0.0, sign * 0.5 * s, 0.0)), rpy="0 0 0")
        out.append(joint)
    return out


def mounted_urdf(
    arm_root: ET.Element,
    bus: BusSpec,
    mount_point: Sequence[float],
    mount_rpy: Sequence[float],
    name: str,
) -> str:
    """URDF text of the arm (``<robot>`` element, unchanged) fixed on the bus."""
    robot = ET.Element("robot", name=name)
    robot.append(
        ET.Comment(
            f" generated by space_teleop.planner.robots: '{arm_root.get('name')}' on a "
            f"{bus.size} m, {bus.mass} kg satellite bus "
        )
    )
    bus_parts = bus_elements(bus)
    taken = {e.get("name") for e in arm_root if e.tag in ("link", "joint")}
    clash = sorted(taken & ({e.get("name") for e in bus_parts} | {MOUNT_JOINT}))
    if clash:
        raise InvalidMount(f"the arm already has links or joints named {clash}")
    for el in bus_parts:
        robot.append(el)
    joint = ET.SubElement(robot, "joint", name=MOUNT_JOINT, type="fixed")
    ET.SubElement(joint, "parent", link=BUS_LINK)
    ET.SubElement(joint, "child", link=root_link(arm_root))
    ET.SubElement(joint, "origin", xyz=_fmt(mount_point), rpy=_fmt(mount_rpy))
    materials = {e.get("name") for e in bus_parts if e.tag == "material"}
    for el in arm_root:
        if el.tag in ("link", "joint") or (
            el.tag == "material" and el.get("name") not in materials
        ):
            robot.append(el)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _write_cached(text: str, stem: str, out_dir: Path | None) -> Path:
    """Write ``text`` to ``<dir>/<stem>-<hash>.urdf`` once (atomic); return the path."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    folders = [out_dir] if out_dir is not None else [cache_dir() / "robots"]
    if out_dir is None:
        user = getattr(os, "getuid", lambda: 0)()
        folders.append(Path(tempfile.gettempdir()) / f"space-teleop-{user}" / "robots")
    error: OSError | None = None
    for folder in folders:
        path = Path(folder) / f"{stem}-{digest}.urdf"
        try:
            if path.is_file() and path.read_text() == text:
                return path
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{stem}-", suffix=".urdf")
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.replace(tmp, path)
            return path
        except OSError as exc:
            error = exc
    raise InvalidMount(f"cannot write the mounted robot's URDF: {error}")


def _relative_meshes_as_packages(root: ET.Element, urdf_dir: Path) -> bool:
    """Rewrite relative mesh paths as ``package://<urdf folder>/...`` (the file moves)."""
    changed = False
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename and "://" not in filename and not Path(filename).is_absolute():
            mesh.set("filename", f"package://{urdf_dir.name}/{filename}")
            changed = True
    return changed


def _vector(value: Sequence[float], what: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise InvalidMount(f"{what} must be 3 numbers, got {value!r}") from None
    if len(out) != 3 or not all(math.isfinite(v) for v in out):
        raise InvalidMount(f"{what} must be 3 finite numbers, got {value!r}")
    return out  # type: ignore[return-value]


def mount_arm(
    arm: str | Path = "panda",
    *,
    bus_size: float = BUS_SIZE,
    bus_mass: float = BUS_MASS,
    panels: bool = True,
    panel_density: float = PANEL_DENSITY,
    mount_point: Sequence[float] | None = None,
    mount_rpy: Sequence[float] = MOUNT_RPY,
    ee_frame: str | None = None,
    home: Mapping[str, float] | None = None,
    home_state: str | None = None,
    srdf: str | Path | None = None,
    lock: Iterable[str] | Mapping[str, float | None] | None = None,
    package_dirs: Iterable[str | Path] = (),
    out_dir: str | Path | None = None,
) -> RobotModel:
    """A free-floating robot: ``arm`` fixed on a generated satellite bus.

    ``arm`` is a catalogued name (:data:`ARMS`, see :func:`available_arms`) or the path
    of any URDF (then give ``ee_frame`` or an ``srdf`` with an ``<end_effector>``).
    ``ee_frame``, ``home`` (joint values, over the SRDF state), ``home_state``, ``srdf``
    and ``lock`` (joints fixed at their home value, default: the catalogue's gripper
    joints) override the catalogue. The arm's URDF is used unchanged apart from the
    locked joints; ``package_dirs`` as in :func:`.loader.from_urdf`.
    """
    bus = BusSpec(float(bus_size), float(bus_mass), bool(panels), float(panel_density))
    point = _vector((0.5 * bus.size, 0.0, 0.0) if mount_point is None else mount_point, "mount")
    rpy = _vector(mount_rpy, "mount_rpy")
    notices: list[str] = []
    if max(abs(c) for c in point) < 0.5 * bus.size - 1e-9:
        notices.append(f"mount point {point} is inside the bus (half size {0.5 * bus.size} m)")

    is_path = isinstance(arm, Path) or str(arm).endswith(".urdf") or os.sep in str(arm)
    if is_path:
        urdf_path, srdf_path, entry = Path(arm).expanduser().resolve(), None, ArmEntry("", "")
        stem = urdf_path.stem
    else:
        entry = ARMS.get(str(arm), ArmEntry("", ""))
        urdf_path, srdf_path = arm_files(str(arm))
        stem = str(arm)
    if srdf is not None:
        srdf_path = Path(srdf).expanduser().resolve()
    if home_state is None and srdf is None:
        home_state = entry.home_state
    overrides = (
        {**entry.home, **(home or {})} if home_state == entry.home_state else dict(home or {})
    )
    lock_spec = entry.lock if lock is None else lock

    root = parse_urdf(urdf_path)
    check_structure(root, urdf_path)
    srdf_info = read_srdf(srdf_path) if srdf_path is not None else None
    state = pick_state(srdf_info, home_state) if srdf_info is not None else None
    joint_els = {j.get("name", ""): j for j in root.findall("joint")}
    values = home_values(urdf_path, srdf_info, state, overrides, joint_els, notices)
    locked = lock_joints(root, joint_els, lock_spec, values, "auto", notices)

    pkg_dirs = [Path(d).expanduser().resolve() for d in package_dirs]
    if _relative_meshes_as_packages(root, urdf_path.parent):
        pkg_dirs.append(urdf_path.parent.parent)
    # The file moves to the cache: the arm's own folders keep resolving its package:// URIs.
    pkg_dirs.extend([urdf_path.parent, *urdf_path.parent.parents])
    text = mounted_urdf(root, bus, point, rpy, f"{stem}_on_bus")
    out = _write_cached(text, f"{stem}_on_bus", Path(out_dir) if out_dir is not None else None)

    robot = from_urdf(
        out,
        ee_frame if ee_frame is not None else entry.ee_frame,
        pkg_dirs,
        srdf=srdf_path,
        home_state=state,
        home={k: v for k, v in overrides.items() if k not in locked.values},
    )
    robot.notices = (*notices, *robot.notices)
    robot.locked_joints = tuple(locked.values.items())
    robot.mimic_joints = (*locked.mimics, *robot.mimic_joints)
    robot.spec = LoadSpec(
        "arm",
        tuple(
            (k, plain(v))
            for k, v in (
                ("arm", str(arm)),
                ("bus_size", bus.size),
                ("bus_mass", bus.mass),
                ("panels", bus.panels),
                ("panel_density", bus.panel_density),
                ("mount_point", point),
                ("mount_rpy", rpy),
                ("ee_frame", ee_frame),
                ("home", dict(home or {})),
                ("home_state", home_state),
                ("srdf", srdf),
                ("lock", None if lock is None else plain(lock)),
                ("package_dirs", tuple(Path(d) for d in package_dirs)),
                ("out_dir", out_dir),
            )
        ),
    )
    return robot


def bus_properties(bus: BusSpec) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass, com, inertia about the com)`` of the bus and panels in the bus frame."""
    s = bus.size
    parts = [(bus.mass, np.zeros(3), np.diag(_box_inertia(bus.mass, (s, s, s))))]
    if bus.panels:
        size = bus.panel_size
        for sign in (1.0, -1.0):
            centre = np.array([0.0, sign * (0.5 * s + PANEL_GAP * s + 0.5 * size[1]), 0.0])
            parts.append((bus.panel_mass, centre, np.diag(_box_inertia(bus.panel_mass, size))))
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i_c in parts:
        d = c - com
        inertia += i_c + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def load(spec: LoadSpec) -> RobotModel:
    """Build the robot a :class:`~.model.LoadSpec` describes (e.g. in a loop process)."""
    kwargs = dict(spec.args)
    if spec.loader == "urdf":
        return from_urdf(**kwargs)
    if spec.loader == "arm":
        return mount_arm(**kwargs)
    raise ValueError(f"unknown robot loader {spec.loader!r}")
