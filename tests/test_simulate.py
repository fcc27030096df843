"""``space-teleop simulate``: outputs, failure hygiene, and an independent momentum check."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from space_teleop.app.cli import main
from space_teleop.app.headless import output, simulate
from space_teleop.app.headless.trace import read_csv

SCENARIO = {
    "name": "short",
    "description": "line, then a circle: smooth targets, a segment switch, a range change",
    "duration": 1.6,
    "joint_ranges": [{"t": 0.8, "joint": "joint4", "range_deg": [-10, 115]}],
    "segments": [
        {"t": [0.0, 0.8], "kind": "line", "to": [0.03, 0.02, 0.02]},
        {"t": [0.8, 1.6], "kind": "circle", "radius": 0.04, "period": 3.0, "ramp": 0.3},
    ],
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sim")
    scenario = root / "short.json"
    scenario.write_text(json.dumps(SCENARIO))
    out = root / "out"
    assert main(["simulate", "--scenario", str(scenario), "--out", str(out)]) == 0
    return out


def test_outputs(run_dir: Path, space_robot, capsys):
    assert sorted(p.name for p in run_dir.iterdir()) == [
        "plots.png",
        "recording.viser",
        "summary.json",
        "trace.csv",
    ]
    cols, rows = read_csv(run_dir / "trace.csv")
    assert rows.shape[0] == 1600
    for name in space_robot.joint_names:
        assert f"q_{name}" in cols and f"dq_{name}" in cols
    for col in ("t", "base_quat_w", "ee_pos_z", "ee_quat_w", "target_pos_x", "attitude_err_deg"):
        assert col in cols
    assert "act_joint4_upper" in cols and "act_link3_base_clearance" in cols
    np.testing.assert_allclose(np.diff(rows[:, cols.index("t")]), 1e-3, atol=1e-12)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["joint_limit_violations"]["count"] == 0
    assert summary["attitude_err_deg"]["max"] < 1e-3
    assert summary["steps"] == 1600 and summary["realtime_factor"] > 0
    for key in ("planner_step_us", "wall_time_s", "constraint_transitions", "max_dtheta_norm"):
        assert key in summary
    assert (run_dir / "plots.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (run_dir / "recording.viser").stat().st_size > 1000
    assert not list(run_dir.parent.glob(".out.partial-*"))


def _configurations(robot, cols: list[str], rows: np.ndarray) -> tuple[np.ndarray, list]:
    """(t, q_k) from the trace's t, base pose and q_* columns only."""
    ix = {c: i for i, c in enumerate(cols)}
    t = rows[:, ix["t"]]
    pos = rows[:, [ix[f"base_pos_{a}"] for a in "xyz"]]
    quat_xyzw = rows[:, [ix[f"base_quat_{a}"] for a in "xyzw"]]
    theta = rows[:, [ix[f"q_{j}"] for j in robot.joint_names]]
    qs = [robot.configuration(th, p, qu) for th, p, qu in zip(theta, pos, quat_xyzw, strict=True)]
    return t, qs


def _relative_drift(robot, samples: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """‖h_k − h_0‖ / scale for (q, v) samples; scale = max ‖A_θ θ̇‖ of the motion."""
    model, data = robot.model, robot.model.createData()
    h, arm = [], []
    for q, v in samples:
        pin.computeCentroidalMap(model, data, q)
        h.append(data.Ag @ v)
        arm.append(np.linalg.norm(data.Ag[:, 6:] @ v[6:]))
    h = np.array(h)
    return np.linalg.norm(h - h[0], axis=1) / max(arm)


def central_differences(robot, cols, rows) -> np.ndarray:
    """v_k = difference(q_{k−1}, q_{k+1}) / (t_{k+1} − t_{k−1}) at q_k.

    O(dt²) where θ̇ is smooth; where the command jumps (θ̇ is held constant over each
    step) the two halves straddle the jump and the error is O(dt · jump).
    """
    t, qs = _configurations(robot, cols, rows)
    model = robot.model
    return _relative_drift(
        robot,
        [
            (qs[k], pin.difference(model, qs[k - 1], qs[k + 1]) / (t[k + 1] - t[k - 1]))
            for k in range(1, len(qs) - 1)
        ],
    )


def midpoint_differences(robot, cols, rows) -> np.ndarray:
    """v = difference(q_k, q_{k+1}) / dt at the interval's midpoint configuration.

    Within one step θ̇ is constant (zero-order hold), so this is O(dt²) everywhere,
    jumps of the command included (they happen at the nodes).
    """
    t, qs = _configurations(robot, cols, rows)
    model = robot.model
    return _relative_drift(
        robot,
        [
            (
                pin.interpolate(model, qs[k], qs[k + 1], 0.5),
                pin.difference(model, qs[k], qs[k + 1]) / (t[k + 1] - t[k]),
            )
            for k in range(len(qs) - 1)
        ],
    )


def test_trace_conserves_momentum(run_dir: Path, space_robot):
    """Recomputed with pinocchio from the trace alone, momentum stays at h0 to < 1e-6."""
    cols, rows = read_csv(run_dir / "trace.csv")
    assert midpoint_differences(space_robot, cols, rows).max() < 1e-6
    # Central differences agree too: the range change at 0.8 s no longer makes the
    # command jump (the acceleration limit: no kink in θ(t) above a_max·dt per step,
    # found from q alone), so they are O(dt²) at every sample.
    central = central_differences(space_robot, cols, rows)  # samples k = 1 … N−2
    theta = rows[:, [cols.index(f"q_{j}") for j in space_robot.joint_names]]
    kink = np.linalg.norm(np.diff(theta, 2, axis=0), axis=1) / 1e-3  # [rad/s] per step
    assert kink.max() < 0.01
    assert central.max() < 1e-6
    # ... and the check has teeth: a base that does not react to the arm fails it.
    frozen = rows.copy()
    for c in ("x", "y", "z"):
        frozen[:, cols.index(f"base_pos_{c}")] = frozen[0, cols.index(f"base_pos_{c}")]
    for c in "wxyz":
        frozen[:, cols.index(f"base_quat_{c}")] = frozen[0, cols.index(f"base_quat_{c}")]
    assert midpoint_differences(space_robot, cols, frozen).max() > 1e-2


def test_every_n_and_no_extras(tmp_path: Path, capsys):
    out = tmp_path / "run"
    args = ["simulate", "--scenario", "reach-return", "--duration", "0.2", "--every", "10"]
    assert main([*args, "--rate", "500", "--no-recording", "--no-plots", "--out", str(out)]) == 0
    assert re.search(r"^100 steps in [0-9.]+ s wall = [0-9.]+× real time", capsys.readouterr().out)
    _, rows = read_csv(out / "trace.csv")
    assert rows.shape[0] == 10
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trace.csv"]


def test_bad_scenario_is_one_clear_error(tmp_path: Path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(dict(SCENARIO, segments=[{"t": [0, 1], "kind": "spiral"}])))
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "scenario 'bad.json': segments[0].kind: unknown kind 'spiral'" in err
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def test_failed_run_leaves_nothing_that_looks_complete(tmp_path: Path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}")  # a previous complete run

    def broken(self, path, title):
        raise RuntimeError("disk full")

    monkeypatch.setattr(simulate.TraceRecorder, "write_plots", broken)
    args = ["simulate", "--scenario", "circle", "--duration", "0.05", "--no-recording"]
    with pytest.raises(RuntimeError, match="disk full"):
        main([*args, "--out", str(out)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no partial directory
    assert [p.name for p in out.iterdir()] == ["summary.json"]  # the old run is untouched


def test_progress_line(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(output.sys, "stderr", err)
    bar = output.Progress("run", 100, enabled=True)
    bar.update(100)
    bar.close()
    assert err.getvalue().startswith("\rrun [") and "100.0%" in err.getvalue()
    quiet = output.Progress("run", 100)  # stderr is not a terminal here: silent ...
    quiet.update(50)
    quiet.close()
    assert err.getvalue().count("run") == 1


def test_progress_in_a_log_is_a_plain_line_now_and_then(monkeypatch):
    """Not a terminal (a log, CI): a line per ``log_every_s`` and one at the end, no ``\\r``;
    a run shorter than that says nothing."""
    err = io.StringIO()
    monkeypatch.setattr(output.sys, "stderr", err)
    clock = iter([0.0, 10.0, 31.0, 40.0, 65.0, 70.0])
    monkeypatch.setattr(output.time, "monotonic", lambda: next(clock))
    log = output.Progress("sweep", 600, enabled=False, log_every_s=30.0)  # t = 0
    for done in (100, 200, 300, 400):  # t = 10, 31, 40, 65
        log.update(done)
    log.close()  # t = 70
    assert err.getvalue().splitlines() == [
        "sweep: 200/600 (33 %), 31 s",
        "sweep: 400/600 (67 %), 65 s",
        "sweep: 600/600 (100 %), 70 s",
    ]


def test_refuses_to_replace_a_foreign_directory(tmp_path: Path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    args = ["simulate", "--scenario", "circle", "--duration", "0.01", "--no-recording"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "not an earlier space-teleop output" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_engines_from_the_command_line(tmp_path: Path, capsys):
    """--engine loop and batch give the same trace."""
    args = ["simulate", "--scenario", "circle", "--duration", "0.3", "--no-recording"]
    traces = {}
    for engine in ("loop", "batch"):
        out = tmp_path / engine
        assert main([*args, "--no-plots", "--engine", engine, "--out", str(out)]) == 0
        assert f"{engine} engine" in capsys.readouterr().out
        traces[engine] = read_csv(out / "trace.csv")
    (cols_a, rows_a), (cols_b, rows_b) = traces["loop"], traces["batch"]
    assert cols_a == cols_b
    np.testing.assert_allclose(rows_b, rows_a, rtol=0, atol=1e-9)
