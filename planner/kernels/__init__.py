"""Compiled numerics (numba) that the planner's law is written on.

This folder holds the low-level pieces: small dense linear algebra (:mod:`.linalg`),
forward kinematics and rotations (:mod:`.frames`), the centroidal momentum map and the
Lie-group integrator (:mod:`.dynamics`), clearance distances (:mod:`.distance`,
:mod:`.gjk`) and the struct types that carry a robot's tables into compiled code
(:mod:`.structs`). The law itself (tasks, constraints, solvers, hard stage, the step)
lives in the planner's concept folders and is written with :data:`kernel` too, so the
code that runs is the code you read.

Two ways to run the same code:

- compiled (the default): numba compiles each kernel on first use and caches it on
  disk (:func:`planner.cache.kernel_cache_dir`, keyed on the planner's source); the
  first run after installing takes about 90 s (2 vCPU), later runs load the cache in
  a fraction of a second;
- interpreted (``NUMBA_DISABLE_JIT=1`` in the environment before the first import):
  every kernel is plain Python on numpy, the linear algebra goes to LAPACK, and
  kinematics and distances come from pinocchio and coal. Slower per step but with no
  compile; used while the compiled code is being built, and by tests as a check.
"""

import os

import numba
from numba import config, njit

from ..cache import kernel_cache_dir

INTERPRETED: bool = bool(config.DISABLE_JIT)

if not os.environ.get("NUMBA_CACHE_DIR"):  # a user's or a test's choice wins
    config.CACHE_DIR = str(kernel_cache_dir(numba.__version__))
"""True when numba's JIT is disabled for this process (every kernel runs as Python)."""

kernel = njit(cache=True, error_model="numpy", nogil=True)
"""The decorator of every kernel: cached on disk, IEEE division (a zero divisor gives
inf/NaN, which the callers check), GIL released. Under ``NUMBA_DISABLE_JIT`` it
returns the Python function unchanged."""

inline_kernel = njit(cache=True, error_model="numpy", nogil=True, inline="always")
""":data:`kernel`, inlined into each compiled caller (numba IR): for a function with
few callers whose body is large, so that it is not compiled a further time on its own
and re-optimised inside every caller (each compiled call site links its callee's whole
code and optimises it again)."""
