"""Baselines the paper compares against: particle GNN dynamics (`gnn`), the analytical simulator
from an estimated state (`analytical`), and a template-fit perception network (`template_fit`).
(The regression Transformers are the DPM/DDM networks trained with `variant: regression`, in
models/.)

Import from the submodules: this package imports none of them, so that a stage that trains the
GNN does not load (and depend on) the simulator the analytical baseline drives.
"""
