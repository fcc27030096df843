"""Compiled kernels (numba) for the per-step hot path of the planner and simulator.

The readable reference implementation is the numpy code in :mod:`planner.kinematics`,
:mod:`planner.solvers`, :mod:`planner.constraints` and :mod:`planner.hard_stage`; these
kernels compute the same quantities without Python's per-call overhead and are tested
against it. Compiled code is cached on disk (numba ``cache=True``): the first run after
installing compiles for about half a minute, later runs load the cache in well under a
second.
"""

from numba import njit

kernel = njit(cache=True, error_model="numpy", nogil=True)
"""The decorator of every kernel: cached on disk, IEEE division (no ZeroDivisionError
branches: a zero divisor gives inf/NaN, which the callers check), GIL released."""
