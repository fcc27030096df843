"""The real-time control loop: commands in, planner + simulator steps, snapshots out.

- :mod:`.control`: :class:`ControlLoop`, the loop itself (commands applied at the next
  tick, one step of each :class:`~.robot.SimulatedRobot`, a snapshot per tick);
- :mod:`.robot`: one simulated robot (planner, simulator, ``q``, ``θ̇``, last result);
- :mod:`.commands`, :mod:`.validation`, :mod:`.messages`: the validated command
  interface, its pure checks, and what travels in and out (commands, snapshots,
  notices);
- :mod:`.scheduler`, :mod:`.statistics`: the fixed-rate thread and its timing figures;
- :mod:`.process`: the same loop in a child process (what the sandbox runs);
- :mod:`.presets`: the GUI's preset target motions.
"""

from space_teleop.planner.types import check_joint_range

from .control import ControlLoop
from .messages import Command, Notice, RobotSnapshot, Snapshot
from .robot import PlannerFactory, PlannerLike, SimulatedRobot, real_planner_factory
from .statistics import LoopStats
from .validation import SETTING_RANGES, solver_names

__all__ = [
    "SETTING_RANGES",
    "Command",
    "ControlLoop",
    "LoopStats",
    "Notice",
    "PlannerFactory",
    "PlannerLike",
    "RobotSnapshot",
    "SimulatedRobot",
    "Snapshot",
    "check_joint_range",
    "real_planner_factory",
    "solver_names",
]
