"""Generate the default space robot (URDF, STL meshes, home pose) from one parameter table.

The default robot is a free-floating satellite bus (link ``base``) with two solar panels
(``panel_left`` / ``panel_right`` on fixed joints) and a 7-DOF SRS arm
(``joint1`` ... ``joint7``, ``link1`` ... ``link7``; shoulder 3 / elbow 1 / wrist 3) on the
bus's +X face, ending in a small gripper link ``ee`` on the fixed joint ``ee_joint``.

All numbers below are our own illustrative choice (not taken from any paper or real
spacecraft). Every link's geometry is built as a watertight trimesh mesh in the link frame;
its mass, centre of mass and inertia tensor (about the centre of mass, link-frame axes) are
taken from trimesh with the stated density, so the URDF inertials are consistent with the
geometry by construction. Vertices are rounded to float32 before the mass properties are
computed, so the inertials match the binary STL files exactly.

Usage::

    python urdf/generate.py            # regenerate urdf/space_robot/ in place

or, from Python, ``generate(out_dir)`` writes the same files into ``out_dir``:
``space_robot.urdf``, ``meshes/<link>.stl``, ``home.json`` and ``params.json``.
The output is deterministic (byte-identical between runs on the same machine).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import trimesh

ROBOT_NAME = "space_robot"
DEFAULT_OUT_DIR = Path(__file__).resolve().parent / ROBOT_NAME

# --------------------------------------------------------------------------------------
# Parameter table (SI units: m, kg, kg/m^3, rad, rad/s, N m)
# --------------------------------------------------------------------------------------
DEG = math.pi / 180.0

#: Densities. The bus is a 1.6 m cube that is mostly empty (tanks, avionics, structure):
#: we use an *effective* density of 120 kg/m^3, giving ~492 kg. The solar panels are
#: 3 cm honeycomb sandwich panels with cells, 100 kg/m^3 effective (= 3 kg/m^2).
#: The arm links, panel yokes and gripper are solid aluminium, 2700 kg/m^3.
DENSITY: dict[str, float] = {
    "bus": 120.0,
    "panel": 100.0,
    "aluminium": 2700.0,
}

BUS = {"size": (1.6, 1.6, 1.6), "density": "bus"}

#: Solar panel wings on the +-Y faces: a thin box (X width, Y span, Z thickness) held by
#: a short aluminium yoke rod (along Y) between the bus side and the panel's inner edge.
PANEL = {
    "size": (1.2, 3.0, 0.03),
    "density": "panel",
    "yoke_length": 0.3,
    "yoke_radius": 0.025,
    "yoke_density": "aluminium",
}

#: Arm mount: joint1 sits on the bus's +X face, near the top edge; its axis (link1's
#: local +z) is the outward face normal (+X of the bus), so the zero pose is the arm
#: stretched straight out along +X.
ARM_MOUNT = {"xyz": (0.8, 0.0, 0.55), "rpy": (0.0, math.pi / 2.0, 0.0)}

#: Arm links: each link frame sits on its joint axis, the link extends along local +z
#: from 0 to ``length`` (a solid cylinder), and the next joint sits at (0, 0, length).
#: Shoulder (joint1-3) and wrist (joint5-7) axes intersect: an SRS layout.
ARM_LINKS: list[dict] = [
    {"name": "link1", "length": 0.20, "radius": 0.070, "material": "joint_accent"},
    {"name": "link2", "length": 0.20, "radius": 0.070, "material": "joint_accent"},
    {"name": "link3", "length": 1.20, "radius": 0.060, "material": "arm_white"},
    {"name": "link4", "length": 1.10, "radius": 0.055, "material": "arm_white"},
    {"name": "link5", "length": 0.15, "radius": 0.050, "material": "joint_accent"},
    {"name": "link6", "length": 0.15, "radius": 0.050, "material": "joint_accent"},
    {"name": "link7", "length": 0.10, "radius": 0.050, "material": "arm_grey"},
]
ARM_DENSITY = "aluminium"
CYLINDER_SECTIONS = 24

#: Arm joints: axis in the child link frame, limits [lower, upper] in rad, velocity
#: limit in rad/s (slow, space-arm like, but usable interactively), effort in N m.
ARM_JOINTS: list[dict] = [
    {"name": "joint1", "axis": (0, 0, 1), "lower": -170 * DEG, "upper": 170 * DEG,
     "velocity": 0.4, "effort": 200.0},
    {"name": "joint2", "axis": (0, 1, 0), "lower": -120 * DEG, "upper": 120 * DEG,
     "velocity": 0.4, "effort": 200.0},
    {"name": "joint3", "axis": (0, 0, 1), "lower": -170 * DEG, "upper": 170 * DEG,
     "velocity": 0.4, "effort": 150.0},
    {"name": "joint4", "axis": (0, 1, 0), "lower": -10 * DEG, "upper": 150 * DEG,
     "velocity": 0.4, "effort": 150.0},
    {"name": "joint5", "axis": (0, 0, 1), "lower": -170 * DEG, "upper": 170 * DEG,
     "velocity": 0.8, "effort": 50.0},
    {"name": "joint6", "axis": (0, 1, 0), "lower": -120 * DEG, "upper": 120 * DEG,
     "velocity": 0.8, "effort": 50.0},
    {"name": "joint7", "axis": (0, 0, 1), "lower": -175 * DEG, "upper": 175 * DEG,
     "velocity": 0.8, "effort": 50.0},
]  # fmt: skip

#: End effector: a small gripper (palm plate + two fingers) on a fixed joint at the tip
#: of link7; the ``ee`` frame is the flange centre, the gripper extends along its +z.
EE = {
    "name": "ee",
    "joint": "ee_joint",
    "palm": (0.12, 0.12, 0.03),
    "finger": (0.02, 0.04, 0.08),
    "finger_gap": 0.06,
    "density": "aluminium",
}

#: Home ("ready") configuration: shoulder pitched up 50 deg, elbow bent 110 deg, wrist
#: bent 80 deg back so the gripper points forward (+X); the rolls are 10 deg off zero so the
#: pose is not planar. All joints are well away from their limits and from the SRS
#: singularities (joint2 = 0, joint4 = 0, joint6 = 0). The gripper flange is ~1.95 m in
#: front of the +X face (at ~(2.75, 0.17, 0.66) in the bus frame); the 6x7 arm Jacobian
#: has condition number ~4.2 there.
HOME: dict[str, float] = {
    "joint1": 10 * DEG,
    "joint2": -50 * DEG,
    "joint3": 10 * DEG,
    "joint4": 110 * DEG,
    "joint5": 10 * DEG,
    "joint6": -80 * DEG,
    "joint7": 0.0,
}

#: Link colours (RGBA).
MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "bus_foil": (0.83, 0.66, 0.22, 1.0),
    "panel_blue": (0.08, 0.12, 0.35, 1.0),
    "arm_white": (0.92, 0.92, 0.92, 1.0),
    "arm_grey": (0.70, 0.70, 0.72, 1.0),
    "joint_accent": (0.25, 0.27, 0.30, 1.0),
    "ee_accent": (0.95, 0.45, 0.10, 1.0),
}

#: Allowed arm mass fraction (link1..link7 + ee over the whole robot).
ARM_MASS_FRACTION_RANGE = (0.10, 0.25)

ARM_LINK_NAMES = tuple(link["name"] for link in ARM_LINKS) + (EE["name"],)


# --------------------------------------------------------------------------------------
# Geometry and mass properties
# --------------------------------------------------------------------------------------
def fmt(value: float) -> str:
    """Format a float deterministically with 10 significant digits (no ``-0``)."""
    text = f"{float(value):.10g}"
    return "0" if text in ("-0", "0") else text


def fmt_vec(values: Sequence[float]) -> str:
    return " ".join(fmt(v) for v in values)


def round_float(value: float) -> float:
    return float(fmt(value))


def translation(xyz: Sequence[float]) -> np.ndarray:
    return trimesh.transformations.translation_matrix(np.asarray(xyz, dtype=float))


def box_mesh(size: Sequence[float], center: Sequence[float] = (0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """Axis-aligned box of extents ``size`` centred at ``center``."""
    return trimesh.creation.box(extents=np.asarray(size, float), transform=translation(center))


def cylinder_z(radius: float, z0: float, z1: float, sections: int = CYLINDER_SECTIONS):
    """Solid cylinder along the local z axis from ``z0`` to ``z1``."""
    return trimesh.creation.cylinder(
        radius=radius,
        height=z1 - z0,
        sections=sections,
        transform=translation((0.0, 0.0, 0.5 * (z0 + z1))),
    )


def cylinder_y(radius: float, y0: float, y1: float, sections: int = CYLINDER_SECTIONS):
    """Solid cylinder along the local y axis from ``y0`` to ``y1``."""
    rot = trimesh.transformations.rotation_matrix(-math.pi / 2.0, (1.0, 0.0, 0.0))
    transform = translation((0.0, 0.5 * (y0 + y1), 0.0)) @ rot
    return trimesh.creation.cylinder(
        radius=radius, height=abs(y1 - y0), sections=sections, transform=transform
    )


def finalize(parts: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Concatenate non-overlapping watertight parts and round vertices to float32.

    The rounding makes the mesh identical to what a binary STL stores, so inertials
    computed here match the exported file exactly.
    """
    mesh = trimesh.util.concatenate(list(parts)) if len(parts) > 1 else parts[0].copy()
    vertices = np.asarray(mesh.vertices, dtype=np.float32).astype(np.float64)
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.asarray(mesh.faces), process=True)
    if not mesh.is_watertight or mesh.volume <= 0.0:
        raise ValueError("link mesh must be watertight with positive volume")
    return mesh


@dataclass
class MassProps:
    mass: float
    com: np.ndarray
    inertia: np.ndarray  # 3x3 about the COM, link-frame axes


def mass_properties(parts: Sequence[tuple[trimesh.Trimesh, float]]) -> MassProps:
    """Combine the trimesh mass properties of non-overlapping (mesh, density) parts."""
    masses, coms, inertias = [], [], []
    for mesh, density in parts:
        mesh = mesh.copy()
        mesh.density = density
        masses.append(float(mesh.mass))
        coms.append(np.asarray(mesh.center_mass, float))
        inertias.append(np.asarray(mesh.moment_inertia, float))
    mass = float(sum(masses))
    com = sum(m * c for m, c in zip(masses, coms, strict=True)) / mass
    inertia = np.zeros((3, 3))
    for m, c, i_c in zip(masses, coms, inertias, strict=True):
        d = c - com
        inertia += i_c + m * (float(d @ d) * np.eye(3) - np.outer(d, d))  # parallel axis
    inertia = 0.5 * (inertia + inertia.T)
    # Snap round-off noise (e.g. 1e-20 products of inertia of symmetric parts) to zero.
    com[np.abs(com) < 1e-12] = 0.0
    inertia[np.abs(inertia) < 1e-12 * float(np.max(np.diag(inertia)))] = 0.0
    return MassProps(mass, com, inertia)


@dataclass
class LinkSpec:
    name: str
    material: str
    parts: list[tuple[trimesh.Trimesh, float]]  # (float32-rounded mesh, density)
    collision: list[tuple[str, dict]]  # (primitive tag, attributes incl. "origin")
    mesh: trimesh.Trimesh = field(init=False)
    props: MassProps = field(init=False)

    def __post_init__(self) -> None:
        self.mesh = finalize([m for m, _ in self.parts])
        self.props = mass_properties(self.parts)


@dataclass
class JointSpec:
    name: str
    type: str
    parent: str
    child: str
    xyz: Sequence[float]
    rpy: Sequence[float] = (0.0, 0.0, 0.0)
    axis: Sequence[float] | None = None
    limit: dict[str, float] | None = None


def build_links() -> list[LinkSpec]:
    rho = DENSITY
    links: list[LinkSpec] = []

    bx, by, bz = BUS["size"]
    links.append(
        LinkSpec(
            "base",
            "bus_foil",
            [(finalize([box_mesh(BUS["size"])]), rho[BUS["density"]])],
            [("box", {"size": BUS["size"], "origin": (0.0, 0.0, 0.0)})],
        )
    )

    # Panels: link frame on the bus side face (y = +-by/2), yoke then panel outward.
    px, py, pz = PANEL["size"]
    yoke_len, yoke_r = PANEL["yoke_length"], PANEL["yoke_radius"]
    for name, sign in (("panel_left", 1.0), ("panel_right", -1.0)):
        y_in, y_out = sorted((0.0, sign * yoke_len))
        yoke = finalize([cylinder_y(yoke_r, y_in, y_out)])
        panel_center = (0.0, sign * (yoke_len + 0.5 * py), 0.0)
        panel = finalize([box_mesh(PANEL["size"], panel_center)])
        links.append(
            LinkSpec(
                name,
                "panel_blue",
                [(panel, rho[PANEL["density"]]), (yoke, rho[PANEL["yoke_density"]])],
                [("box", {"size": PANEL["size"], "origin": panel_center})],
            )
        )

    for link in ARM_LINKS:
        length, radius = link["length"], link["radius"]
        links.append(
            LinkSpec(
                link["name"],
                link["material"],
                [(finalize([cylinder_z(radius, 0.0, length)]), rho[ARM_DENSITY])],
                [
                    (
                        "cylinder",
                        {"radius": radius, "length": length, "origin": (0, 0, 0.5 * length)},
                    )
                ],
            )
        )

    palm, finger, gap = EE["palm"], EE["finger"], EE["finger_gap"]
    finger_z = palm[2] + 0.5 * finger[2]
    finger_x = 0.5 * (gap + finger[0])
    ee_parts = [
        box_mesh(palm, (0.0, 0.0, 0.5 * palm[2])),
        box_mesh(finger, (finger_x, 0.0, finger_z)),
        box_mesh(finger, (-finger_x, 0.0, finger_z)),
    ]
    ee_height = palm[2] + finger[2]
    links.append(
        LinkSpec(
            EE["name"],
            "ee_accent",
            [(finalize([part]), rho[EE["density"]]) for part in ee_parts],
            [
                (
                    "box",
                    {
                        "size": (palm[0], palm[1], ee_height),
                        "origin": (0.0, 0.0, 0.5 * ee_height),
                    },
                )
            ],
        )
    )
    return links


def build_joints() -> list[JointSpec]:
    by = BUS["size"][1]
    joints = [
        JointSpec("panel_left_joint", "fixed", "base", "panel_left", (0.0, 0.5 * by, 0.0)),
        JointSpec("panel_right_joint", "fixed", "base", "panel_right", (0.0, -0.5 * by, 0.0)),
    ]
    parent, xyz, rpy = "base", ARM_MOUNT["xyz"], ARM_MOUNT["rpy"]
    for link, joint in zip(ARM_LINKS, ARM_JOINTS, strict=True):
        limit = {k: joint[k] for k in ("lower", "upper", "effort", "velocity")}
        joints.append(
            JointSpec(
                joint["name"], "revolute", parent, link["name"], xyz, rpy, joint["axis"], limit
            )
        )
        parent, xyz, rpy = link["name"], (0.0, 0.0, link["length"]), (0.0, 0.0, 0.0)
    joints.append(JointSpec(EE["joint"], "fixed", parent, EE["name"], xyz))
    return joints


# --------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------
def inertial_element(parent: ET.Element, props: MassProps) -> None:
    inertial = ET.SubElement(parent, "inertial")
    ET.SubElement(inertial, "origin", xyz=fmt_vec(props.com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=fmt(props.mass))
    i = props.inertia
    ET.SubElement(
        inertial,
        "inertia",
        ixx=fmt(i[0, 0]),
        ixy=fmt(i[0, 1]),
        ixz=fmt(i[0, 2]),
        iyy=fmt(i[1, 1]),
        iyz=fmt(i[1, 2]),
        izz=fmt(i[2, 2]),
    )


def urdf_tree(links: Sequence[LinkSpec], joints: Sequence[JointSpec]) -> ET.ElementTree:
    robot = ET.Element("robot", name=ROBOT_NAME)
    for name, rgba in MATERIALS.items():
        material = ET.SubElement(robot, "material", name=name)
        ET.SubElement(material, "color", rgba=fmt_vec(rgba))
    for link in links:
        el = ET.SubElement(robot, "link", name=link.name)
        inertial_element(el, link.props)
        visual = ET.SubElement(el, "visual")
        ET.SubElement(visual, "origin", xyz="0 0 0", rpy="0 0 0")
        geometry = ET.SubElement(visual, "geometry")
        ET.SubElement(geometry, "mesh", filename=f"meshes/{link.name}.stl")
        material = ET.SubElement(visual, "material", name=link.material)
        ET.SubElement(material, "color", rgba=fmt_vec(MATERIALS[link.material]))
        for tag, attrs in link.collision:
            collision = ET.SubElement(el, "collision")
            ET.SubElement(collision, "origin", xyz=fmt_vec(attrs["origin"]), rpy="0 0 0")
            geometry = ET.SubElement(collision, "geometry")
            ET.SubElement(
                geometry,
                tag,
                {
                    k: fmt_vec(v) if k == "size" else fmt(v)
                    for k, v in attrs.items()
                    if k != "origin"
                },
            )
    for joint in joints:
        el = ET.SubElement(robot, "joint", name=joint.name, type=joint.type)
        ET.SubElement(el, "parent", link=joint.parent)
        ET.SubElement(el, "child", link=joint.child)
        ET.SubElement(el, "origin", xyz=fmt_vec(joint.xyz), rpy=fmt_vec(joint.rpy))
        if joint.axis is not None:
            ET.SubElement(el, "axis", xyz=fmt_vec(joint.axis))
        if joint.limit is not None:
            ET.SubElement(el, "limit", {k: fmt(v) for k, v in joint.limit.items()})
    tree = ET.ElementTree(robot)
    ET.indent(tree, space="  ")
    return tree


def write_urdf(path: Path, tree: ET.ElementTree, comment: str) -> None:
    body = ET.tostring(tree.getroot(), encoding="unicode")
    text = f'<?xml version="1.0"?>\n<!-- {comment} -->\n{body}\n'
    path.write_text(text, encoding="utf-8")


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def rounded(obj):
    """Recursively round floats (10 significant digits) for deterministic JSON."""
    if isinstance(obj, float):
        return round_float(obj)
    if isinstance(obj, dict):
        return {k: rounded(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v) for v in obj]
    return obj


def params_table(links: Sequence[LinkSpec]) -> dict:
    masses = {link.name: link.props.mass for link in links}
    total = sum(masses.values())
    arm = sum(masses[name] for name in ARM_LINK_NAMES)
    base = next(link for link in links if link.name == "base")
    return rounded(
        {
            "robot": ROBOT_NAME,
            "units": "SI (m, kg, kg/m^3, rad, rad/s, N m)",
            "density": DENSITY,
            "bus": BUS,
            "panel": PANEL,
            "arm_mount": ARM_MOUNT,
            "arm_density": ARM_DENSITY,
            "arm_links": ARM_LINKS,
            "arm_joints": ARM_JOINTS,
            "cylinder_sections": CYLINDER_SECTIONS,
            "ee": EE,
            "home": HOME,
            "materials": MATERIALS,
            "arm_mass_fraction_range": ARM_MASS_FRACTION_RANGE,
            "derived": {
                "mass": masses,
                "total_mass": total,
                "arm_mass": arm,
                "arm_mass_fraction": arm / total,
                "bus_inertia": base.props.inertia.tolist(),
            },
        }
    )


def check(links: Sequence[LinkSpec]) -> None:
    """Sanity checks on the table: arm mass fraction, valid inertias, home inside limits."""
    masses = {link.name: link.props.mass for link in links}
    fraction = sum(masses[n] for n in ARM_LINK_NAMES) / sum(masses.values())
    lo, hi = ARM_MASS_FRACTION_RANGE
    assert lo <= fraction <= hi, f"arm mass fraction {fraction:.3f} outside [{lo}, {hi}]"
    for link in links:
        eig = np.linalg.eigvalsh(link.props.inertia)
        assert eig[0] > 0.0, f"{link.name}: inertia not positive definite"
        assert eig[0] + eig[1] >= eig[2] * (1 - 1e-9), f"{link.name}: triangle inequality"
    for joint in ARM_JOINTS:
        q = HOME[joint["name"]]
        assert joint["lower"] < q < joint["upper"], f"home {joint['name']} outside limits"


def generate(out_dir: Path) -> None:
    """Write ``space_robot.urdf``, ``meshes/*.stl``, ``home.json``, ``params.json``."""
    out_dir = Path(out_dir)
    mesh_dir = out_dir / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    links = build_links()
    joints = build_joints()
    check(links)
    for link in links:
        (mesh_dir / f"{link.name}.stl").write_bytes(trimesh.exchange.stl.export_stl(link.mesh))
    write_urdf(
        out_dir / f"{ROBOT_NAME}.urdf",
        urdf_tree(links, joints),
        "Generated by urdf/generate.py from its parameter table; do not edit by hand.",
    )
    write_json(out_dir / "home.json", rounded(HOME))
    write_json(out_dir / "params.json", params_table(links))


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    out_dir = Path(args[0]) if args else DEFAULT_OUT_DIR
    generate(out_dir)
    print(f"wrote {out_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
