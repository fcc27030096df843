"""Targets a free-floating arm can reach with its base attitude held: sampling and checks.

With the base at a fixed attitude ``R_0`` and the centre of mass where it is (no
external force, zero linear momentum), the base position is a function of the joints
alone, so the end-effector position is a map ``x(θ)`` [ours: the sweep's notion of
an *attitude-reachable* target]. A target ``x(θ*)`` for ``θ*`` drawn inside the joint
limits, clear of the bus, is reachable in the static sense: a configuration puts the
end effector there with the base as it was. Whether a motion gets there while holding
the attitude *throughout* (the base attitude is not a function of θ: the motion's path
matters) is the question the sweep and the reach planner answer.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..constraints.clearance import ClearancePairs
from ..model import RobotModel


class ReachTarget(NamedTuple):
    """One target and the configuration that witnesses it (None when unfiltered)."""

    p_world_ee: np.ndarray  # (3,) [m]
    theta: np.ndarray | None  # (n,) joints putting the ee there with the base attitude held
    distance: float  # [m] from the start's end-effector position


class FixedAttitudeMap:
    """``x(θ)``: the end-effector position with the base attitude and the CoM held."""

    def __init__(self, robot: RobotModel, q0: np.ndarray) -> None:
        self.robot = robot
        self.model, self.data = robot.model, robot.model.createData()
        self.q0 = np.asarray(q0, dtype=float).copy()
        self.c0 = pin.centerOfMass(self.model, self.data, self.q0).copy()

    def configuration(self, theta: np.ndarray) -> np.ndarray:
        """(nq,) the configuration of ``θ`` with the base at q0's attitude, the CoM at c0."""
        q = self.robot.configuration(theta, np.zeros(3), self.q0[3:7])
        c = pin.centerOfMass(self.model, self.data, q)
        q[:3] = self.c0 - c  # the CoM moves with the base position one for one
        return q

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        q = self.configuration(theta)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.robot.ee_frame_id].translation.copy()


def sample_targets(
    robot: RobotModel,
    count: int,
    seed: int,
    *,
    q0: np.ndarray | None = None,
    radius: tuple[float, float] = (0.05, 0.4),
    filtered: bool = True,
    joint_margin: float = 0.15,
    clearance: float = 0.1,
    max_draws: int = 200_000,
) -> list[ReachTarget]:
    """``count`` seeded targets at ``radius[0] ≤ ‖x − x_0‖ ≤ radius[1]`` from the start.

    ``filtered``: attitude-reachable targets ``x(θ*)``, ``θ*`` uniform within the joint
    limits shrunk by ``joint_margin`` [rad] (at most a quarter of a range; continuous
    joints: ±π), every arm link at
    least ``clearance`` [m] from the bus (coal distances). Unfiltered: uniform in the
    spherical shell, reachable or not (``theta`` is None).
    """
    rng = np.random.default_rng(seed)
    q0 = robot.q_home() if q0 is None else np.asarray(q0, dtype=float)
    x_map = FixedAttitudeMap(robot, q0)
    x0 = x_map(robot.theta(q0))
    r_lo, r_hi = radius
    out: list[ReachTarget] = []
    if not filtered:
        while len(out) < count:
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            r = (rng.uniform(r_lo**3, r_hi**3)) ** (1.0 / 3.0)  # uniform in volume
            out.append(ReachTarget(x0 + r * direction, None, float(r)))
        return out
    # the margin, or a quarter of a range narrower than twice the margin (a short
    # prismatic joint)
    margin = np.minimum(joint_margin, 0.25 * (robot.upper - robot.lower))
    lo = np.where(np.isfinite(robot.lower), robot.lower + margin, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper - margin, np.pi)
    pairs = ClearancePairs(robot)
    body_pairs = np.array([j2 == 1 for _, j2 in pairs.pair_joints], dtype=bool)
    distance, witness = np.zeros(len(pairs.pairs)), np.zeros((len(pairs.pairs), 9))
    data = robot.model.createData()
    far = np.array([1e3, 1e3, 1e3])  # the obstacle out of the way
    for _ in range(max_draws):
        theta = rng.uniform(lo, hi)
        x = x_map(theta)
        d = float(np.linalg.norm(x - x0))
        if not r_lo <= d <= r_hi:
            continue
        if body_pairs.any():
            pin.forwardKinematics(robot.model, data, x_map.configuration(theta))
            pairs.exact(data, far, 0.01, distance, witness, np.flatnonzero(body_pairs))
            if distance[body_pairs].min() < clearance:
                continue
        out.append(ReachTarget(x, theta, d))
        if len(out) == count:
            return out
    raise RuntimeError(f"found {len(out)} of {count} targets in {max_draws} draws")
