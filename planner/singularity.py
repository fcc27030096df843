"""Find algorithmic singularities: ``J_g P`` loses rank while ``J_b``, ``J_g`` do not.

Used once per robot to find the configuration committed in
``urdf/space_robot/algorithmic_singularity.json`` (the default robot; ``python -m
space_teleop.planner.singularity`` re-runs its search) or ``urdf/singular_paths/<robot>.json``
(``space-teleop find-singularity`` with any robot's options), and to build the target
path through it that the tests and scenarios use.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .kernels.linalg import singular_values
from .kinematics import compute_kinematics
from .model import RobotModel


class SingularityMeasures(NamedTuple):
    sigma_J_b: np.ndarray  # (3,)
    sigma_J_g: np.ndarray  # (3,) position rows
    sigma_J_gP: np.ndarray  # (3,) position rows restricted to the RNS


class SingularPath(NamedTuple):
    """Start configuration and a straight end-effector target line toward the AS."""

    theta_singular: np.ndarray  # (n,) the algorithmic singularity
    theta_start: np.ndarray  # (n,) θ* + s·w, w in the row space of J_g P
    p_start: np.ndarray  # (3,) end-effector position at the start (world, base at origin)
    velocity: np.ndarray  # (3,) constant target velocity [m/s]
    duration: float  # [s]


def measures(robot: RobotModel, theta: np.ndarray) -> SingularityMeasures:
    ff = compute_kinematics(robot, robot.configuration(theta)).free_floating
    J_p = np.ascontiguousarray(ff.J_g[:3])
    return SingularityMeasures(
        ff.J_b_sigma, singular_values(J_p), singular_values(np.ascontiguousarray(J_p @ ff.P))
    )


def find_algorithmic_singularity(
    robot: RobotModel,
    seed: int = 0,
    trials: int = 12,
    min_sigma_b: float = 0.03,
    min_sigma_g: float = 0.4,
) -> np.ndarray:
    """θ minimising σ₃(J_g P)/σ₃(J_g) with J_b, J_g kept well conditioned (Nelder–Mead)."""
    from scipy.optimize import minimize

    lo, hi = robot.lower + 0.3, robot.upper - 0.3
    rng = np.random.default_rng(seed)

    def cost(theta: np.ndarray) -> float:
        m = measures(robot, theta)
        penalty = 1e4 * max(0.0, min_sigma_b - m.sigma_J_b[-1]) ** 2
        penalty += 1e3 * max(0.0, min_sigma_g - m.sigma_J_g[-1]) ** 2
        penalty += 1e3 * float(
            np.sum(np.maximum(0, lo - theta) ** 2 + np.maximum(0, theta - hi) ** 2)
        )
        return float(m.sigma_J_gP[2] / m.sigma_J_g[-1]) + penalty

    best, best_cost = robot.q_home_theta, np.inf
    for _ in range(trials):
        x0 = robot.q_home_theta + rng.normal(scale=0.5, size=robot.n)
        res = minimize(cost, x0, method="Nelder-Mead", options={"maxiter": 3000, "fatol": 1e-12})
        res = minimize(cost, res.x, method="Powell", options={"maxiter": 3000, "ftol": 1e-14})
        if res.fun < best_cost:
            best, best_cost = res.x, res.fun
    return best


def approach_direction(robot: RobotModel, theta_singular: np.ndarray) -> np.ndarray:
    """Unit direction in the row space of J_g P along which σ₃(J_g P) grows fastest.

    Moving back along it is (to first order) exactly what strict RNS control does for
    the matching end-effector velocity, so that law is driven into the singularity.
    """
    step = 1e-5
    grad = np.array(
        [
            measures(robot, theta_singular + step * e).sigma_J_gP[2]
            - measures(robot, theta_singular - step * e).sigma_J_gP[2]
            for e in np.eye(robot.n)
        ]
    ) / (2 * step)
    kin = compute_kinematics(robot, robot.configuration(theta_singular))
    JgP = kin.J_g[:3] @ kin.P
    w = np.linalg.pinv(JgP) @ JgP @ grad
    return w / np.linalg.norm(w)


def singular_path(robot: RobotModel, data: dict) -> SingularPath:
    """The committed path: start ``offset`` along ``w``, ee target line toward the AS."""
    theta_s = np.radians(data["theta_deg"])
    w = np.asarray(data["approach_direction"])
    theta_0 = theta_s + data["offset"] * w
    p0 = compute_kinematics(robot, robot.configuration(theta_0)).T_world_ee.translation
    p_s = compute_kinematics(robot, robot.configuration(theta_s)).T_world_ee.translation
    duration = float(data["duration"])
    velocity = data["overshoot"] * (p_s - p0) / duration
    return SingularPath(theta_s, theta_0, p0.copy(), velocity, duration)


def load(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def path_record(
    robot: RobotModel,
    theta: np.ndarray,
    about: str,
    offset: float = 0.1,
    duration: float = 10.0,
    overshoot: float = 1.5,
) -> dict:
    """The JSON record of a singular path through ``theta`` (what :func:`singular_path`
    reads): the configuration, its measures, the approach direction and the line's
    ``offset`` (along the direction, [rad]), ``duration`` [s] and ``overshoot``."""
    m = measures(robot, theta)
    return {
        "about": about,
        "joint_names": list(robot.joint_names),
        "theta_deg": np.degrees(theta).round(8).tolist(),
        "sigma_J_b": m.sigma_J_b.tolist(),
        "sigma_J_g_position": m.sigma_J_g.tolist(),
        "sigma_J_gP_position": m.sigma_J_gP.tolist(),
        "approach_direction": approach_direction(robot, theta).tolist(),
        "offset": offset,
        "duration": duration,
        "overshoot": overshoot,
    }


def main() -> None:
    """Re-run the default robot's search (``space-teleop find-singularity`` does this for
    any robot)."""
    from space_teleop.urdf import DEFAULT_URDF_DIR

    from .loader import default_robot

    robot = default_robot()
    theta = find_algorithmic_singularity(robot)
    data = path_record(
        robot,
        theta,
        "algorithmic singularity of the default robot: sigma_3(J_g,pos P) ~ 0 while "
        "J_b and J_g,pos stay well conditioned; found by planner/singularity.py",
    )
    out = DEFAULT_URDF_DIR / "algorithmic_singularity.json"
    out.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {out}: {data['theta_deg']} σ(J_gP) = {data['sigma_J_gP_position']}")


if __name__ == "__main__":
    main()
