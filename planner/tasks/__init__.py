"""Tasks: one module per task kind."""
