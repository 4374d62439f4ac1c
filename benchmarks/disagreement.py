"""metrics.disagreement at large n: the convex-hull diameter against all pairs.

Prints, per n, the time and the peak memory (tracemalloc) of one sample, for p_e drawn as a
formation error would look (a Gaussian cloud) and for the worst case of the hull method (every
point on a sphere, so every point is a hull vertex).

    .venv/bin/python benchmarks/disagreement.py
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from formation_playground.results.metrics import _disagreement_all_pairs, disagreement


def measure(fn, p: np.ndarray) -> tuple[float, float]:
    tracemalloc.start()
    start = time.perf_counter()
    fn(p)
    seconds = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return seconds, peak / 2**20


def main() -> None:
    rng = np.random.default_rng(0)
    disagreement(rng.standard_normal((1, 100, 3)))  # import scipy.spatial before timing
    print(f"{'n':>7} {'cloud':>8} {'hull s':>9} {'hull MiB':>9} {'pairs s':>9} {'pairs MiB':>10}")
    for n in (1000, 5000, 20000):
        for kind in ("gauss", "sphere"):
            p = rng.standard_normal((1, n, 3))
            if kind == "sphere":
                p /= np.linalg.norm(p, axis=-1, keepdims=True)
            hull = measure(lambda x: disagreement(x), p)
            pairs = measure(_disagreement_all_pairs, p) if n <= 5000 else (float("nan"),) * 2
            print(f"{n:>7} {kind:>8} {hull[0]:>9.4f} {hull[1]:>9.1f} {pairs[0]:>9.3f} "
                  f"{pairs[1]:>10.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
