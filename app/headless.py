"""Headless Chromium settings and a free-port helper, shared by tests and benchmarks."""

from __future__ import annotations

import socket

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


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that was free a moment ago (bind to port 0, read it back)."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]
