"""Headless Chromium for the loop benchmark and the browser tests."""

from __future__ import annotations

import os
import stat
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"  # Debian's chromium (the README's test command installs it)
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",  # this machine's network is closed
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def low_priority_browser(executable: str, folder: Path, pin_to_last_cpu: bool = False) -> str:
    """A wrapper script in ``folder`` (the caller removes it) that starts the browser at
    nice 19 (optionally on the last CPU)."""
    cpus = sorted(os.sched_getaffinity(0))
    pin = f"taskset -c {cpus[-1]} " if pin_to_last_cpu and len(cpus) > 1 else ""
    path = folder / "chromium"
    path.write_text(f'#!/bin/sh\nexec nice -n 19 {pin}{executable} "$@"\n')
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return str(path)
