"""A scenario fitted to a robot: its own home, its reach, its committed singular path.

The built-in scenarios are written for any robot:

- lengths (``line.to``, ``circle.radius``, ``wander.amplitude``) are in metres for an arm
  of ``reference_reach`` [m] and are scaled by ``reach / reference_reach``, where
  ``reach`` is the robot's own arm reach (:func:`planner.tables.arm_reach`: the sum of
  the segment lengths from the first arm joint to the end effector at home; 3.1 m for
  the default robot, 1.09 m for the mounted Panda); the obstacle's centre and radius
  are world values and are not scaled;
- base angles (``base_rotation.angle_deg``) are for a robot whose base turns
  ``reference_base_coupling`` rad per rad of joint motion at most (σ₁ of ``J_b`` at
  home, 0.306 for the default robot, 0.028 for the mounted Panda: a 17 kg arm on a
  419 kg bus) and are scaled by the robot's own σ₁(J_b) / reference, so that they ask
  for the same joint motion;
- positions are relative to the end effector's initial position, joint ranges may be
  relative to the home (``range_from_home_deg``, for every bounded joint with
  ``"joint": "*"``), clipped to the URDF limits;
- what belongs to one robot is named by that robot's key (:func:`robot_key`): a
  ``"robots": {key: {...}}`` entry replaces ``initial_joints_deg`` / ``joint_ranges``
  on that robot only, a scenario with ``"robot": key`` runs on that robot only (any
  other is a :class:`ScenarioError`, exit status 2), and ``singular_path`` uses the
  robot's own committed path (:func:`singular_path_for`), written by
  ``space-teleop find-singularity``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from space_teleop.planner.model import RobotModel
from space_teleop.planner.singularity import SingularPath, load, measures, singular_path
from space_teleop.planner.tables import arm_reach
from space_teleop.urdf import DEFAULT_URDF_DIR

from .format import ALL_JOINTS, JointRangeChange, Scenario, ScenarioError, Segment

#: Committed algorithmic-singularity paths of robots other than the default one.
SINGULAR_PATH_DIR = DEFAULT_URDF_DIR.parent / "singular_paths"
DEFAULT_ROBOT_KEY = "space_robot"
#: σ₃(J_g P) / σ₃(J_g) at the committed configuration must stay below this on the robot
#: it is used on (else the path was found for a differently built robot).
SINGULAR_RATIO_TOL = 1e-6


def robot_key(robot: RobotModel) -> str:
    """The robot's name in scenario files: the arm's name for ``--arm`` (its URDF's stem
    for a path), else the URDF's stem (``space_robot`` for the default robot)."""
    spec = robot.spec
    if spec is not None and spec.loader == "arm":
        arm = str(dict(spec.args)["arm"])
        return Path(arm).stem if arm.endswith(".urdf") else arm
    return robot.urdf_path.stem


def singular_path_file(robot: RobotModel) -> Path:
    """Where the robot's committed singular path lives (it may not exist yet)."""
    key = robot_key(robot)
    if key == DEFAULT_ROBOT_KEY:
        return DEFAULT_URDF_DIR / "algorithmic_singularity.json"
    return SINGULAR_PATH_DIR / f"{key}.json"


def singular_path_for(robot: RobotModel, path: Path | None = None) -> SingularPath:
    """The committed target line into ``robot``'s algorithmic singularity, checked: the
    file exists, names the robot's joints, and its configuration is singular on this
    robot (σ₃(J_g P)/σ₃(J_g) < :data:`SINGULAR_RATIO_TOL`) with the start inside the limits.
    """
    key = robot_key(robot)
    path = singular_path_file(robot) if path is None else path
    hint = "run `space-teleop find-singularity` with this robot's options to find one"
    if not path.is_file():
        raise ScenarioError(
            f"robot '{key}' has no committed algorithmic-singularity path ({path}): {hint}"
        )
    data = load(path)
    names = data.get("joint_names", robot.joint_names if key == DEFAULT_ROBOT_KEY else None)
    if list(names or ()) != robot.joint_names:
        raise ScenarioError(
            f"the singular path {path.name} is for joints {names}, not robot '{key}''s "
            f"{robot.joint_names}: {hint}"
        )
    theta = np.radians(np.asarray(data["theta_deg"], dtype=float))
    m = measures(robot, theta)
    ratio = float(m.sigma_J_gP[2] / m.sigma_J_g[-1])
    if not ratio < SINGULAR_RATIO_TOL:
        raise ScenarioError(
            f"the committed singular path {path.name} is not singular on this robot "
            f"(σ₃(J_g P)/σ₃(J_g) = {ratio:.2e}; built with another bus or mounting?): {hint}"
        )
    result = singular_path(robot, data)
    start = result.theta_start
    if np.any(start < robot.lower) or np.any(start > robot.upper):
        raise ScenarioError(f"the singular path {path.name} starts outside the joint limits")
    return result


#: ``"near_body"``: the start's smallest link–body distance, as a fraction of the buffer
#: beyond ``clearance_min`` (inside the buffer: the clearance rows are active).
NEAR_BODY_FRACTION = 0.45
_NEAR_BODY: dict[tuple, np.ndarray] = {}  # by URDF file (a mounted one's name is its hash)


def near_body_theta(robot: RobotModel) -> np.ndarray:
    """(n,) the home with one joint turned (the smallest turn relative to its range) so
    that the arm's nearest link capsule is ``clearance_min + NEAR_BODY_FRACTION ·
    clearance_buffer`` (default settings) from the satellite body: a start inside the
    clearance buffer for any robot (checked with the exact distances). Deterministic
    (a 2° scan per joint and direction, then bisection), cached per robot.
    """
    key = (str(robot.urdf_path), robot.ee_frame, tuple(robot.q_home_theta.tolist()))
    cached = _NEAR_BODY.get(key)
    if cached is not None:
        return cached.copy()
    from space_teleop.planner.planner import Planner
    from space_teleop.planner.step import measure
    from space_teleop.planner.types import PlannerSettings

    s = PlannerSettings()
    goal = s.clearance_min + NEAR_BODY_FRACTION * s.clearance_buffer
    planner = Planner(robot)
    body = np.flatnonzero(planner.pairs.pair_joints[:, 1] == 1)  # arm link – base body
    if body.size == 0:
        raise ScenarioError(f"robot '{robot_key(robot)}' has no link–body clearance pair")
    home = robot.q_home_theta
    lo = np.where(np.isfinite(robot.lower), robot.lower, home - np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, home + np.pi)
    span = np.maximum(hi - lo, 1e-9)
    targets = planner.default_targets(robot.q_home())
    targets.obstacle_center = np.array([1e3, 0.0, 0.0])  # out of the way

    center = np.ascontiguousarray(targets.obstacle_center)

    def bound(theta: np.ndarray) -> float:
        """The broad phase's lower bound (capsules; no exact query: fast)."""
        q = robot.configuration(theta)
        measure(planner.tables, planner.work, q, center, 0.1, -1.0, True)
        return float(planner.arrays["distance"][body].min())

    def exact(theta: np.ndarray) -> float:
        planner.measure(robot.configuration(theta), targets)
        return float(planner.arrays["distance"][body].min())

    def near(theta: np.ndarray) -> bool:
        return bound(theta) <= goal and exact(theta) <= goal

    # One joint turned from the home, the smallest turn (relative to its range) that
    # brings a link to the goal distance (capsules first, exact where they may be near);
    # then bisection on that turn.
    best: tuple[float, int, float] | None = None
    steps = np.radians(np.arange(2.0, 182.0, 2.0))
    for j in range(robot.n):
        for sign in (1.0, -1.0):
            theta = home.copy()
            previous = 0.0
            for step in steps:
                theta[j] = home[j] + sign * step
                if not lo[j] <= theta[j] <= hi[j]:
                    break
                if near(theta):
                    if best is None or step / span[j] < best[0] / span[best[1]]:
                        best = (step, j, sign * previous)
                    break
                previous = step
    if best is None:
        raise ScenarioError(f"robot '{robot_key(robot)}': no single joint brings the arm near "
                            "its body")  # fmt: skip
    step, j, outside = best
    a, b = outside, math.copysign(step, outside if outside != 0.0 else 1.0)
    if outside == 0.0:  # the first step already reached it: search its sign again
        theta = home.copy()
        theta[j] = home[j] + step
        b = step if near(theta) else -step
    theta = home.copy()
    for _ in range(40):  # a: outside the goal distance, b: inside
        theta[j] = home[j] + 0.5 * (a + b)
        if near(theta):
            b = 0.5 * (a + b)
        else:
            a = 0.5 * (a + b)
    theta[j] = home[j] + b
    d = exact(theta)
    if not (s.clearance_min < d < s.clearance_min + s.clearance_buffer):
        raise ScenarioError(
            f"robot '{robot_key(robot)}': no start near the body found (nearest link "
            f"{d:.3f} m from it)"
        )
    _NEAR_BODY[key] = theta
    return theta.copy()


def base_coupling(robot: RobotModel) -> float:
    """σ₁(J_b) at the robot's home [rad of base rotation per rad of joint motion]."""
    from space_teleop.planner.singularity import measures

    return float(measures(robot, robot.q_home_theta).sigma_J_b[0])


def _scaled(segment: Segment, scale: float, angle_scale: float) -> Segment:
    p = dict(segment.params)
    if segment.kind == "line" and scale != 1.0:
        p["to"] = scale * p["to"]
    elif segment.kind == "circle" and scale != 1.0:
        p["radius"] = scale * p["radius"]
    elif segment.kind == "wander" and scale != 1.0:
        p["amp"] = scale * p["amp"]
    elif segment.kind == "base_rotation" and angle_scale != 1.0:
        p["angle"] = angle_scale * p["angle"]
    else:
        return segment
    return dataclasses.replace(segment, params=p)


def _absolute_ranges(
    changes: tuple[JointRangeChange, ...], robot: RobotModel, source: str
) -> tuple[JointRangeChange, ...]:
    """``"*"`` expanded to every bounded joint; ranges relative to home made absolute
    (clipped to the URDF limits)."""
    home = robot.q_home_theta
    out: list[JointRangeChange] = []
    for i, change in enumerate(changes):
        if change.joint == ALL_JOINTS:
            joints = [j.name for j in robot.joints if j.bounded]
        else:
            joints = [change.joint]
        for name in joints:
            if not change.from_home:
                out.append(dataclasses.replace(change, joint=name))
                continue
            if name not in robot.joint_names:
                raise ScenarioError(
                    f"scenario '{source}': joint_ranges[{i}].joint: unknown joint '{name}' "
                    f"(robot joints: {', '.join(robot.joint_names)})"
                )
            j = robot.joint_names.index(name)
            assert change.range_rad is not None
            lo = max(float(robot.lower[j]), home[j] + change.range_rad[0])
            hi = min(float(robot.upper[j]), home[j] + change.range_rad[1])
            out.append(JointRangeChange(change.t, name, (lo, hi)))
    return tuple(out)


def fit_to_robot(scenario: Scenario, robot: RobotModel) -> Scenario:
    """``scenario`` as it runs on ``robot`` (see the module docstring); the scenario itself
    when nothing changes. Raises :class:`ScenarioError` for a scenario of another robot."""
    key = robot_key(robot)
    if scenario.robot is not None and scenario.robot != key:
        raise ScenarioError(
            f"scenario '{scenario.source}' is written for robot '{scenario.robot}', not "
            f"'{key}' (its joint values, ranges or paths belong to that robot)"
        )
    changes: dict[str, object] = {}
    if key in scenario.variants:
        init, ranges = scenario.variants[key]
        if init is not None:
            changes["initial_joints_deg"] = init
        if ranges is not None:
            changes["joint_ranges"] = ranges
    ranges = changes.get("joint_ranges", scenario.joint_ranges)
    assert isinstance(ranges, tuple)
    if any(ch.joint == ALL_JOINTS or ch.from_home for ch in ranges):
        changes["joint_ranges"] = _absolute_ranges(ranges, robot, scenario.source)
    scale = angle_scale = 1.0
    if scenario.reference_reach is not None:
        scale = arm_reach(robot) / scenario.reference_reach
    if scenario.reference_base_coupling is not None:
        angle_scale = base_coupling(robot) / scenario.reference_base_coupling
    if not all(math.isfinite(x) and x > 0 for x in (scale, angle_scale)):
        raise ScenarioError(f"robot '{key}': its reach or base coupling is not usable")
    if scale != 1.0 or angle_scale != 1.0:
        changes["segments"] = tuple(_scaled(s, scale, angle_scale) for s in scenario.segments)
    references = (scenario.reference_reach, scenario.reference_base_coupling)
    if not changes and not scenario.variants and references == (None, None):
        return scenario
    # The fitted scenario is final: no variants left, bound to this robot.
    return dataclasses.replace(
        scenario, **changes, variants={}, robot=key, reference_reach=None,
        reference_base_coupling=None,
    )  # fmt: skip


def initial_theta(scenario: Scenario, robot: RobotModel) -> np.ndarray:
    """The scenario's initial joint angles [rad] on ``robot`` (validated against it)."""
    fitted = fit_to_robot(scenario, robot)
    if fitted is not scenario:
        return initial_theta(fitted, robot)
    init = scenario.initial_joints_deg
    if init is None:
        return robot.theta(robot.q_home())
    if init == "singular_path":
        return singular_path_for(robot).theta_start.copy()
    if init == "near_body":
        return near_body_theta(robot)
    theta = np.radians(np.asarray(init, dtype=float))
    where = f"scenario '{scenario.source}': initial_joints_deg"
    if theta.shape != (robot.n,):
        raise ScenarioError(f"{where}: {theta.size} angles for a robot with {robot.n} joints")
    outside = (theta < robot.lower - 1e-9) | (theta > robot.upper + 1e-9)
    if np.any(outside):
        i = int(np.flatnonzero(outside)[0])
        raise ScenarioError(
            f"{where}[{i}]: {init[i]}° is outside {robot.joint_names[i]}'s limits "
            f"[{np.degrees(robot.lower[i]):.1f}, {np.degrees(robot.upper[i]):.1f}]°"
        )
    return theta


def check_robot(scenario: Scenario, robot: RobotModel) -> None:
    """Raise :class:`ScenarioError` if ``scenario`` does not fit ``robot``: written
    for another robot, joints it lacks, ranges outside its limits, no singular path."""
    fitted = fit_to_robot(scenario, robot)
    if fitted is not scenario:
        check_robot(fitted, robot)
        return
    initial_theta(scenario, robot)
    for i, change in enumerate(scenario.joint_ranges):
        where = f"scenario '{scenario.source}': joint_ranges[{i}]"
        if change.joint not in robot.joint_names:
            raise ScenarioError(
                f"{where}.joint: unknown joint "
                f"'{change.joint}' (robot joints: {', '.join(robot.joint_names)})"
            )
        j = robot.joint_names.index(change.joint)
        if change.range_rad is not None:
            lo, hi = change.range_rad
            if lo < robot.lower[j] - 1e-9 or hi > robot.upper[j] + 1e-9:
                raise ScenarioError(
                    f"{where}.range_deg: [{np.degrees(lo):g}, {np.degrees(hi):g}]° is outside "
                    f"{change.joint}'s URDF limits [{np.degrees(robot.lower[j]):.1f}, "
                    f"{np.degrees(robot.upper[j]):.1f}]°"
                )
    if any(s.kind == "singular_path" for s in scenario.segments):
        singular_path_for(robot)  # this robot's committed path, or a clear error
