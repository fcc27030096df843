"""Constraints: one module per kind (joint position, joint speed, clearance).

Each kind has ``compute_margin`` (distance to the limit, ≥ 0 on the safe side),
``compute_jacobian`` (one row ``∂ċ/∂θ̇``) and ``compute_rate`` (the rate an active row
asks for); :mod:`.activation` turns margins into smooth activations and
:mod:`.rows` stacks the active rows for the solvers. All are compiled kernels.
"""
