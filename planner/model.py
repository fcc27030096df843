"""A free-floating robot: its pinocchio model, arm joints and how it was built.

The root link is the base, attached to the world by a free-flyer joint, so the
configuration is ``q = (p_world_base, quat_world_base [x y z w], θ)`` and the velocity
``v = (v_base, ω_base, θ̇)`` with the base twist in the base frame (pinocchio's
convention). Only 1-DOF joints are handled (revolute, continuous, prismatic); fixed
joints are merged by pinocchio. A continuous joint has ``nq = 2, nv = 1``, so code
never indexes ``q`` by joint number: use :attr:`RobotModel.idx_q` and
``pin.integrate`` / ``pin.difference``.

Robots are built by :func:`.loader.from_urdf` (any URDF) and :func:`.robots.mount_arm`
(an installed arm on a generated bus); :func:`.robots.load` builds one again from its
:class:`LoadSpec` (in another process).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .packages import resolve_mesh_path

if TYPE_CHECKING:
    from .proxies import GeometryProxy


@dataclass(frozen=True)
class JointInfo:
    """One actuated degree of freedom of the arm."""

    name: str
    kind: str  # "revolute" | "continuous" | "prismatic"
    idx_q: int  # first index in q (continuous joints use idx_q, idx_q + 1 = cos, sin)
    idx_v: int  # index in v
    lower: float  # [rad] or [m]; -inf for continuous joints
    upper: float  # [rad] or [m]; +inf for continuous joints
    velocity_limit: float  # [rad/s] or [m/s]

    @property
    def bounded(self) -> bool:
        return bool(np.isfinite(self.lower) and np.isfinite(self.upper))


@dataclass(frozen=True)
class MimicJoint:
    """A URDF ``<mimic>`` joint: ``value = multiplier · value(primary) + offset``.

    ``followed``: the model carries it as pinocchio's ``JointModelMimic`` (no coordinate
    of its own, moved by its primary); else it was fixed at ``fixed_value``.
    """

    name: str
    primary: str
    multiplier: float
    offset: float
    followed: bool
    fixed_value: float | None = None


@dataclass(frozen=True)
class LoadSpec:
    """How a :class:`RobotModel` was built, to build the same one again (picklable).

    ``loader`` is ``"urdf"`` (:func:`.loader.from_urdf`) or ``"arm"``
    (:func:`.robots.mount_arm`); ``args`` its keyword arguments as plain values
    (strings, numbers, tuples, dicts). Send it to another process and call
    :func:`.robots.load` there.
    """

    loader: str
    args: tuple[tuple[str, Any], ...]


@dataclass
class RobotModel:
    """A free-floating robot: pinocchio model, data, collision geometry and arm joints."""

    model: pin.Model
    data: pin.Data
    urdf_path: Path
    ee_frame: str
    ee_frame_id: int
    joints: tuple[JointInfo, ...]
    collision_model: pin.GeometryModel
    mesh_root: Path
    q_home_theta: np.ndarray  # (n,) joint coordinates θ of the home configuration
    total_mass: float  # [kg]
    package_dirs: tuple[Path, ...] = field(default_factory=tuple)
    #: Further folders ``package://`` was looked up in at load time (ROS_PACKAGE_PATH,
    #: AMENT_PREFIX_PATH/share, installed share folders), so :meth:`resolve_mesh` finds
    #: what the loader found.
    search_dirs: tuple[Path, ...] = field(default_factory=tuple)
    #: Warnings about what the loader changed or could not honour (one sentence each).
    notices: tuple[str, ...] = field(default_factory=tuple)
    srdf_path: Path | None = None
    home_state: str | None = None  # the SRDF group state the home pose came from
    mimic_joints: tuple[MimicJoint, ...] = field(default_factory=tuple)
    locked_joints: tuple[tuple[str, float], ...] = field(default_factory=tuple)
    spec: LoadSpec | None = None  # how to load this robot again (another process)

    def __post_init__(self) -> None:
        self.eye_n = np.eye(len(self.joints))  # (n, n), reused in hot loops
        # Joint arrays are read every control step: build them once, read-only.
        self._lower = _frozen([j.lower for j in self.joints])
        self._upper = _frozen([j.upper for j in self.joints])
        self._velocity_limit = _frozen([j.velocity_limit for j in self.joints])
        self._idx_q = np.array([j.idx_q for j in self.joints], dtype=int)
        self._continuous = np.array(
            [i for i, j in enumerate(self.joints) if j.kind == "continuous"], dtype=int
        )
        self._proxies: tuple[GeometryProxy, ...] | None = None

    @property
    def n(self) -> int:
        """Number of actuated joints (= nv − 6)."""
        return len(self.joints)

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def lower(self) -> np.ndarray:
        """(n,) URDF lower bounds of θ (−inf for continuous joints), read-only."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """(n,) URDF upper bounds of θ (+inf for continuous joints), read-only."""
        return self._upper

    @property
    def velocity_limit(self) -> np.ndarray:
        """(n,) joint speed limits [rad/s or m/s], read-only."""
        return self._velocity_limit

    @property
    def collision_proxies(self) -> tuple[GeometryProxy, ...]:
        """Convex proxy of every collision geometry (capsules around meshes), fitted once.

        Indexed like ``collision_model.geometryObjects``; see :mod:`.proxies`.
        """
        if self._proxies is None:
            from .proxies import geometry_proxies

            self._proxies = geometry_proxies(self.collision_model)
        return self._proxies

    def theta(self, q: np.ndarray) -> np.ndarray:
        """(n,) joint coordinates θ of a configuration (angle for continuous joints)."""
        out = q[self._idx_q]
        if self._continuous.size:
            iq = self._idx_q[self._continuous]
            out[self._continuous] = np.arctan2(q[iq + 1], q[iq])
        return out

    def configuration(
        self,
        theta: np.ndarray,
        p_world_base: np.ndarray | None = None,
        quat_world_base_xyzw: np.ndarray | None = None,
    ) -> np.ndarray:
        """(nq,) configuration from joint coordinates θ and a base pose (default identity)."""
        q = pin.neutral(self.model)
        if p_world_base is not None:
            q[0:3] = p_world_base
        if quat_world_base_xyzw is not None:
            quat = np.asarray(quat_world_base_xyzw, dtype=float)
            q[3:7] = quat / np.linalg.norm(quat)
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n,):
            raise ValueError(f"expected {self.n} joint values, got shape {theta.shape}")
        for i, j in enumerate(self.joints):
            if j.kind == "continuous":
                q[j.idx_q] = np.cos(theta[i])
                q[j.idx_q + 1] = np.sin(theta[i])
            else:
                q[j.idx_q] = theta[i]
        return q

    def q_home(self) -> np.ndarray:
        """(nq,) home configuration: base at the origin, arm in its home pose."""
        return self.configuration(self.q_home_theta)

    def resolve_mesh(self, filename: str) -> str:
        """Absolute path of a mesh referenced by the URDF (``package://`` or relative)."""
        return str(
            resolve_mesh_path(filename, self.urdf_path.parent, self.package_dirs, self.search_dirs)
        )


def _frozen(values: list[float]) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.flags.writeable = False
    return arr
