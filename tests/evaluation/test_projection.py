"""The strain projection of mesh estimates (evaluation/projection.py) and its rows in the perception table."""
import numpy as np
import pytest

from helpers import LookupPerception, perception_observation
from uniclothdiff.evaluation.perception import perception_table
from uniclothdiff.evaluation.plausibility import template_edge_ratios
from uniclothdiff.evaluation.projection import StrainProjection
from uniclothdiff.models.shape import outside_share
from uniclothdiff.report import tables as T
from uniclothdiff.sim.mesh_operators import triangle_frames


def _clumped(template, seed: int = 0) -> np.ndarray:
    """The rest mesh with its vertices snapped into clumps (a grid of 2.5 mean edge lengths), a little noise on
    each: the DPM's failure, vertices near the surface but collapsed onto a few points."""
    v = np.asarray(template.vertices, np.float64)
    cell = 2.5 * np.linalg.norm(v[template.edges[:, 0]] - v[template.edges[:, 1]], axis=1).mean()
    snapped = np.round(v / cell) * cell
    return snapped + np.random.default_rng(seed).normal(0.0, 1e-4, v.shape)


def _rigid(x: np.ndarray, seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return x @ (q * np.sign(np.linalg.det(q))).T + [0.1, 0.2, -0.3]


def _stretches(mesh: np.ndarray, template) -> np.ndarray:
    """(F, 2) principal stretches of every triangle of mesh against the template's rest shape."""
    _, G = triangle_frames(np.asarray(template.vertices, np.float64), np.asarray(template.faces))
    F = np.einsum("fkc,fkm->fcm", mesh[template.faces], G)
    return np.linalg.svd(F, compute_uv=False)


def test_a_possible_state_is_left_as_it_is(cloth_template, tshirt_template):
    for t in (cloth_template, tshirt_template):
        project = StrainProjection(t, max_stretch=0.05, sweeps=64)
        meshes = np.stack([t.vertices, _rigid(t.vertices, 1)]).astype(np.float32)
        out = project(meshes)
        assert out.dtype == np.float32 and out.shape == meshes.shape
        np.testing.assert_array_equal(out, meshes)


def test_clumps_become_a_mesh_within_the_strain_limit(cloth_template, tshirt_template):
    for t in (cloth_template, tshirt_template):
        clumps = np.stack([_clumped(t, seed=k) for k in range(2)])
        before = outside_share(template_edge_ratios(clumps, t))
        assert (before > 0.2).all()  # a quarter of the edges collapsed or torn, as the DPM's estimates
        out = StrainProjection(t, max_stretch=0.05, sweeps=200)(clumps)
        # Gauss-Seidel settles at the limit, not exactly within it (as the simulator's, which redoes a step only
        # beyond twice its limit): every triangle's stretches, and so every edge, within 1 -/+ 0.1.
        for mesh in out:
            s = _stretches(mesh, t)
            assert s.min() > 0.9 and s.max() < 1.1 and np.median(np.abs(s - 1.0)) < 0.05
        ratios = template_edge_ratios(out, t)
        assert ratios.min() > 0.9 and ratios.max() < 1.1
        assert outside_share(ratios).max() == 0.0
        # The projection moves vertices locally: the mesh stays where the estimate was.
        assert np.abs(out.mean(axis=1) - clumps.mean(axis=1)).max() < 0.01


def test_few_sweeps_stop_early_and_the_limits_are_checked(cloth_template):
    clumps = _clumped(cloth_template)[None]
    one = StrainProjection(cloth_template, max_stretch=0.05, sweeps=1)(clumps)
    many = StrainProjection(cloth_template, max_stretch=0.05, sweeps=64)(clumps)
    share = lambda m: outside_share(template_edge_ratios(m, cloth_template)).item()  # noqa: E731
    assert share(many) <= share(one) < share(clumps)
    for max_stretch, sweeps, field in ((0.0, 4, "max_stretch"), (1.0, 4, "max_stretch"), (0.05, 0, "sweeps")):
        with pytest.raises(ValueError, match=f"{field} = "):
            StrainProjection(cloth_template, max_stretch, sweeps)


def test_the_perception_table_gets_a_projected_row_per_method(cloth_template):
    t = cloth_template
    rng = np.random.default_rng(0)
    obs = [perception_observation(k, _rigid(t.vertices, k), rng) for k in range(3)]
    clumps = LookupPerception({o.points.tobytes(): _rigid(_clumped(t, seed=k), k).astype(np.float32)
                      for k, o in enumerate(obs)})
    estimates: dict = {}
    table = perception_table({"dpm": clumps}, obs, emd_points=64, samples=1, template=t, estimates=estimates,
                             reference="dpm", project=StrainProjection(t, 0.05, 64))
    assert list(table["methods"]) == ["dpm", "dpm_projected"] and list(estimates) == ["dpm", "dpm_projected"]
    plaus = table["plausibility"]
    assert plaus["dpm"]["edges_outside_pct"]["mean"] > 20.0 and plaus["dpm_projected"]["edges_outside_pct"]["mean"] < 1.0
    assert "dpm_projected_over_dpm" in table["ratios"]
    # Without a projection, no such row: the table is what it was.
    plain = perception_table({"dpm": clumps}, obs, emd_points=64, samples=1, template=t, reference="dpm")
    assert list(plain["methods"]) == ["dpm"] and plain["methods"]["dpm"] == table["methods"]["dpm"]
    md = T.table1({"cloth": type("R", (), {"perception": table})()}, T.Notes())
    assert "| cloth | DPM, strain-projected |" in md
    assert "DPM strain-projected / DPM" in T.ratios({"cloth": type("R", (), {"perception": table, "dynamics": {}})()})
