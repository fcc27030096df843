"""Scenarios: what to ask of the robot over time, whatever the solver.

:mod:`.format` loads and validates scenario files (the JSON format is documented in
this folder's README.md, next to the six built-in files); :mod:`.fit` fits a scenario
to a robot (its variant, lengths scaled to the robot's reach, its initial joints);
:mod:`.program` evaluates a scenario's target program on a robot.
"""

from .fit import check_robot, fit_to_robot, initial_theta
from .format import (
    BUILTIN,
    SCENARIO_DIR,
    SEGMENT_KINDS,
    JointRangeChange,
    Scenario,
    ScenarioError,
    Segment,
    builtin_path,
    load_builtins,
    load_scenario,
    parse_scenario,
    resolve,
)
from .program import TabulatedProgram, TargetProgram

__all__ = [
    "BUILTIN",
    "SCENARIO_DIR",
    "SEGMENT_KINDS",
    "JointRangeChange",
    "Scenario",
    "ScenarioError",
    "Segment",
    "TabulatedProgram",
    "TargetProgram",
    "builtin_path",
    "check_robot",
    "fit_to_robot",
    "initial_theta",
    "load_builtins",
    "load_scenario",
    "parse_scenario",
    "resolve",
]
