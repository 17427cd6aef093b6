"""Neural networks of the DPM and DDM: tokenizer, point encoder, AdaLN-zero blocks, decoder, denoisers."""
from .blocks import Attention, TemporalAttention, TransformerBlock
from .decoder import VertexDecoder, centre_weights
from .embeddings import FourierActionEmbedding, TimestepEmbedder, sincos_3d, timestep_embedding
from .networks import PRESETS, DynamicsNet, PerceptionNet
from .point_encoder import PointCloudEncoder, farthest_point_sample, knn
from .tokenizer import MeshTokenizer

__all__ = [
    "Attention", "TemporalAttention", "TransformerBlock", "VertexDecoder", "centre_weights",
    "FourierActionEmbedding", "TimestepEmbedder", "sincos_3d", "timestep_embedding",
    "PRESETS", "DynamicsNet", "PerceptionNet", "PointCloudEncoder", "farthest_point_sample", "knn",
    "MeshTokenizer",
]
