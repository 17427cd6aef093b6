"""A depth-sensor error model applied to noiseless rendered frames.

Noise. The depth z of every return gets gaussian noise with standard deviation
    sigma(z) = noise_base_m + noise_quad_per_m * z**2,
the quadratic growth of stereo (D435) and, more weakly, time-of-flight (L515) depth error.
Because the pixel's ray is fixed, perturbing z moves the back-projected point along that
ray (its range error is sigma(z) / cos of the angle from the optical axis).

Missing returns (depth 0), as real sensors lose them:
  * depth discontinuities: a pixel whose clean depth differs from one of its 4 neighbours by
    more than edge_threshold_m (a neighbour with no return counts) is dropped with
    probability edge_dropout (mixed pixels / stereo occlusion shadows);
  * grazing surfaces: returns whose incidence angle exceeds grazing_deg are dropped;
  * uniform random dropout with probability pixel_dropout.
Finally depth is rounded to quantisation_m when that is > 0 (a D435 reports 1 mm steps).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .raycast import Frame


def _discontinuities(z: np.ndarray, threshold: float) -> np.ndarray:
    edge = np.zeros(z.shape, dtype=bool)
    jump_x = np.abs(z[:, 1:] - z[:, :-1]) > threshold
    jump_y = np.abs(z[1:, :] - z[:-1, :]) > threshold
    edge[:, 1:] |= jump_x
    edge[:, :-1] |= jump_x
    edge[1:, :] |= jump_y
    edge[:-1, :] |= jump_y
    return edge


@dataclass(frozen=True)
class SensorModel:
    """Depth noise and dropout of a consumer depth camera (see the module docstring)."""

    noise_base_m: float = 0.001
    noise_quad_per_m: float = 0.0025
    edge_threshold_m: float = 0.02
    edge_dropout: float = 0.8
    grazing_deg: float = 78.0
    pixel_dropout: float = 0.0
    quantisation_m: float = 0.0

    def sigma(self, z):
        """Depth-noise standard deviation (m) at depth z (m)."""
        return self.noise_base_m + self.noise_quad_per_m * np.square(z)

    def apply(self, rng: np.random.Generator, frame: Frame) -> np.ndarray:
        """Noisy depth (H, W) float32 of a rendered frame, 0 where the return is missing."""
        clean = frame.depth
        keep = clean > 0
        if self.edge_dropout > 0:
            edge = keep & _discontinuities(clean, self.edge_threshold_m)
            # Random numbers only for the candidate pixels keep the per-frame cost low.
            idx = np.flatnonzero(edge)
            keep.flat[idx[rng.random(idx.size) < self.edge_dropout]] = False
        if self.grazing_deg < 90:
            keep &= frame.cos_incidence >= np.cos(np.radians(self.grazing_deg))
        if self.pixel_dropout > 0:
            idx = np.flatnonzero(keep)
            keep.flat[idx[rng.random(idx.size) < self.pixel_dropout]] = False
        idx = np.flatnonzero(keep)
        z = clean.flat[idx].astype(np.float64)
        z += self.sigma(z) * rng.standard_normal(idx.size, dtype=np.float32)
        if self.quantisation_m > 0:
            z = np.round(z / self.quantisation_m) * self.quantisation_m
        out = np.zeros(clean.shape, dtype=np.float32)
        out.flat[idx] = np.where(z > 0, z, 0.0)  # noise never yields a return behind the camera
        return out
