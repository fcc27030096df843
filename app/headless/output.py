"""Output directories of headless runs, and a terminal progress bar.

A run writes into a temporary directory next to ``--out`` (:func:`prepare_out`) that
is renamed into place only when everything is written (:func:`commit`), so a failed or
interrupted run never leaves a directory that looks complete.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

from ..errors import AppError

# A directory holding one of these is an earlier output and may be replaced.
MARKERS = ("summary.json", "comparison.json", "demo.json", "sweep.json")


LOG_EVERY_S = 30.0  # [s] between two progress lines when stderr is not a terminal


class Progress:
    """Progress on stderr: one ``\\r`` line on a terminal; otherwise (a log, CI) a plain
    line every :data:`LOG_EVERY_S` seconds, so a short run stays silent and a long one is
    seen to advance."""

    def __init__(
        self, label: str, total: int, enabled: bool | None = None, log_every_s: float = LOG_EVERY_S
    ) -> None:
        self.label, self.total = label, max(int(total), 1)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.log_every_s = log_every_s
        self._start = self._logged = time.monotonic()
        self._last = -1.0
        self._told = False  # a plain line was written (not a terminal)

    def update(self, done: int) -> None:
        now = time.monotonic()
        if not self.enabled:
            if now - self._logged >= self.log_every_s:
                self._logged, self._told = now, True
                self._line(done, now)
            return
        if now - self._last < 0.1 and done < self.total:
            return
        self._last = now
        frac = done / self.total
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}%")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
        elif self._told:  # a log that showed progress also shows the end
            self._line(self.total, time.monotonic())

    def _line(self, done: int, now: float) -> None:
        elapsed = now - self._start
        sys.stderr.write(
            f"{self.label}: {done}/{self.total} ({100 * done / self.total:.0f} %), "
            f"{elapsed:.0f} s\n"
        )
        sys.stderr.flush()


def prepare_out(out: Path) -> Path:
    """A fresh temporary directory next to ``out`` (renamed into place by :func:`commit`)."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    if out.exists() and not out.is_dir():
        raise AppError(f"--out '{out}' exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not any((out / m).exists() for m in MARKERS):
        raise AppError(
            f"--out '{out}' is a non-empty directory that is not an earlier space-teleop "
            "output (it would be replaced): choose a new or empty directory"
        )
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=parent))


def commit(tmp: Path, out: Path) -> None:
    """Replace ``out`` by the finished ``tmp`` (the old ``out`` is removed last)."""
    out = Path(out)
    old = None
    if out.exists():
        old = out.with_name(f".{out.name}.old-{time.time_ns()}")
        out.rename(old)
    tmp.chmod(0o755)  # mkdtemp makes it private
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
