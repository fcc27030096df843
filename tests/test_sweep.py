"""``space-teleop sweep`` (app/headless/sweep.py): the table, the JSON, Ray = processes."""

from __future__ import annotations

import json
from pathlib import Path

from space_teleop.app.cli import main

TINY = ["sweep", "--count", "3", "--seed", "4", "--radius", "0.15", "--move", "1.0",
        "--hold", "0.5", "--solvers", "hybrid,chiaverini"]  # fmt: skip


def _episodes(out: Path) -> dict[tuple[str, int], dict]:
    data = json.loads((out / "sweep.json").read_text())
    return {(r["solver"], r["target"]): r for r in data["episodes"]}


def test_sweep_writes_every_episode_and_a_table(tmp_path: Path):
    out = tmp_path / "local"
    assert main([*TINY, "--workers", "2", "--out", str(out)]) == 0
    episodes = _episodes(out)
    assert sorted(episodes) == [(s, i) for s in ("chiaverini", "hybrid") for i in range(3)]
    for r in episodes.values():
        assert r["position_violations"] == r["speed_violations"] == 0
        assert r["acceleration_violations"] == 0
        assert r["max_command_change_ratio"] <= 1.0 + 1e-6
    summary = json.loads((out / "sweep.json").read_text())["summary"]
    share = sum(r["end_error"] < 5e-3 for (s, _), r in episodes.items() if s == "hybrid") / 3
    assert summary["hybrid"]["share_within_5mm"] == share
    table = (out / "sweep.md").read_text()
    assert "| `hybrid` |" in table and "| `chiaverini` |" in table
    # the header is the command that made the table (not where it was written, nor how)
    made_by = ("`space-teleop sweep --count 3 --seed 4 --radius 0.15 --move 1 --hold 0.5 "
               "--solvers hybrid,chiaverini` on space_robot.urdf")  # fmt: skip
    assert table.startswith(made_by)


def test_ray_runs_the_same_episodes(tmp_path: Path):
    """On a local Ray instance (``--ray local``) the episodes are those of the process
    pool, bit for bit: each is deterministic and independent of where it runs."""
    pool, on_ray = tmp_path / "pool", tmp_path / "ray"
    assert main([*TINY, "--workers", "1", "--out", str(pool)]) == 0
    assert main([*TINY, "--ray", "local", "--out", str(on_ray)]) == 0
    a, b = _episodes(pool), _episodes(on_ray)
    assert a.keys() == b.keys()
    for key in a:
        assert a[key]["end_error"] == b[key]["end_error"]
        assert a[key]["max_attitude_error_deg"] == b[key]["max_attitude_error_deg"]


def test_sweep_on_another_robot(tmp_path: Path):
    """``--robot`` (six joints, a prismatic one): the JSON records the robot's options."""
    data = Path(__file__).parent / "data"
    robot = ["--robot", str(data / "six_dof" / "six_dof.urdf"), "--ee-frame", "tool",
             "--package-dir", str(data)]  # fmt: skip
    out = tmp_path / "six"
    assert main([*TINY, *robot, "--workers", "1", "--out", str(out)]) == 0
    assert len(_episodes(out)) == 6
    assert "six_dof.urdf" in (out / "sweep.json").read_text()
    assert "--robot " in (table := (out / "sweep.md").read_text()) and "--ee-frame tool" in table


def test_ceiling_searches_the_unreached_targets_with_the_budget_given(tmp_path: Path):
    """``--ceiling``: every target no prioritised solver reached is searched, with at most
    ``--ceiling-candidates`` reconfigurations each (stopping at the first success), and
    the ceiling counts both kinds of success."""
    out = tmp_path / "ceil"
    args = [*TINY, "--move", "0.3", "--ceiling", "--ceiling-candidates", "2"]
    assert main([*args, "--workers", "1", "--out", str(out)]) == 0
    data = json.loads((out / "sweep.json").read_text())
    ceiling = data["ceiling"]
    by_law = {r["target"] for r in data["episodes"]
              if r["solver"] == "hybrid" and r["end_error"] < 5e-3}  # fmt: skip
    assert set(ceiling["by_solvers"]) == by_law
    searched = [r["target"] for r in ceiling["episodes"]]
    assert searched  # a 0.3 s move leaves targets to search (all three, at this seed)
    assert sorted(searched) == sorted(set(range(3)) - by_law)
    assert ceiling["searched"] == len(searched)
    assert all(1 <= r["candidates_tried"] <= 3 for r in ceiling["episodes"])  # law + 2
    found = {r["target"] for r in ceiling["episodes"] if r["end_error"] < 5e-3}
    assert set(ceiling["by_planner"]) == found
    assert ceiling["share"] == (len(by_law) + len(found)) / 3
    table = (out / "sweep.md").read_text()
    assert "--ceiling --ceiling-candidates 2" in table.splitlines()[0]
    assert "with 2 reconfigurations on the others" in table


def test_header_names_the_mode_and_the_ceiling():
    """A planned-mode or ceiling table says so in its first line (they differ from the
    law's table for the same seed)."""
    import argparse

    from space_teleop.app.headless.sweep import add_arguments, command_line

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    line = command_line(parser.parse_args(["--out", "x", "--seed", "17", "--mode", "planned",
                                           "--ceiling", "--workers", "2"]))  # fmt: skip
    assert line == "space-teleop sweep --count 100 --seed 17 --mode planned --ceiling"


def test_bad_solver_is_a_clear_error(tmp_path: Path, capsys):
    assert main(["sweep", "--solvers", "magic", "--out", str(tmp_path / "x")]) == 2
    assert "magic" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
