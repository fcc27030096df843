"""``space-teleop serve`` as a real process in its own group, for tests that need one."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

from space_teleop.app.sandbox.net import free_port


def ctrl_c_default() -> None:
    """``preexec_fn`` of a ``serve`` the test stops with Ctrl-C (SIGINT): a shell that
    starts the test run in the background has SIGINT ignored, children inherit that, and
    Python then never raises KeyboardInterrupt (serve, rightly, keeps the ignore)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextlib.contextmanager
def serve_process(args: list[str], start_timeout: float, stop_timeout: float) -> Iterator[str]:
    """``serve ARGS`` on 127.0.0.1 and a free port; yields its URL once announced, then
    stops it with SIGINT (exit status 0 asserted) and kills the whole group, the spawned
    loop process included, whatever happened."""
    port = free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    argv = [sys.executable, "-m", "space_teleop.app.cli", "serve", *args, "--port", str(port)]
    process = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        start_new_session=True, preexec_fn=ctrl_c_default,
    )  # fmt: skip
    try:
        deadline, lines = time.monotonic() + start_timeout, []
        assert process.stdout is not None
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "sandbox on http://127.0.0.1:" in line:
                break
        assert any(f"sandbox on http://127.0.0.1:{port}" in x for x in lines), "".join(lines)
        yield f"http://127.0.0.1:{port}"
        os.killpg(process.pid, signal.SIGINT)
        try:
            code = process.wait(timeout=stop_timeout)
        except subprocess.TimeoutExpired:
            hung = f"serve did not stop in {stop_timeout} s\n{stacks(process)}"
            raise AssertionError(hung) from None
        assert code == 0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(10)


def dump_stacks(pid: int) -> None:
    """Have a hung ``serve`` write every thread's stack to its stderr (its faulthandler
    on SIGUSR1) and give it a second to do so."""
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGUSR1)
        time.sleep(1.0)


def stacks(process: subprocess.Popen) -> str:
    """A hung ``serve``'s threads (:func:`dump_stacks`) and its last output; it is killed."""
    dump_stacks(process.pid)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(10)
    out = process.stdout.read() if process.stdout is not None else ""
    return out[-12_000:]
