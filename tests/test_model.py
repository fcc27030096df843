"""Loading robots: joint bookkeeping, mesh resolution, bad input, yourdfpy agreement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from conftest import DATA, SIX_DOF_URDF, random_theta

from space_teleop.planner import errors, from_urdf, robots
from space_teleop.planner.packages import resolve_mesh_path

INERTIAL = (
    '<inertial><mass value="{m}"/>'
    '<inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial>'
)


def _urdf(body: str, base_inertial: str = INERTIAL.format(m=10, i=1)) -> str:
    """A tiny robot: base + one revolute link + ``body`` (extra links / joints)."""
    return f"""<?xml version="1.0"?>
<robot name="tiny">
  <link name="base">{base_inertial}</link>
  <link name="arm">{INERTIAL.format(m=1, i=0.1)}</link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="0.5" effort="10"/>
  </joint>
  {body}
</robot>"""


def _mesh_link(filename: str) -> str:
    """An extra link with a visual mesh, fixed to ``arm``."""
    visual = f'<visual><geometry><mesh filename="{filename}"/></geometry></visual>'
    return (
        f'<link name="x">{visual}</link>'
        '<joint name="jx" type="fixed"><parent link="arm"/><child link="x"/></joint>'
    )


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return path


def test_default_robot(space_robot):
    assert space_robot.n == 7
    assert space_robot.nq == 14 and space_robot.nv == 13
    assert space_robot.ee_frame == "ee"
    assert np.all(space_robot.lower < space_robot.q_home_theta)
    assert np.all(space_robot.q_home_theta < space_robot.upper)
    assert not np.allclose(np.abs(space_robot.upper), np.pi)  # realistic, not all ±π


def test_six_dof_joint_kinds():
    robot = from_urdf(SIX_DOF_URDF, "tool", package_dirs=[DATA])
    kinds = [j.kind for j in robot.joints]
    assert robot.n == 6 and robot.nv == 12 and robot.nq == 14  # continuous: nq = 2
    assert "continuous" in kinds and "prismatic" in kinds
    cont = robot.joints[kinds.index("continuous")]
    assert not cont.bounded and np.isinf(cont.lower)


def test_theta_configuration_round_trip(robot):
    rng = np.random.default_rng(0)
    theta = random_theta(robot, rng)
    q = robot.configuration(theta, [1.0, 2.0, 3.0], [0.0, 0.0, np.sin(0.3), np.cos(0.3)])
    np.testing.assert_allclose(robot.theta(q), theta, atol=1e-14)
    np.testing.assert_allclose(q[:3], [1, 2, 3])
    assert pin.isNormalized(robot.model, q)


def test_yourdfpy_and_pinocchio_agree_on_link_poses(robot):
    """The two consumers of the one URDF place every link identically."""
    urdf = yourdfpy.URDF.load(
        str(robot.urdf_path),
        load_meshes=False,
        build_scene_graph=True,
        filename_handler=robot.resolve_mesh,
    )
    rng = np.random.default_rng(4)
    base_link = urdf.base_link
    links = [name for name in urdf.link_map if name != base_link]
    for _ in range(5):
        theta = random_theta(robot, rng)
        urdf.update_cfg({name: theta[i] for i, name in enumerate(robot.joint_names)})
        q = robot.configuration(theta)  # base at the world origin
        pin.framesForwardKinematics(robot.model, robot.data, q)
        for link in links:
            T_yourdfpy = urdf.get_transform(frame_to=link, frame_from=base_link)
            T_pin = robot.data.oMf[robot.model.getFrameId(link)].homogeneous
            np.testing.assert_allclose(T_pin, T_yourdfpy, atol=1e-12, err_msg=link)


def test_mesh_references_resolve_both_ways():
    urdf_dir = SIX_DOF_URDF.parent
    by_package = resolve_mesh_path("package://six_dof/meshes/l1.stl", urdf_dir)
    by_relative = resolve_mesh_path("meshes/l1.stl", urdf_dir)
    assert by_package == by_relative == (urdf_dir / "meshes" / "l1.stl").resolve()


# --- bad input: each gets a specific error whose message names the problem ----------


def test_missing_file(tmp_path):
    with pytest.raises(errors.RobotFileNotFound, match="not found"):
        from_urdf(tmp_path / "nope.urdf", "ee")


def test_malformed_xml(tmp_path):
    path = _write(tmp_path, "<robot><link name='a'></robot>")
    with pytest.raises(errors.MalformedURDF, match="malformed XML"):
        from_urdf(path, "arm")


def test_unknown_ee_frame_lists_the_frames(tmp_path):
    with pytest.raises(errors.UnknownFrame, match=r"'gripper'.*available.*'arm'"):
        from_urdf(_write(tmp_path, _urdf("")), "gripper")


def test_no_movable_joint(tmp_path):
    text = _urdf("").replace('type="revolute"', 'type="fixed"')
    with pytest.raises(errors.NoMovableJoint, match="no movable joint"):
        from_urdf(_write(tmp_path, text), "arm")


def test_missing_mesh(tmp_path):
    body = _mesh_link("meshes/gone.stl")
    with pytest.raises(errors.MeshNotFound, match="gone.stl"):
        from_urdf(_write(tmp_path, _urdf(body)), "arm")


@pytest.mark.parametrize("filename", ["../../etc/passwd", "/etc/passwd", "file:///etc/passwd"])
def test_mesh_outside_robot_folder_is_refused(tmp_path, filename):
    body = (
        f'<link name="x"><visual><geometry><mesh filename="{filename}"/></geometry></visual></link>'
    )
    body += '<joint name="jx" type="fixed"><parent link="arm"/><child link="x"/></joint>'
    with pytest.raises(errors.UnsafeMeshPath, match="outside|absolute"):
        from_urdf(_write(tmp_path, _urdf(body)), "arm")


@pytest.mark.parametrize(
    ("inertial", "message"),
    [
        (INERTIAL.format(m=0, i=1), "mass must be positive"),
        (INERTIAL.format(m=5, i=-1), "not positive definite"),
        (
            '<inertial><mass value="5"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" '
            'izz="5"/></inertial>',
            "triangle inequality",
        ),
        ('<inertial><mass value="5"/></inertial>', "needs both"),
    ],
)
def test_invalid_inertia(tmp_path, inertial, message):
    with pytest.raises(errors.InvalidInertia, match=message):
        from_urdf(_write(tmp_path, _urdf("", base_inertial=inertial)), "arm")


def test_kinematic_loop(tmp_path):
    body = '<joint name="j2" type="revolute"><parent link="arm"/><child link="base"/>'
    body += '<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
    with pytest.raises(errors.MalformedURDF, match="loop"):
        from_urdf(_write(tmp_path, _urdf(body)), "arm")


def test_errors_share_one_base_class():
    for name in ("RobotFileNotFound", "MalformedURDF", "UnknownFrame", "NoMovableJoint"):
        assert issubclass(getattr(errors, name), errors.SpaceTeleopError)


def test_base_without_inertial_is_refused(tmp_path):
    """A missing <inertial> on the base would silently drop its mass."""
    with pytest.raises(errors.InvalidInertia, match=r"base \(root link 'base'\) has no mass"):
        from_urdf(_write(tmp_path, _urdf("", base_inertial="")), "arm")


def test_joint_moving_no_mass_is_refused(tmp_path):
    text = _urdf("").replace(INERTIAL.format(m=1, i=0.1), "")  # the arm link loses its mass
    with pytest.raises(errors.InvalidInertia, match="joint 'j1' moves no mass"):
        from_urdf(_write(tmp_path, text), "arm")


def test_massless_helper_link_on_a_massive_chain_is_fine(tmp_path):
    body = '<link name="tip"/><joint name="jt" type="fixed"><parent link="arm"/>'
    body += '<child link="tip"/></joint>'
    assert from_urdf(_write(tmp_path, _urdf(body)), "tip").n == 1


@pytest.mark.parametrize("kind", ["directory", "fifo"])
def test_not_a_regular_file_is_refused(tmp_path, kind):
    """A FIFO would block read_text() forever; a directory fails oddly."""
    import os

    path = tmp_path / "robot.urdf"
    if kind == "directory":
        path.mkdir()
    else:
        os.mkfifo(path)
    with pytest.raises(errors.RobotFileNotFound, match="not a regular file"):
        from_urdf(path, "ee")


# --- real-URDF features: massless links, mimic and locked joints, SRDF, package lookup -


def _massless(name: str) -> str:
    return f'<link name="{name}">{INERTIAL.format(m=0, i=0)}</link>'


def test_zero_mass_link_is_merged_into_its_parent(tmp_path):
    """A flange/TCP frame with ``<mass value="0"/>`` and a zero inertia (stock Panda)."""
    body = _massless("flange") + (
        '<joint name="jf" type="fixed"><parent link="arm"/><child link="flange"/>'
        '<origin xyz="0 0 0.1"/></joint>'
    )
    robot = from_urdf(_write(tmp_path, _urdf(body)), "flange")
    assert robot.n == 1 and robot.total_mass == pytest.approx(11.0)
    assert robot.model.frames[robot.ee_frame_id].parentJoint == 2  # on the arm's body


def test_massless_link_on_a_moving_joint_with_a_massive_child_is_fine(tmp_path):
    """A massless intermediate link (e.g. between two joint axes) moves its child's mass."""
    body = _massless("mid") + f'<link name="tip">{INERTIAL.format(m=1, i=0.1)}</link>'
    body += '<joint name="j2" type="revolute"><parent link="arm"/><child link="mid"/>'
    body += '<axis xyz="0 1 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
    body += '<joint name="j3" type="revolute"><parent link="mid"/><child link="tip"/>'
    body += '<axis xyz="1 0 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
    assert from_urdf(_write(tmp_path, _urdf(body)), "tip").n == 3


def test_massless_moving_subtree_is_refused_by_joint_name(tmp_path):
    body = _massless("sensor")
    body += '<joint name="j2" type="revolute"><parent link="arm"/><child link="sensor"/>'
    body += '<axis xyz="0 1 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
    with pytest.raises(errors.InvalidInertia, match="joint 'j2' moves no mass"):
        from_urdf(_write(tmp_path, _urdf(body)), "arm")


def test_zero_mass_with_an_inertia_is_refused(tmp_path):
    body = f'<link name="x">{INERTIAL.format(m=0, i=0.1)}</link>'
    body += '<joint name="jx" type="fixed"><parent link="arm"/><child link="x"/></joint>'
    with pytest.raises(errors.InvalidInertia, match="link 'x': mass must be positive"):
        from_urdf(_write(tmp_path, _urdf(body)), "arm")


def _mimic_urdf(multiplier: float = 2.0, offset: float = 0.1) -> str:
    body = f'<link name="b">{INERTIAL.format(m=1, i=0.1)}</link>'
    body += f'<link name="c">{INERTIAL.format(m=1, i=0.1)}</link>'
    body += '<joint name="j2" type="revolute"><parent link="arm"/><child link="b"/>'
    body += '<origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>'
    body += '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
    body += '<joint name="j3" type="revolute"><parent link="b"/><child link="c"/>'
    body += '<origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>'
    body += '<limit lower="-3" upper="3" velocity="1" effort="1"/>'
    body += f'<mimic joint="j2" multiplier="{multiplier}" offset="{offset}"/></joint>'
    return _urdf(body)


def _assert_poses_match_yourdfpy(robot, path: Path, theta: np.ndarray) -> None:
    urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True)
    urdf.update_cfg({name: theta[i] for i, name in enumerate(robot.joint_names)})
    pin.framesForwardKinematics(robot.model, robot.data, robot.configuration(theta))
    for link in urdf.link_map:
        T = urdf.get_transform(frame_to=link, frame_from=urdf.base_link)
        T_pin = robot.data.oMf[robot.model.getFrameId(link)].homogeneous
        np.testing.assert_allclose(T_pin, T, atol=1e-12, err_msg=link)


def test_mimic_joint_is_followed(tmp_path):
    from space_teleop.planner.urdf_xml import pinocchio_follows_mimic

    assert pinocchio_follows_mimic()  # pin >= 3.4: the branch below is the one that runs
    path = _write(tmp_path, _mimic_urdf())
    robot = from_urdf(path, "c", mimic="auto")
    assert robot.joint_names == ["j1", "j2"] and robot.nv == 8
    (mimic,) = robot.mimic_joints
    assert (mimic.name, mimic.primary, mimic.multiplier, mimic.offset) == ("j3", "j2", 2.0, 0.1)
    assert mimic.followed and any("mimic='fix'" in n for n in robot.notices)
    _assert_poses_match_yourdfpy(robot, path, np.array([0.3, -0.4]))


def test_mimic_joint_fixed_on_request_with_a_notice(tmp_path):
    robot = from_urdf(_write(tmp_path, _mimic_urdf()), "c", mimic="fix", home={"j2": 0.5})
    (mimic,) = robot.mimic_joints
    assert not mimic.followed and mimic.fixed_value == pytest.approx(2.0 * 0.5 + 0.1)
    assert robot.joint_names == ["j1", "j2"]
    assert any("mimic joint 'j3'" in n and "fixed at 1.1" in n for n in robot.notices)
    # c hangs at j3 = 1.1 relative to b whatever j2 does
    follow = from_urdf(_write(tmp_path, _mimic_urdf()), "c", mimic="auto")
    for robot_ in (robot, follow):
        pin.framesForwardKinematics(robot_.model, robot_.data, robot_.configuration([0.0, 0.5]))
    np.testing.assert_allclose(
        robot.data.oMf[robot.ee_frame_id].homogeneous,
        follow.data.oMf[follow.ee_frame_id].homogeneous,
        atol=1e-12,
    )


def test_locked_joint_becomes_part_of_its_parent_body(tmp_path):
    path = _write(tmp_path, _mimic_urdf())
    free = from_urdf(path, "c", mimic="auto")
    locked = from_urdf(path, "c", lock={"j2": 0.3})
    assert from_urdf(path, "c", lock="j2").joint_names == ["j1"]  # a name, not letters
    assert locked.joint_names == ["j1"] and locked.locked_joints == (("j2", 0.3),)
    assert [m.followed for m in locked.mimic_joints] == [False]  # j3 locked with j2
    assert locked.total_mass == pytest.approx(free.total_mass)
    for robot_, theta in ((free, [0.2, 0.3]), (locked, [0.2])):
        pin.framesForwardKinematics(robot_.model, robot_.data, robot_.configuration(theta))
    np.testing.assert_allclose(
        locked.data.oMf[locked.ee_frame_id].homogeneous,
        free.data.oMf[free.ee_frame_id].homogeneous,
        atol=1e-12,
    )
    with pytest.raises(errors.UnknownJoint, match="cannot lock joint 'nope'"):
        from_urdf(path, "c", lock=["nope"])
    with pytest.raises(errors.InvalidHome, match="lock value 5.0 of joint 'j2'"):
        from_urdf(path, "c", lock={"j2": 5.0})


SRDF = """<?xml version="1.0"?>
<robot name="tiny">
  <group name="arm"><joint name="j1"/><joint name="j2"/></group>
  <group_state name="other" group="arm"><joint name="j1" value="-0.5"/></group_state>
  <group_state name="ready" group="arm">
    <joint name="j1" value="0.25"/><joint name="j2" value="{j2}"/><joint name="ghost" value="1"/>
  </group_state>
  <end_effector name="hand" parent_link="c" group="arm"/>
</robot>"""


def test_srdf_group_state_is_the_home_and_its_end_effector_the_ee_frame(tmp_path):
    path = _write(tmp_path, _mimic_urdf())
    srdf = tmp_path / "robot.srdf"
    srdf.write_text(SRDF.format(j2=0.75))
    robot = from_urdf(path, srdf=srdf)
    assert robot.ee_frame == "c" and robot.home_state == "ready"
    np.testing.assert_allclose(robot.q_home_theta, [0.25, 0.75])
    assert any("ghost" in n for n in robot.notices)
    other = from_urdf(path, srdf=srdf, home_state="other", home={"j2": -0.1})
    np.testing.assert_allclose(other.q_home_theta, [-0.5, -0.1])
    with pytest.raises(errors.UnknownGroupState, match=r"'nope'.*\['other', 'ready'\]"):
        from_urdf(path, srdf=srdf, home_state="nope")
    with pytest.raises(errors.UnknownGroupState, match="needs an SRDF"):
        from_urdf(path, "c", home_state="ready")


def test_srdf_value_outside_the_limits_is_clamped_with_a_notice(tmp_path):
    srdf = tmp_path / "robot.srdf"
    srdf.write_text(SRDF.format(j2=2.5))
    robot = from_urdf(_write(tmp_path, _mimic_urdf()), srdf=srdf)
    assert robot.q_home_theta[1] == 1.0
    assert any("joint 'j2'" in n and "clamped to 1" in n for n in robot.notices)


def test_bad_home_values_and_srdf_are_refused(tmp_path):
    path = _write(tmp_path, _mimic_urdf())
    with pytest.raises(errors.InvalidHome, match="joint 'j1' is outside"):
        from_urdf(path, "c", home={"j1": 2.0})
    with pytest.raises(errors.UnknownJoint, match="unknown joint 'j9'"):
        from_urdf(path, "c", home={"j9": 0.0})
    with pytest.raises(errors.RobotFileNotFound, match="SRDF file not found"):
        from_urdf(path, "c", srdf=tmp_path / "none.srdf")
    bad = tmp_path / "bad.srdf"
    bad.write_text("<robot><group_state></robot>")
    with pytest.raises(errors.MalformedSRDF, match="malformed XML"):
        from_urdf(path, "c", srdf=bad)
    with pytest.raises(errors.UnknownFrame, match="no end-effector frame given"):
        from_urdf(path)


def test_continuous_home_is_wrapped(tmp_path):
    text = _urdf("").replace('type="revolute"', 'type="continuous"')
    robot = from_urdf(_write(tmp_path, text), "arm", home={"j1": 4.0})
    assert robot.q_home_theta[0] == pytest.approx(4.0 - 2 * np.pi)
    assert robot.theta(robot.q_home())[0] == pytest.approx(4.0 - 2 * np.pi)


def _package_tree(tmp_path: Path) -> tuple[Path, Path]:
    """``pkgs/mypkg/meshes/m.stl`` and a URDF elsewhere that references it."""
    import trimesh

    mesh_dir = tmp_path / "pkgs" / "mypkg" / "meshes"
    mesh_dir.mkdir(parents=True)
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(mesh_dir / "m.stl")
    robot_dir = tmp_path / "elsewhere"
    robot_dir.mkdir()
    path = robot_dir / "robot.urdf"
    path.write_text(_urdf(_mesh_link("package://mypkg/meshes/m.stl")))
    return path, tmp_path / "pkgs"


@pytest.fixture
def no_package_env(monkeypatch):
    """No ROS variables and no installed share folder: only what a test sets."""
    from space_teleop.planner import packages as packages_module

    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.setattr(packages_module, "installed_share_dirs", lambda: ())
    return monkeypatch


def test_package_uris_through_package_dirs(tmp_path, no_package_env):
    path, pkgs = _package_tree(tmp_path)
    expected = (pkgs / "mypkg" / "meshes" / "m.stl").resolve()
    for dirs in ([pkgs], [pkgs / "mypkg"]):  # a folder of packages, or the package itself
        robot = from_urdf(path, "arm", package_dirs=dirs)
        assert robot.resolve_mesh("package://mypkg/meshes/m.stl") == str(expected)


@pytest.mark.parametrize("variable", ["ROS_PACKAGE_PATH", "ROS_PACKAGE_PATH=pkg", "AMENT"])
def test_package_uris_through_ros_variables(tmp_path, no_package_env, variable):
    path, pkgs = _package_tree(tmp_path)
    if variable == "AMENT":
        (tmp_path / "prefix" / "share").mkdir(parents=True)
        (tmp_path / "prefix" / "share" / "mypkg").symlink_to(pkgs / "mypkg")
        no_package_env.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'nothing'}:{tmp_path / 'prefix'}")
    else:
        entry = pkgs / "mypkg" if variable.endswith("pkg") else pkgs
        no_package_env.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'nothing'}:{entry}")
    robot = from_urdf(path, "arm")
    no_package_env.delenv("ROS_PACKAGE_PATH", raising=False)
    no_package_env.delenv("AMENT_PREFIX_PATH", raising=False)
    # the model keeps what the loader found, for the viewer's later look-ups
    assert Path(robot.resolve_mesh("package://mypkg/meshes/m.stl")).is_file()
    with pytest.raises(errors.MeshNotFound):
        from_urdf(path, "arm")


def test_unknown_package_names_the_ways_to_find_it(tmp_path, no_package_env):
    path, pkgs = _package_tree(tmp_path)
    no_package_env.setenv("ROS_PACKAGE_PATH", str(pkgs))
    with pytest.raises(errors.MeshNotFound, match=r"package 'mypkg' not found.*--package-dir"):
        from_urdf(path, "arm", search_packages=False)
    (tmp_path / "empty" / "mypkg").mkdir(parents=True)  # the package, without the mesh
    with pytest.raises(errors.MeshNotFound, match=r"not found in package 'mypkg'"):
        from_urdf(path, "arm", package_dirs=[tmp_path / "empty"], search_packages=False)


def test_symlinked_package_folder_is_followed_but_dotdot_is_not(tmp_path, no_package_env):
    path, pkgs = _package_tree(tmp_path)
    (tmp_path / "links").mkdir()
    (tmp_path / "links" / "mypkg").symlink_to(pkgs / "mypkg", target_is_directory=True)
    assert from_urdf(path, "arm", package_dirs=[tmp_path / "links"]).n == 1
    (pkgs / "other").mkdir()
    (pkgs / "other" / "m.stl").write_bytes((pkgs / "mypkg" / "meshes" / "m.stl").read_bytes())
    path.write_text(_urdf(_mesh_link("package://mypkg/../other/m.stl")))
    with pytest.raises(errors.UnsafeMeshPath, match="outside"):
        from_urdf(path, "arm", package_dirs=[pkgs])


def test_load_spec_rebuilds_the_same_robot(tmp_path):
    import pickle

    srdf = tmp_path / "robot.srdf"
    srdf.write_text(SRDF.format(j2=0.75))
    robot = from_urdf(_write(tmp_path, _mimic_urdf()), srdf=srdf, lock=["j1"])
    again = robots.load(pickle.loads(pickle.dumps(robot.spec)))
    assert again.joint_names == robot.joint_names == ["j2"]
    assert again.locked_joints == robot.locked_joints == (("j1", 0.25),)
    np.testing.assert_array_equal(again.q_home_theta, robot.q_home_theta)
    assert again.ee_frame == "c"
