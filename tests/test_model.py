"""Loading robots: joint bookkeeping, mesh resolution, bad input, yourdfpy agreement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from conftest import DATA, SIX_DOF_URDF, random_theta

from space_teleop.planner import errors
from space_teleop.planner.model import from_urdf, resolve_mesh_path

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
