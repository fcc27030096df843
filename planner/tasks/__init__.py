"""Tasks: one module per kind (base attitude, end effector, posture).

Each kind has ``compute_error`` (target − current) and ``compute_jacobian``, and
``command`` gives the rows ``J θ̇ ≈ ẋ* − ẋ_drift`` the solvers use (a
:class:`.task.TaskRows`). All are compiled kernels.
"""
