"""Shared fixtures: the default robot and a second, different robot (tests/data/six_dof)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from space_teleop.planner import RobotModel, default_robot, from_urdf

# No per-example deadline: the first call of a kernel loads it from numba's cache
# (tenths of a second), and the machines are shared; examples stay bounded by count.
settings.register_profile("space-teleop", deadline=None)
settings.load_profile("space-teleop")

DATA = Path(__file__).parent / "data"
SIX_DOF_URDF = DATA / "six_dof" / "six_dof.urdf"


def load_six_dof() -> RobotModel:
    """6 joints: revolute, continuous, prismatic and a fixed joint mid-chain."""
    return from_urdf(SIX_DOF_URDF, "tool", package_dirs=[DATA])


@pytest.fixture(scope="session", params=["space_robot", "six_dof"])
def robot(request: pytest.FixtureRequest) -> RobotModel:
    """Each robot in turn: nothing in the planner may assume 7 DOF."""
    return default_robot() if request.param == "space_robot" else load_six_dof()


@pytest.fixture(scope="session")
def space_robot() -> RobotModel:
    return default_robot()


@pytest.fixture(scope="session")
def panda_on_bus(tmp_path_factory: pytest.TempPathFactory) -> RobotModel:
    """The stock example-robot-data Panda mounted on the default bus (``--arm panda``).

    Needs example-robot-data (the ``test`` extra installs it; without it tests using
    this fixture fail). The mounted URDF and the capsule fits go to a private cache.
    """
    from space_teleop.planner.robots import mount_arm

    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("SPACE_TELEOP_CACHE", str(tmp_path_factory.mktemp("panda-cache")))
        robot = mount_arm("panda")
        assert robot.collision_proxies  # fitted now, inside the private cache
    return robot


def random_theta(robot: RobotModel, rng: np.random.Generator, margin: float = 0.1) -> np.ndarray:
    """Joint coordinates drawn inside the limits (shrunk by ``margin`` of each range)."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    span = hi - lo
    return rng.uniform(lo + margin * span, hi - margin * span)


def random_q(robot: RobotModel, rng: np.random.Generator) -> np.ndarray:
    """A random configuration: random base pose and joint coordinates inside the limits."""
    quat = rng.normal(size=4)
    return robot.configuration(
        random_theta(robot, rng), rng.normal(size=3), quat / np.linalg.norm(quat)
    )


class SmoothMotion:
    """Random smooth joint-velocity profile: a few sines per joint, within speed limits."""

    def __init__(self, robot: RobotModel, rng: np.random.Generator, fraction: float = 0.5):
        n = robot.n
        self.amp = rng.uniform(0.2, 1.0, size=(3, n)) * fraction * robot.velocity_limit / 3.0
        self.freq = rng.uniform(0.05, 0.5, size=(3, n)) * 2 * np.pi  # [rad/s]
        self.phase = rng.uniform(0, 2 * np.pi, size=(3, n))

    def __call__(self, t: float) -> np.ndarray:
        return np.sum(self.amp * np.sin(self.freq * t + self.phase), axis=0)


COLD_START_TEST = "test_cold_start_answers_at_once_then_the_compiled_path_takes_over"
COLD_CACHE = pytest.StashKey[bool]()  # the cold-start test compiles into the real cache


def kernel_folder(env: dict[str, str] | None = None) -> Path:
    """The kernel cache folder for this exact planner source, under ``env``'s cache root."""
    import numba

    from space_teleop.planner.cache import cache_dir, kernel_cache_dir

    name = kernel_cache_dir(numba.__version__).name
    root = (env or {}).get("SPACE_TELEOP_CACHE")
    return (Path(root).expanduser() if root else cache_dir()) / name


def kernels_cached(env: dict[str, str] | None = None) -> bool:
    """That folder holds compiled kernels."""
    folder = kernel_folder(env)
    return folder.is_dir() and any(folder.rglob("*.nbi"))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Compile (or load from numba's cache) the planner's kernels once, up front.

    Later tests start subprocesses that would otherwise all compile at the same time.
    With an empty cache (a fresh CI machine) and the cold-start test selected, that test
    runs first against the real cache instead: its server's compile is the one compile
    of the session (not one for it in a private cache and one here), and it loads the
    kernels into this process when it ends.
    """
    from space_teleop.planner.warmup import warm_up

    cold = [item for item in items if item.name == COLD_START_TEST]
    if cold and not kernels_cached():
        config.stash[COLD_CACHE] = True
        items.remove(cold[0])
        items.insert(0, cold[0])
        return
    warm_up()
