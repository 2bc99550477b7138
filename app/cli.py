"""The command line: ``formation-designer simulate|analyze|tune|sweep|serve``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadcore import InputError, Model, Scenario, run
from quadcore.fields import loads
from quadcore.sweep import SCHEDULER_ENV

from . import summary
from .analysis import analysis_dict
from .outputs import OutputOptions, format_for_path
from .settings import DEFAULT_API_PORT, DEFAULT_GUI_PORT, DEFAULT_HOST
from .sweeps import MAX_JOB_SECONDS


def _load(path: str) -> Scenario:
    p = Path(path)
    if not p.is_file():
        raise InputError("SCENARIO", f"no such file: {path}")
    return Scenario.from_json(p.read_text(encoding="utf-8"))


def cmd_simulate(args: argparse.Namespace) -> int:
    fmt = format_for_path(args.out) if args.out else None  # a bad suffix is refused before flying
    sc = _load(args.scenario)
    if args.model:
        sc = sc.with_(model=Model(args.model))
    if args.duration is not None:
        sc = sc.with_(duration=args.duration)
    opts = OutputOptions(include=frozenset({"states"} if args.states else ()))
    flight = run(sc, record_states=opts.needs_states)
    print(summary.plain(summary.flight_rows(flight) + summary.warning_rows(flight)))
    if args.out and fmt is not None:
        Path(args.out).write_bytes(fmt.write(flight, opts))
        print(f"wrote {args.out} ({fmt.name})")
    return 0 if flight.result.status == "ok" else 3


def cmd_analyze(args: argparse.Namespace) -> int:
    a = analysis_dict(_load(args.scenario))
    if args.json:
        drop = ("A", "B", "C", "K", "outputs", "units")  # the matrices: /api/analyze has them
        print(json.dumps({k: v for k, v in a.items() if k not in drop}, indent=2))
    else:
        print(summary.plain(summary.analysis_rows(a)))
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from quadcore.tune import fastest_safe

    from .runs import tune_dict

    sc = _load(args.scenario)
    done = [0]

    def progress(trial) -> None:  # one line per flight, on stderr, so that --json stays clean
        done[0] += 1
        verdict = "safe" if trial.safe else "breaks " + ", ".join(trial.broken)
        print(f"  flight {done[0]:2d}: pole_scale {trial.pole_scale:.4g} — {verdict}", file=sys.stderr)

    r = fastest_safe(sc, max_saturation=args.max_saturation, time_limit=args.time_limit, progress=progress)
    if args.json:
        print(json.dumps(tune_dict(r), indent=2))
    else:
        print(summary.plain(summary.tune_rows(r)))
    if args.out and r.scenario is not None:
        Path(args.out).write_text(r.scenario.to_json(), encoding="utf-8")
        print(f"wrote {args.out} (the design at pole_scale {r.pole_scale:.4g})")
    return 0 if r.pole_scale is not None else 3


def _load_sweep(path: str):  # -> quadcore.sweep.Sweep
    """A sweep JSON file; its ``base`` may be a scenario file's path (relative to the sweep file)
    or a shipped scenario's name instead of the scenario itself."""
    from .sweeps import parse

    p = Path(path)
    if not p.is_file():
        raise InputError("SWEEP", f"no such file: {path}")
    data = loads(p.read_text(encoding="utf-8"), "sweep")
    if isinstance(data, dict) and isinstance(data.get("base"), str) and (p.parent / data["base"]).is_file():
        data["base"] = loads((p.parent / data["base"]).read_text(encoding="utf-8"), "base")
    return parse(data)  # (a shipped scenario's name as the base, as the API takes it)


class _Bar:
    """A progress bar on stderr (one line per 10 % where stderr is not a terminal)."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.shown = -1

    def __call__(self, p) -> None:  # p: quadcore.sweep.Progress
        share = p.done / max(1, p.total)
        left = p.elapsed * (1 - share) / share if share > 0 else float("nan")
        text = f"  sweep [{'#' * int(30 * share):<30}] {p.done}/{p.total} designs, {p.elapsed:.1f} s, ~{left:.0f} s left"
        if self.tty:
            print("\r" + text, end="" if p.done < p.total else "\n", file=sys.stderr, flush=True)
        elif int(10 * share) > self.shown:
            self.shown = int(10 * share)
            print(text, file=sys.stderr, flush=True)


def cmd_sweep(args: argparse.Namespace) -> int:
    from quadcore.sweep import Engine, run_sweep

    if args.out and not args.out.lower().endswith((".parquet", ".pq", ".csv", ".json")):
        raise InputError("--out", f"name a .parquet, .csv or .json file, got {args.out!r}")
    sweep = _load_sweep(args.sweep)
    engine = Engine(scheduler=args.scheduler, threads=args.threads)
    try:
        table = run_sweep(sweep, engine=engine, progress=None if args.quiet else _Bar(), time_limit=args.time_limit)
    finally:
        engine.close()
    print(summary.plain(summary.sweep_rows(table)))
    if args.out:
        table.write(args.out)
        print(f"wrote {args.out} ({len(table.rows)} rows)")
    return 0 if table.status == "done" else 3


def cmd_serve(args: argparse.Namespace) -> int:
    from .launcher import serve

    if args.scenario:
        _load(args.scenario)  # a bad initial design is refused before anything starts

    serve(host=args.host, port=args.port, gui_port=args.gui_port, scenario=args.scenario, open_gui=not args.no_gui,
          scheduler=args.scheduler, sweep_seconds=args.sweep_seconds)  # fmt: skip
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="formation-designer",
        description="Design and simulate quadcopter formations (Hesselmar & Brodin, KTH 2015).",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="run a scenario JSON headlessly and print a summary")
    s.add_argument("scenario", help="scenario JSON file, e.g. scenarios/fig14_viviani_v21.json")
    s.add_argument("--out", help="write the flight to this file: .json (full result), .csv (one row per time and drone) "
                               "or .npz (numpy archive: np.load(file))")  # fmt: skip
    s.add_argument("--model", choices=[m.value for m in Model], help="override the scenario's model")
    s.add_argument("--duration", type=float, help="override the duration, s")
    s.add_argument("--states", action="store_true", help="include full 12-state trajectories in --out (.json, .npz)")
    s.set_defaults(fn=cmd_simulate)
    a = sub.add_parser("analyze", help="print the controller analysis (ranks, gains, poles, settling)")
    a.add_argument("scenario")
    a.add_argument("--json", action="store_true", help="print JSON instead of a summary")
    a.set_defaults(fn=cmd_analyze)
    t = sub.add_parser("tune", help="find the fastest safe speed of the design's poles (nonlinear model)")
    t.add_argument("scenario")
    t.add_argument("--max-saturation", type=float, default=0.05, help="largest allowed share of the time a rotor saturates (default 0.05)")
    t.add_argument("--time-limit", type=float, default=5.0, help="s, wall time of the search (default 5)")
    t.add_argument("--out", help="write the tuned scenario JSON here")
    t.add_argument("--json", action="store_true", help="print the result as JSON (as POST /api/tune)")
    t.set_defaults(fn=cmd_tune)
    w = sub.add_parser("sweep", help="fly many variations of a design on Dask and write one row per design")
    w.add_argument("sweep", help="sweep JSON: {base, vary: [{path, values | min, max, count, scale}], mode, samples, seed}")
    w.add_argument("--out", help="write the table: .parquet, .csv or .json")
    w.add_argument("--scheduler", help=f"run on this Dask cluster (tcp://HOST:8786; default: ${SCHEDULER_ENV}, else an embedded one)")
    w.add_argument("--threads", type=int, help="the embedded cluster's worker threads (default: one per core)")
    w.add_argument("--time-limit", type=float, help="s; past it the sweep stops with the rows done (exit 3)")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(fn=cmd_sweep)
    v = sub.add_parser("serve", help="start the REST API and the browser designer")
    v.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST})")
    v.add_argument("--port", type=int, default=DEFAULT_API_PORT, help=f"REST API and home page port (default {DEFAULT_API_PORT}; 0 = any free)")
    v.add_argument("--gui-port", type=int, default=DEFAULT_GUI_PORT, help=f"3-D designer port (default {DEFAULT_GUI_PORT}; 0 = any free)")
    v.add_argument("--scenario", help="initial design (default: scenarios/designer_default.json, the thesis's 21-drone 3-D V with normal offsets)")
    v.add_argument("--no-gui", action="store_true", help="serve the REST API only")
    v.add_argument("--scheduler", help=f"run sweeps on this Dask cluster (tcp://HOST:8786; default: ${SCHEDULER_ENV}, else embedded)")
    v.add_argument("--sweep-seconds", type=float, default=MAX_JOB_SECONDS, help=f"s, wall time of one sweep job (default {MAX_JOB_SECONDS:g})")
    v.set_defaults(fn=cmd_serve)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return int(args.fn(args))
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
