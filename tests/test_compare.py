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
