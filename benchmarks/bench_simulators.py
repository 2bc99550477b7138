"""Speed of quadcore's simulators against what a user would otherwise write.

30 s of flight sampled at 100 Hz, thesis 3-D track (Viviani), V formation, ground start.
Rows: N = 3, 21, 100, 1000 drones. Columns (median wall time, ms):
- quadcore linear (exact solution) and nonlinear (compiled RK4), whole formation at once;
- per-drone loops: python-control ``input_output_response`` of the linear closed loop, and
  ``solve_ivp`` (RK45, rtol 1e-6, atol 1e-8) of the linear and the nonlinear closed loop.
A per-drone loop costs exactly N times one drone, so the baselines are timed on up to
``--baseline-drones`` drones and scaled to N (marked ``*``). Ratios are baseline / quadcore.

    python benchmarks/bench_simulators.py [--repeats 5] [--baseline-drones 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import control
import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # thesis_model: the loop a user would write

import thesis_model as tm  # noqa: E402
from quadcore.controller import design  # noqa: E402
from quadcore.flight import prepare  # noqa: E402
from quadcore.formations import Formation  # noqa: E402
from quadcore.model import hover_linearization  # noqa: E402
from quadcore.scenario import Scenario  # noqa: E402
from quadcore.simulate import simulate  # noqa: E402
from quadcore.start import Start  # noqa: E402
from quadcore.tracks import evaluate, make_track  # noqa: E402

DURATION, RATE = 30.0, 100.0


def scenario(n: int) -> Scenario:
    spacing = 0.3 if n <= 21 else 3.0 / n  # keep the V inside the track for large N
    lag = 0.5 if n <= 21 else 5.0 / n
    return Scenario(
        n_drones=n,
        formation=Formation(shape="v", spacing=spacing, lag=lag),
        track=make_track("viviani", radius=4.0, angular_speed=0.3, height=6.0),
        start=Start(kind="ground"),
        duration=DURATION,
        sample_rate=RATE,
    )


def median_ms(fn, repeats: int) -> float:
    fn()  # compile / warm up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


class Baselines:
    """The closed loop of one drone written the ordinary way: a Python right-hand side."""

    def __init__(self, sc: Scenario):
        self.sc = sc
        f = prepare(sc)
        self.terms, self.lag, self.s0 = f.terms, f.lag, f.start_states
        self.design = design(sc.poles)
        self.lin = hover_linearization(sc.params)
        self.t = np.arange(int(DURATION * RATE) + 1) / RATE

    def rhs(self, j: int, linear: bool):
        terms, lag, p = self.terms, self.lag, self.sc.params

        def f(t, s):
            ref = evaluate(terms, np.array([t]), lag)[0, j]
            u = tm.control(tm.errors(s, ref, p.g), ref, self.design, p)
            if linear:
                return self.lin.A @ s + self.lin.B @ u
            return tm.newton_euler(s, np.clip(tm.rotor_squares(u, p), 0.0, p.omega_limit**2), p)

        return f

    def solve_ivp(self, drones: int, linear: bool) -> None:
        for j in range(drones):
            solve_ivp(self.rhs(j, linear), (0, DURATION), self.s0[j], t_eval=self.t, rtol=1e-6, atol=1e-8)

    def python_control(self, drones: int) -> None:
        for j in range(drones):
            f = self.rhs(j, True)
            sys_ = control.nlsys(lambda t, x, u_, params, f=f: f(t, x), None, inputs=0, states=12, outputs=12)
            control.input_output_response(sys_, self.t, 0, X0=self.s0[j])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline-drones", type=int, default=3, help="drones timed per baseline, then scaled to N")
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 21, 100, 1000])
    args = ap.parse_args()

    head = (
        f"{'N':>5} | {'qc linear':>10} {'qc nonlin':>10} | {'pyctrl lin':>11} {'ivp lin':>10} {'ivp nonlin':>11} |"
        f" {'lin: pyctrl/qc':>14} {'ivp/qc':>8} | {'nonlin: ivp/qc':>14} | {'MB out':>7}"
    )
    print(f"30 s at 100 Hz, Viviani V from the ground; medians of {args.repeats} (ms); * = scaled from "
          f"{args.baseline_drones} drones")
    print(head)
    print("-" * len(head))
    for n in args.sizes:
        sc = scenario(n)

        def ours(model, sc=sc):
            flight = prepare(sc.with_(model=model))
            return lambda: simulate(flight)

        lin = median_ms(ours("linear"), args.repeats)
        non = median_ms(ours("nonlinear"), args.repeats)
        res = ours("nonlinear")()
        mb = sum(a.nbytes for a in (res.positions, res.attitudes, res.references)) / 1e6
        b = Baselines(sc)
        k = min(n, args.baseline_drones)
        scale = n / k
        mark = "*" if k < n else " "

        def once(fn, scale=scale):
            t0 = time.perf_counter()
            fn()
            return 1e3 * (time.perf_counter() - t0) * scale

        pc = once(lambda b=b, k=k: b.python_control(k))
        il = once(lambda b=b, k=k: b.solve_ivp(k, True))
        inl = once(lambda b=b, k=k: b.solve_ivp(k, False))
        print(
            f"{n:>5} | {lin:>10.1f} {non:>10.1f} | {pc:>10.0f}{mark} {il:>9.0f}{mark} {inl:>10.0f}{mark} |"
            f" {pc / lin:>14.0f} {il / lin:>8.0f} | {inl / non:>14.0f} | {mb:>7.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
