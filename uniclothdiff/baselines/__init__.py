"""Baselines the paper compares against: particle GNN dynamics (gnn.py), the analytical simulator from an
estimated state (analytical.py) and a template-fit perception network (template_fit.py). (The regression
Transformers are the DPM/DDM networks trained with `variant: regression`, in models/.)

Import from the modules: the package imports none of them, so loading a GNN does not load the simulator.
"""
