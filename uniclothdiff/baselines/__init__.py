"""Baselines the paper compares against: particle GNN dynamics, the analytical simulator from an
estimated state, and a template-fit perception network. (The regression Transformers are the
DPM/DDM networks trained with `variant: regression`, in models/.)

Names are exported lazily (uniclothdiff.lazy): loading a GNN does not import the simulator."""
from ..lazy import lazy_exports

_EXPORTS = {
    **dict.fromkeys(["AnalyticalDynamics", "obstacles_from_geometry", "simulate_rollout"], "analytical"),
    **dict.fromkeys(["GNNPredictor", "GNNWindows", "ParticleGNN"], "gnn"),
    **dict.fromkeys(["TemplateFitNet", "TemplateFitPredictor"], "template_fit"),
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
