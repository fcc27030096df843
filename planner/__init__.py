"""The planner: pure maths on numpy and pinocchio, no viser, no threads.

The public API::

    from space_teleop.planner import Planner, PlannerSettings, Simulator, Targets, default_robot

    robot = default_robot()
    planner, sim = Planner(robot), Simulator(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + [0.1, 0.0, 0.0]
    for _ in range(3000):
        result = planner.step(q, targets, 1e-3)  # StepResult: θ̇ and everything shown
        q = sim.step(q, result.dtheta, 1e-3)
"""

from .errors import (
    InvalidJointRange,
    InvalidSetting,
    InvalidTarget,
    RobotModelError,
    SpaceTeleopError,
    UnknownSolver,
)
from .loader import default_robot, from_urdf
from .model import RobotModel
from .planner import SOLVER_NAMES, Planner, TeachingInfo
from .simulator import Simulator
from .solvers import PRIORITISED
from .types import (
    ConstraintReport,
    PlannerSettings,
    SettingInfo,
    StepResult,
    Targets,
    check_setting,
    check_target_field,
    setting_fields,
    validate_targets,
)

__all__ = [
    "PRIORITISED",
    "SOLVER_NAMES",
    "ConstraintReport",
    "InvalidJointRange",
    "InvalidSetting",
    "InvalidTarget",
    "Planner",
    "PlannerSettings",
    "RobotModel",
    "RobotModelError",
    "SettingInfo",
    "Simulator",
    "SpaceTeleopError",
    "StepResult",
    "Targets",
    "TeachingInfo",
    "UnknownSolver",
    "check_setting",
    "check_target_field",
    "default_robot",
    "from_urdf",
    "setting_fields",
    "validate_targets",
]
