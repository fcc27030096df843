"""Solvers, selectable by name at run time, all with one signature ``(Problem, s) → θ̇``.

One module per law; :func:`solve` dispatches on the law's code (``s.law``).
"""

from __future__ import annotations

import numpy as np

from ..errors import UnknownSolver
from ..kernels import kernel
from . import chiaverini, ee_only, extended_ls, hybrid, rns_strict
from .common import Problem, make_problem, with_rows

SOLVER_NAMES: tuple[str, ...] = (
    "hybrid",
    "hybrid-uncompensated",
    "rns-strict",
    "chiaverini",
    "extended-ls",
    "ee-only",
)
HYBRID, UNCOMPENSATED, RNS_STRICT, CHIAVERINI, EXTENDED_LS, EE_ONLY = range(len(SOLVER_NAMES))

# Solvers that treat the base attitude as a strict primary task (the hard stage keeps
# their attitude rate when it can); the others have no strict attitude task.
PRIORITISED = frozenset(SOLVER_NAMES[: CHIAVERINI + 1])


def law_code(name: str) -> int:
    """The code of solver ``name`` (:class:`UnknownSolver` for other names)."""
    try:
        return SOLVER_NAMES.index(name)
    except ValueError:
        choices = ", ".join(SOLVER_NAMES)
        raise UnknownSolver(f"unknown solver '{name}'; choose one of {choices}") from None


@kernel
def is_prioritised(law: int) -> bool:
    return law <= CHIAVERINI


@kernel
def holds_attitude(law: int, attitude_enabled: bool) -> bool:
    """Whether law ``law`` has an attitude task (ee-only never does)."""
    return attitude_enabled and law != EE_ONLY


@kernel
def solve(law: int, problem: Problem, s) -> np.ndarray:
    """θ̇ of control law ``law``."""
    if law == HYBRID:
        return hybrid.solve(problem, s)
    if law == UNCOMPENSATED:
        return hybrid.solve_uncompensated(problem, s)
    if law == RNS_STRICT:
        return rns_strict.solve(problem, s)
    if law == CHIAVERINI:
        return chiaverini.solve(problem, s)
    if law == EXTENDED_LS:
        return extended_ls.solve(problem, s)
    return ee_only.solve(problem, s)


__all__ = [
    "PRIORITISED",
    "SOLVER_NAMES",
    "Problem",
    "law_code",
    "make_problem",
    "solve",
    "with_rows",
]
