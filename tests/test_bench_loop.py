"""The loop benchmark runs end to end with browsers attached (functional facts only).

The figures themselves (rate within 2 % of target, longest stall) depend on the machine
and are reported by ``space-teleop bench loop``, not asserted here.
"""

from __future__ import annotations

import os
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


def test_delay_run_records_and_reports(tmp_path) -> None:
    """``--delay 7 --record``: the sandbox behind a 7 s round trip, a session recorded
    during the steady phase; its temporary folders (the runs, the browser's nice
    wrapper) are removed."""
    proc = subprocess.run(
        [sys.executable, "-m", "space_teleop.app.cli", "bench", "loop", "--clients", "1"]
        + ["--seconds", "1.5", "--delay", "7", "--record"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "TMPDIR": str(tmp_path)},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    ours = sorted(
        p.name for p in tmp_path.iterdir() if p.name.startswith(("space-teleop-", "bench-"))
    )
    assert ours == [], ours
    out = proc.stdout
    assert re.search(r"steady 1.5 s: achieved ([\d.]+) Hz", out), out
    recorded = re.search(r"^recorded ([\d.]+) s of session \((\d+) bytes\)", out, re.MULTILINE)
    assert recorded is not None and float(recorded[1]) > 1.0 and int(recorded[2]) > 0, out


def test_side_by_side_table() -> None:
    from space_teleop.app.bench.loop import Run, side_by_side
    from space_teleop.app.loop.statistics import idle_stats

    stats = idle_stats(1000.0)._replace(
        achieved_rate=999.5, step_median_us=120.0, step_p99_us=310.0, max_stall_ms=2.5,
        overruns=1, late_ticks=3,
    )  # fmt: skip
    table = side_by_side(
        [Run("no link", stats, 999.9, None), Run("7 s round trip", stats, 998.0, 9.5)], 1000.0
    )
    lines = table.splitlines()
    assert lines[0].split() == ["no", "link", "7", "s", "round", "trip"]
    assert lines[1].split()[-2:] == ["999.5", "999.5"]
    assert "99.99" in lines[3] and "99.80" in lines[3]
    assert lines[-1].split()[-2:] == ["-", "9.5"]
    assert len({len(line) for line in lines}) == 1  # aligned columns
