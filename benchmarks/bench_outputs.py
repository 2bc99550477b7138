"""A big flight as a file: JSON (what a client reads today) against npz, side by side.

The fig14 design (Viviani V, nonlinear, from the ground) for 21 and 1,000 drones × 30 s at
100 Hz. For each format: the time to write it the way the API does (``app.outputs``), its size,
and the time a client needs to read it back into numpy arrays (``json.loads`` + ``np.asarray``
against ``np.load``). Medians of ``--repeats`` runs; the flight itself is timed alongside.

    python benchmarks/bench_outputs.py [--repeats 3] [--sizes 21 1000]
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.outputs import FORMATS, OutputOptions  # noqa: E402
from app.resources import default_example  # noqa: E402
from quadcore import Scenario, run  # noqa: E402


def median_s(fn, repeats: int):
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def read_json(body: bytes) -> np.ndarray:
    return np.asarray(json.loads(body)["positions"], dtype=float)


def read_npz(body: bytes) -> np.ndarray:
    return np.load(io.BytesIO(body))["positions"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[21, 1000])
    args = ap.parse_args()
    base = Scenario.from_dict(default_example())
    head = (f"{'N':>5} | {'flight s':>8} | {'JSON write s':>12} {'JSON MB':>8} {'JSON read s':>11} | "
            f"{'npz write s':>11} {'npz MB':>7} {'npz read s':>10} | {'write x':>7} {'size x':>6} {'read x':>6}")  # fmt: skip
    print(f"fig14 design, nonlinear, 30 s at 100 Hz; medians of {args.repeats}; x = JSON / npz")
    print(head)
    print("-" * len(head))
    opts = OutputOptions()
    for n in args.sizes:
        sc = base.with_(n_drones=n)
        if n > 21:  # keep the V inside the track for large N, as the simulator benchmark does
            from quadcore.formations import Formation

            sc = sc.with_(formation=Formation(shape="v", spacing=3.0 / n, lag=5.0 / n))
        run(sc.with_(duration=1.0))  # compile
        t_fly, flight = median_s(lambda sc=sc: run(sc), args.repeats)
        row = {}
        for name, reader in (("json", read_json), ("npz", read_npz)):
            fmt = FORMATS[name]
            t_w, body = median_s(lambda fmt=fmt, flight=flight: fmt.write(flight, opts), args.repeats)
            t_r, pos = median_s(lambda reader=reader, body=body: reader(body), args.repeats)
            np.testing.assert_array_equal(pos, flight.result.positions)  # the same numbers come back
            row[name] = (t_w, len(body) / 1e6, t_r)
        (jw, jmb, jr), (nw, nmb, nr) = row["json"], row["npz"]
        print(f"{n:>5} | {t_fly:>8.3f} | {jw:>12.3f} {jmb:>8.1f} {jr:>11.3f} | {nw:>11.3f} {nmb:>7.1f} {nr:>10.3f} | "
              f"{jw / nw:>7.0f} {jmb / nmb:>6.1f} {jr / nr:>6.0f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
