"""The loop benchmark runs end to end with browsers attached (functional facts only).

The figures themselves (rate within 2 % of target, longest stall) depend on the machine
and are reported by ``space-teleop bench loop``, not asserted here.
"""

from __future__ import annotations

import re
import subprocess
import sys


def test_bench_with_three_clients_reports_its_figures() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "space_teleop.app.cli", "bench", "loop", "--clients", "3"]
        + ["--seconds", "2"],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    assert "3 clients connected" in out
    steady = re.search(r"steady 2 s: achieved ([\d.]+) Hz .* max stall ([\d.]+) ms", out)
    assert steady is not None, out
    run = re.search(r"steps over the run: (\d+) in ([\d.]+) s .* clients (\d+)", out)
    assert run is not None, out
    steps, seconds, clients = int(run[1]), float(run[2]), int(run[3])
    assert clients == 3  # all still connected at the end
    assert steps > 0 and seconds > 1.5  # the loop ran while they watched
