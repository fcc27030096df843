"""Compile the planner's kernels ahead of the first step (or load numba's cache)."""

from __future__ import annotations

import time

import numpy as np

from .batch import Buffers, run_chunk
from .loader import default_robot
from .planner import Planner
from .simulator import Simulator
from .types import validate_targets


def warm_up() -> float:
    """Compile the kernels, or load them from numba's on-disk cache; returns the seconds.

    One step of the default robot with every constraint kind near its limit, one
    batch step and one simulator step exercise every kernel; the compiled code serves
    any robot (the types do not depend on it). The first run after installing takes
    about 90 s on a 2-vCPU machine, later ones a fraction of a second.
    """
    t0 = time.perf_counter()
    robot = default_robot()
    planner = Planner(robot)
    q = robot.q_home()
    targets = planner.default_targets(q)
    targets.obstacle_center = targets.p_world_ee.copy()
    validate_targets(targets)
    result = planner.step(q, targets, 1e-3)
    sim = Simulator(robot)
    sim.velocity(sim.step(q, result.dtheta, 1e-3), result.dtheta)
    rows = len(planner.report_labels()[0])
    out = Buffers.allocate(1, robot.nq, robot.n, rows)
    run_chunk(
        planner, q, 0, 1, targets.p_world_ee[None], targets.R_world_base[None],
        np.zeros((1, 3)), np.zeros((1, 3)), targets.R_world_ee, targets.obstacle_center,
        targets.obstacle_radius, 1e-3, out,
    )  # fmt: skip
    return time.perf_counter() - t0
