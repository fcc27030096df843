"""Traces of headless runs: per-step rows, ``trace.csv``, ``summary.json`` metrics, plots.

A row describes the state at time ``t`` *and* the command issued there: ``q`` at
``t``, the planner's result computed from that ``q`` (errors, activations) and the
joint velocity it commanded, held until the next step. Every number comes from the
loop's snapshot (the planner's :class:`StepResult`); only the end-effector pose is
forward kinematics of the recorded ``q``.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from space_teleop.planner.lie import quat_wxyz_from_matrix
from space_teleop.planner.model import RobotModel
from space_teleop.planner.types import StepResult, Targets

from ..why import WINDOW_S, ActiveConstraint, closing_rate, explain

VIOLATION_TOL = 1e-9  # [rad] outside the current bounds by more: a violation (ours)


def column_token(name: str) -> str:
    """A constraint name as a CSV token: 'link3–base clearance' → 'link3_base_clearance'."""
    return re.sub(r"[^0-9A-Za-z]+", "_", name).strip("_")


class TraceRecorder:
    """Collects rows in preallocated arrays (fast) and writes them as CSV."""

    def __init__(self, robot: RobotModel, constraint_names: tuple[str, ...], capacity: int):
        self.robot = robot
        self.constraint_names = tuple(constraint_names)
        self._index = {name: i for i, name in enumerate(self.constraint_names)}
        self._data = robot.model.createData()
        n, m = robot.n, len(self.constraint_names)
        cap = max(int(capacity), 1)
        self.t = np.zeros(cap)
        self.q = np.zeros((cap, robot.nq))
        self.dq = np.zeros((cap, n))
        self.ee = np.zeros((cap, 7))  # position, quaternion wxyz
        self.target = np.zeros((cap, 3))
        self.att_deg = np.zeros(cap)
        self.ee_mm = np.zeros(cap)
        self.att_err = np.zeros((cap, 3))  # [rad] rotation vector, as the planner reported
        self.ee_err = np.zeros((cap, 3))  # [m]
        self._derived = 0  # rows whose ee pose and error norms are filled in
        self.momentum = np.zeros(cap)
        self.act = np.zeros((cap, m))
        self.lower = np.zeros((cap, n))
        self.upper = np.zeros((cap, n))
        self.hard_stage = np.zeros(cap, dtype=bool)
        self.out_of_reach = np.zeros(cap, dtype=bool)
        self.count = 0

    def append(
        self,
        t: float,
        q: np.ndarray,
        dtheta: np.ndarray,
        result: StepResult | None,
        targets: Targets,
        momentum_residual: float,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> None:
        k = self.count
        if k >= len(self.t):
            raise IndexError("trace capacity exceeded")
        self.t[k] = t
        self.q[k] = q
        self.dq[k] = dtheta
        self.target[k] = targets.p_world_ee
        self.momentum[k] = momentum_residual
        self.lower[k] = lower
        self.upper[k] = upper
        if result is not None:
            self.att_err[k] = result.attitude_error
            self.ee_err[k] = result.ee_position_error
            c = result.constraints
            if c.names == self.constraint_names:
                self.act[k] = c.activation
            else:
                for name, h in zip(c.names, c.activation, strict=True):
                    i = self._index.get(name)
                    if i is not None:
                        self.act[k, i] = h
            self.hard_stage[k] = result.hard_stage_engaged
            self.out_of_reach[k] = result.ee_out_of_reach
        self.count += 1

    def extend(
        self,
        *,
        t: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        att_err: np.ndarray,
        ee_err: np.ndarray,
        act_columns: np.ndarray,
        act: np.ndarray,
        target: np.ndarray,
        momentum: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        hard_stage: np.ndarray,
        out_of_reach: np.ndarray,
    ) -> None:
        """Many rows at once (the batch runner): the columns of :meth:`append`, as arrays;
        ``act`` holds the constraints ``act_columns`` of :attr:`constraint_names`."""
        k, m = self.count, len(t)
        if k + m > len(self.t):
            raise IndexError("trace capacity exceeded")
        rows = slice(k, k + m)
        self.t[rows] = t
        self.q[rows] = q
        self.dq[rows] = dq
        self.att_err[rows] = att_err
        self.ee_err[rows] = ee_err
        self.act[rows] = 0.0
        self.act[k : k + m, act_columns] = act
        self.target[rows] = target
        self.momentum[rows] = momentum
        self.lower[rows] = lower
        self.upper[rows] = upper
        self.hard_stage[rows] = hard_stage
        self.out_of_reach[rows] = out_of_reach
        self.count += m

    def _derive(self) -> None:
        """Fill in what ``append`` leaves for later: the end-effector pose (forward
        kinematics of the recorded q) and the error norms, for rows not done yet."""
        robot = self.robot
        for k in range(self._derived, self.count):
            pin.forwardKinematics(robot.model, self._data, self.q[k])
            T = pin.updateFramePlacement(robot.model, self._data, robot.ee_frame_id)
            self.ee[k, :3] = T.translation
            self.ee[k, 3:] = quat_wxyz_from_matrix(T.rotation)
        rows = slice(self._derived, self.count)
        self.att_deg[rows] = np.degrees(np.linalg.norm(self.att_err[rows], axis=1))
        self.ee_mm[rows] = 1e3 * np.linalg.norm(self.ee_err[rows], axis=1)
        self._derived = self.count

    # ------------------------------------------------------------------ columns

    def columns(self) -> list[str]:
        names = self.robot.joint_names
        cols = ["t"]
        cols += [f"base_pos_{a}" for a in "xyz"] + [f"base_quat_{a}" for a in "wxyz"]
        cols += [f"q_{j}" for j in names] + [f"dq_{j}" for j in names]
        cols += [f"ee_pos_{a}" for a in "xyz"] + [f"ee_quat_{a}" for a in "wxyz"]
        cols += [f"target_pos_{a}" for a in "xyz"]
        cols += ["attitude_err_deg", "ee_pos_err_mm", "momentum_residual"]
        cols += [f"act_{column_token(c)}" for c in self.constraint_names]
        return cols

    def matrix(self) -> np.ndarray:
        """All rows as one float array, in :meth:`columns` order."""
        self._derive()
        k, robot = self.count, self.robot
        q = self.q[:k]
        theta = np.stack([robot.theta(qi) for qi in q]) if k else np.zeros((0, robot.n))
        base_quat = q[:, [6, 3, 4, 5]]  # pinocchio stores x y z w; the trace writes w x y z
        parts = [
            self.t[:k, None],
            q[:, :3],
            base_quat,
            theta,
            self.dq[:k],
            self.ee[:k],
            self.target[:k],
            self.att_deg[:k, None],
            self.ee_mm[:k, None],
            self.momentum[:k, None],
            self.act[:k],
        ]
        return np.hstack(parts)

    def write_csv(self, path: Path) -> None:
        """Write with ``repr`` precision (17 significant digits: finite differences work)."""
        data = self.matrix()
        with open(path, "w", newline="") as f:
            f.write(",".join(self.columns()) + "\n")
            for row in data:
                f.write(",".join(map(repr, row.tolist())) + "\n")

    # ------------------------------------------------------------------ metrics

    def summary(self) -> dict[str, Any]:
        """The run's metrics (the comparison's columns); JSON-ready."""
        self._derive()
        k, robot = self.count, self.robot
        theta = np.stack([robot.theta(qi) for qi in self.q[:k]])
        below = self.lower[:k] - theta
        above = theta - self.upper[:k]
        excess = np.maximum(below, above)  # (k, n) > 0 outside [lower, upper]
        violating = excess > VIOLATION_TOL
        speed = np.linalg.norm(self.dq[:k], axis=1)
        active = self.act[:k] > 0.0
        transitions = int(np.count_nonzero(active[1:] != active[:-1])) if k > 1 else 0
        transitions_by_kind: dict[str, int] = {}
        if k > 1:
            flips = np.count_nonzero(active[1:] != active[:-1], axis=0)
            for name, f in zip(self.constraint_names, flips, strict=True):
                kind = _kind_of(name)
                transitions_by_kind[kind] = transitions_by_kind.get(kind, 0) + int(f)
        active_fraction = {
            kind: float(np.mean(active[:, idx].any(axis=1))) if idx and k else 0.0
            for kind, idx in self._kind_indices().items()
        }
        step_change = np.linalg.norm(np.diff(self.dq[:k], axis=0), axis=1) if k > 1 else [0.0]
        worst = float(np.degrees(excess.max())) if violating.any() else 0.0
        ratio = np.abs(self.dq[:k]) / robot.velocity_limit
        return {
            "steps_recorded": int(k),
            "attitude_err_deg": {
                "max": float(self.att_deg[:k].max()),
                "rms": _rms(self.att_deg[:k]),
                "final": float(self.att_deg[k - 1]),
            },
            "ee_pos_err_mm": {
                "max": float(self.ee_mm[:k].max()),
                "rms": _rms(self.ee_mm[:k]),
                "final": float(self.ee_mm[k - 1]),
            },
            "joint_limit_violations": {
                "count": int(np.count_nonzero(violating)),  # (sample, joint) pairs
                "samples": int(np.count_nonzero(violating.any(axis=1))),
                "worst_deg": worst,
                "tolerance_rad": VIOLATION_TOL,
            },
            "max_dtheta_norm": float(speed.max()),  # [rad/s]
            "max_speed_ratio": float(ratio.max()),  # max |θ̇_i| / v_max,i
            "max_dtheta_step_change": float(np.max(step_change)),  # [rad/s] smoothness
            "constraint_transitions": transitions,
            "constraint_transitions_by_kind": transitions_by_kind,
            "active_fraction_by_kind": active_fraction,  # share of samples with any row h > 0
            "max_momentum_residual": float(self.momentum[:k].max()),  # ‖h − h0‖ [N s]
            "hard_stage_engaged_steps": int(np.count_nonzero(self.hard_stage[:k])),
            "out_of_reach_steps": int(np.count_nonzero(self.out_of_reach[:k])),
            "why": self.why(),  # why the ee ends away from its target (None: it does not)
        }

    def why(self) -> dict[str, str] | None:
        """The reason the final ee error persists (:func:`..why.explain` on the last row
        and the last second of rows), as ``{"kind", "text"}``; None when it is small."""
        k, robot = self.count, self.robot
        if k == 0:
            return None
        self._derive()
        last = k - 1
        active = [
            ActiveConstraint(name, float(h), bool(h >= 1.0))
            for name, h in zip(self.constraint_names, self.act[last], strict=True)
            if h > 0.0
        ]
        narrowed = {
            joint.name
            for i, joint in enumerate(robot.joints)
            if self.lower[last, i] > robot.lower[i] + 1e-6
            or self.upper[last, i] < robot.upper[i] - 1e-6
        }
        start = int(np.searchsorted(self.t[:k], self.t[last] - 2.0 * WINDOW_S))
        reason = explain(
            float(self.ee_mm[last]),
            out_of_reach=bool(self.out_of_reach[last]),
            active=active,
            narrowed=narrowed,
            rate_mm_s=closing_rate(self.t[start:k], self.ee_mm[start:k]),
            hard_stage=bool(self.hard_stage[last]),
        )
        return None if reason is None else {"kind": reason.kind, "text": reason.text}

    def _kind_indices(self) -> dict[str, list[int]]:
        kinds: dict[str, list[int]] = {"joint_position": [], "joint_velocity": [], "clearance": []}
        for i, name in enumerate(self.constraint_names):
            kinds.setdefault(_kind_of(name), []).append(i)
        return kinds

    # ------------------------------------------------------------------ plots

    def write_plots(self, path: Path, title: str) -> None:
        """The GUI's five curves, stacked vs t (matplotlib, Agg backend)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self._derive()
        k = self.count
        t = self.t[:k]
        kinds = self._kind_indices()
        fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True, constrained_layout=True)
        axes[0].plot(t, self.att_deg[:k], color="C0")
        axes[0].set_ylabel("base attitude\nerror [deg]")
        axes[1].plot(t, self.ee_mm[:k], color="C1")
        axes[1].set_ylabel("end-effector\nerror [mm]")
        for kind, idx in kinds.items():
            level = self.act[:k, idx].max(axis=1) if idx else np.zeros(k)
            axes[2].plot(t, level, label=kind.replace("_", " "))
        axes[2].set_ylabel("activation\n(max per kind)")
        axes[2].set_ylim(-0.05, 1.05)
        axes[2].legend(loc="upper right", fontsize=8)
        axes[3].plot(t, np.linalg.norm(self.dq[:k], axis=1), color="C3")
        axes[3].set_ylabel("‖θ̇‖ [rad/s]")
        axes[4].semilogy(t, np.maximum(self.momentum[:k], 1e-18), color="C4")
        axes[4].set_ylabel("momentum\nresidual [N s]")
        axes[4].set_xlabel("t [s]")
        for ax in axes:
            ax.grid(alpha=0.3)
        fig.suptitle(title)
        fig.savefig(path, dpi=90)
        plt.close(fig)


def _kind_of(name: str) -> str:
    if name.endswith("clearance"):
        return "clearance"
    if name.endswith("speed"):
        return "joint_velocity"
    return "joint_position"


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else 0.0


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """(columns, rows) of a trace file, parsed back to float64."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = np.array([[float(x) for x in row] for row in reader], dtype=float)
    return header, rows
