"""``space-teleop bench server``: start-up, flood and stop figures of ``serve``, printed.

Starts ``space-teleop serve`` in a session of its own (``--cold``: with an empty kernel
cache), times the first page and the switch to the compiled planner, then floods it
from one websocket client (``--flood-rate`` target updates per second for
``--flood-seconds``) while a second client watches, and reports the watcher's frame
rate, the loop's longest gap (from the Loop tab), the server's memory and how far
behind it fell; finally SIGTERM and the time until every process is gone.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

from ..sandbox.net import free_port


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cold", action="store_true", help="start with an empty kernel cache")
    parser.add_argument("--flood-rate", type=float, default=5000.0, help="[messages/s]")
    parser.add_argument("--flood-seconds", type=float, default=10.0, help="[s] (0: no flood)")
    parser.add_argument("--timeout", type=float, default=300.0, help="[s] for the compile")


class _Client:
    """A raw viser websocket client; optionally decodes what it receives."""

    def __init__(self, port: int, decode: bool = False) -> None:
        import msgspec
        import viser
        import zstandard
        from websockets.sync.client import connect

        self._msgpack = msgspec.msgpack
        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
        )
        self.decode = decode
        self.frames = 0
        self.loop_text = ""  # the latest Loop-tab text seen
        self.ee_positions: list[tuple[float, tuple[float, ...]]] = []  # (t, position)
        self._zstd = zstandard.ZstdDecompressor()
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()
        self.send(
            {
                "type": "ViewerCameraMessage",
                "wxyz": [1.0, 0.0, 0.0, 0.0],
                "position": [1.2, -5.6, 3.0],
                "fov": 1.0,
                "near": 0.01,
                "far": 100.0,
                "image_height": 480,
                "image_width": 640,
                "look_at": [1.9, 0.0, 0.3],
                "up_direction": [0.0, 0.0, 1.0],
            }
        )

    def send(self, message: dict[str, Any]) -> None:
        self.ws.send(self._msgpack.encode(message))

    def _drain(self) -> None:
        try:
            while True:
                frame = self.ws.recv()
                self.frames += 1
                if self.decode:
                    self._read(frame)  # type: ignore[arg-type]
        except Exception:  # closed
            return

    def _read(self, frame: bytes) -> None:
        size = int.from_bytes(frame[8:16], "little")
        inner = self._msgpack.decode(self._zstd.decompress(frame[16 : 16 + size]))
        now = time.monotonic()
        for m in inner["messages"]:
            kind = m.get("type")
            if kind == "SetPositionMessage" and m.get("name") == "/targets/ee":
                self.ee_positions.append((now, tuple(m["position"])))
                del self.ee_positions[:-50]
            elif kind == "GuiUpdateMessage":
                for content in m.get("updates", {}).values():  # markdown: its source
                    if isinstance(content, str) and "longest gap" in content:
                        self.loop_text = content

    def close(self) -> None:
        self.ws.close()


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def _session(sid: int) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2 :].split()
            if int(fields[3]) == sid and fields[0] != "Z":
                pids.append(int(entry.name))
    return pids


def _longest_gap(text: str) -> float:
    found = re.search(r"longest gap ([\d.]+) ms", text)
    return float(found[1]) if found else math.nan


def _wait(condition: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return False


def run(args: argparse.Namespace) -> int:
    port = free_port()
    env = dict(os.environ)
    cache = None
    if args.cold:
        cache = tempfile.TemporaryDirectory(prefix="space-teleop-cold-")
        env["SPACE_TELEOP_CACHE"] = cache.name
        env.pop("NUMBA_CACHE_DIR", None)
    log_dir = tempfile.TemporaryDirectory(prefix="space-teleop-bench-")
    log_path = Path(log_dir.name) / "serve.log"
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "space_teleop.app.cli", "serve", "--port", str(port)],
        stdout=log_path.open("w"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env=env,
    )

    def answers() -> bool:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1.0) as r:
                return r.status == 200
        except OSError:
            return False

    try:
        if not _wait(answers, args.timeout):
            print("the page never answered", _tail(log_path), sep="\n", file=sys.stderr)
            return 1
        first_page = time.monotonic() - t0
        print(f"{'cold' if args.cold else 'warm'} start: first page after {first_page:.1f} s")
        if not _wait(lambda: "compiled planner active" in log_path.read_text(), args.timeout):
            print("the compiled planner never took over", _tail(log_path), sep="\n",
                  file=sys.stderr)  # fmt: skip
            return 1
        print(f"compiled planner active after {time.monotonic() - t0:.1f} s")
        if args.flood_seconds > 0:
            _flood(proc.pid, port, args.flood_rate, args.flood_seconds)
        t_stop = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _wait(lambda: not _session(proc.pid), 10.0)
        print(
            f"SIGTERM: every process gone after {time.monotonic() - t_stop:.2f} s "
            f"(exit status {proc.wait(5.0)})"
        )
        size = log_path.stat().st_size
        print(f"server log: {size} bytes")
        return 0
    finally:
        for pid in _session(proc.pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if cache is not None:
            cache.cleanup()
        log_dir.cleanup()


def _tail(log_path: Path, lines: int = 20) -> str:
    """The server log's last lines (its folder is removed when the run ends)."""
    text = log_path.read_text(errors="replace").splitlines()[-lines:]
    return "server log, last lines:\n" + "\n".join(text)


def _flood(pid: int, port: int, rate: float, seconds: float) -> None:
    watcher = _Client(port, decode=True)
    flooder = _Client(port)
    time.sleep(2.0)
    gap_before = _longest_gap(watcher.loop_text)
    rss_before = _rss_mb(pid)
    frames0, t0 = watcher.frames, time.monotonic()
    sent, last = 0, (2.0, 0.0, 0.5)
    while time.monotonic() - t0 < seconds:
        for _ in range(50):
            sent += 1
            last = (2.0, 0.2 * math.sin(sent * 1e-3), 0.5)
            flooder.send(
                {
                    "type": "TransformControlsUpdateMessage",
                    "name": "/targets/ee",
                    "wxyz": [1.0, 0.0, 0.0, 0.0],
                    "position": list(last),
                }
            )
        time.sleep(max(0.0, t0 + sent / rate - time.monotonic()))
    t_end = time.monotonic()
    fps = (watcher.frames - frames0) / (t_end - t0)
    rss_flood = _rss_mb(pid)

    def caught_up() -> bool:
        return any(
            t >= t_end and all(abs(a - b) < 1e-4 for a, b in zip(p, last, strict=True))
            for t, p in list(watcher.ee_positions)
        )

    behind = time.monotonic() - t_end if _wait(caught_up, 30.0) else math.inf
    time.sleep(1.0)
    gap_after = _longest_gap(watcher.loop_text)
    flooder.close()
    time.sleep(1.0)
    rss_after = _rss_mb(pid)
    watcher.close()
    print(f"flood: {sent} target updates in {t_end - t0:.1f} s ({sent / (t_end - t0):.0f}/s)")
    print(f"  watcher: {fps:.1f} frames/s during the flood")
    print(
        f"  loop longest gap: {gap_before:.1f} ms before, {gap_after:.1f} ms after "
        "(since the compiled loop started)"
    )
    print(f"  last flood target shown to the watcher {behind:.2f} s after the flood ended")
    print(
        f"  server memory: {rss_before:.0f} MB before, {rss_flood:.0f} MB at the end, "
        f"{rss_after:.0f} MB after the flooder left"
    )
