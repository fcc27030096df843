"""Solvers, selectable by name at run time, all with one signature: ``(Problem) → θ̇``."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import UnknownSolver
from . import chiaverini, ee_only, extended_ls, hybrid, rns_strict
from .common import Problem

Solver = Callable[[Problem], np.ndarray]

SOLVERS: dict[str, Solver] = {
    "hybrid": hybrid.solve,
    "hybrid-uncompensated": hybrid.solve_uncompensated,
    "rns-strict": rns_strict.solve,
    "chiaverini": chiaverini.solve,
    "extended-ls": extended_ls.solve,
    "ee-only": ee_only.solve,
}
SOLVER_NAMES: tuple[str, ...] = tuple(SOLVERS)

# Solvers that treat the base attitude as a strict primary task (the hard stage keeps
# their attitude rate when it can); the others have no strict attitude task.
PRIORITISED = frozenset({"hybrid", "hybrid-uncompensated", "rns-strict", "chiaverini"})


def get_solver(name: str) -> Solver:
    try:
        return SOLVERS[name]
    except KeyError:
        choices = ", ".join(SOLVER_NAMES)
        raise UnknownSolver(f"unknown solver '{name}'; choose one of {choices}") from None


__all__ = ["PRIORITISED", "SOLVERS", "SOLVER_NAMES", "Problem", "Solver", "get_solver"]
