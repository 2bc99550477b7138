"""Speed and memory of wind, turbulence, a Kalman filter and many runs.

Rows (median wall time over --repeats, ms, on this machine):
- 21 drones × 30 s at 100 Hz on the thesis's 3-D track: still air and perfect sensing (today's
  flight) against drag, a 4 m/s wind, Dryden turbulence and a Kalman filter on noisy
  position/yaw measurements (the issue's target: at most 3× today's), each model;
- 20 runs × 21 drones of that design in one ``run`` (stacked, vectorised over runs × drones;
  target ≤ 0.5 s) against the loop a user would otherwise write: 20 separate ``run`` calls
  with seeds s … s + 19;
- peak memory (tracemalloc) of one run and of 20 runs, next to the bytes of the arrays they return.

    python benchmarks/bench_air.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._timing import median_time, median_times  # noqa: E402
from quadcore import Scenario, run  # noqa: E402

BASE = {"n_drones": 21, "formation": {"shape": "v", "spacing": 0.3, "lag": 0.5},
        "track": {"kind": "viviani", "radius": 4, "angular_speed": 0.3, "height": 6}, "duration": 30, "sample_rate": 100}  # fmt: skip
AIR = {"params": {"drag": [0.25, 0.25, 0.25]},
       "environment": {"wind": [4.0, 0.0, 0.0], "turbulence": {"seed": 1}},
       "sensing": {"noise": {"position": 0.02, "angles": 0.01}, "estimator": {"kind": "kalman"}}}  # fmt: skip


def scenario(model: str, air: bool, rate: float | None = None, kalman: bool = True, **extra) -> Scenario:
    data = {**BASE, **(AIR if air else {}), "model": model, **extra}
    if air and not kalman:
        del data["sensing"]
    elif air and rate is not None:
        data["sensing"] = {**AIR["sensing"], "rate": rate}
    return Scenario.from_dict(data)


def peak_mb(fn) -> float:
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{'flight':58s} {'ms':>9s} {'ratio':>8s}")
    for model in ("nonlinear", "linear"):
        flights = [scenario(model, False), scenario(model, True), scenario(model, True, rate=50.0), scenario(model, True, rate=25.0),
                   scenario(model, True, kalman=False)]  # fmt: skip
        # flown in turn, so that each ratio compares the same minutes
        still, windy, at50, at25, gusts = median_times([lambda s=s: run(s) for s in flights], args.repeats)
        print(f"{'21 drones x 30 s ' + model + ', still air, perfect sensing':58s} {1e3 * still:9.1f} {'1.00':>8s}")
        print(f"{'  + drag, wind, Dryden turbulence, Kalman filter (100 Hz)':58s} {1e3 * windy:9.1f} {windy / still:8.2f}")
        for rate, slow in ((50.0, at50), (25.0, at25)):
            print(f"{f'  the same, measured at {rate:g} Hz':58s} {1e3 * slow:9.1f} {slow / still:8.2f}")
        print(f"{'  drag, wind and turbulence only (perfect sensing)':58s} {1e3 * gusts:9.1f} {gusts / still:8.2f}")
    for model in ("nonlinear", "linear"):
        gusts, _ = median_time(lambda m=model: run(scenario(m, True, kalman=False, runs=20)), args.repeats)
        print(f"{'20 runs x 21 drones ' + model + ', wind and turbulence only':58s} {1e3 * gusts:9.1f}")
        many = scenario(model, True, runs=20)
        stacked, _ = median_time(lambda s=many: run(s), args.repeats)

        def loop(m=model) -> None:
            for r in range(20):
                data = {**BASE, **AIR, "model": m}
                data["environment"] = {**AIR["environment"], "turbulence": {"seed": 1 + r}}
                data["sensing"] = {**AIR["sensing"], "seed": r}
                run(Scenario.from_dict(data))

        looped, _ = median_time(loop, max(1, args.repeats // 2))
        print(f"{'20 runs x 21 drones ' + model + ', + Kalman (100 Hz), one run()':58s} {1e3 * stacked:9.1f} {'1.00':>8s}")
        print(f"{'  a loop of 20 run() calls, one seed each':58s} {1e3 * looped:9.1f} {looped / stacked:8.2f}")
    one = scenario("nonlinear", True)
    many = scenario("nonlinear", True, runs=20)
    f1 = run(one)
    arrays = sum(a.nbytes for a in (f1.result.positions, f1.result.references, f1.result.attitudes)) / 1e6
    print(f"\npeak memory, nonlinear: 1 run {peak_mb(lambda: run(one)):.1f} MB, 20 runs {peak_mb(lambda: run(many)):.1f} MB "
          f"(one run's arrays: {arrays:.1f} MB; the runs are flown {many.runs} at once, kept as run 0's flight and the spread)")


if __name__ == "__main__":
    main()
