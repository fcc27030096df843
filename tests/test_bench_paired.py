"""``bench paired`` (app/bench/paired.py): checkouts timed in turns (functional facts only:
the figures depend on the machine and are printed, not asserted)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import space_teleop.planner

# the installed package as a checkout (app/, planner/, urdf/): it runs as installed, on
# the kernels the session compiled (another path would compile them again)
INSTALLED = Path(space_teleop.planner.__file__).resolve().parents[1]


def _bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "space_teleop.app.cli", "bench", "paired", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_this_checkout_against_itself_prints_a_ratio_per_side() -> None:
    proc = _bench("--against", f"self={INSTALLED}", "--turns", "3", "--steps", "20")
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = {line.split()[0]: line for line in proc.stdout.splitlines() if "turn medians" in line}
    assert set(lines) == {"self", "now"}, proc.stdout
    assert "× self: median 1.000" in lines["self"]  # the reference, against itself
    ratio = re.search(r"× self: median ([\d.]+)", lines["now"])
    assert ratio is not None and 0.0 < float(ratio[1]) < 100.0, lines["now"]


def test_a_folder_that_is_not_a_checkout_is_one_clear_line(tmp_path: Path) -> None:
    (tmp_path / "planner").mkdir()
    proc = _bench("--against", f"old={tmp_path}")
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines()[-1] == (
        f"space-teleop bench paired: {tmp_path.resolve()} has no app, urdf/"
    )
    proc = _bench("--against", "no-equals-sign")
    assert "needs LABEL=DIR" in proc.stderr
