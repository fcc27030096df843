"""Compile (or load) the planner's kernels before the first step, telling the user if slow.

Numba compiles the kernels on first use and caches them on disk; after a fresh
install that takes about 90 s once (2-vCPU machine). Commands call
:func:`prepare_kernels` after validating their inputs, so a bad argument is reported at
once and a real-time loop never stalls on its first step.
"""

from __future__ import annotations

import sys
import threading
import time

NOTICE_AFTER_S = 1.0  # say something if the kernels are not ready by then
PROGRESS_EVERY_S = 15.0  # [s] between two "still compiling" lines
_ready = False


def prepare_kernels() -> None:
    """Compile or load the kernels once per process; a note on stderr if it takes > 1 s."""
    global _ready
    if _ready:
        return
    from space_teleop.planner.warmup import warm_up

    done = threading.Event()
    told = threading.Event()

    def notice() -> None:
        if done.wait(NOTICE_AFTER_S):
            return
        told.set()
        print(
            "space-teleop: compiling the planner's kernels "
            "(first run after install only, about 90 s; longer on a busy machine)…",
            file=sys.stderr,
            flush=True,
        )
        t0 = time.monotonic()
        while not done.wait(PROGRESS_EVERY_S):  # progress, so a long wait is not a hang
            print(
                f"space-teleop: still compiling … {time.monotonic() - t0 + NOTICE_AFTER_S:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    watcher = threading.Thread(target=notice, daemon=True)
    watcher.start()
    try:
        seconds = warm_up()
    finally:
        done.set()
        watcher.join()
    _ready = True
    if told.is_set():
        print(f"space-teleop: kernels ready in {seconds:.0f} s", file=sys.stderr, flush=True)
