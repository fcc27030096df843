"""Errors of the application layer (server, loop), part of the package's error family."""

from __future__ import annotations

import stat
from pathlib import Path

from space_teleop.planner.errors import SpaceTeleopError


class AppError(SpaceTeleopError):
    """The application cannot do what was asked (bad option, bad command)."""


class PortInUse(AppError, OSError):
    """The server's port is already taken."""


class LoopError(AppError):
    """The control loop was used wrongly or the planner returned something unusable."""


def check_regular_file(path: str | Path, what: str) -> Path:
    """``path`` if it names a regular file, else :class:`AppError` naming ``what``.

    Reading a FIFO or a device (``/dev/zero``, ``/dev/stdin``) would block or never end,
    so such paths are refused before anything opens them.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise AppError(f"{what} '{path}' does not exist") from None
    except OSError as exc:
        raise AppError(f"{what} '{path}': cannot read ({exc.strerror})") from None
    if not stat.S_ISREG(mode):
        kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
        raise AppError(f"{what} '{path}' is {kind}")
    return path
