"""Controller design: hover vs flat feedforward on the thesis's scenarios, and the fastest-safe
search against the grid a user would otherwise fly by hand.

    python benchmarks/bench_controller.py

Prints two tables. Steady error = the largest tracking error over the last 10 % of the flight
(nonlinear model, reference start). The search is ``quadcore.tune.fastest_safe``; the grid flies
48 pole scales spaced evenly in log between 1/8 and 8 of the design's and takes the fastest safe
one (so it is as fine as the search only where its spacing is, ~10 %).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _timing import median_time  # noqa: E402

from quadcore import Scenario, run  # noqa: E402
from quadcore.start import Start  # noqa: E402
from quadcore.tune import fastest_safe, judge  # noqa: E402

THESIS = ["fig09_circle_v3", "fig12_viviani_v3", "fig14_viviani_v21", "fig16_viviani_line21", "fig17_viviani_heights21"]



def feedforward_table() -> None:
    print("| scenario | drones | hover steady error | flat steady error | hover flight | flat flight |")
    print("|---|---|---|---|---|---|")
    for name in THESIS:
        sc = Scenario.load(ROOT / "scenarios" / f"{name}.json").with_(model="nonlinear", start=Start(kind="reference"))
        flat = sc.with_(controller=replace(sc.controller, feedforward="flat"))
        th, fh = median_time(lambda s=sc: run(s))
        tf, ff = median_time(lambda s=flat: run(s))
        print(f"| {name} | {sc.n_drones} | {1e3 * fh.metrics.steady_error:.1f} mm | {1e6 * ff.metrics.steady_error:.2f} µm "
              f"| {1e3 * th:.0f} ms | {1e3 * tf:.0f} ms |")


def grid_search(sc: Scenario, n: int = 48) -> tuple[float | None, int]:
    best = None
    for s in sc.controller.pole_scale * np.geomspace(1 / 8, 8, n):
        flight = run(sc.with_(model="nonlinear", controller=replace(sc.controller, pole_scale=float(s))))
        if not judge(flight, 0.05)[0]:
            best = float(s)
    return best, n


def tune_table() -> None:
    print("| design (21 drones) | search: pole_scale | flights | time | hand grid: pole_scale | flights | time | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    base = Scenario.load(ROOT / "tests" / "data" / "v21_below_no_takeoff.json")  # the first design until Dec 2026: its limits bind
    for label, ctl in (("21-drone V from below, poles", base.controller), ("21-drone V from below, LQR", replace(base.controller, design="lqr"))):
        sc = base.with_(controller=ctl)
        ts, r = median_time(lambda s=sc: fastest_safe(s), repeats=3)
        tg, (g, ng) = median_time(lambda s=sc: grid_search(s), repeats=1)
        scale = "none" if r.pole_scale is None else f"{r.pole_scale:.4g} ({', '.join(r.binding)} binds)"
        print(f"| {label} | {scale} | {len(r.trials)} | {ts:.2f} s | {g if g is None else f'{g:.4g}'} | {ng} | {tg:.2f} s "
              f"| {tg / ts:.1f}x |")


if __name__ == "__main__":
    feedforward_table()
    print()
    tune_table()
