"""A whole flight's closest-pair check: the engine's sweeps against a k-d tree per sample, side by side.

Every flight's metrics check the flown and the planned paths for the closest pair and each drone's
first sample within the safety distance of another (``quadcore.engine.separation``). Columns, for
the same positions, in the same minutes (medians of ``--repeats``, interleaved):
- **plain sweep**: the drones sorted along one axis and swept along it (``plain_sweep``; every
  flight's check before the strips);
- **the check**: what a flight's metrics call (``min_separation``): from ``STRIP_DRONES`` drones,
  where many share a stretch of that axis at sample 0 (a show's wall: its columns), the same
  sweep within strips of a second axis (``strip_sweep``; the "strips" column), else the plain one;
- **k-d tree**: what one would otherwise write: per sample scipy's ``cKDTree`` (built, the nearest
  neighbour of each drone, the pairs within the safety distance).
The three agree on the closest distance and each drone's first close sample (checked); the two
sweeps also on the pair and its sample.

    python benchmarks/bench_separation.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _timing import median_times  # noqa: E402
from bench_big import wall  # noqa: E402

from quadcore import Scenario, run  # noqa: E402
from quadcore.engine import separation  # noqa: E402

SAFETY = 0.5


def kd_tree(pos: np.ndarray) -> tuple[float, np.ndarray]:
    """The closest distance and each drone's first close sample, sample by sample with a k-d tree."""
    n_t, n = pos.shape[:2]
    close = np.full(n, -1)
    best = np.inf
    for k in range(n_t):
        tree = cKDTree(pos[k])
        d, _ = tree.query(pos[k], k=2)
        best = min(best, float(d[:, 1].min()))
        pairs = tree.query_pairs(SAFETY, output_type="ndarray")
        if len(pairs):
            hit = np.unique(pairs)
            close[hit[close[hit] < 0]] = k
    return best, close


def cases() -> list[tuple[str, np.ndarray]]:
    out = []
    for model in ("linear", "nonlinear"):
        r = run(Scenario.from_dict(wall(1000, model, 100.0))).result
        out.append((f"1,000-drone wall (32 × 32, 1.5 m), {model}, flown", r.positions))
        if model == "linear":
            out.append(("the same wall, planned paths", r.references))
    r = run(Scenario.from_dict({"n_drones": 1000, "model": "linear", "duration": 30})).result
    out.append(("1,000-drone V (the default formation), linear, flown", r.positions))
    line = {**wall(1000, "nonlinear", 100.0), "formation": {"shape": "custom", "offsets": [[(j - 500) * 0.9, 0.0, 0.0] for j in range(1000)]}}
    out.append(("1,000 drones on a line 0.9 m apart, nonlinear, flown", run(Scenario.from_dict(line)).result.positions))
    return [(name, np.ascontiguousarray(p)) for name, p in out]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    separation.compile_measures()
    separation.BIG_MEASURE.compile()
    print("| positions (3,001 samples) | strips | plain sweep s | the check s | k-d tree s | check / plain | k-d tree / check |")
    print("|---|---|---|---|---|---|---|")
    for name, pos in cases():
        n = pos.shape[1]
        c_plain, c_check = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        plain = separation.plain_sweep(pos, pos.shape[0], SAFETY, c_plain)
        check = separation.min_separation(pos, pos.shape[0], SAFETY, c_check)
        kd_best, kd_close = kd_tree(pos)
        assert plain == check == separation.strip_sweep(pos, pos.shape[0], SAFETY, c_check) and np.array_equal(c_plain, c_check), name
        assert abs(plain[0] - kd_best) <= 1e-12 * max(1.0, kd_best) and np.array_equal(c_plain, kd_close), name
        by_strips = separation.by_strips(pos, pos.shape[0], SAFETY, c_check)
        t_plain, t_check, t_kd = median_times(
            [lambda p=pos, c=c_plain: separation.plain_sweep(p, p.shape[0], SAFETY, c),
             lambda p=pos, c=c_check: separation.min_separation(p, p.shape[0], SAFETY, c),
             lambda p=pos: kd_tree(p)], repeats=args.repeats)  # fmt: skip
        print(
            f"| {name} | {'yes' if by_strips else 'no'} | {t_plain:.3f} | {t_check:.3f} | {t_kd:.2f} | {t_check / t_plain:.2f} | "
            f"{t_kd / t_check:.0f}× |"
        )


if __name__ == "__main__":
    main()
