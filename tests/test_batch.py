"""The batch runner (app/headless/batch.py) against the ControlLoop: the same trace, per step."""

from __future__ import annotations

import numpy as np
import pytest

from space_teleop.app.errors import AppError
from space_teleop.app.headless.simulate import run_scenario
from space_teleop.app.scenarios import BUILTIN, load_scenario


@pytest.mark.parametrize("name", BUILTIN)
def test_batch_trace_equals_control_loop_trace(space_robot, name):
    """1.5 s of every built-in scenario (range changes included where scheduled early):
    q and θ̇ agree to 1e-12 (the same compiled arithmetic; only the calls are grouped),
    activations and flags exactly, the momentum residual to 1e-12 N s (the loop uses
    pinocchio's momentum, the batch the compiled centroidal map: both ~1e-15)."""
    scenario = load_scenario(name)
    loop = run_scenario(space_robot, scenario, "hybrid", duration=1.5, engine="loop")
    batch = run_scenario(space_robot, scenario, "hybrid", duration=1.5, engine="batch")
    a, b = loop.trace, batch.trace
    assert a.count == b.count == 1500
    k = a.count
    np.testing.assert_allclose(b.q[:k], a.q[:k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.dq[:k], a.dq[:k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.act[:k], a.act[:k], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.momentum[:k], a.momentum[:k], rtol=0, atol=1e-12)
    assert np.array_equal(b.hard_stage[:k], a.hard_stage[:k])
    assert np.array_equal(b.lower[:k], a.lower[:k]) and np.array_equal(b.upper[:k], a.upper[:k])
    np.testing.assert_allclose(b.target[:k], a.target[:k], rtol=0, atol=0)
    assert batch.summary["engine"] == "batch" and loop.summary["engine"] == "loop"
    assert batch.summary["planner_step_us"]["timed_steps"] >= 1500 // 50


def test_batch_with_every_and_schedule(space_robot):
    """--every 7 keeps rows 0, 7, 14, …; the range changes of joint-limits (t = 0 and
    t = 14.5 s) land on the same rows as in the loop."""
    scenario = load_scenario("joint-limits")
    loop = run_scenario(space_robot, scenario, "hybrid", duration=15.0, every=7, engine="loop")
    batch = run_scenario(space_robot, scenario, "hybrid", duration=15.0, every=7, engine="batch")
    a, b = loop.trace, batch.trace
    assert a.count == b.count
    np.testing.assert_array_equal(b.t[: b.count], a.t[: a.count])
    np.testing.assert_allclose(b.q[: b.count], a.q[: a.count], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(b.lower[: b.count], a.lower[: a.count])
    changed = np.flatnonzero(np.any(a.lower[1 : a.count] != a.lower[: a.count - 1], axis=1))
    assert changed.size == 1  # the t = 14.5 s change is inside the run


@pytest.mark.parametrize("solver", ["rns-strict", "chiaverini", "extended-ls", "ee-only"])
def test_batch_equals_loop_for_the_baselines(space_robot, solver):
    """The baselines too: 1 s of scenario 3 (constraints active), q to 1e-12."""
    scenario = load_scenario("joint-limits")
    loop = run_scenario(space_robot, scenario, solver, duration=1.0, engine="loop")
    batch = run_scenario(space_robot, scenario, solver, duration=1.0, engine="batch")
    np.testing.assert_allclose(batch.trace.q[:1000], loop.trace.q[:1000], rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.trace.dq[:1000], loop.trace.dq[:1000], rtol=0, atol=1e-12)


def test_unknown_engine_is_refused(space_robot):
    with pytest.raises(AppError, match="unknown engine"):
        run_scenario(space_robot, load_scenario("circle"), "hybrid", engine="warp")


def test_planner_failure_is_one_clear_error(space_robot, monkeypatch):
    """As with the loop engine, a planner exception ends the run with the step named."""
    from space_teleop.app.headless import batch

    def broken(self, q, targets, dt, activation_override=None):
        raise RuntimeError("singular normal equations")

    monkeypatch.setattr(batch.Planner, "step", broken)
    with pytest.raises(AppError, match=r"step 0 \(t = 0.000 s\): singular normal equations"):
        run_scenario(space_robot, load_scenario("circle"), "hybrid", duration=0.2, engine="batch")


def test_long_runs_load_targets_chunk_by_chunk(space_robot):
    """A run longer than one chunk (CHUNK steps) gives the same trace as the loop."""
    from space_teleop.app.headless import batch

    scenario = load_scenario("circle")
    steps = batch.CHUNK + 700
    loop = run_scenario(space_robot, scenario, "hybrid", duration=steps / 1000, engine="loop")
    fast = run_scenario(space_robot, scenario, "hybrid", duration=steps / 1000, engine="batch")
    np.testing.assert_array_equal(fast.trace.target[:steps], loop.trace.target[:steps])
    np.testing.assert_allclose(fast.trace.q[:steps], loop.trace.q[:steps], rtol=0, atol=1e-12)
