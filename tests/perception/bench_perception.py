"""Timing of the perception stage (not a test): python tests/perception/bench_perception.py."""
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from conftest import grid_cloth, observe, table_rows  # noqa: E402

from uniclothdiff.perception.cameras import look_at, preset  # noqa: E402
from uniclothdiff.perception.raycast import SceneGeometry  # noqa: E402


def _best(fn, repeat=7):
    """Median seconds of fn over repeat runs after one warm-up."""
    fn()
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return float(np.median(t))


def main():
    """Print render and full-observation timings for a 625-vertex cloth over a table."""
    v, f = grid_cloth(25)
    rows = table_rows()
    pose = look_at((0.4, 0.3, 0.6), (0.0, 0.0, 0.0))
    K = preset("d435")
    scene = SceneGeometry(v, f, rows)
    print(f"scene build (625 verts + table): {1e3 * _best(lambda: SceneGeometry(v, f, rows)):.2f} ms")
    print(f"render 1 view 640x480: {1e3 * _best(lambda: scene.render(K, pose)):.1f} ms")
    print(f"render 1 view 640x480, cloth window: {1e3 * _best(lambda: scene.render(K, pose, True)):.1f} ms")
    print(f"visible_vertices 4 views: {1e3 * _best(lambda: scene.visible_vertices([pose] * 4, K)):.2f} ms")
    for scale in (1.0, 0.5):
        for window in (False, True):
            rng = np.random.default_rng(0)
            t = _best(lambda: observe(rng, v, f, rows, 4, scale, occlude=False, cloth_window=window))
            print(f"full 4-view observation, d435 scale {scale}, cloth_window={window}: {1e3 * t:.1f} ms")

if __name__ == "__main__":
    main()
