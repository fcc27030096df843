"""``space-teleop bench loop``: the real-time loop with browsers attached.

Starts the sandbox on a free port, connects N headless Chromium pages (default 3),
runs the loop for a while (default 10 s at 1 kHz) and prints the achieved rate, the
planner + simulator step time (median / p99), the longest gap between two ticks and
the overruns, for the connection phase and for the steady phase separately.

The browsers run at the lowest CPU priority (``nice 19``; with ``--pin-browsers`` also
on the last CPU only) in small 480×360 viewports: they stand for viewers on other
machines, and software WebGL on the server's own cores would otherwise measure the
renderer, not the loop.
"""

from __future__ import annotations

import argparse
import time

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


def run(args: argparse.Namespace) -> int:
    from playwright.sync_api import sync_playwright

    executable = args.chromium
    if not args.no_browser_nice:
        executable = low_priority_browser(args.chromium, args.pin_browsers)
    sandbox = Sandbox(
        load_robot(args),
        port=free_port(),
        rate=args.rate,
        publish_rate=args.publish_rate,
        algorithm=args.algorithm,
    )
    sandbox.start()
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
            assert sandbox.server is not None
            while len(sandbox.server.get_clients()) < args.clients:
                if time.monotonic() - start > 60:
                    raise SystemExit("browsers did not connect within 60 s")
                time.sleep(0.1)
            time.sleep(1.0)
            connect = sandbox.loop.stats()
            print(f"{args.clients} clients connected in {time.monotonic() - start:.1f} s")
            print(report("connection phase", connect))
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
            browser.close()
    finally:
        sandbox.stop()
    return 0
