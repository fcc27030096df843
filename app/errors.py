"""Errors of the application layer (server, loop), part of the package's error family."""

from __future__ import annotations

from space_teleop.planner.errors import SpaceTeleopError


class AppError(SpaceTeleopError):
    """The application cannot do what was asked (bad option, bad command)."""


class PortInUse(AppError, OSError):
    """The server's port is already taken."""


class LoopError(AppError):
    """The control loop was used wrongly or the planner returned something unusable."""
