"""``space-teleop bench loop``: the real-time loop with browsers attached.

Starts the sandbox on a free port, connects N headless Chromium pages (default 3),
runs the loop for a while (default 10 s at 1 kHz) and prints the achieved rate, the
planner + simulator step time (median / p99), the longest gap between two ticks and
the overruns, for the connection phase and for the steady phase separately.

The browsers run at the lowest CPU priority (``nice 19``; with ``--pin-browsers`` also
on the last CPU only) in small 480×360 viewports: they stand for viewers on other
machines, and software WebGL on the server's own cores would otherwise measure the
renderer, not the loop.

``--delay S`` runs the sandbox behind a simulated link of round trip S (split
evenly); ``--compare-delay S`` runs twice in one call, without a link and with S, and
prints the two side by side; ``--record`` records a session (app/sandbox/record_panel.py)
during each steady phase. A circle preset runs during the steady phase (with a link: the
phantom predicts it, the commands travel the uplink).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, NamedTuple

from ..link.model import LinkSettings
from ..options import add_algorithm_option, add_rate_option, add_robot_options, load_robot
from ..sandbox.net import free_port
from ..sandbox.server import Sandbox
from .browser import CHROMIUM, CHROMIUM_ARGS, low_priority_browser


def report(label: str, st) -> str:
    pct = 100.0 * st.achieved_rate / st.target_rate
    return (
        f"{label}: achieved {st.achieved_rate:.1f} Hz ({pct:.2f} % of {st.target_rate:.0f}) · "
        f"step median {st.step_median_us:.0f} µs · p99 {st.step_p99_us:.0f} µs · "
        f"max stall {st.max_stall_ms:.2f} ms · overruns {st.overruns} · "
        f"late ticks {st.late_ticks} · steps {st.steps}"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--clients", type=int, default=3, help="browsers (default 3)")
    parser.add_argument("--seconds", type=float, default=10.0, help="steady phase [s]")
    add_rate_option(parser)
    parser.add_argument("--publish-rate", type=float, default=30.0, help="[Hz]")
    add_algorithm_option(parser)
    add_robot_options(parser)
    parser.add_argument("--chromium", default=CHROMIUM, help="browser executable")
    parser.add_argument(
        "--pin-browsers", action="store_true", help="run the browsers on the last CPU only"
    )
    parser.add_argument("--no-browser-nice", action="store_true", help="browsers at nice 0")
    delay = parser.add_mutually_exclusive_group()
    delay.add_argument(
        "--delay", type=float, default=None, metavar="S", help="a simulated link, round trip [s]"
    )
    delay.add_argument(
        "--compare-delay",
        type=float,
        default=None,
        metavar="S",
        help="two runs: no link, then a round trip of S [s]; printed side by side",
    )
    parser.add_argument(
        "--record", action="store_true", help="record a session during each steady phase"
    )


class Run(NamedTuple):
    """One measured run: the steady phase's statistics and its step count over time."""

    label: str
    steady: Any  # LoopStats
    rate_hz: float  # steps over the run / its duration
    recorded_s: float | None  # [s] of session recorded (None: not recording)


def run(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="space-teleop-bench-") as folder:
        executable = args.chromium
        if not args.no_browser_nice:
            executable = low_priority_browser(args.chromium, Path(folder), args.pin_browsers)
        return _run(args, executable)


def _run(args: argparse.Namespace, executable: str) -> int:
    if args.compare_delay is not None:
        plans = [("no link", None), (f"{args.compare_delay:g} s round trip", args.compare_delay)]
    elif args.delay is not None:
        plans = [(f"{args.delay:g} s round trip", args.delay)]
    else:
        plans = [("no link", None)]
    runs = []
    for label, delay in plans:
        if len(plans) > 1:
            print(f"--- {label}", flush=True)
        runs.append(measure(args, executable, label, delay))
    if len(runs) > 1:
        print(side_by_side(runs, args.rate))
    return 0


def measure(args: argparse.Namespace, executable: str, label: str, delay: float | None) -> Run:
    from playwright.sync_api import sync_playwright

    link = None if delay is None else LinkSettings.from_options(delay=delay)
    runs_dir = Path(tempfile.mkdtemp(prefix="bench-loop-runs-")) if args.record else None
    sandbox = Sandbox(
        load_robot(args),
        port=free_port(),
        rate=args.rate,
        publish_rate=args.publish_rate,
        algorithm=args.algorithm,
        link=link,
        runs_dir=runs_dir,
    )
    sandbox.start()
    recorded = None
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
            time.sleep(1.0)
            sandbox.loop.reset_stats()
            start = time.monotonic()
            pages = []
            for _ in range(args.clients):
                page = browser.new_page(viewport={"width": 480, "height": 360})
                page.goto(sandbox.url)
                pages.append(page)
            for page in pages:
                page.get_by_text("Algorithm").first.wait_for(timeout=120_000)
            assert sandbox.server is not None and sandbox.gui is not None
            while len(sandbox.server.get_clients()) < args.clients:
                if time.monotonic() - start > 60:
                    raise SystemExit("browsers did not connect within 60 s")
                time.sleep(0.1)
            time.sleep(1.0)
            connect = sandbox.loop.stats()
            print(f"{args.clients} clients connected in {time.monotonic() - start:.1f} s")
            print(report("connection phase", connect))
            sandbox.loop.start_preset("circle", sandbox.loop.snapshot.result.p_world_ee)
            if args.record:
                sandbox.gui.recording.start()
            sandbox.loop.reset_stats()
            time.sleep(0.5)  # the reset reaches the loop; a fresh statistics message
            first = sandbox.loop.stats()
            time.sleep(args.seconds)
            steady = sandbox.loop.stats()
            deadline = time.monotonic() + 10.0  # statistics arrive periodically: a fresh one
            while steady.measured_at - first.measured_at < 0.95 * args.seconds:
                if time.monotonic() > deadline:
                    break
                time.sleep(0.05)
                steady = sandbox.loop.stats()
            elapsed = steady.measured_at - first.measured_at  # both stamped by the loop
            rate = (steady.steps - first.steps) / elapsed
            print(report(f"steady {args.seconds:g} s", steady))
            print(
                f"steps over the run: {steady.steps - first.steps} in {elapsed:.2f} s = "
                f"{rate:.1f} Hz ({100.0 * rate / args.rate:.2f} % of target) · clients "
                f"{len(sandbox.server.get_clients())} · sim lag {steady.lag_s * 1e3:.1f} ms"
            )
            if args.record:
                session = sandbox.gui.recording.session
                writer = sandbox.gui.recording.stop()
                if writer is not None:
                    writer.join(120.0)
                recorded = None if session is None else session.duration_s  # all chunks in
                size = sum(f.stat().st_size for d in sandbox.gui.recording.saved
                           for f in d.iterdir())  # fmt: skip
                print(f"recorded {recorded or 0.0:.1f} s of session ({size} bytes)")
            browser.close()
    finally:
        sandbox.stop()
        if runs_dir is not None:  # the recording was for its cost only
            shutil.rmtree(runs_dir, ignore_errors=True)
    return Run(label, steady, rate, recorded)


def side_by_side(runs: list[Run], target_hz: float) -> str:
    """The runs' steady-phase figures as a table, one column per run."""
    rows = [
        ("achieved rate [Hz]", lambda r: f"{r.steady.achieved_rate:.1f}"),
        ("steps / s over the run", lambda r: f"{r.rate_hz:.1f}"),
        ("% of target", lambda r: f"{100.0 * r.rate_hz / target_hz:.2f}"),
        ("step median [µs]", lambda r: f"{r.steady.step_median_us:.0f}"),
        ("step p99 [µs]", lambda r: f"{r.steady.step_p99_us:.0f}"),
        ("max stall [ms]", lambda r: f"{r.steady.max_stall_ms:.2f}"),
        ("overruns", lambda r: f"{r.steady.overruns}"),
        ("late ticks", lambda r: f"{r.steady.late_ticks}"),
        ("recorded [s]", lambda r: "-" if r.recorded_s is None else f"{r.recorded_s:.1f}"),
    ]
    width = max(len(name) for name, _ in rows)
    cols = [max(len(r.label), 10) for r in runs]
    head = "  ".join(r.label.rjust(c) for r, c in zip(runs, cols, strict=True))
    lines = [" " * width + "  " + head]
    for name, cell in rows:
        values = "  ".join(cell(r).rjust(c) for r, c in zip(runs, cols, strict=True))
        lines.append(f"{name.ljust(width)}  {values}")
    return "\n".join(lines)
