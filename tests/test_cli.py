"""The installed command: works from any directory, every subcommand answers --help."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from space_teleop.app.bench import TARGETS
from space_teleop.app.cli import SUBCOMMANDS


def _run(args: list[str], cwd, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def test_console_script_from_another_directory(tmp_path):
    """`space-teleop --help` and the default robot work outside the checkout."""
    beside = Path(sys.executable).parent / "space-teleop"  # a venv's scripts folder
    exe = str(beside) if beside.exists() else shutil.which("space-teleop")
    assert exe is not None, "the console script is not installed"
    proc = _run([exe, "--help"], tmp_path)
    assert proc.returncode == 0 and "serve" in proc.stdout
    code = (
        "from space_teleop.planner import default_robot; r = default_robot(); "
        "print(r.n, r.urdf_path.is_file(), r.ee_frame)"
    )
    proc = _run([sys.executable, "-c", code], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["7", "True", "ee"]


@pytest.mark.parametrize("command", [*sorted(SUBCOMMANDS), *(f"bench {t}" for t in TARGETS)])
def test_every_subcommand_has_help(command, capsys):
    """In process (main() as the console script calls it; the console script itself
    runs in a fresh interpreter in the test above): exit 0 and a usage line."""
    from space_teleop.app.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main([*command.split(), "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: space-teleop {command}")


def test_bench_json_lists_every_solver(tmp_path):
    """A short `bench --json` run: figures for every solver and the bare reference."""
    from space_teleop.planner.planner import SOLVER_NAMES

    args = [sys.executable, "-m", "space_teleop.app.cli", "bench", "--steps", "20", "--json"]
    proc = _run(args, tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert set(report["solvers"]) == set(SOLVER_NAMES)
    for entry in report["solvers"].values():
        assert entry["median_us"] > 0 and entry["p99_us"] >= entry["median_us"]
        assert entry["ratio_to_bare"] > 1
    assert report["bare_kinematics"]["median_us"] > 0


def test_every_subpackage_is_packaged():
    """pyproject's explicit package list names every folder that holds code (an
    __init__.py) or data (the robot's URDF and meshes): a missing code folder installs
    fine and fails only on import, in a non-editable install; a data folder missing
    from the list made setuptools print ~40 lines of warnings per folder at install."""
    import re

    root = Path(__file__).resolve().parents[1]
    text = (root / "pyproject.toml").read_text()
    block = re.search(r"^packages = \[(.*?)\]", text, re.S | re.M)
    assert block is not None
    listed = set(re.findall(r'"([^"]+)"', block.group(1)))
    found = set()
    for top in ("app", "planner", "urdf"):
        for path in (root / top).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts:
                rel = path.parent.relative_to(root / top).parts
                found.add(".".join(("space_teleop", top, *rel)))
    assert found == listed


def test_top_level_help_imports_no_subcommand(tmp_path):
    """`space-teleop --help` builds only the subcommands' names: none of their modules
    (viser, the sandbox, the sweep…) is imported, so it answers in well under a second
    of imports (3.1 s when every module was imported)."""
    code = (
        "import sys\n"
        "from space_teleop.app.cli import SUBCOMMANDS, main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "loaded = [m for m, _ in SUBCOMMANDS.values() if m in sys.modules]\n"
        "print('LOADED', loaded, 'viser' in sys.modules)\n"
    )
    proc = _run([sys.executable, "-c", code], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "LOADED [] False" in proc.stdout
