"""Generate ``six_dof.urdf`` and its meshes: a second, small robot for generality tests.

Free-floating hub (``hub``, a box) carrying a 6-joint chain with every joint kind the code
must handle: ``yaw`` (continuous), ``lift`` (prismatic, limited), four limited revolute
joints, a FIXED joint (``bracket_joint``, with a rotation) in the middle of the chain and
the end-effector link ``tool`` on the fixed joint ``tool_joint``.

Visual meshes use both path styles: ``package://six_dof/meshes/<x>.stl`` (resolve with
``package_dirs=[tests/data]``) and relative ``meshes/<y>.stl``; the hub visual is a
primitive box. Collisions are primitives. Inertials come from the geometry (trimesh).
Standalone on purpose (does not share code with ``urdf/generate.py``).

Run ``python tests/data/six_dof/make.py`` to regenerate; output is deterministic.
"""

from __future__ import annotations

import math
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
ALU = 2700.0
HUB_DENSITY = 400.0
SECTIONS = 16
DEG = math.pi / 180.0

# name: (kind, dims, density, visual mesh path or None for a primitive visual, colour)
#   kind "box": dims = (sx, sy, sz), box centred at (0, 0, sz/2) (hub: centred at origin)
#   kind "cyl": dims = (radius, length), cylinder from z=0 to z=length
LINKS: dict[str, tuple] = {
    "hub": ("box", (0.5, 0.5, 0.4), HUB_DENSITY, None, (0.6, 0.6, 0.65, 1.0)),
    "l1": ("cyl", (0.05, 0.10), ALU, "package://six_dof/meshes/l1.stl", (0.2, 0.4, 0.8, 1.0)),
    "l2": ("box", (0.06, 0.06, 0.30), ALU, "meshes/l2.stl", (0.8, 0.8, 0.8, 1.0)),
    "l3": ("cyl", (0.035, 0.50), ALU, "meshes/l3.stl", (0.8, 0.8, 0.8, 1.0)),
    "l3b": ("box", (0.08, 0.08, 0.08), ALU, "meshes/l3b.stl", (0.3, 0.3, 0.3, 1.0)),
    "l4": ("cyl", (0.03, 0.40), ALU, "meshes/l4.stl", (0.8, 0.8, 0.8, 1.0)),
    "l5": ("cyl", (0.025, 0.10), ALU, "meshes/l5.stl", (0.3, 0.3, 0.3, 1.0)),
    "l6": ("cyl", (0.025, 0.06), ALU, "package://six_dof/meshes/l6.stl", (0.2, 0.4, 0.8, 1.0)),
    "tool": ("box", (0.05, 0.05, 0.08), ALU, "meshes/tool.stl", (0.9, 0.5, 0.1, 1.0)),
}

# (name, type, parent, child, xyz, rpy, axis, limit(lower, upper, effort, velocity) or None)
JOINTS: list[tuple] = [
    ("yaw", "continuous", "hub", "l1", (0, 0, 0.2), (0, 0, 0), (0, 0, 1), (None, None, 20, 1.0)),
    ("lift", "prismatic", "l1", "l2", (0, 0, 0.1), (0, 0, 0), (0, 0, 1), (0.0, 0.25, 100, 0.1)),
    ("shoulder", "revolute", "l2", "l3", (0, 0, 0.3), (0, 0, 0), (0, 1, 0),
     (-100 * DEG, 100 * DEG, 20, 1.0)),
    ("bracket_joint", "fixed", "l3", "l3b", (0, 0, 0.5), (0, 0, math.pi / 2), None, None),
    ("elbow", "revolute", "l3b", "l4", (0, 0, 0.08), (0, 0, 0), (1, 0, 0),
     (-135 * DEG, 135 * DEG, 10, 1.0)),
    ("wrist_pitch", "revolute", "l4", "l5", (0, 0, 0.4), (0, 0, 0), (0, 1, 0),
     (-90 * DEG, 90 * DEG, 5, 2.0)),
    ("wrist_roll", "revolute", "l5", "l6", (0, 0, 0.1), (0, 0, 0), (0, 0, 1),
     (-170 * DEG, 170 * DEG, 5, 2.0)),
    ("tool_joint", "fixed", "l6", "tool", (0, 0, 0.06), (0, 0, 0), None, None),
]  # fmt: skip


def fmt(value: float) -> str:
    text = f"{float(value):.10g}"
    return "0" if text in ("-0", "0") else text


def vec(values) -> str:
    return " ".join(fmt(v) for v in values)


def link_mesh(name: str) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Watertight mesh (float32-rounded vertices) and the primitive's centre (link frame)."""
    kind, dims, *_ = LINKS[name]
    if kind == "box":
        center = np.zeros(3) if name == "hub" else np.array([0.0, 0.0, dims[2] / 2])
        mesh = trimesh.creation.box(
            extents=dims, transform=trimesh.transformations.translation_matrix(center)
        )
    else:
        radius, length = dims
        center = np.array([0.0, 0.0, length / 2])
        mesh = trimesh.creation.cylinder(
            radius=radius,
            height=length,
            sections=SECTIONS,
            transform=trimesh.transformations.translation_matrix(center),
        )
    vertices = np.asarray(mesh.vertices, np.float32).astype(np.float64)
    mesh = trimesh.Trimesh(vertices=vertices, faces=mesh.faces, process=True)
    assert mesh.is_watertight
    return mesh, center


def main() -> None:
    (HERE / "meshes").mkdir(exist_ok=True)
    robot = ET.Element("robot", name="six_dof")
    material = ET.SubElement(robot, "material", name="hub_grey")
    ET.SubElement(material, "color", rgba=vec(LINKS["hub"][4]))
    for name, (kind, dims, density, visual_path, rgba) in LINKS.items():
        mesh, center = link_mesh(name)
        mesh.density = density
        inertia = np.asarray(mesh.moment_inertia)
        inertia[np.abs(inertia) < 1e-12 * inertia.max()] = 0.0
        com = np.asarray(mesh.center_mass)
        com[np.abs(com) < 1e-12] = 0.0
        el = ET.SubElement(robot, "link", name=name)
        inertial = ET.SubElement(el, "inertial")
        ET.SubElement(inertial, "origin", xyz=vec(com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=fmt(mesh.mass))
        ET.SubElement(
            inertial,
            "inertia",
            ixx=fmt(inertia[0, 0]),
            ixy=fmt(inertia[0, 1]),
            ixz=fmt(inertia[0, 2]),
            iyy=fmt(inertia[1, 1]),
            iyz=fmt(inertia[1, 2]),
            izz=fmt(inertia[2, 2]),
        )
        if kind == "box":
            primitive = ("box", {"size": vec(dims)})
        else:
            primitive = ("cylinder", {"radius": fmt(dims[0]), "length": fmt(dims[1])})
        visual = ET.SubElement(el, "visual")
        ET.SubElement(visual, "origin", xyz=vec(center) if visual_path is None else "0 0 0")
        geometry = ET.SubElement(visual, "geometry")
        if visual_path is None:
            ET.SubElement(geometry, *primitive)
            ET.SubElement(visual, "material", name="hub_grey")
        else:
            ET.SubElement(geometry, "mesh", filename=visual_path)
            (HERE / "meshes" / f"{name}.stl").write_bytes(trimesh.exchange.stl.export_stl(mesh))
            mat = ET.SubElement(visual, "material", name=f"{name}_colour")
            ET.SubElement(mat, "color", rgba=vec(rgba))
        collision = ET.SubElement(el, "collision")
        ET.SubElement(collision, "origin", xyz=vec(center), rpy="0 0 0")
        ET.SubElement(ET.SubElement(collision, "geometry"), *primitive)
    for name, jtype, parent, child, xyz, rpy, axis, limit in JOINTS:
        el = ET.SubElement(robot, "joint", name=name, type=jtype)
        ET.SubElement(el, "parent", link=parent)
        ET.SubElement(el, "child", link=child)
        ET.SubElement(el, "origin", xyz=vec(xyz), rpy=vec(rpy))
        if axis is not None:
            ET.SubElement(el, "axis", xyz=vec(axis))
        if limit is not None:
            lower, upper, effort, velocity = limit
            attrs = {"effort": fmt(effort), "velocity": fmt(velocity)}
            if lower is not None:
                attrs = {"lower": fmt(lower), "upper": fmt(upper), **attrs}
            ET.SubElement(el, "limit", attrs)
    tree = ET.ElementTree(robot)
    ET.indent(tree, space="  ")
    body = ET.tostring(robot, encoding="unicode")
    (HERE / "six_dof.urdf").write_text(
        f'<?xml version="1.0"?>\n<!-- Generated by tests/data/six_dof/make.py -->\n{body}\n',
        encoding="utf-8",
    )


if __name__ == "__main__":
    main()
