"""Errors raised by the planner, one class per kind of problem.

Every error derives from :class:`SpaceTeleopError` so callers (the CLI, the GUI) can
catch the whole family and show its message, which always names the problem.
"""

from __future__ import annotations


class SpaceTeleopError(Exception):
    """Base class of every error this package raises on purpose."""


class RobotModelError(SpaceTeleopError):
    """A robot description cannot be used (file, XML, frames, joints, inertias)."""


class RobotFileNotFound(RobotModelError, FileNotFoundError):
    """The URDF file does not exist or cannot be read."""


class MalformedURDF(RobotModelError):
    """The URDF is not well-formed XML or breaks the URDF structure."""


class UnknownFrame(RobotModelError):
    """The requested end-effector frame is not in the model."""


class NoMovableJoint(RobotModelError):
    """The URDF has no movable joint: nothing to control."""


class UnsupportedJoint(RobotModelError):
    """A joint kind the free-floating planner does not handle (only 1-DOF joints are)."""


class MeshNotFound(RobotModelError):
    """A mesh referenced by the URDF cannot be found."""


class UnsafeMeshPath(RobotModelError):
    """A mesh path points outside the robot's own folder (absolute or ``..``)."""


class InvalidInertia(RobotModelError):
    """A link has zero/negative mass or an inertia tensor that is not physically valid."""


class MalformedSRDF(RobotModelError):
    """The SRDF is missing, not well-formed XML, or not an SRDF."""


class UnknownGroupState(RobotModelError):
    """The requested SRDF group state (home pose) is not in the SRDF."""


class UnknownJoint(RobotModelError):
    """A joint named by the caller (home value, locked joint) is not in the model."""


class InvalidHome(RobotModelError):
    """A home or locked-joint value is non-finite or outside the joint's limits."""


class UnknownArm(RobotModelError):
    """No arm of that name is in the catalogue of installed robot descriptions."""


class InvalidMount(RobotModelError, ValueError):
    """A satellite-bus or mounting parameter is non-finite, non-positive or clashes."""


class RobotDescriptionNotInstalled(RobotModelError):
    """The robot-description package an arm comes from (example-robot-data) is missing."""


class InvalidJointRange(SpaceTeleopError, ValueError):
    """A joint range is reversed, empty, non-finite or outside the URDF limits."""


class InvalidTarget(SpaceTeleopError, ValueError):
    """A target pose contains NaN/inf or is otherwise unusable."""


class InvalidSetting(SpaceTeleopError, ValueError):
    """A planner setting is unknown, of the wrong type or outside its accepted range."""


class UnknownSolver(SpaceTeleopError, KeyError):
    """No solver is registered under the requested name."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""
