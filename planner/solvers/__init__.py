"""Solvers, selectable by name at run time."""
