"""Every script in examples/ runs (in a subprocess, headless) and stays short and public."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import space_teleop.planner as api

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("[0-9][0-9]_*.py"))
SIX_DOF = ROOT / "tests" / "data" / "six_dof" / "six_dof.urdf"

# script -> (arguments, a regular expression its output must match)
RUNS = {
    "01_headless_reach.py": (["--out", "reach.png"], r"→ 0\.\d+ mm in 4 s"),
    "02_compare_solvers.py": (["--seconds", "3"], r"hybrid .* \d\.\d+e-0[5-9]\n"),
    "03_load_urdf.py": ([], r"space_robot\.urdf: 7 joints"),
    "04_viser_app.py": (["--headless-steps", "600"], r"600 steps: end-effector error \d\.\d mm"),
}


def test_every_example_is_listed():
    assert [p.name for p in EXAMPLES] == sorted(RUNS)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_is_short_with_main_and_public_imports(path):
    text = path.read_text()
    assert len(text.splitlines()) <= 80
    tree = ast.parse(text)
    doc = ast.get_docstring(tree)
    assert doc is not None and "\n" not in doc.strip(), "a one-line title docstring"
    assert any(isinstance(n, ast.FunctionDef) and n.name == "main" for n in tree.body)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("space_teleop"):
            assert node.module == "space_teleop.planner", node.module
            assert {a.name for a in node.names} <= set(api.__all__)
        if isinstance(node, ast.Import):
            assert not any(a.name.startswith("space_teleop") for a in node.names)


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=180
    )


@pytest.mark.parametrize("name", sorted(RUNS))
def test_example_runs(name, tmp_path):
    args, expected = RUNS[name]
    proc = _run([str(ROOT / "examples" / name), *args], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert re.search(expected, proc.stdout), proc.stdout
    if name == "01_headless_reach.py":
        assert (tmp_path / "reach.png").stat().st_size > 10_000
    if name == "04_viser_app.py":  # it bound a free loopback port and stopped
        assert re.search(r"http://127\.0\.0\.1:\d+", proc.stdout)


def test_loading_another_urdf_example(tmp_path):
    args = [str(SIX_DOF), "--ee-frame", "tool", "--package-dir", str(SIX_DOF.parents[1])]
    proc = _run([str(ROOT / "examples" / "03_load_urdf.py"), *args], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "six_dof.urdf: 6 joints, end effector 'tool'" in proc.stdout
    assert re.search(r"yaw +continuous +continuous", proc.stdout)
