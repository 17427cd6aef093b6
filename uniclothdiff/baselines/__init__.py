"""Baselines the paper compares against: particle GNN dynamics, the analytical simulator from an
estimated state, and a template-fit perception network. (The regression Transformers are the
DPM/DDM networks trained with `variant: regression`, in models/.)"""
from .analytical import obstacles_from_geometry, simulate_rollout
from .gnn import GNNPredictor, GNNWindows, ParticleGNN
from .template_fit import TemplateFitNet, TemplateFitPredictor

__all__ = ["obstacles_from_geometry", "simulate_rollout", "GNNPredictor", "GNNWindows", "ParticleGNN",
           "TemplateFitNet", "TemplateFitPredictor"]
