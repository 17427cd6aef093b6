"""The two denoisers: PerceptionNet (DPM: mesh from point cloud) and DynamicsNet (DDM: future mesh motion)."""
from __future__ import annotations

import inspect
from dataclasses import dataclass

import torch
import torch.nn as nn

from ..section import ConfigError
from .blocks import TemporalAttention, TransformerBlock, adaln, modulate
from .decoder import VertexDecoder
from .embeddings import FourierActionEmbedding, TimestepEmbedder, mlp
from .point_encoder import PointCloudEncoder
from .tokenizer import MeshTokenizer

# Sizes only; each network's from_preset takes the keys its constructor knows.
PRESETS: dict[str, dict] = {
    "tiny": dict(dim=32, heads=2, layers=1, cond_dim=32, tokenizer_hidden=32, pc_groups=16, pc_group_size=8,
                 pc_hidden=(16, 32), pc_pos_dim=16, decoder_hidden=(64, 32), mlp_ratio=2.0,
                 n_history=3, n_future=5, action_freqs=8, action_hidden=(32, 32), causal=True, vertex_code=24),
    "small": dict(dim=128, heads=4, layers=2, cond_dim=128, tokenizer_hidden=64, pc_groups=64, pc_group_size=16,
                  pc_hidden=(64, 128), pc_pos_dim=64, decoder_hidden=(128, 64), mlp_ratio=4.0,
                  n_history=3, n_future=5, action_freqs=8, action_hidden=(128, 128), causal=True, vertex_code=48),
    # The default study on a 2-core CPU: a quarter of "small"'s DDM cost. The DPM's groups cover a
    # 2048-point cloud (64 x 32, as the template fit's), and every point also reaches its Voronoi group.
    "cpu": dict(dim=64, heads=4, layers=2, cond_dim=64, tokenizer_hidden=32, pc_groups=64, pc_group_size=32,
                pc_hidden=(32, 64), pc_pos_dim=32, decoder_hidden=(64, 32), mlp_ratio=4.0,
                n_history=3, n_future=5, action_freqs=8, action_hidden=(64, 64), causal=True, vertex_code=48),
    "paper": dict(dim=16 * 88, heads=16, layers=4, cond_dim=1024, tokenizer_hidden=128, pc_groups=256,
                  pc_group_size=64, pc_hidden=(128, 512), pc_pos_dim=128, decoder_hidden=(512, 256), mlp_ratio=4.0,
                  n_history=3, n_future=5, action_freqs=8, action_hidden=(512, 512), causal=True, vertex_code=96),
}


def build_preset_net(cls, section: str, net_params, template, extra: dict | None = None):
    """A network class (PerceptionNet, DynamicsNet) at a preset's sizes with the params' overrides
    (`<section>.net`, a models.config.NetParams) and extra keywords, on a template (initialised from torch's
    global RNG: train/saved.make_net seeds it). An override the class does not take is a one-line error."""
    allowed = sorted(set(inspect.signature(cls.__init__).parameters) & set(PRESETS[net_params.preset]))
    for key in net_params.overrides:
        if key not in allowed:
            raise ConfigError(f"params.yaml: {section}.net.overrides.{key}: unknown size (allowed: "
                              f"{', '.join(allowed)})")
    return cls.from_preset(net_params.preset, template.vertices, template.patch_of_vertex, template.patch_centres,
                           **{**net_params.overrides, **(extra or {})})


class _FromPreset:
    @classmethod
    def from_preset(cls, name: str, vertices, patch_of_vertex, patch_centres, **overrides):
        """Build from PRESETS[name] (keys this class does not take are ignored), with keyword overrides."""
        keys = inspect.signature(cls.__init__).parameters
        sizes = {k: v for k, v in {**PRESETS[name], **overrides}.items() if k in keys}
        return cls(vertices, patch_of_vertex, patch_centres, **sizes)


class PerceptionNet(_FromPreset, nn.Module):
    """DPM denoiser: noisy template-ordered vertices x (B, V, 3), step t (B,), points (B, N, 3) -> (B, V, 3).

    The adaLN conditioning is c = t_embed(t) + a code of the whole cloud (its group tokens max-pooled,
    projected), so every block's modulation sees the cloud's global shape, not only its cross-attention.
    The regression ablation is the same network fed x = 0 and t = 0 (its c is then the cloud code alone).
    vertex_code: channels of each vertex's own rest-position code in the decoder (VertexDecoder; 0: none).
    """

    def __init__(self, vertices, patch_of_vertex, patch_centres, dim: int, heads: int, layers: int,
                 cond_dim: int, tokenizer_hidden: int, pc_groups: int, pc_group_size: int,
                 pc_hidden: tuple[int, ...], pc_pos_dim: int, decoder_hidden: tuple[int, ...],
                 vertex_code: int, mlp_ratio: float = 4.0, dropout: float = 0.0):
        super().__init__()
        self.t_embed = TimestepEmbedder(dim)
        self.tokenizer = MeshTokenizer(3, tokenizer_hidden, dim, vertices, patch_of_vertex, patch_centres)
        self.points = PointCloudEncoder(pc_groups, pc_group_size, tuple(pc_hidden), cond_dim, pc_pos_dim,
                                        cover=True)
        self.cloud_code = mlp([cond_dim, dim, dim])
        self.blocks = nn.ModuleList(TransformerBlock(dim, heads, cond_dim, mlp_ratio, dropout) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)
        self.decoder = VertexDecoder(dim, tokenizer_hidden, tuple(decoder_hidden), 3, vertices, patch_centres,
                                     vertex_code=vertex_code)

    def forward(self, x: torch.Tensor, t: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        cond = self.points(points)
        c = self.t_embed(t) + self.cloud_code(cond.amax(dim=1))
        tokens, skip = self.tokenizer(x)
        for block in self.blocks:
            tokens = block(tokens, c, cond)
        return self.decoder(self.norm(tokens), skip)


@dataclass
class DynamicsCache:
    """What a causal DynamicsNet computes once per model call and reuses at every denoising step."""

    # per layer, the keys and values (B, P, heads, H, dim / heads) of the history frames that the future
    # frames' temporal attention reads
    keys: list[tuple[torch.Tensor, torch.Tensor]]
    fixed: torch.Tensor  # the tokenizer's first layer on the future frames' inputs but x (B*F, V, hidden)
    # per layer, the cross-attention's keys and values (B, heads, 1 + F, dim / heads) of the action tokens
    # (the null token first)
    cross: list[tuple[torch.Tensor, torch.Tensor]]


class DynamicsNet(_FromPreset, nn.Module):
    """DDM denoiser: noisy future displacements x (B, F, V, 3), t (B,), history (B, H, V, 3), the grasp
    mask of each future step (B, F, V) (or (B, V) for all of them) and actions (B, F, 3) -> (B, F, V, 3).

    Inputs are normalised: positions in pos_scale units, actions in action_std units, x in the target's
    units (displacement minus mean over std). vel_gain and act_gain turn a position difference and an
    action into those target units, so the velocity and vertex-action inputs (DynamicsPrior) read like
    the displacement the network predicts. With causal=True a future frame attends the history and the
    future frames up to itself only, and the actions up to its own: physics is causal, and a window of
    F' < F frames then predicts exactly the first F' frames of a longer one. The regression ablation is
    the same network fed x = 0 and t = 0.

    History frames are a function of the history alone: they are modulated by a learned vector instead
    of t, carry no grasp, and cross-attend only a learned null token (which every frame may attend). A
    causal network therefore encodes a history once (encode_history) and denoises the future frames
    alone against it (prepare, then forward_cached), exactly as forward does with all frames.
    """

    # [position (3), velocity (3), grasp (1), action on the vertex (3), future x (3), future flag (1)];
    # future frames carry the last observed position and velocity.
    IN_DIM = 14
    X_COLUMNS = slice(10, 13)

    def __init__(self, vertices, patch_of_vertex, patch_centres, dim: int, heads: int, layers: int,
                 cond_dim: int, tokenizer_hidden: int, decoder_hidden: tuple[int, ...], mlp_ratio: float = 4.0,
                 n_history: int = 3, n_future: int = 5, action_freqs: int = 8,
                 action_hidden: tuple[int, ...] = (512, 512), dropout: float = 0.0, causal: bool = True,
                 velocity: bool = True, vertex_action: bool = True, vel_gain=(1.0, 1.0, 1.0),
                 act_gain=(1.0, 1.0, 1.0)):
        super().__init__()
        self.n_history, self.n_future, self.causal = n_history, n_future, bool(causal)
        self.velocity, self.vertex_action = bool(velocity), bool(vertex_action)
        self.register_buffer("vel_gain", torch.as_tensor(vel_gain, dtype=torch.float32).reshape(3))
        self.register_buffer("act_gain", torch.as_tensor(act_gain, dtype=torch.float32).reshape(3))
        self.t_embed = TimestepEmbedder(dim)
        self.history_c = nn.Parameter(torch.randn(dim) * 0.02)  # the history frames' c, in place of t's
        self.tokenizer = MeshTokenizer(self.IN_DIM, tokenizer_hidden, dim, vertices, patch_of_vertex, patch_centres)
        self.actions = FourierActionEmbedding(action_freqs, tuple(action_hidden), cond_dim)
        # Fourier features carry an action's value, not its step; this tells frame f which action is its own.
        self.action_step = nn.Parameter(torch.randn(n_future, cond_dim) * 0.02)
        self.null_action = nn.Parameter(torch.randn(1, cond_dim) * 0.02)  # the one cond token of history frames
        self.frame_embed = nn.Parameter(torch.randn(n_history + n_future, 1, dim) * 0.02)
        self.spatial = nn.ModuleList(TransformerBlock(dim, heads, cond_dim, mlp_ratio, dropout) for _ in range(layers))
        self.temporal = nn.ModuleList(TemporalAttention(dim, heads, dropout) for _ in range(layers))
        self.norm = nn.LayerNorm(dim, elementwise_affine=False)
        self.final_ada = adaln(dim, 2)  # the decoder sees t too (DiT's final layer)
        self.decoder = VertexDecoder(dim, tokenizer_hidden, tuple(decoder_hidden), 3, vertices, patch_centres)

    def _velocity(self, history: torch.Tensor) -> torch.Tensor:
        vel = torch.diff(history, dim=1, prepend=history[:, :1]) * self.vel_gain
        return vel if self.velocity else torch.zeros_like(vel)

    def history_features(self, history: torch.Tensor) -> torch.Tensor:
        """History frames' inputs (B, H, V, IN_DIM): position and velocity, the rest zero."""
        return torch.cat([history, self._velocity(history), history.new_zeros(*history.shape[:3], 8)], dim=-1)

    def future_static(self, history: torch.Tensor, grasp_mask: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Future frames' inputs before x and the flag (B, F, V, 10): last position and velocity, grasp, vertex action."""
        b, f, v = grasp_mask.shape
        grasp = grasp_mask.to(history.dtype)[..., None]  # (B, F, V, 1)
        act = actions[:, :, None, :] * self.act_gain * grasp
        if not self.vertex_action:
            act = torch.zeros_like(act)
        return torch.cat([history[:, -1:].expand(b, f, v, 3), self._velocity(history)[:, -1:].expand(b, f, v, 3),
                          grasp, act], dim=-1)

    @staticmethod
    def _future_features(static: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([static, x, x.new_ones(*x.shape[:3], 1)], dim=-1)

    def frame_features(self, x: torch.Tensor, history: torch.Tensor, grasp_mask: torch.Tensor,
                       actions: torch.Tensor) -> torch.Tensor:
        """Per-frame per-vertex inputs (B, H+F, V, IN_DIM), history frames first."""
        future = self._future_features(self.future_static(history, grasp_mask, actions), x)
        return torch.cat([self.history_features(history), future], dim=1)

    def action_tokens(self, actions: torch.Tensor) -> torch.Tensor:
        """Cross-attention tokens (B, 1 + F, cond_dim): the null token, then each step's action."""
        b, f, _ = actions.shape
        return torch.cat([self.null_action.expand(b, 1, -1), self.actions(actions) + self.action_step[:f]], dim=1)

    def masks(self, f: int, device) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """Causal masks: frames (T, T) for the temporal attention, cond tokens (T, 1 + F) for the
        cross-attention (the null token for every frame, a future frame's actions up to its own, no
        action for a history frame). None, None when not causal."""
        if not self.causal:
            return None, None
        h = self.n_history
        i = torch.arange(h + f, device=device)
        frames = (i[None] < h) | ((i[:, None] >= h) & (i[None] <= i[:, None]))
        acts = (i[:, None] >= h) & (torch.arange(f, device=device)[None] <= i[:, None] - h)
        return frames, torch.cat([torch.ones_like(acts[:, :1]), acts], dim=1)

    def _check(self, history: torch.Tensor, f: int) -> None:
        if history.shape[1] != self.n_history or f > self.n_future:
            raise ValueError(f"DynamicsNet: built for {self.n_history} history / <= {self.n_future} future frames, "
                             f"got {history.shape[1]} / {f}")

    def _frame_tokens(self, features: torch.Tensor, first: int):
        """Patch tokens (B, T, P, dim) with frame embeddings from frame `first` on, and skip features (B*T, V, hidden)."""
        b, t = features.shape[:2]
        tokens, skip = self.tokenizer(features.flatten(0, 1))
        return tokens.unflatten(0, (b, t)) + self.frame_embed[first:first + t], skip

    def _decode(self, tokens: torch.Tensor, skip: torch.Tensor, c: torch.Tensor, blend_last: bool = False):
        """Future tokens (B, F, P, dim), their skip features (B*F, V, hidden) and c (B, dim) -> (B, F, V, 3)."""
        b, f = tokens.shape[:2]
        shift, scale = self.final_ada(c).repeat_interleave(f, dim=0).chunk(2, dim=-1)
        decode = self.decoder.forward_blend_last if blend_last else self.decoder
        return decode(modulate(self.norm(tokens.flatten(0, 1)), shift, scale), skip).unflatten(0, (b, f))

    def forward(self, x: torch.Tensor, t: torch.Tensor, history: torch.Tensor, grasp_mask: torch.Tensor,
                actions: torch.Tensor) -> torch.Tensor:
        b, f, v, _ = x.shape
        self._check(history, f)
        if grasp_mask.dim() == 2:  # one mask for the whole window
            grasp_mask = grasp_mask[:, None].expand(b, f, v)
        h, frames = self.n_history, self.n_history + f
        c_future = self.t_embed(t)
        c = torch.cat([self.history_c.expand(b, h, -1), c_future[:, None].expand(b, f, -1)], dim=1)  # (B, T, dim)
        tokens, skip = self._frame_tokens(self.frame_features(x, history, grasp_mask, actions), 0)
        frame_mask, act_mask = self.masks(f, x.device)
        if act_mask is not None:
            act_mask = act_mask.repeat(b, 1)[:, None, None]  # (B*T, 1, 1, 1 + F)
        # Spatial blocks see every frame as its own batch item, with the frame's c and the action tokens.
        c_frames = c.flatten(0, 1)
        cond_frames = self.action_tokens(actions).repeat_interleave(frames, dim=0)
        for spatial, temporal in zip(self.spatial, self.temporal):
            tokens = spatial(tokens.flatten(0, 1), c_frames, cond_frames, act_mask).unflatten(0, (b, frames))
            tokens = temporal(tokens, c, frame_mask)
        skip = skip.unflatten(0, (b, frames))[:, h:].flatten(0, 1)
        return self._decode(tokens[:, h:], skip, c_future)

    def encode_history(self, history: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per layer, the keys and values (B, P, heads, H, dim / heads) of the history frames that the future
        frames' temporal attention reads: a function of the history alone (a causal network's history
        frames never see t, x, grasp or actions)."""
        if not self.causal:
            raise ValueError("DynamicsNet.encode_history: a non-causal network's history frames see the future")
        b, h = history.shape[:2]
        self._check(history, 0)
        tokens, _ = self._frame_tokens(self.history_features(history), 0)
        c = self.history_c.expand(b, h, -1)
        null = self.null_action.expand(b * h, 1, -1)  # a history frame's only cond token
        keys = []
        for spatial, temporal in zip(self.spatial, self.temporal):
            tokens = spatial(tokens.flatten(0, 1), c.flatten(0, 1), null).unflatten(0, (b, h))
            keys.append(temporal.past_keys_values(tokens, c))
            tokens = temporal(tokens, c)  # history frames attend every history frame
        return keys

    def prepare(self, history: torch.Tensor, grasp_mask: torch.Tensor, actions: torch.Tensor,
                rows: torch.Tensor | None = None) -> DynamicsCache:
        """The per-call cache of forward_cached: U histories (U, H, V, 3), each encoded once, and for the
        B batch items their history's row rows (B,) (None: U = B, one each), grasp masks and actions
        (whose tokens' cross-attention keys and values every layer makes here, once)."""
        b, f = actions.shape[:2]
        if grasp_mask.dim() == 2:
            grasp_mask = grasp_mask[:, None].expand(b, f, grasp_mask.shape[-1])
        keys = self.encode_history(history)
        if rows is not None:
            history, keys = history[rows], [(k[rows], v[rows]) for k, v in keys]
        zeros = actions.new_zeros(*grasp_mask.shape, 3)
        future = self._future_features(self.future_static(history, grasp_mask, actions), zeros).flatten(0, 1)
        cond = self.action_tokens(actions)
        return DynamicsCache(keys, self.tokenizer.first_layer_fixed(future, self.X_COLUMNS),
                             [spatial.cross.keys_values(cond) for spatial in self.spatial])

    def forward_cached(self, x: torch.Tensor, t: torch.Tensor, cache: DynamicsCache) -> torch.Tensor:
        """forward on the future frames alone, against the history and actions encoded in cache (prepare):
        the history frames' temporal keys / values and the action tokens' cross keys / values are read,
        not made again, and the spatial blocks run an item's frames together (TransformerBlock.forward_frames)."""
        b, f = x.shape[:2]
        h, p = self.n_history, self.tokenizer.n_patches
        c = self.t_embed(t)
        frame_mask, act_mask = self.masks(f, x.device)
        frame_mask, cross_mask = frame_mask[h:], act_mask[h:].repeat_interleave(p, dim=0)  # future rows
        tokens, skip = self.tokenizer.forward_varying(cache.fixed, x.flatten(0, 1), self.X_COLUMNS)
        tokens = tokens.unflatten(0, (b, f)) + self.frame_embed[h:h + f]
        for spatial, temporal, past, cross in zip(self.spatial, self.temporal, cache.keys, cache.cross):
            tokens = spatial.forward_frames(tokens, c, cross, cross_mask)
            tokens = temporal.forward_past(tokens, c, frame_mask, past)
        return self._decode(tokens, skip, c, blend_last=True)
