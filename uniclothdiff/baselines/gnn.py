"""Particle GNN dynamics baseline in the style of AdaptiGraph (Zhang et al. 2024) / DPI-Net.

The cloth is represented by ~100 farthest-point-sampled template vertices ("particles") plus one
end-effector particle that sits on the grasped vertex. Each step, every particle receives edges
from its top-k nearest particles within a radius (rebuilt from the current positions); a
propagation network (node and edge encoders, a few residual message-passing steps) predicts each
particle's next displacement from relative-position features of the last H frames, particle
attributes (tool, grasped, height above the table) and the action given to grasped particles.
Grasped particles follow the action exactly. Each of these end-effector priors is switchable
(params: dynamics_prior, data.datasets.DynamicsPrior), the same ones the DDM gets; with vertex_action
off the action still reaches the end-effector particle, the GNN's only way to know it. Particle displacements reach every vertex by the
inverse-distance interpolation of the models' decoder, computed on the rest template.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from ..data.datasets import DynamicsPrior, DynamicsStats, DynamicsWindows, history_centre
from ..models.decoder import centre_weights
from ..models.embeddings import mlp
from ..models.point_encoder import farthest_point_sample
from ..models.tokenizer import as_tensor


class GNNWindows(DynamicsWindows):
    """DDM windows with the grasp vertex of every future step (the GNN steps one action at a time).

    Positions are normalised by pos_scale after removing the last frame's x-y centroid (the 3-D one
    without the height prior), so heights above the table stay absolute.
    """

    def __getitem__(self, i):
        hist, disp, acts, _ = self.raw(i)
        k, s = self.windows[i]
        e, s_ = self.stats, s + self.history - 1
        centre = history_centre(hist[-1], self.prior.height)
        return {"history": torch.from_numpy(((hist - centre) / e.pos_scale).astype(np.float32)),
                "grasp": torch.from_numpy(self.episodes[k].grasp[s_:s_ + self.future].astype(np.int64)),
                "actions": torch.from_numpy((acts / e.action_std).astype(np.float32)),
                "target": torch.from_numpy(((disp - e.disp_mean) / e.disp_std).astype(np.float32))}


class ParticleGNN(nn.Module):
    """One dynamics step on particles: (B, H, N+1, 3) normalised history -> (B, N+1, 3) normalised displacement.

    Node N is the end effector. Positions are in pos_scale units; displacements in disp_std units.
    """

    def __init__(self, template_vertices, n_particles: int = 100, radius: float = 0.8, topk: int = 5,
                 hidden: int = 150, message_steps: int = 3, history: int = 3, vel_scale=(1.0, 1.0, 1.0),
                 *, prior: DynamicsPrior):
        super().__init__()
        self.prior = prior
        verts = as_tensor(template_vertices, torch.float32)
        n = min(n_particles, len(verts))
        particles = farthest_point_sample(verts[None], n)[0]
        self.register_buffer("particles", particles)
        idx, w = centre_weights(verts, verts[particles], k=3)
        self.register_buffer("nbr", idx)
        self.register_buffer("weight", w)
        # The particle standing in for each vertex (for the grasp flag): its nearest on the rest template.
        self.register_buffer("nearest", (verts[:, None] - verts[particles][None]).norm(dim=-1).argmin(-1))
        self.register_buffer("vel_scale", torch.as_tensor(vel_scale, dtype=torch.float32))
        self.n_particles, self.radius, self.topk, self.history = n, float(radius), topk, history
        node_in = 3 * (history - 1) + 3 + 3  # velocities, (tool, grasped, height), action
        edge_in = 3 + 1 + 3 + 1  # relative position, distance, relative velocity, sender is the tool
        self.node_enc = mlp([node_in, hidden, hidden])
        self.edge_enc = mlp([edge_in, hidden, hidden])
        self.edge_prop = nn.ModuleList(mlp([3 * hidden, hidden, hidden]) for _ in range(message_steps))
        self.node_prop = nn.ModuleList(mlp([2 * hidden, hidden, hidden]) for _ in range(message_steps))
        self.decoder = mlp([hidden, hidden, 3])
        nn.init.zeros_(self.decoder[-1].weight)  # starts by predicting the mean displacement
        nn.init.zeros_(self.decoder[-1].bias)

    @torch.no_grad()
    def edges(self, x: torch.Tensor, tool_active: torch.Tensor):
        """Senders (B, N+1, k) and validity mask of each particle's incoming edges at positions x (B, N+1, 3)."""
        d = torch.cdist(x, x)
        d.diagonal(dim1=1, dim2=2).fill_(float("inf"))
        d[:, :, -1] = torch.where(tool_active[:, None], d[:, :, -1], torch.full_like(d[:, :, -1], float("inf")))
        dist, idx = d.topk(min(self.topk, x.shape[1] - 1), dim=-1, largest=False)
        return idx, dist <= self.radius

    def forward(self, hist: torch.Tensor, grasped: torch.Tensor, tool_active: torch.Tensor,
                action: torch.Tensor) -> torch.Tensor:
        """hist (B, H, N+1, 3), grasped (B, N+1) 0/1, tool_active (B,) bool, action (B, 3) -> (B, N+1, 3)."""
        b, _, m, _ = hist.shape
        x = hist[:, -1]
        vel = (hist[:, 1:] - hist[:, :-1]) / self.vel_scale  # (B, H-1, N+1, 3)
        is_tool = torch.zeros(b, m, device=x.device, dtype=x.dtype)
        is_tool[:, -1] = 1.0
        driven = grasped * tool_active[:, None].to(x.dtype)
        told = driven if self.prior.vertex_action else driven * is_tool  # who reads the action
        # Velocities still give the edges their relative motion; the prior switches the node inputs.
        node_vel = vel if self.prior.velocity else torch.zeros_like(vel)
        height = x[..., 2:] if self.prior.height else torch.zeros_like(x[..., 2:])
        nodes = torch.cat([node_vel.permute(0, 2, 1, 3).flatten(2), is_tool[..., None], driven[..., None], height,
                           action[:, None] * told[..., None]], dim=-1)
        send, valid = self.edges(x, tool_active)
        rows = torch.arange(b, device=x.device)[:, None, None]
        rel = (x[:, :, None] - x[rows, send]) / self.radius
        rel_v = vel[:, -1][:, :, None] - vel[:, -1][rows, send]
        e0 = self.edge_enc(torch.cat([rel, rel.norm(dim=-1, keepdim=True), rel_v, is_tool[rows, send][..., None]],
                                     dim=-1))
        mask = valid[..., None].to(x.dtype)
        h = self.node_enc(nodes)
        for edge_mlp, node_mlp in zip(self.edge_prop, self.node_prop):
            e = edge_mlp(torch.cat([e0, h[rows, send], h[:, :, None].expand_as(e0)], dim=-1)) * mask
            h = h + node_mlp(torch.cat([h, e.sum(dim=2)], dim=-1))
        return self.decoder(h)

    def interpolate(self, particle_disp: torch.Tensor) -> torch.Tensor:
        """Particle displacements (B, N, 3) -> every vertex (B, V, 3)."""
        return torch.einsum("bvkd,vk->bvd", particle_disp[:, self.nbr], self.weight.to(particle_disp.dtype))


class GNNPredictor:
    """The GNN as a dynamics model: the DDM's inputs in, per-step vertex positions out."""

    variant, stochastic = "regression", False  # one deterministic prediction

    def __init__(self, net: ParticleGNN, stats: DynamicsStats, hand_radius_m: float, prior: DynamicsPrior):
        self.net, self.stats, self.hand_radius_m, self.prior = net, stats, hand_radius_m, prior

    @property
    def history(self) -> int:
        """Frames of history it reads."""
        return self.net.history

    @property
    def future(self) -> int:
        """Steps one network call predicts (it rolls out any horizon one step at a time)."""
        return 1

    def _grasp_flags(self, x_vertices: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        """(B, N+1) 1 on the particle nearest the grasped vertex (for a hand: all within its radius) and the tool."""
        b = len(grasp)
        flags = x_vertices.new_zeros(b, self.net.n_particles + 1)
        g = grasp.clamp_min(0)
        flags[torch.arange(b), self.net.nearest[g]] = 1.0
        if self.hand_radius_m > 0:
            parts = x_vertices[:, self.net.particles]
            centre = x_vertices[torch.arange(b), g][:, None]
            flags[:, :-1] = torch.maximum(flags[:, :-1],
                                          ((parts - centre).norm(dim=-1) * self.stats.pos_scale
                                           <= self.hand_radius_m).to(flags.dtype))
        flags[:, -1] = 1.0
        return flags

    def _roll(self, net, hist_v: torch.Tensor, grasp: torch.Tensor, actions: torch.Tensor):
        """Normalised vertex history (B, H, V, 3), grasp (B, T), normalised actions (B, T, 3) ->
        normalised vertex positions (B, T, V, 3) and particle displacements in disp_std units (B, T, N, 3)."""
        s = self.stats
        dev, dt = hist_v.device, hist_v.dtype
        mean = torch.as_tensor(s.disp_mean, dtype=dt, device=dev) / s.pos_scale
        std = torch.as_tensor(s.disp_std, dtype=dt, device=dev) / s.pos_scale
        a_std = torch.as_tensor(s.action_std, dtype=dt, device=dev) / s.pos_scale
        rows = torch.arange(len(hist_v), device=dev)
        h = net.history
        verts = list(hist_v[:, -h:].unbind(1))
        if len(verts) < h:  # short history: repeat the first frame (at rest)
            verts = [verts[0]] * (h - len(verts)) + verts
        out_x, out_d = [], []
        for t in range(actions.shape[1]):
            g = grasp[:, t]
            active = g >= 0
            # The end effector sits on the grasped vertex (pinned to it), so its history is that vertex's.
            parts = torch.stack([torch.cat([v[:, net.particles], v[rows, g.clamp_min(0)][:, None]], dim=1)
                                 for v in verts], dim=1)
            flags = self._grasp_flags(verts[-1], g)
            out = net(parts, flags, active, actions[:, t])[:, :-1]
            disp = out * std + mean
            if self.prior.residual_velocity:  # the change from each particle's last displacement
                disp = disp + (parts[:, -1, :-1] - parts[:, -2, :-1])
            step = actions[:, t] * a_std
            if self.prior.pin_grasp:  # grasped particles, and the grasped vertex, follow the action
                driven = (flags[:, :-1] * active[:, None].to(dt))[..., None]
                disp = disp * (1 - driven) + step[:, None] * driven
            x_next = verts[-1] + net.interpolate(disp)
            if self.prior.pin_grasp:
                pinned = active[:, None] & (torch.arange(x_next.shape[1], device=dev)[None] == g.clamp_min(0)[:, None])
                x_next = torch.where(pinned[..., None], (verts[-1] + step[:, None]), x_next)
            out_x.append(x_next)
            out_d.append((disp - mean) / std)
            verts = verts[1:] + [x_next]
        return torch.stack(out_x, dim=1), torch.stack(out_d, dim=1)

    def loss(self, net, batch, generator=None) -> torch.Tensor:
        """MSE over a multi-step rollout of particle displacements (disp_std units), errors carried forward."""
        pred_x, _ = self._roll(net, batch["history"], batch["grasp"], batch["actions"])
        s = self.stats
        std = torch.as_tensor(s.disp_std, dtype=pred_x.dtype, device=pred_x.device) / s.pos_scale
        mean = torch.as_tensor(s.disp_mean, dtype=pred_x.dtype, device=pred_x.device) / s.pos_scale
        true_x = batch["history"][:, -1:] + torch.cumsum(batch["target"] * std + mean, dim=1)
        p = net.particles
        return (((pred_x[:, :, p] - true_x[:, :, p]) / std) ** 2).mean()

    def _normalise(self, history_world, actions_world):
        s = self.stats
        centre = history_centre(history_world[:, -1], self.prior.height)
        acts = actions_world / torch.as_tensor(s.action_std, dtype=history_world.dtype, device=history_world.device)
        return (history_world - centre) / s.pos_scale, acts, centre

    @torch.no_grad()
    def rollout(self, history_world, grasp, actions_world, samples: int = 1, generator=None, **_) -> torch.Tensor:
        """history (B, H, V, 3) m, grasp (B, T), actions (B, T, 3) m -> positions (1, B, T, V, 3) m (deterministic)."""
        self.net.eval()
        hist, acts, centre = self._normalise(history_world, actions_world)
        x, _ = self._roll(self.net, hist, torch.as_tensor(grasp, device=hist.device).long(), acts)
        return (x * self.stats.pos_scale + centre)[None]

    @torch.no_grad()
    def predict(self, history_world, grasp, actions_world, samples: int = 1, generator=None, **_) -> torch.Tensor:
        """The DDM's window interface: grasp vertex per step (B, F) or per window (B,), actions (B, F, 3)
        -> (1, B, F, V, 3)."""
        g = torch.as_tensor(np.asarray(grasp), dtype=torch.long).reshape(len(history_world), -1)
        return self.rollout(history_world, g.expand(-1, actions_world.shape[1]), actions_world)
