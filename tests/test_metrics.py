"""uniclothdiff.metrics against brute-force references and known closed-form cases."""
import itertools
import json
import math

import numpy as np
import pytest

from uniclothdiff.metrics import (
    chamfer_many_m,
    chamfer_mm,
    emd_mm,
    mean_ci95,
    paired_difference,
    paired_ratio,
    per_vertex_spread_mm,
    spearman,
    summary,
    vertex_mse_mm2,
)


def _dist(p, q):
    return math.sqrt(sum((float(p[k]) - float(q[k])) ** 2 for k in range(3)))


def _mse_ref(pred, truth):
    p, t = pred.reshape(-1, 3), truth.reshape(-1, 3)
    return sum(_dist(p[i], t[i]) ** 2 for i in range(len(p))) / len(p) * 1e6


def _chamfer_ref(a, b):
    ab = sum(min(_dist(p, q) for q in b) for p in a) / len(a)
    ba = sum(min(_dist(q, p) for p in a) for q in b) / len(b)
    return 0.5 * (ab + ba) * 1e3


def _emd_ref(a, b):
    n = len(a)
    perms = itertools.permutations(range(n))
    return min(sum(_dist(a[i], b[j]) for i, j in enumerate(p)) for p in perms) / n * 1e3


def _grid(n_side=4, spacing=0.1):
    g = np.arange(n_side) * spacing
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)


def _shift(rng, magnitude=0.003):
    d = rng.normal(size=3)
    return d / np.linalg.norm(d) * magnitude


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_mse_matches_bruteforce(dtype):
    rng = np.random.default_rng(0)
    pred, truth = rng.normal(size=(2, 3, 7, 3)).astype(dtype) * 0.05
    ref = _mse_ref(pred.astype(np.float64), truth.astype(np.float64))
    assert vertex_mse_mm2(pred, truth) == pytest.approx(ref, rel=1e-9)
    assert vertex_mse_mm2(truth, truth) == 0.0


def test_chamfer_matches_bruteforce_and_is_symmetric():
    rng = np.random.default_rng(1)
    for n, m in [(5, 9), (12, 3), (1, 1)]:
        a, b = rng.uniform(size=(n, 3)), rng.uniform(size=(m, 3))
        assert chamfer_mm(a, b) == pytest.approx(_chamfer_ref(a, b), rel=1e-9)
        assert chamfer_mm(a, b) == pytest.approx(chamfer_mm(b, a), rel=1e-12)
        assert chamfer_mm(a, a) == 0.0
    a = _grid()
    s = _shift(rng)
    assert chamfer_mm(a, a + s) == pytest.approx(3.0, rel=1e-9)  # NOT squared: 3 mm, not 9 mm^2


def test_chamfer_many_is_each_sets_chamfer_and_rejects_bad_shapes():
    """The planner's batched Chamfer (m): set by set the brute force, whatever the other sets are."""
    rng = np.random.default_rng(5)
    sets, target = rng.uniform(size=(4, 6, 3)), rng.uniform(size=(9, 3))
    many = chamfer_many_m(sets, target)
    assert many.shape == (4,)
    for s, d in zip(sets, many):
        assert d * 1e3 == pytest.approx(_chamfer_ref(s, target), rel=1e-9)
    assert chamfer_many_m(sets[2:3], target)[0] == many[2]
    with pytest.raises(ValueError, match=r"\(N, V, 3\)"):
        chamfer_many_m(sets[0], target)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_emd_matches_bruteforce(n):
    rng = np.random.default_rng(n)
    for _ in range(3):
        a, b = rng.uniform(size=(2, n, 3)).astype(np.float32)
        ref = _emd_ref(a.astype(np.float64), b.astype(np.float64))
        assert emd_mm(a, b) == pytest.approx(ref, rel=1e-9)


def test_emd_permutation_and_translation():
    rng = np.random.default_rng(2)
    a = _grid()
    perm = rng.permutation(len(a))
    assert emd_mm(a, a[perm]) == 0.0
    s = _shift(rng)
    assert emd_mm(a, a + s) == pytest.approx(np.linalg.norm(s) * 1e3, rel=1e-9)
    assert emd_mm(a, (a + s)[perm]) == pytest.approx(3.0, rel=1e-9)


def test_emd_unequal_sizes_raise():
    with pytest.raises(ValueError, match="5 and 4"):
        emd_mm(np.zeros((5, 3)), np.zeros((4, 3)))


def test_emd_subsampling_uses_same_indices():
    rng = np.random.default_rng(3)
    a = _grid(5)  # 125 points
    b = a.copy()  # unpermuted copy: only identical indices give 0
    assert emd_mm(a, b, max_points=20, seed=7) == 0.0
    s = _shift(rng)
    assert emd_mm(a, a + s, max_points=20, seed=7) == pytest.approx(3.0, rel=1e-9)
    # a deformation touching only some vertices: the result depends on which indices (via seed)
    # are drawn, and max_points >= N means no subsampling
    noisy = a + rng.normal(scale=0.002, size=a.shape)
    assert emd_mm(a, noisy, max_points=20, seed=7) == emd_mm(a, noisy, max_points=20, seed=7)
    assert emd_mm(a, noisy, max_points=125) == emd_mm(a, noisy)


def test_ci95_coverage_and_edge_cases():
    rng = np.random.default_rng(4)
    true_mean, n, trials = 1.5, 10, 2000
    hits = 0
    for x in rng.normal(true_mean, 2.0, size=(trials, n)):
        m, h = mean_ci95(x)
        hits += abs(m - true_mean) <= h
    assert 0.93 <= hits / trials <= 0.97

    m, h = mean_ci95([1.0, 2.0, 3.0])
    assert m == 2.0 and h == pytest.approx(4.302652729911275 * 1.0 / math.sqrt(3))
    m, h = mean_ci95(np.float32([2.5]))
    assert m == 2.5 and math.isnan(h)
    with pytest.raises(ValueError):
        mean_ci95([])


def test_summary_is_json_friendly():
    s = summary(np.float32([1.0, 2.0, 3.0]))
    assert set(s) == {"mean", "ci95", "n"} and s["n"] == 3 and isinstance(s["n"], int)
    assert isinstance(s["mean"], float) and isinstance(s["ci95"], float)
    one = summary([4.0])
    assert one == {"mean": 4.0, "ci95": None, "n": 1}
    json.dumps(one, allow_nan=False)


def test_per_vertex_spread():
    x = np.random.default_rng(5).normal(size=(2, 4, 3))
    same = np.broadcast_to(x, (5, 2, 4, 3)).astype(np.float32)
    out = per_vertex_spread_mm(same)
    assert out.shape == (2, 4) and np.all(out == 0.0)
    # two samples of one vertex at +-(0.001, 0.002, 0.002) m around a centre: per-axis variance
    # (ddof=0) is d^2, so spread = |d| = 3 mm
    d = np.array([0.001, 0.002, 0.002])
    samples = np.stack([d, -d])[:, None, :] + 0.5
    assert per_vertex_spread_mm(samples) == pytest.approx([3.0], rel=1e-9)


def test_spearman():
    x = np.arange(10.0)
    assert spearman(x, np.exp(x)) == pytest.approx(1.0)
    assert spearman(x, -(x**3)) == pytest.approx(-1.0)
    assert math.isnan(spearman(x, np.ones(10)))
    assert math.isnan(spearman(np.zeros(10), x))


def test_the_paired_bootstrap_interval_covers_the_true_ratio_at_about_its_level():
    """Seeded simulation: items of varying difficulty (a shared lognormal factor), method A's error 1.5x
    method B's in expectation. The paired percentile interval of the ratio of means covers 1.5 in about
    95% of 300 studies of 50 items, and is much narrower than an interval that resamples the two methods'
    items independently (which ignores that both err most on the same hard items)."""
    rng = np.random.default_rng(7)
    true, hits, widths, unpaired = 1.5, 0, [], []
    for k in range(300):
        difficulty = rng.lognormal(0.0, 0.8, 50)
        b = difficulty * rng.gamma(20.0, 1 / 20.0, 50)
        a = true * difficulty * rng.gamma(20.0, 1 / 20.0, 50)
        r = paired_ratio(a, b, seed=k, resamples=2000)
        assert r["ci95_lo"] < r["ratio"] < r["ci95_hi"] and r["n"] == 50
        hits += r["ci95_lo"] <= true <= r["ci95_hi"]
        widths.append(r["ci95_hi"] - r["ci95_lo"])
        if k < 20:
            ia, ib = rng.integers(0, 50, (2, 2000, 50))
            unpaired.append(np.subtract(*np.percentile(a[ia].mean(1) / b[ib].mean(1), [97.5, 2.5])))
    assert 0.90 <= hits / 300 <= 0.99
    assert np.median(widths) < 0.5 * np.median(unpaired)


def test_the_paired_bootstrap_is_seeded_and_refuses_unpaired_sets():
    a, b = np.random.default_rng(0).lognormal(0.0, 1.0, (2, 10))
    assert paired_ratio(a, b, seed=3) == paired_ratio(a, b, seed=3)
    assert paired_ratio(a, b, seed=3) != paired_ratio(a, b, seed=4)
    assert paired_ratio(a, b)["ratio"] == pytest.approx(a.mean() / b.mean())
    one = paired_ratio([2.0], [4.0])
    assert one == {"ratio": 0.5, "ci95_lo": None, "ci95_hi": None, "n": 1}  # no interval from one item
    assert paired_ratio([1.0, 2.0], [0.0, 0.0])["ratio"] is None  # undefined, not inf
    with pytest.raises(ValueError, match="equal, non-empty"):
        paired_ratio([1.0, 2.0], [1.0])


def test_the_paired_difference_of_successes_on_shared_trials():
    ours = np.array([1, 1, 1, 0, 1, 1, 1, 1, 0, 1], float)
    theirs = np.array([0, 1, 0, 0, 1, 0, 1, 0, 0, 1], float)
    d = paired_difference(ours, theirs, seed=0)
    assert d["difference"] == pytest.approx(0.4) and d["n"] == 10
    assert 0.0 < d["ci95_lo"] < 0.4 < d["ci95_hi"] <= 0.8  # the pairs disagree 4 times, always our way
    same = paired_difference(ours, ours)
    assert same["difference"] == 0.0 and same["ci95_lo"] == same["ci95_hi"] == 0.0
