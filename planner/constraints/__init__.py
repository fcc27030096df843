"""Constraints: one module per constraint kind."""
