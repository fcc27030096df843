"""``space-teleop compare`` writes a readable table and the JSON behind it."""

from __future__ import annotations

import json
from pathlib import Path

from space_teleop.app.cli import main


def test_compare_small(tmp_path: Path):
    out = tmp_path / "cmp"
    args = ["compare", "--scenarios", "reach-return,singularity", "--algorithms", "hybrid,ee-only"]
    assert main([*args, "--duration", "0.3", "--rate", "200", "--out", str(out)]) == 0
    data = json.loads((out / "comparison.json").read_text())
    assert data["meta"]["rate_hz"] == 200 and data["meta"]["runs"] == 4
    assert set(data["results"]) == {"reach-return", "singularity"}
    hybrid = data["results"]["reach-return"]["hybrid"]
    assert hybrid["joint_limit_violations"]["count"] == 0
    md = (out / "comparison.md").read_text()
    assert "### singularity" in md and "## Overview" in md and "**200 Hz**" in md
    rows = [line for line in md.splitlines() if line.startswith("| `")]
    assert sum(r.startswith("| `hybrid` |") for r in rows) == 2  # one per scenario table
    assert sum(r.startswith("| `ee-only` |") for r in rows) == 2
    assert "| singularity | " in md  # overview rows
    assert '`{"hard_stage": false}`' in md


def test_compare_rejects_unknown_solver(tmp_path: Path, capsys):
    assert main(["compare", "--algorithms", "magic", "--out", str(tmp_path / "x")]) == 2
    assert "unknown algorithm 'magic'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_readme_table_is_the_generated_one(tmp_path: Path):
    """The README quotes compare's overview table; --readme rewrites it from a run."""
    from space_teleop.app.headless.compare import README_BEGIN, overview_table, readme_begin

    root = Path(__file__).resolve().parents[1]
    committed = (root / "static" / "comparison.md").read_text()
    readme = (root / "README.md").read_text()
    assert f"{README_BEGIN}\n{overview_table(committed)}<!--" in readme
    panda = (root / "static" / "comparison-panda.md").read_text()
    assert f"{readme_begin('panda')}\n{overview_table(panda)}<!--" in readme
    assert "--arm panda" in panda and "Joint-limit violations" in panda
    scenarios = root / "app" / "scenarios" / "README.md"
    assert "988 rad/s" not in scenarios.read_text()  # no stale copy of the figures

    mine = tmp_path / "notes.md"
    mine.write_text(f"intro\n{README_BEGIN}\n| old |\n<!-- end of generated table -->\nrest\n")
    args = ["compare", "--scenarios", "reach-return", "--algorithms", "hybrid,ee-only"]
    out = tmp_path / "cmp"
    assert main([*args, "--duration", "0.2", "--out", str(out), "--readme", str(mine)]) == 0
    text = mine.read_text()
    assert "| old |" not in text and text.startswith("intro\n") and text.endswith("rest\n")
    assert overview_table((out / "comparison.md").read_text()) in text
    assert "| reach-return | " in text


def test_hybrid_tracks_at_least_as_well_as_rns_strict(tmp_path: Path):
    """The issue's bar at 1 kHz on the full scenarios: `hybrid`'s RMS end-effector error
    ≤ `rns-strict`'s on reach-return, circle, joint-limits and clearance-wander. Where no
    constraint acts the two laws agree to ~1e-9 relative (different formulas, rounding
    over 12 000 steps), so ≤ is checked with 1e-6 relative slack; the floor damping
    without refinement was 5 % behind (12.3 vs 11.7 µm on reach-return)."""
    out = tmp_path / "cmp"
    scenarios = "reach-return,circle,joint-limits,clearance-wander"
    args = ["compare", "--scenarios", scenarios, "--algorithms", "hybrid,rns-strict"]
    assert main([*args, "--out", str(out)]) == 0
    results = json.loads((out / "comparison.json").read_text())["results"]
    for scenario, by_solver in results.items():
        hybrid = by_solver["hybrid"]["ee_pos_err_mm"]["rms"]
        strict = by_solver["rns-strict"]["ee_pos_err_mm"]["rms"]
        assert hybrid <= strict * (1 + 1e-6), (scenario, hybrid, strict)
        assert by_solver["hybrid"]["joint_limit_violations"]["count"] == 0
