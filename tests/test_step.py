"""The step's entry point from Python (planner/step.py): ``Planner.step`` reads its
arrays out of one buffer that :func:`measure_and_plan_into` fills, measuring and
planning in one call, or in two when a pair needs coal. Both paths must give exactly
what :func:`plan_step` returns: the same compiled law, so equality is bitwise."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_q

from space_teleop.planner import step as step_module
from space_teleop.planner.kernels import INTERPRETED
from space_teleop.planner.planner import SOLVER_NAMES, Planner
from space_teleop.planner.step import OUTPUT_FIELDS, output_sizes
from space_teleop.planner.types import PlannerSettings


def _direct(planner: Planner, q: np.ndarray, targets, dt: float) -> step_module.StepOutputs:
    """:func:`plan_step` called as the kernels call it, after ``Planner.measure``."""
    planner.measure(q, targets)
    c = np.ascontiguousarray
    rows = len(planner.report_labels()[0])
    return step_module.plan_step(
        planner.tables, planner.work, planner.settings_record(), c(targets.p_world_ee),
        c(targets.R_world_ee), c(targets.R_world_base), c(targets.omega_ref_world),
        c(targets.v_ref_world_ee), c(targets.theta_ref), c(targets.dtheta_ref),
        np.full(rows, np.nan), dt,
    )  # fmt: skip


def _scene(planner: Planner, robot, rng: np.random.Generator):
    """A random state with the obstacle at the end effector and a target 10 cm off, so
    that clearance, joint-limit and speed rows take part."""
    q = random_q(robot, rng)
    targets = planner.default_targets(q)
    targets.obstacle_center = targets.p_world_ee + rng.normal(scale=0.1, size=3)
    targets.p_world_ee = targets.p_world_ee + rng.normal(scale=0.1, size=3)
    return q, targets


@pytest.mark.parametrize("use_gjk", [True, False], ids=["compiled-distances", "coal-pairs"])
@pytest.mark.parametrize("solver", SOLVER_NAMES)
def test_step_equals_plan_step_bitwise(robot, solver, use_gjk):
    """Every array and flag of ``Planner.step`` equals :func:`plan_step`'s, bit for bit,
    from the same state and previous command (fresh planners: the distances' warm
    starts carry history); without the compiled distances
    (``use_gjk=False``) pairs go to coal first, the second path of the step."""
    rng = np.random.default_rng(7)
    pending = 0
    for _ in range(4):
        wide = PlannerSettings(solver=solver, clearance_buffer=0.6)  # more pairs near
        planner, reference = (Planner(robot, wide, use_gjk=use_gjk) for _ in range(2))  # fresh:
        q, targets = _scene(planner, robot, rng)  # fresh: no warm start (GJK's, coal's) differs
        previous = rng.normal(scale=0.2, size=robot.n)
        planner.dtheta_prev[:] = previous
        reference.dtheta_prev[:] = previous
        result = planner.step(q, targets, 1e-3)
        ref = _direct(reference, q, targets, 1e-3)
        pending += int(planner.arrays["needs_exact"].any())
        for mine, theirs in [
            (result.dtheta, ref.dtheta),
            (result.dtheta_law, ref.dtheta_law),
            (result.omega_base_world, ref.omega_base_world),
            (result.omega_cmd_world, ref.omega_cmd_world),
            (result.attitude_error, ref.attitude_error),
            (np.concatenate((result.ee_position_error, result.ee_orientation_error)), ref.ee_error),
            (result.constraints.margin, ref.margin),
            (result.constraints.activation, ref.activation),
            (result.p_world_ee, ref.p_world_ee),
            (result.R_world_ee, ref.R_world_ee),
            (result.p_world_joints, planner.arrays["p_w"][2:]),
        ]:
            assert mine.shape == theirs.shape
            np.testing.assert_array_equal(mine, theirs)
        assert result.attitude_residual == ref.attitude_residual
        assert result.hard_stage_engaged == ref.hard_stage_engaged
        assert result.hard_stage_attitude_exact == ref.hard_stage_attitude_exact
        assert result.ee_out_of_reach == ref.ee_out_of_reach
        assert len(result.constraints.names) == ref.margin.shape[0]
    if not use_gjk and not INTERPRETED:  # compiled measuring handed pairs to coal
        assert pending > 0


def test_results_of_two_steps_do_not_share_memory(space_robot):
    """Each step's arrays are views of its own buffer: a later step changes none."""
    planner = Planner(space_robot)
    q = space_robot.q_home()
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + 0.1
    first = planner.step(q, targets, 1e-3)
    kept = first.dtheta.copy()
    second = planner.step(q, targets, 1e-3)
    assert not np.shares_memory(first.dtheta, second.dtheta)
    np.testing.assert_array_equal(first.dtheta, kept)


def test_buffer_layout_names_every_output():
    assert len(OUTPUT_FIELDS) == len(output_sizes(7, 4))
    assert sum(output_sizes(7, 4)) == 5 * 7 + 27 + 2 * 4


def _run(planner: Planner, robot, steps: int = 40) -> np.ndarray:
    """The commands of a closed-loop reach from home (joint4 in its buffer)."""
    from space_teleop.planner.simulator import Simulator

    sim, q = Simulator(robot), robot.q_home()
    planner.set_joint_range(3, robot.theta(q)[3] - 0.08, robot.upper[3])
    targets = planner.default_targets(q)
    targets.p_world_ee = targets.p_world_ee + np.array([0.1, 0.05, 0.0])
    out = []
    for _ in range(steps):
        result = planner.step(q, targets, 1e-3)
        out.append(result.dtheta)
        q = sim.step(q, result.dtheta, 1e-3)
    return np.array(out)


def test_the_compiled_entry_gives_what_the_dispatcher_gives(space_robot, monkeypatch):
    """After its first step a planner calls the step's compiled code directly (numba's
    dispatcher typed all 18 arguments each call); the commands are bit for bit those of
    calls through the dispatcher, and a change of settings looks the entry up again.
    Interpreted, there is no compiled code: no entry is looked up, the law runs as is."""
    import space_teleop.planner.planner as planner_module

    direct = Planner(space_robot)
    commands = _run(direct, space_robot)
    if INTERPRETED:
        assert direct._entry is None
    else:
        assert direct._entry not in (None, step_module.measure_and_plan_into)
    with monkeypatch.context() as m:
        m.setattr(planner_module, "_compiled_entry", lambda dispatcher, args: dispatcher)
        dispatched = Planner(space_robot)
        np.testing.assert_array_equal(_run(dispatched, space_robot), commands)
        expected = None if INTERPRETED else step_module.measure_and_plan_into
        assert dispatched._entry is expected
    direct.settings.solver = "rns-strict"  # a new revision: a new settings record
    direct._step_setup()
    assert direct._entry is None  # looked up at the next step


def test_targets_not_of_the_compiled_types_go_through_the_dispatcher(space_robot):
    """The entry unboxes arguments without checking their types: anything else than a
    ``Targets`` whose arrays have their fields' dimensions goes through the dispatcher
    (which types it, and refuses or compiles)."""
    from types import SimpleNamespace

    planner = Planner(space_robot)
    q = space_robot.q_home()
    targets = planner.default_targets(q)
    planner.step(q, targets, 1e-3)

    def refuse(*args):
        raise AssertionError("the compiled entry was called")

    planner._entry = refuse
    duck = SimpleNamespace(**{name: getattr(targets, name) for name in vars(targets)})
    assert planner.step(q, duck, 1e-3).dtheta.shape == (space_robot.n,)
    with pytest.raises(AssertionError, match="the compiled entry was called"):
        planner.step(q, targets, 1e-3)


def test_targets_note_which_arrays_have_the_compiled_types():
    """``Targets.kernel_typed``: every array field is float64 of its field's dimension;
    an array that is read-only is copied (the compiled step takes writable arrays; a
    read-only one would compile it a second time); a copy keeps its own note."""
    import copy

    from space_teleop.planner.types import Targets

    t = Targets(p_world_ee=np.zeros(3), R_world_ee=np.eye(3), R_world_base=np.eye(3))
    assert t.kernel_typed
    t.R_world_base = np.eye(3).ravel()  # 9 numbers, one dimension: not the field's
    assert not t.kernel_typed
    u = copy.copy(t)
    u.R_world_base = np.eye(3)
    assert u.kernel_typed and not t.kernel_typed
    t.R_world_base = np.eye(3, dtype=np.float32)
    assert t.kernel_typed and t.R_world_base.dtype == np.float64
    t.p_world_ee = ["x", "y", "z"]  # kept as given, for validate_targets to refuse
    assert not t.kernel_typed and t.p_world_ee == ["x", "y", "z"]
    frozen = np.zeros(3)
    frozen.flags.writeable = False
    t.p_world_ee = frozen
    assert t.kernel_typed and t.p_world_ee.flags.writeable and t.p_world_ee is not frozen
    mine = np.zeros(3)
    t.obstacle_center = mine
    assert t.obstacle_center is mine  # no copy when it already has the compiled type
