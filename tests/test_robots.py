"""Real arms from example-robot-data: the stock URDFs load unchanged, and mount on a bus.

These tests need the ``example-robot-data`` package (in the ``test`` extra); without it
they fail (``RobotDescriptionNotInstalled``), they are not skipped.
"""

from __future__ import annotations

import hashlib
import pickle
import shutil
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import test_model
import yourdfpy
from conftest import SmoothMotion, random_theta

from space_teleop.planner import Planner, Simulator, errors, from_urdf
from space_teleop.planner.errors import UnsupportedJoint
from space_teleop.planner.kinematics import centroidal_momentum, momentum_scale
from space_teleop.planner.packages import installed_share_dirs
from space_teleop.planner.robots import (
    ARMS,
    BUS_LINK,
    BusSpec,
    available_arms,
    bus_properties,
    load,
    mount_arm,
    robot_data_dir,
)

DT = 1e-3
no_package_env = test_model.no_package_env  # fixture: no ROS variables, no share folders
PANDA_MASS = 17.451901  # [kg] sum of the stock panda.urdf's link masses
UR5_MASS = 20.9939


@pytest.fixture(scope="module")
def robots_dir() -> Path:
    return robot_data_dir()


@pytest.fixture(scope="module")
def panda_urdf(robots_dir) -> Path:
    return robots_dir / "panda_description" / "urdf" / "panda.urdf"


@pytest.fixture(scope="module")
def panda_srdf(robots_dir) -> Path:
    return robots_dir / "panda_description" / "srdf" / "panda.srdf"


@pytest.fixture(scope="module")
def share_dir(robots_dir) -> Path:
    """The folder holding the ``example-robot-data`` package (its package:// parent)."""
    return robots_dir.parent.parent


@pytest.fixture(scope="module", autouse=True)
def _private_cache(tmp_path_factory):
    """Mounted URDFs and proxy fits go to this module's own cache folder."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("SPACE_TELEOP_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="module")
def mounted_panda():
    return mount_arm("panda")


@pytest.fixture(scope="module")
def mounted_ur5():
    return mount_arm("ur5")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _copy_stock(path: Path, tmp_path: Path) -> Path:
    """The stock file, byte for byte, outside the package tree (no ancestor lookup)."""
    out = tmp_path / "robot" / path.name
    out.parent.mkdir()
    shutil.copyfile(path, out)
    assert _sha(out) == _sha(path)
    return out


# --- what the package ships -----------------------------------------------------------


def test_example_robot_data_ships_the_catalogued_arms(robots_dir):
    arms = available_arms()
    assert {"panda", "ur5", "ur3", "ur10", "xarm7", "kinova", "z1"} <= set(arms), arms
    assert "iiwa" not in arms  # example-robot-data 6 has no KUKA
    assert robots_dir.parent.name == "example-robot-data"
    assert robots_dir.parent.parent in installed_share_dirs()


def test_unknown_arm_lists_the_available_ones():
    with pytest.raises(errors.UnknownArm, match=r"no arm 'iiwa'.*available: kinova, panda"):
        mount_arm("iiwa")


def test_missing_package_is_a_clear_error(no_package_env):
    with pytest.raises(errors.RobotDescriptionNotInstalled, match=r"space-teleop\[robots\]"):
        mount_arm("panda")


# --- the stock Panda, unchanged ---------------------------------------------------------


def test_stock_panda_loads_unchanged(panda_urdf):
    before = _sha(panda_urdf)
    start = time.perf_counter()
    robot = from_urdf(panda_urdf, "panda_hand_tcp")
    elapsed = time.perf_counter() - start
    assert _sha(panda_urdf) == before
    # 7 arm joints + finger 1; finger 2 mimics finger 1: fixed by default, with a notice
    assert robot.n == 8 and robot.nv == 14 and robot.nq == 15
    assert [m.name for m in robot.mimic_joints if not m.followed] == ["panda_finger_joint2"]
    followed = from_urdf(panda_urdf, "panda_hand_tcp", mimic="auto")
    assert [m.name for m in followed.mimic_joints if m.followed] == ["panda_finger_joint2"]
    assert robot.total_mass == pytest.approx(PANDA_MASS, abs=1e-9)
    assert robot.model.existFrame("panda_link8")  # massless, merged into link7's body
    meshes = [
        o.meshPath for o in robot.collision_model.geometryObjects if o.meshPath.endswith("stl")
    ]
    assert len(meshes) == 9 and all(Path(m).is_file() for m in meshes)
    assert elapsed < 2.0, elapsed  # ~20 ms measured


def test_stock_panda_with_package_dirs(panda_urdf, share_dir, tmp_path, no_package_env):
    copy = _copy_stock(panda_urdf, tmp_path)
    robot = from_urdf(copy, "panda_hand_tcp", package_dirs=[share_dir])
    for obj in robot.collision_model.geometryObjects:
        if obj.meshPath.endswith(".stl"):
            assert Path(obj.meshPath).is_relative_to(share_dir.resolve())


def test_stock_panda_through_the_installed_share_folder(panda_urdf, tmp_path, monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    robot = from_urdf(_copy_stock(panda_urdf, tmp_path), "panda_hand_tcp")
    assert robot.n == 8 and robot.search_dirs  # found via <site-packages>/cmeel.prefix/share


@pytest.mark.parametrize("how", ["ROS_PACKAGE_PATH", "ROS_PACKAGE_PATH=package", "AMENT"])
def test_stock_panda_through_ros_variables(panda_urdf, share_dir, tmp_path, no_package_env, how):
    if how == "AMENT":
        no_package_env.setenv("AMENT_PREFIX_PATH", str(share_dir.parent))
    elif how.endswith("package"):
        no_package_env.setenv("ROS_PACKAGE_PATH", str(share_dir / "example-robot-data"))
    else:
        no_package_env.setenv("ROS_PACKAGE_PATH", f"/nonexistent:{share_dir}")
    assert from_urdf(_copy_stock(panda_urdf, tmp_path), "panda_hand_tcp").n == 8


def test_package_dir_without_the_description_is_mesh_not_found(
    panda_urdf, tmp_path, no_package_env
):
    empty = tmp_path / "workspace" / "src"
    empty.mkdir(parents=True)
    with pytest.raises(errors.MeshNotFound, match=r"package 'example-robot-data' not found"):
        from_urdf(_copy_stock(panda_urdf, tmp_path), "panda_hand_tcp", package_dirs=[empty])
    # the package folder exists there but without this robot's meshes
    (empty / "example-robot-data" / "robots").mkdir(parents=True)
    with pytest.raises(errors.MeshNotFound, match=r"link0.dae' not found in package"):
        from_urdf(_copy_stock(panda_urdf, tmp_path / "workspace"), "panda_hand_tcp", [empty])


def test_stock_panda_home_and_end_effector_from_its_srdf(panda_urdf, panda_srdf):
    robot = from_urdf(panda_urdf, srdf=panda_srdf)
    assert robot.ee_frame == "panda_hand_tcp" and robot.home_state == "default"
    srdf = {
        j.get("name"): float(j.get("value"))
        for j in ET.parse(panda_srdf).iter("joint")
        if j.get("value")
    }
    for name, value in zip(robot.joint_names, robot.q_home_theta, strict=True):
        if name in srdf and name.startswith("panda_joint"):
            assert value == srdf[name], name
    assert np.all(robot.lower <= robot.q_home_theta) and np.all(robot.q_home_theta <= robot.upper)
    assert robot.notices == tuple(n for n in robot.notices if "mimic" in n)


def test_stock_ur5_loads_unchanged(robots_dir):
    """Root link 'world' without inertial, zero-mass 'base', 'ee_link' and 'tool0'."""
    robot = from_urdf(robots_dir / "ur_description/urdf/ur5_robot.urdf", "tool0")
    assert robot.n == 6 and robot.total_mass == pytest.approx(UR5_MASS, abs=1e-9)
    assert not robot.mimic_joints and not robot.notices


def _worst_pose_error(robot, rng) -> float:
    urdf = yourdfpy.URDF.load(
        str(robot.urdf_path),
        load_meshes=False,
        build_scene_graph=True,
        filename_handler=robot.resolve_mesh,
    )
    assert sorted(urdf.actuated_joint_names) == sorted(robot.joint_names)
    worst = 0.0
    for _ in range(5):
        theta = random_theta(robot, rng)
        urdf.update_cfg({name: theta[i] for i, name in enumerate(robot.joint_names)})
        pin.framesForwardKinematics(robot.model, robot.data, robot.configuration(theta))
        for link in urdf.link_map:
            T = urdf.get_transform(frame_to=link, frame_from=urdf.base_link)
            T_pin = robot.data.oMf[robot.model.getFrameId(link)].homogeneous
            worst = max(worst, float(np.abs(T - T_pin).max()))
    return worst


@pytest.mark.parametrize("which", ["stock panda", "mounted panda", "mounted ur5"])
def test_yourdfpy_and_pinocchio_agree(which, panda_urdf, mounted_panda, mounted_ur5):
    robot = {
        "stock panda": lambda: from_urdf(panda_urdf, "panda_hand_tcp", mimic="auto"),
        "mounted panda": lambda: mounted_panda,
        "mounted ur5": lambda: mounted_ur5,
    }[which]()
    assert _worst_pose_error(robot, np.random.default_rng(7)) < 1e-12


# --- momentum ---------------------------------------------------------------------------


def _momentum_residual(robot, sim: Simulator, seconds: float = 2.0, seed: int = 3) -> float:
    """Worst ‖A_G v − h0‖ over ``seconds`` of random smooth joint motion, relative."""
    rng = np.random.default_rng(seed)
    motion = SmoothMotion(robot, rng, fraction=0.5)
    q = robot.q_home()
    worst, scale = 0.0, 0.0
    for k in range(round(seconds / DT)):
        dtheta = motion(k * DT)
        v = sim.velocity(q, dtheta)
        worst = max(worst, float(np.linalg.norm(centroidal_momentum(robot, q, v) - sim.h0)))
        scale = max(scale, momentum_scale(robot, q, dtheta))
        q = sim.step(q, dtheta, DT, k * DT)
    assert scale > 0.1, scale  # the arm really moved
    return worst / scale


@pytest.mark.parametrize("arm", ["panda", "ur5"])
def test_mounted_arm_conserves_momentum(arm, mounted_panda, mounted_ur5):
    robot = mounted_panda if arm == "panda" else mounted_ur5
    assert _momentum_residual(robot, Simulator(robot)) < 1e-9


def test_stock_panda_conserves_momentum(panda_urdf):
    """Mimic finger followed: pinocchio's simulator path; mimic fixed: the compiled one."""
    followed = from_urdf(panda_urdf, "panda_hand_tcp", mimic="auto")
    assert _momentum_residual(followed, Simulator(followed, compiled=False)) < 1e-9
    fixed = from_urdf(panda_urdf, "panda_hand_tcp")
    assert _momentum_residual(fixed, Simulator(fixed)) < 1e-9


def test_followed_mimic_joints_are_refused_by_the_planner(panda_urdf):
    """The planner's kinematics have no mimic joints: a model that follows one is refused
    by name (rather than simulated wrong), and the default load fixes them."""
    followed = from_urdf(panda_urdf, "panda_hand_tcp", mimic="auto")
    with pytest.raises(UnsupportedJoint, match="mimic joints .*panda_finger_joint2"):
        Planner(followed)
    with pytest.raises(UnsupportedJoint, match="mimic='fix'"):
        Simulator(followed)
    fixed = from_urdf(panda_urdf, "panda_hand_tcp")
    assert any("mimic" in notice for notice in fixed.notices)
    Planner(fixed)


# --- mounting ---------------------------------------------------------------------------


def test_mounted_panda_mass_com_and_inertia(mounted_panda, panda_urdf):
    """Against an independent sum: the stock arm (fixed base, its own pinocchio model)
    moved by the mount transform, plus the analytic bus and panels."""
    robot = mounted_panda
    bus = BusSpec()
    assert bus.panel_mass == pytest.approx(3.0 * 1.125 * 2.8125)
    assert robot.total_mass == pytest.approx(bus.mass + 2 * bus.panel_mass + PANDA_MASS, abs=1e-9)

    arm = pin.buildModelFromUrdf(str(panda_urdf))  # fixed base, fingers as plain joints
    arm_data = arm.createData()
    q_arm = pin.neutral(arm)
    for name, value in zip(robot.joint_names, robot.q_home_theta, strict=True):
        q_arm[arm.idx_qs[arm.getJointId(name)]] = value
    for finger in ("panda_finger_joint1", "panda_finger_joint2"):
        q_arm[arm.idx_qs[arm.getJointId(finger)]] = dict(robot.locked_joints)["panda_finger_joint1"]
    pin.forwardKinematics(arm, arm_data, q_arm)
    arm_inertia = pin.Inertia.Zero()
    for j in range(arm.njoints):
        arm_inertia += arm_data.oMi[j].act(arm.inertias[j])
    assert arm_inertia.mass == pytest.approx(PANDA_MASS)
    mount = pin.SE3(pin.rpy.rpyToMatrix(0.0, np.pi / 2, 0.0), np.array([0.75, 0.0, 0.0]))
    mass, com, inertia = bus_properties(bus)
    expected = pin.Inertia(mass, com, inertia) + mount.act(arm_inertia)

    q = robot.q_home()
    data = robot.data
    pin.ccrba(robot.model, data, q, np.zeros(robot.nv))
    c = pin.centerOfMass(robot.model, data, q)
    np.testing.assert_allclose(c, expected.lever, atol=1e-12)
    np.testing.assert_allclose(data.Ig.inertia, expected.inertia, rtol=1e-10, atol=1e-10)
    # sensible: the arm moves the CoM a few cm toward its face, the bus dominates
    assert 0.0 < c[0] < 0.05 and abs(c[1]) < 1e-3 and abs(c[2]) < 0.02
    eig = np.linalg.eigvalsh(data.Ig.inertia)
    assert eig.min() > bus.mass * bus.size**2 / 6 * 0.99


def test_mounted_panda_description(mounted_panda, panda_urdf, panda_srdf):
    robot = mounted_panda
    assert robot.ee_frame == "panda_hand_tcp" and robot.home_state == "default"
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert robot.locked_joints == (("panda_finger_joint1", 0.001),)
    srdf = {
        j.get("name"): float(j.get("value"))
        for j in ET.parse(panda_srdf).iter("joint")
        if j.get("value")
    }
    np.testing.assert_array_equal(robot.q_home_theta, [srdf[n] for n in robot.joint_names])
    assert np.all(robot.lower < robot.q_home_theta) and np.all(robot.q_home_theta < robot.upper)
    assert robot.model.frames[robot.model.getFrameId(BUS_LINK)].parentJoint == 1  # the base
    assert not robot.notices, robot.notices

    # the arm's links are the stock ones, element for element
    def canonical(element: ET.Element) -> str:  # indentation aside
        return ET.canonicalize(ET.tostring(element), strip_text=True)

    stock = {e.get("name"): canonical(e) for e in ET.parse(panda_urdf).getroot().iter("link")}
    mounted = {e.get("name"): canonical(e) for e in ET.parse(robot.urdf_path).iter("link")}
    for name, text in stock.items():
        assert mounted[name] == text, name
    assert set(mounted) == set(stock) | {"bus", "bus_panel_left", "bus_panel_right"}


def test_mounting_options_and_errors(tmp_path):
    robot = mount_arm(
        "ur5",
        bus_size=2.0,
        bus_mass=800.0,
        panels=False,
        mount_point=(0.0, 0.0, 1.0),
        mount_rpy=(0.0, 0.0, 0.0),
        home={"elbow_joint": 1.0},
        out_dir=tmp_path,
    )
    assert robot.total_mass == pytest.approx(800.0 + UR5_MASS)
    assert robot.urdf_path.parent == tmp_path.resolve()
    assert robot.q_home_theta[robot.joint_names.index("elbow_joint")] == 1.0
    assert robot.q_home_theta[robot.joint_names.index("wrist_2_joint")] == pytest.approx(-np.pi / 2)
    pin.framesForwardKinematics(robot.model, robot.data, robot.q_home())
    assert robot.data.oMf[robot.ee_frame_id].translation[2] > 1.0  # on top of the bus
    inside = mount_arm("ur5", mount_point=(0.1, 0.0, 0.0), out_dir=tmp_path)
    assert any("inside the bus" in n for n in inside.notices)
    for kwargs, match in (
        ({"bus_size": 0.0}, "bus size must be a positive"),
        ({"bus_mass": float("nan")}, "bus mass"),
        ({"mount_point": (0, 0)}, "mount must be 3"),
        ({"home": {"elbow_joint": 9.0}}, "outside"),
        ({"lock": ["nope"]}, "cannot lock joint 'nope'"),
    ):
        with pytest.raises(errors.RobotModelError, match=match):
            mount_arm("ur5", out_dir=tmp_path, **kwargs)


def test_any_urdf_can_be_mounted(robots_dir, tmp_path):
    path = robots_dir / "ur_description" / "urdf" / "ur5_robot.urdf"
    robot = mount_arm(path, ee_frame="tool0", out_dir=tmp_path)
    assert robot.n == 6 and robot.q_home_theta.tolist() == [0.0] * 6  # zero, no catalogue
    with pytest.raises(errors.UnknownFrame, match="no end-effector frame given"):
        mount_arm(path, out_dir=tmp_path)


def test_every_catalogued_arm_mounts_with_a_usable_home():
    """Home inside the limits and away from singularities (σ_min of the arm Jacobian)."""
    for name in available_arms():
        robot = mount_arm(name)
        assert robot.n == 6 or robot.n == 7, name
        inside = (robot.lower <= robot.q_home_theta) & (robot.q_home_theta <= robot.upper)
        assert np.all(inside), name
        q = robot.q_home()
        pin.computeJointJacobians(robot.model, robot.data, q)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        J = pin.getFrameJacobian(
            robot.model, robot.data, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        sigma = np.linalg.svd(J[:, 6:], compute_uv=False)
        assert sigma[-1] > 0.1, (name, sigma)
        ee = robot.data.oMf[robot.ee_frame_id].translation
        assert ee[0] > 0.75 + 0.1, (name, ee)  # in front of the +X face
        assert robot.ee_frame == (ARMS[name].ee_frame or robot.ee_frame)


def test_mounted_spec_rebuilds_the_same_robot(mounted_panda):
    again = load(pickle.loads(pickle.dumps(mounted_panda.spec)))
    assert again.urdf_path == mounted_panda.urdf_path  # same cached file
    assert again.joint_names == mounted_panda.joint_names
    np.testing.assert_array_equal(again.q_home_theta, mounted_panda.q_home_theta)
    assert again.total_mass == mounted_panda.total_mass


def test_planner_runs_on_the_mounted_panda(mounted_panda):
    """The step's measured kinematics equal pinocchio's on the mounted Panda (meshes,
    boxes), and a 7 cm reach converges with the attitude held."""
    robot = mounted_panda
    q = robot.q_home()
    planner = Planner(robot)
    targets = planner.default_targets(q)
    planner.measure(q, targets)
    data = robot.model.createData()
    A_ref = pin.computeCentroidalMap(robot.model, data, q)
    np.testing.assert_allclose(planner.arrays["A_G"], A_ref, atol=1e-12 * np.abs(A_ref).max())
    targets.p_world_ee = targets.p_world_ee + np.array([0.0, 0.05, 0.05])
    sim = Simulator(robot)
    for _ in range(3000):
        result = planner.step(q, targets, DT)
        # the Panda reacts weakly on a 400 kg bus: σ_min(J_b) < ε, the primary is damped
        # and tracks with a tiny lag instead of exactly: the attitude error stays < 1e-6 rad
        assert np.linalg.norm(result.attitude_error) < 1e-6
        q = sim.step(q, result.dtheta, DT)
    assert np.linalg.norm(result.ee_position_error) < 1e-3
