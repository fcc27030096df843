"""Tests for the generated default robot (urdf/) and the second test robot (tests/data/six_dof)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import trimesh
import yourdfpy

from space_teleop.urdf import (
    DEFAULT_EE_FRAME,
    DEFAULT_HOME_JSON,
    DEFAULT_PARAMS_JSON,
    DEFAULT_URDF,
    DEFAULT_URDF_DIR,
)
from space_teleop.urdf import generate as gen

REPO = Path(__file__).resolve().parents[1]
REGEN = "generated robot is out of date: run `python urdf/generate.py`"
ARM_LINKS = [f"link{i}" for i in range(1, 8)] + ["ee"]
ARM_JOINTS = [f"joint{i}" for i in range(1, 8)]
SIX_DOF_DIR = REPO / "tests" / "data" / "six_dof"
SIX_DOF_URDF = SIX_DOF_DIR / "six_dof.urdf"


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def _numbers(text: str) -> list[float] | None:
    try:
        return [float(t) for t in text.split()]
    except ValueError:
        return None


def _assert_xml_equal(a: ET.Element, b: ET.Element, where: str = "") -> None:
    where = f"{where}/{a.tag}[{a.get('name', '')}]"
    assert a.tag == b.tag, f"{where}: tag {a.tag} != {b.tag}; {REGEN}"
    assert set(a.attrib) == set(b.attrib), f"{where}: attributes differ; {REGEN}"
    for key, va in a.attrib.items():
        vb = b.attrib[key]
        na, nb = _numbers(va), _numbers(vb)
        if na is not None and nb is not None and na and len(na) == len(nb):
            assert np.allclose(na, nb, rtol=1e-9, atol=1e-12), (
                f"{where}@{key}: {va} != {vb}; {REGEN}"
            )
        else:
            assert va == vb, f"{where}@{key}: {va!r} != {vb!r}; {REGEN}"
    ca, cb = list(a), list(b)
    assert len(ca) == len(cb), f"{where}: {len(ca)} != {len(cb)} children; {REGEN}"
    for x, y in zip(ca, cb, strict=True):
        _assert_xml_equal(x, y, where)


def _assert_json_equal(a, b, where: str = "") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), f"{where}: keys differ; {REGEN}"
        for k in a:
            _assert_json_equal(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{where}: lists differ; {REGEN}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_json_equal(x, y, f"{where}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), f"{where}: {a} != {b}; {REGEN}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}; {REGEN}"


def _inertials(path: Path) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """link name -> (mass, com, 3x3 inertia) read from a URDF."""
    out = {}
    for link in ET.parse(path).getroot().iter("link"):
        inertial = link.find("inertial")
        assert inertial is not None, f"link {link.get('name')} has no inertial"
        com = np.array(_numbers(inertial.find("origin").get("xyz")))
        assert _numbers(inertial.find("origin").get("rpy", "0 0 0")) == [0, 0, 0]
        mass = float(inertial.find("mass").get("value"))
        i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        inertia = np.array(
            [
                [i["ixx"], i["ixy"], i["ixz"]],
                [i["ixy"], i["iyy"], i["iyz"]],
                [i["ixz"], i["iyz"], i["izz"]],
            ]
        )
        out[link.get("name")] = (mass, com, inertia)
    return out


def _assert_valid_inertia(name: str, mass: float, inertia: np.ndarray) -> None:
    assert mass > 0, name
    np.testing.assert_allclose(inertia, inertia.T, err_msg=name)
    eig = np.linalg.eigvalsh(inertia)
    assert eig[0] > 0, f"{name}: not positive definite: {eig}"
    assert eig[0] + eig[1] >= eig[2] * (1 - 1e-9), f"{name}: triangle inequality {eig}"


def _home_q(model: pin.Model) -> np.ndarray:
    home = json.loads(DEFAULT_HOME_JSON.read_text())
    q = pin.neutral(model)
    for name, value in home.items():
        q[model.idx_qs[model.getJointId(name)]] = value
    return q


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return pin.buildModelFromUrdf(str(DEFAULT_URDF), pin.JointModelFreeFlyer())


# --------------------------------------------------------------------------------------
# default robot
# --------------------------------------------------------------------------------------
def test_committed_files_match_generator(tmp_path: Path) -> None:
    gen.generate(tmp_path)
    assert (tmp_path / "space_robot.urdf").exists()
    assert DEFAULT_URDF.exists(), REGEN
    _assert_xml_equal(
        ET.parse(tmp_path / "space_robot.urdf").getroot(), ET.parse(DEFAULT_URDF).getroot()
    )
    fresh = sorted(p.name for p in (tmp_path / "meshes").glob("*.stl"))
    committed = sorted(p.name for p in (DEFAULT_URDF_DIR / "meshes").glob("*.stl"))
    assert fresh == committed, REGEN
    total_bytes = 0
    for name in fresh:
        a = trimesh.load(tmp_path / "meshes" / name, force="mesh")
        b = trimesh.load(DEFAULT_URDF_DIR / "meshes" / name, force="mesh")
        assert a.vertices.shape == b.vertices.shape and a.faces.shape == b.faces.shape, (
            f"{name}: {REGEN}"
        )
        assert np.allclose(a.vertices, b.vertices, rtol=0, atol=1e-9), f"{name}: {REGEN}"
        assert np.array_equal(a.faces, b.faces), f"{name}: {REGEN}"
        assert b.is_watertight, name
        total_bytes += (DEFAULT_URDF_DIR / "meshes" / name).stat().st_size
    assert total_bytes < 1_000_000
    for name in ("home.json", "params.json"):
        _assert_json_equal(
            json.loads((tmp_path / name).read_text()),
            json.loads((DEFAULT_URDF_DIR / name).read_text()),
            name,
        )


def test_generator_is_deterministic(tmp_path: Path) -> None:
    gen.generate(tmp_path / "a")
    gen.generate(tmp_path / "b")
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*.*"))
    assert files
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def test_arm_mass_fraction() -> None:
    inertials = _inertials(DEFAULT_URDF)
    assert set(ARM_LINKS) | {"base", "panel_left", "panel_right"} == set(inertials)
    total = sum(m for m, _, _ in inertials.values())
    arm = sum(inertials[name][0] for name in ARM_LINKS)
    assert 0.10 <= arm / total <= 0.25, (arm, total)
    assert 450 <= inertials["base"][0] <= 550
    params = json.loads(DEFAULT_PARAMS_JSON.read_text())
    assert math.isclose(params["derived"]["total_mass"], total, rel_tol=1e-8)


def test_inertias_valid_and_match_trimesh() -> None:
    params = json.loads(DEFAULT_PARAMS_JSON.read_text())
    for name, (mass, _com, inertia) in _inertials(DEFAULT_URDF).items():
        _assert_valid_inertia(name, mass, inertia)
        assert math.isclose(mass, params["derived"]["mass"][name], rel_tol=1e-8)

    # Independent recomputation from the generator's geometry.
    links = {link.name: link for link in gen.build_links()}
    for name, (mass, com, inertia) in _inertials(DEFAULT_URDF).items():
        parts = links[name].parts
        for mesh, _ in parts:
            assert mesh.is_watertight
        masses, coms, inertias = [], [], []
        for mesh, density in parts:
            m = mesh.copy()
            m.density = density
            masses.append(m.mass)
            coms.append(m.center_mass)
            inertias.append(m.moment_inertia)
        m_tot = sum(masses)
        c_tot = sum(mi * ci for mi, ci in zip(masses, coms, strict=True)) / m_tot
        i_tot = sum(
            ii
            + mi * (np.dot(ci - c_tot, ci - c_tot) * np.eye(3) - np.outer(ci - c_tot, ci - c_tot))
            for mi, ci, ii in zip(masses, coms, inertias, strict=True)
        )
        assert math.isclose(mass, m_tot, rel_tol=1e-8), name
        np.testing.assert_allclose(com, c_tot, rtol=1e-8, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(inertia, i_tot, rtol=1e-8, atol=1e-9 * i_tot.max(), err_msg=name)

    # Single-part links: the committed STL alone reproduces the inertial (float32 vertices).
    for name in ("base", "link3"):
        mesh = trimesh.load(DEFAULT_URDF_DIR / "meshes" / f"{name}.stl", force="mesh")
        mesh.density = links[name].parts[0][1]
        mass, com, inertia = _inertials(DEFAULT_URDF)[name]
        assert math.isclose(mesh.mass, mass, rel_tol=1e-8)
        np.testing.assert_allclose(mesh.moment_inertia, inertia, rtol=1e-8, atol=1e-9)


def test_trimesh_moment_inertia_is_about_com() -> None:
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    box.density = 10.0
    box.apply_translation((5.0, -1.0, 2.0))
    m = box.mass
    np.testing.assert_allclose(
        np.diag(box.moment_inertia), [m * (4 + 9) / 12, m * (1 + 9) / 12, m * (1 + 4) / 12]
    )
    np.testing.assert_allclose(box.center_mass, (5.0, -1.0, 2.0))


def test_pinocchio_loads(model: pin.Model) -> None:
    assert model.nq == 14 and model.nv == 13
    assert model.existFrame(DEFAULT_EE_FRAME)
    assert model.existFrame("panel_left") and model.existFrame("panel_right")
    lower, upper = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    assert np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))
    assert not (np.allclose(lower, -math.pi) and np.allclose(upper, math.pi))
    assert len(set(np.round(upper - lower, 6))) > 2  # a mix of ranges, not all +-pi
    assert np.all(model.velocityLimit[6:] > 0) and np.all(model.velocityLimit[6:] <= 1.0)
    for gtype in (pin.GeometryType.COLLISION, pin.GeometryType.VISUAL):
        geom = pin.buildGeomFromUrdf(
            model, str(DEFAULT_URDF), gtype, package_dirs=[str(DEFAULT_URDF_DIR)]
        )
        assert geom.ngeoms == 11
        if gtype == pin.GeometryType.VISUAL:
            for obj in geom.geometryObjects:
                assert Path(obj.meshPath).exists(), obj.meshPath
    collision = pin.buildGeomFromUrdf(
        model, str(DEFAULT_URDF), pin.GeometryType.COLLISION, package_dirs=[str(DEFAULT_URDF_DIR)]
    )
    kinds = {
        obj.name.rsplit("_", 1)[0]: type(obj.geometry).__name__ for obj in collision.geometryObjects
    }
    assert kinds["base"] == "Box" and kinds["link3"] == "Cylinder", kinds


def test_yourdfpy_loads() -> None:
    robot = yourdfpy.URDF.load(str(DEFAULT_URDF))
    assert len(robot.actuated_joint_names) == 7
    names = set(robot.scene.geometry.keys())
    for link in ["base", "panel_left", "panel_right", *ARM_LINKS]:
        assert f"{link}.stl" in names, names


def test_home_inside_limits(model: pin.Model) -> None:
    home = json.loads(DEFAULT_HOME_JSON.read_text())
    assert set(home) == set(ARM_JOINTS)
    q = _home_q(model)
    margin = 5 * math.pi / 180
    assert np.all(q[7:] > model.lowerPositionLimit[7:] + margin)
    assert np.all(q[7:] < model.upperPositionLimit[7:] - margin)
    # away from the SRS singularities and in front of the bus's +X face
    for name in ("joint2", "joint4", "joint6"):
        assert abs(home[name]) > 20 * math.pi / 180, name
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    fid = model.getFrameId(DEFAULT_EE_FRAME)
    p = data.oMf[fid].translation
    assert p[0] > 0.8 + 0.5, p
    jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:, 6:]
    sv = np.linalg.svd(jac, compute_uv=False)
    assert sv[-1] > 0.2 and sv[0] / sv[-1] < 10, sv


def test_reach_tilts_base(model: pin.Model) -> None:
    data = model.createData()
    q = _home_q(model)
    a_g = pin.computeCentroidalMap(model, data, q)
    dtheta = np.zeros(model.nv - 6)
    dtheta[1] = 0.3  # joint2, rad/s, for 1 s
    v_base = -np.linalg.solve(a_g[:, :6], a_g[:, 6:] @ dtheta)
    assert np.allclose(a_g @ np.concatenate([v_base, dtheta]), 0, atol=1e-9)
    tilt = np.linalg.norm(v_base[3:]) * 1.0
    assert tilt > 0.035, tilt


# --------------------------------------------------------------------------------------
# second robot
# --------------------------------------------------------------------------------------
def test_six_dof_robot_loads() -> None:
    model = pin.buildModelFromUrdf(str(SIX_DOF_URDF), pin.JointModelFreeFlyer())
    assert (model.nq, model.nv) == (14, 12)
    assert model.existFrame("tool") and model.existFrame("l3b")
    shortnames = {model.names[i]: model.joints[i].shortname() for i in range(1, model.njoints)}
    assert shortnames["yaw"].startswith("JointModelRUB")  # continuous: unbounded, nq=2
    assert shortnames["lift"].startswith("JointModelP")
    lift = model.idx_qs[model.getJointId("lift")]
    assert model.lowerPositionLimit[lift] == 0 and model.upperPositionLimit[lift] == 0.25
    text = SIX_DOF_URDF.read_text()
    assert "package://six_dof/meshes/" in text and 'filename="meshes/' in text
    dirs = [str(SIX_DOF_DIR.parent), str(SIX_DOF_DIR)]
    visual = pin.buildGeomFromUrdf(
        model, str(SIX_DOF_URDF), pin.GeometryType.VISUAL, package_dirs=dirs
    )
    meshes = [o.meshPath for o in visual.geometryObjects if o.meshPath.endswith(".stl")]
    assert len(meshes) == 8 and all(Path(m).exists() for m in meshes)
    collision = pin.buildGeomFromUrdf(
        model, str(SIX_DOF_URDF), pin.GeometryType.COLLISION, package_dirs=dirs
    )
    assert all(not o.meshPath.endswith(".stl") for o in collision.geometryObjects)
    for name, (mass, _, inertia) in _inertials(SIX_DOF_URDF).items():
        _assert_valid_inertia(name, mass, inertia)
    robot = yourdfpy.URDF.load(str(SIX_DOF_URDF))
    assert {"l1.stl", "l6.stl", "tool.stl"} <= set(robot.scene.geometry.keys())
