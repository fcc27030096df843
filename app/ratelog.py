"""Logging that cannot be flooded: a repeated message is logged once, then counted.

:class:`ThrottledLog` writes the first occurrence of each key, counts the repeats for
``interval`` seconds and then writes one summary line ("… 4 999 more times in 5 s").
Every argument is cut to :data:`SNIPPET` characters, so a client's 5 MB value can never
reach the log (or a browser) whole.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

SNIPPET = 80  # [characters] longest piece of a foreign value ever logged or shown


def snippet(value: Any, limit: int = SNIPPET) -> str:
    """``repr(value)`` cut to ``limit`` characters (the cut marked with its full length)."""
    if isinstance(value, bytes | bytearray | memoryview):
        text = f"<{len(value)} bytes>"
    else:
        try:
            text = value if isinstance(value, str) else repr(value)
        except Exception:  # a hostile __repr__
            text = f"<{type(value).__name__}>"
    if len(text) <= limit:
        return text
    return f"{text[: max(0, limit - 20)]}… ({len(text)} characters)"


class ThrottledLog:
    """Log each key at most once per ``interval`` [s]; count and summarise the repeats."""

    def __init__(self, logger: logging.Logger, interval: float = 5.0) -> None:
        self.logger = logger
        self.interval = float(interval)
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}  # key -> time.monotonic of the last line
        self._repeats: dict[str, int] = {}  # key -> occurrences not logged since
        self.total: dict[str, int] = {}  # key -> every occurrence (tests, statistics)

    def log(self, level: int, key: str, message: str, *args: Any, exc_info: bool = False) -> bool:
        """Log ``message % args`` (arguments cut to a snippet) unless ``key`` was logged
        less than ``interval`` ago; True if a line was written."""
        now = time.monotonic()
        with self._lock:
            self.total[key] = self.total.get(key, 0) + 1
            last = self._last.get(key)
            if last is not None and now - last < self.interval:
                self._repeats[key] = self._repeats.get(key, 0) + 1
                return False
            repeats = self._repeats.pop(key, 0)
            self._last[key] = now
            if len(self._last) > 1000:  # bounded: forget the oldest keys
                for old in sorted(self._last, key=self._last.__getitem__)[:500]:
                    self._last.pop(old, None)
                    self._repeats.pop(old, None)
        text = message % tuple(snippet(a) if not isinstance(a, int | float) else a for a in args)
        if repeats:
            text += f" (and {repeats} more time{'s' if repeats != 1 else ''} in the last "
            text += f"{now - last:.0f} s)" if last is not None else ")"
        self.logger.log(level, "%s", text, exc_info=exc_info)
        return True

    def warning(self, key: str, message: str, *args: Any) -> bool:
        return self.log(logging.WARNING, key, message, *args)

    def error(self, key: str, message: str, *args: Any, exc_info: bool = False) -> bool:
        return self.log(logging.ERROR, key, message, *args, exc_info=exc_info)

    def flush(self) -> None:
        """Write the summary of every key that has uncounted repeats (at shutdown)."""
        with self._lock:
            pending = dict(self._repeats)
            self._repeats.clear()
        for key, count in pending.items():
            self.logger.warning("%s: %d more time%s", key, count, "s" if count != 1 else "")
