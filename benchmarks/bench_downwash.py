"""Downwash's cost: the same flights with ``environment.downwash`` off and on, side by side, and
the neighbour search against the all-pairs sum a user would otherwise write (numpy).

Rows (medians of interleaved runs in one process, the flight alone: ``simulate``):
- 21 drones, the thesis's "different heights" V (Fig. 17: Δχ 0.3 m, Δh 0.3 m), nonlinear, 30 s;
- 1,000 drones, the same V shape (spacing 0.6 m, lag 0.05 s, height step 0.3 m) on a line track
  (no drone in another's wake: what the coupling itself costs);
- 1,000 drones in a show's wall: 32 columns × 32 rows 1.5 m apart, stacked (each drone in 23
  others' wakes on average, up to 30, within their cut-off);
- the wakes of one step of the 1,000-drone wall: the engine's neighbour search (``engine.wake``)
  against ``quadcore.downwash.wakes_at`` (numpy over all pairs).
Ratios are on / off (for the search: numpy / engine). Drag 0.25 kg/s per axis throughout.

    python benchmarks/bench_downwash.py [--repeats 5]
    python benchmarks/bench_downwash.py --verdicts   # the README's table: is a stacked formation safe with downwash on?
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from quadcore import Scenario, downwash
from quadcore.engine import wake
from quadcore.flight import prepare
from quadcore.layout import N_STATE, X, Y, Z
from quadcore.simulate import simulate

DRAG = {"drag": [0.25, 0.25, 0.25]}


def heights_v(n: int, on: bool) -> Scenario:
    spacing, lag = (0.3, 0.5) if n <= 21 else (0.6, 0.05)
    track = {"kind": "viviani", "radius": 8, "angular_speed": 0.3, "height": 3} if n <= 21 else {"kind": "line", "speed": 1.0, "height": 3}
    return Scenario.from_dict({"n_drones": n, "model": "nonlinear", "formation": {"shape": "heights", "spacing": spacing, "lag": lag,
                               "height_step": 0.3}, "track": track, "start": {"kind": "reference"}, "params": DRAG,
                               "environment": {"downwash": on}, "duration": 30, "sample_rate": 100})  # fmt: skip


def wall(n: int, on: bool, gap: float = 1.5) -> Scenario:
    cols = int(np.ceil(np.sqrt(n)))
    offsets = [[(j % cols - cols / 2) * gap, 0.0, (j // cols) * gap] for j in range(n)]
    return Scenario.from_dict({"n_drones": n, "model": "nonlinear", "formation": {"shape": "custom", "offsets": offsets},
                               "track": {"kind": "line", "speed": 1.0, "height": 3}, "start": {"kind": "reference"}, "params": DRAG,
                               "environment": {"downwash": on}, "duration": 30, "sample_rate": 100})  # fmt: skip


def timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def flights(make, n: int, repeats: int) -> tuple[float, float, float]:
    off, on = prepare(make(n, False)), prepare(make(n, True))
    simulate(off), simulate(on)  # compiled, and the prepared flights' caches filled
    t_off: list[float] = []
    t_on: list[float] = []
    for _ in range(repeats):  # interleaved
        t_off += timed(lambda: simulate(off), 1)
        t_on += timed(lambda: simulate(on), 1)
    strongest = float(simulate(on).wake_speeds.max())
    return statistics.median(t_off), statistics.median(t_on), strongest


def search(n: int, repeats: int) -> tuple[float, float]:
    sc = wall(n, True)
    f = prepare(sc)
    pos = f.start_states[:, [0, 2, 4]]
    S, F = np.zeros((N_STATE, n)), np.zeros((N_STATE, n))
    S[X], S[Y], S[Z] = pos.T
    thrust = np.full(n, sc.params.m * sc.params.g)
    out, order = np.zeros((n, 3)), np.arange(n)
    wake.wakes(S, thrust, np.ones(n), sc.params.rotor_radius, 1.225, n, order, out, F, 0.0)
    engine = statistics.median(timed(lambda: wake.wakes(S, thrust, np.ones(n), sc.params.rotor_radius, 1.225, n, order, out, F, 0.0), repeats * 20))
    numpy = statistics.median(timed(lambda: downwash.wakes_at(pos, thrust, sc.params.rotor_radius, 1.225), repeats))
    assert np.allclose(out, downwash.wakes_at(pos, thrust, sc.params.rotor_radius, 1.225), rtol=1e-12, atol=1e-12)
    return engine, numpy


VERDICT_CASES = {
    "thesis Fig. 17, different heights (21, normal offsets)": ("fig17_viviani_heights21.json", {"formation": {"offset_mode": "normal"}}),
    "stacked V (9, scenarios/stacked_v_downwash.json)": ("stacked_v_downwash.json", {}),
}


def verdicts() -> None:
    """Each case with downwash off and on: safe or not, the closest pair, the ellipsoid's least
    clearance, the strongest wake and the deepest sag below the reference (after the first third)."""
    import json
    from pathlib import Path

    from quadcore import run

    root = Path(__file__).resolve().parents[1] / "scenarios"
    print("| formation | downwash | safe | min separation | min clearance (ellipsoid) | strongest wake | deepest sag |")
    print("|---|---|---|---|---|---|---|")
    for name, (file, extra) in VERDICT_CASES.items():
        data = json.loads((root / file).read_text())
        for key, value in extra.items():
            data.setdefault(key, {}).update(value)
        data.update(model="nonlinear")
        data.setdefault("params", {})["drag"] = [0.25, 0.25, 0.25]
        data.setdefault("limits", {})["safety_ellipsoid"] = [0.3, 0.3, 0.8]
        for on in (False, True):
            data.setdefault("environment", {})["downwash"] = on
            f = run(Scenario.from_dict(data))
            m, r = f.metrics, f.result
            codes = {w.code for w in m.warnings}
            safe = r.status == "ok" and not codes & {"separation", "transition", "diverged"}
            sag = float((r.positions[:, :, 2] - r.references[:, :, 2])[len(r.t) // 3 :].min())
            top = 0.0 if r.wake_speeds is None else float(r.wake_speeds.max())
            print(f"| {name} | {'on' if on else 'off'} | {'yes' if safe else 'NO'} | {m.min_separation:.3f} m | {m.min_clearance:.2f} | "
                  f"{top:.2f} m/s | {sag:.3f} m |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--verdicts", action="store_true", help="print the README's table of stacked formations instead")
    args = ap.parse_args()
    if args.verdicts:
        verdicts()
        return
    print(f"{'flight (simulate, 30 s, 100 Hz)':44s} {'off s':>8s} {'on s':>8s} {'on/off':>7s}  strongest wake")
    for name, make, n in (("21 drones, heights V (Fig. 17)", heights_v, 21), ("1,000 drones, heights V", heights_v, 1000),
                          ("1,000 drones, stacked wall 1.5 m", wall, 1000)):  # fmt: skip
        a, b, top = flights(make, n, args.repeats)
        print(f"{name:44s} {a:8.3f} {b:8.3f} {b / a:7.2f}  {top:.2f} m/s")
    engine, numpy = search(1000, args.repeats)
    print(f"{'wakes of one step, 1,000-drone wall':44s} {'engine':>8s} {'numpy':>8s} {'np/eng':>7s}")
    print(f"{'(neighbour search vs all pairs)':44s} {1e3 * engine:6.2f}ms {1e3 * numpy:6.1f}ms {numpy / engine:7.0f}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
