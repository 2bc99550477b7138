"""The flight engine against another checkout of this project (today's main, say), side by side.

Rows (medians of interleaved runs, each timed in a fresh process of its own checkout):
- warm speed: fig14 (21 drones, 30 s, nonlinear), 1,000 drones (30 s, 100 Hz, from the ground),
  10,000 drones (30 s, 10 Hz output, from the reference; the checkout's largest N if it takes fewer),
  a 20-run x 21-drone flight with a 100 Hz Kalman filter, each through ``run()`` (metrics included);
- the first flight on an empty compile cache (``NUMBA_CACHE_DIR`` a fresh folder): the CLI's
  ``simulate scenarios/fig09_circle_v3.json`` from the start of the process to its end.
Ratios are this tree over the other (below 1: this tree is faster).

    python benchmarks/bench_engine.py --other /path/to/checkout [--repeats 3] [--cold 2]

Make the other checkout with ``git worktree add /tmp/main main``. Without --other only this tree
is timed. Memory: the peak resident size of each warm process (``ru_maxrss``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WARM = r"""
import json, resource, statistics, sys, time
from quadcore import Scenario, run
import quadcore.formations as fm
def big(n, rate, start):
    spacing, lag = (0.3, 0.5) if n <= 21 else (3.0 / n, 5.0 / n)
    return Scenario.from_dict({"n_drones": n, "formation": {"shape": "v", "spacing": spacing, "lag": lag},
        "track": {"kind": "viviani", "radius": 4, "angular_speed": 0.3, "height": 6}, "start": {"kind": start},
        "duration": 30, "sample_rate": rate})
cases = {
    "fig14 nonlinear": lambda: Scenario.load("scenarios/fig14_viviani_v21.json").with_(model="nonlinear"),
    "1,000 drones": lambda: big(1000, 100.0, "ground"),
    "10,000 drones, 10 Hz": lambda: big(min(10000, fm.MAX_DRONES), 10.0, "reference"),
    "20 runs x 21, Kalman 100 Hz": lambda: Scenario.load("scenarios/fig14_viviani_v21.json").with_(
        model="nonlinear", runs=20, sensing=Scenario.from_dict({"sensing": {"estimator": {"kind": "kalman"},
        "noise": {"position": 0.02, "angles": 0.01}}}).sensing),
}
name = sys.argv[1]
sc = cases[name]()
run(sc)
times = []
for _ in range(int(sys.argv[2])):
    t0 = time.perf_counter()
    f = run(sc)
    times.append(time.perf_counter() - t0)
print(json.dumps({"s": statistics.median(times), "n": sc.n_drones, "status": f.result.status,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""
CASES = ("fig14 nonlinear", "1,000 drones", "10,000 drones, 10 Hz", "20 runs x 21, Kalman 100 Hz")


def warm(tree: Path, case: str, repeats: int) -> dict:
    out = subprocess.run([sys.executable, "-c", WARM, case, str(repeats)], cwd=tree, check=True, capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(tree)))  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def cold(tree: Path) -> float:
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "app.cli", "simulate", "scenarios/fig09_circle_v3.json"], cwd=tree, check=True,
                       capture_output=True, env=dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache))  # fmt: skip
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--other", type=Path, help="another checkout of the project to time beside this one")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved processes per case and tree")
    ap.add_argument("--cold", type=int, default=2, help="first flights on an empty cache per tree")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    args = ap.parse_args()
    trees = {"this": ROOT} | ({"other": args.other.resolve()} if args.other else {})
    for tree in trees.values():  # fill each tree's own cache first
        subprocess.run([sys.executable, "-m", "app.cli", "simulate", "scenarios/fig09_circle_v3.json"], cwd=tree, check=True,
                       capture_output=True, env=dict(os.environ, PYTHONPATH=str(tree)))  # fmt: skip
    head = f"{'case':<30} | " + " | ".join(f"{k:>22}" for k in trees) + (" | this/other" if args.other else "")
    print(head)
    print("-" * len(head))
    for case in args.cases:
        got: dict[str, list] = {k: [] for k in trees}
        for _ in range(args.repeats):
            for k, tree in trees.items():
                got[k].append(warm(tree, case, 3))
        med = {k: statistics.median(r["s"] for r in v) for k, v in got.items()}
        cells = []
        for k in trees:
            n = got[k][0]["n"]
            cells.append(f"{1e3 * med[k]:>9.1f} ms {max(r['rss_mb'] for r in got[k]):>6.0f} MB" + (f" N={n}" if n != got["this"][0]["n"] else ""))
        ratio = f" | {med['this'] / med['other']:>10.2f}" if args.other else ""
        print(f"{case:<30} | " + " | ".join(f"{c:>22}" for c in cells) + ratio, flush=True)
    if args.cold < 1:
        return
    firsts: dict[str, list[float]] = {k: [] for k in trees}
    for _ in range(args.cold):
        for k, tree in trees.items():
            firsts[k].append(cold(tree))
    med = {k: statistics.median(v) for k, v in firsts.items()}
    cells = [f"{med[k]:>12.1f} s" + " " * 8 for k in trees]
    ratio = f" | {med['this'] / med['other']:>10.2f}" if args.other else ""
    print(f"{'first flight, empty cache (CLI)':<30} | " + " | ".join(f"{c:>22}" for c in cells) + ratio)
    print("(first flights: " + "; ".join(f"{k} " + ", ".join(f"{v:.1f}" for v in firsts[k]) + " s" for k in trees) + ")")


if __name__ == "__main__":
    main()
