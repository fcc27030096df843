"""Solvers, selectable by name at run time, all with one signature ``(Problem, s) → θ̇``.

One module per law; :func:`solve` dispatches on the law's code (``s.law``). A law with
constraint rows solves in two parts, so that a step's second solve (with the
joint-speed rows) reuses the first's task rows: :func:`prepare` builds the normal
equations of the task rows, :func:`finish` adds the constraint rows and solves.
"""

from __future__ import annotations

import numpy as np

from ..errors import UnknownSolver
from ..kernels import kernel
from . import chiaverini, ee_only, extended_ls, hybrid, rns_strict
from .common import Normal, Problem, make_problem, no_normal, with_rows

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
def takes_rows(law: int) -> bool:
    """Whether law ``law`` reads the constraint rows (rns-strict and chiaverini do not)."""
    return law not in (RNS_STRICT, CHIAVERINI)


@kernel
def prepare(law: int, problem: Problem, s) -> Normal:
    """Law ``law``'s normal equations for its task rows, once per step (empty for the
    laws without rows)."""
    if law in (HYBRID, UNCOMPENSATED):
        return hybrid.prepare(problem, s, law == HYBRID)
    if law == EXTENDED_LS:
        return extended_ls.prepare(problem, s)
    if law == EE_ONLY:
        return ee_only.prepare(problem, s)
    return no_normal()


@kernel
def finish(law: int, problem: Problem, normal: Normal, s) -> np.ndarray:
    """θ̇ of law ``law`` with ``problem``'s constraint rows, from :func:`prepare`'s
    ``normal``: the step calls it once without and once with the joint-speed rows."""
    if law in (HYBRID, UNCOMPENSATED):
        return hybrid.finish(problem, normal, s, law == HYBRID)
    if law == RNS_STRICT:
        return rns_strict.solve(problem, s)
    if law == CHIAVERINI:
        return chiaverini.solve(problem, s)
    if law == EXTENDED_LS:
        return extended_ls.finish(problem, normal, s)
    return ee_only.finish(problem, normal, s)


@kernel
def solve(law: int, problem: Problem, s) -> np.ndarray:
    """θ̇ of control law ``law``."""
    return finish(law, problem, prepare(law, problem, s), s)


__all__ = [
    "PRIORITISED",
    "SOLVER_NAMES",
    "Normal",
    "Problem",
    "finish",
    "law_code",
    "make_problem",
    "prepare",
    "solve",
    "takes_rows",
    "with_rows",
]
