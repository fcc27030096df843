"""``space-teleop find-singularity``: find and commit a robot's algorithmic-singularity path.

Searches (:func:`planner.singularity.find_algorithmic_singularity`) for a configuration
where ``J_g P`` loses rank while ``J_b`` and ``J_g`` stay well conditioned, polishes it,
and writes the path record the ``singularity`` scenario uses on that robot to
:func:`.scenarios.fit.singular_path_file` (``urdf/singular_paths/<robot>.json``; the
default robot's is ``urdf/space_robot/algorithmic_singularity.json``) or ``--out``.
The record is checked as the scenario will check it (singular on this robot, start
inside the limits) before it is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..errors import AppError
from ..options import add_robot_options, load_robot
from ..scenarios.fit import SINGULAR_RATIO_TOL, robot_key, singular_path_file, singular_path_for


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_robot_options(parser)
    parser.add_argument("--seed", type=int, default=0, help="search seed (default 0)")
    parser.add_argument("--trials", type=int, default=12, help="random starts (default 12)")
    parser.add_argument(
        "--conditioning",
        type=float,
        default=CONDITIONING,
        help="σ₃(J_b) and σ₃(J_g) at the singularity at least this fraction of theirs at "
        f"home (default {CONDITIONING:g}: J_b and J_g stay well conditioned)",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="file to write (default: the robot's own)"
    )


#: The search's conditioning floors relative to the robot's own home values (the default
#: robot's absolute floors, 0.03 and 0.4, are 0.77 and 0.70 of its home values; a light
#: arm on a heavy bus has a J_b ~20× smaller, so absolute floors cannot carry over).
CONDITIONING = 0.5
OFFSETS = (0.1, 0.07, 0.05, 0.03)  # [rad] along the approach direction, largest that fits


def _polish(robot, theta: np.ndarray) -> np.ndarray:
    """Drive σ₃(J_g P)/σ₃(J_g) further down from the search's best (Nelder–Mead, tight)."""
    from scipy.optimize import minimize

    from space_teleop.planner.singularity import measures

    def ratio(x: np.ndarray) -> float:
        m = measures(robot, x)
        return float(m.sigma_J_gP[2] / m.sigma_J_g[-1])

    for _ in range(3):
        res = minimize(
            ratio, theta, method="Nelder-Mead",
            options={"maxiter": 4000, "xatol": 1e-12, "fatol": 1e-18, "initial_simplex": None},
        )  # fmt: skip
        if res.fun < ratio(theta):
            theta = res.x
    return theta


def run(args: argparse.Namespace) -> int:
    from space_teleop.planner.singularity import (
        find_algorithmic_singularity,
        measures,
        path_record,
    )

    robot = load_robot(args)
    if args.trials < 1:
        raise AppError(f"--trials must be ≥ 1, got {args.trials}")
    key = robot_key(robot)
    print(f"space-teleop: searching {key}'s algorithmic singularity ({args.trials} starts)…",
          file=sys.stderr)  # fmt: skip
    if not 0.0 < args.conditioning < 1.0:
        raise AppError(f"--conditioning must be in (0, 1), got {args.conditioning}")
    home = measures(robot, robot.q_home_theta)
    theta = find_algorithmic_singularity(
        robot, args.seed, args.trials,
        min_sigma_b=args.conditioning * float(home.sigma_J_b[-1]),
        min_sigma_g=args.conditioning * float(home.sigma_J_g[-1]),
    )  # fmt: skip
    theta = _polish(robot, theta)
    about = (
        f"algorithmic singularity of robot '{key}': sigma_3(J_g,pos P) ~ 0 while J_b and "
        f"J_g,pos stay well conditioned; found by space-teleop find-singularity "
        f"(seed {args.seed}, {args.trials} starts, polished)"
    )
    from space_teleop.planner.singularity import approach_direction

    w = approach_direction(robot, theta)
    fits = [
        o
        for o in OFFSETS
        if np.all((theta + o * w >= robot.lower) & (theta + o * w <= robot.upper))
    ]
    if not fits:
        raise AppError(
            f"the singularity found for '{key}' is too close to its joint limits: "
            "try another --seed"
        )
    data = path_record(robot, theta, about, offset=fits[0])
    out = args.out if args.out is not None else singular_path_file(robot)
    tmp = out.with_name(f".{out.name}.tmp")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    try:
        singular_path_for(robot, tmp)  # what the scenario will check
    except Exception:
        tmp.unlink()
        raise
    tmp.replace(out)
    sigma = data["sigma_J_gP_position"]
    print(
        f"wrote {out}: θ* = {np.round(data['theta_deg'], 2).tolist()}° σ(J_g P) = "
        f"{[f'{x:.3g}' for x in sigma]} (< {SINGULAR_RATIO_TOL:g} relative)"
    )
    return 0
