"""A small synthetic garment template for the model tests: a 10 x 10 grid cut into 8 nearest-centre patches."""
import numpy as np
import pytest
import torch


def grid_template(n=10, side_m=0.3, n_patches=8, seed=0):
    """(vertices (V,3) float32, patch_of_vertex (V,) int64, patch_centres (P,) int64) of a flat, slightly bumpy grid."""
    rng = np.random.default_rng(seed)
    s = np.linspace(-side_m / 2, side_m / 2, n)
    gx, gy = np.meshgrid(s, s, indexing="ij")
    v = np.stack([gx.ravel(), gy.ravel(), 0.01 * rng.standard_normal(n * n)], axis=1).astype(np.float32)
    centres = np.sort(rng.choice(n * n, n_patches, replace=False)).astype(np.int64)
    d = np.linalg.norm(v[:, None] - v[centres][None], axis=-1)
    return v, d.argmin(1).astype(np.int64), centres


@pytest.fixture(scope="session")
def template():
    return grid_template()


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)

