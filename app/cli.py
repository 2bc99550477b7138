"""The command line: ``formation-designer simulate|analyze|tune|change-search|export|sweep|serve``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadcore import InputError, Model, Scenario, run
from quadcore.fields import loads, set_path
from quadcore.sweep import SCHEDULER_ENV

from . import summary
from .analysis import analysis_dict
from .outputs import OutputOptions, format_for_path
from .settings import DEFAULT_API_PORT, DEFAULT_GUI_PORT, DEFAULT_HOST
from .sweeps import MAX_JOB_SECONDS


def _load(path: str, sets: list[str] | None = None) -> Scenario:
    """A scenario file, with each ``--set PATH=VALUE`` applied (VALUE as JSON: 0.4, true, [0.3, 0.3, 0.8]; else text)."""
    p = Path(path)
    if not p.is_file():
        raise InputError("SCENARIO", f"no such file: {path}")
    if not sets:
        return Scenario.from_json(p.read_text(encoding="utf-8"))
    data = loads(p.read_text(encoding="utf-8"), "scenario")
    for item in sets:
        key, eq, text = item.partition("=")
        if not eq or not key.strip():
            raise InputError("--set", f"needs PATH=VALUE (e.g. environment.downwash=true), got {item!r}")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        set_path(data, key.strip(), value)
    return Scenario.from_dict(data)


def cmd_simulate(args: argparse.Namespace) -> int:
    fmt = format_for_path(args.out) if args.out else None  # a bad suffix is refused before flying
    sc = _load(args.scenario, args.set)
    if args.model:
        sc = sc.with_(model=Model(args.model))
    if args.duration is not None:
        sc = sc.with_(duration=args.duration)
    if args.runs is not None:
        sc = Scenario.from_dict({**sc.to_dict(), "runs": args.runs})
    opts = OutputOptions(include=frozenset({"states"} if args.states else ()))
    flight = run(sc, record_states=opts.needs_states)
    print(summary.plain(summary.flight_rows(flight) + summary.warning_rows(flight)))
    if args.out and fmt is not None:
        Path(args.out).write_bytes(fmt.write(flight, opts))
        print(f"wrote {args.out} ({fmt.name})")
    return 0 if flight.result.status == "ok" else 3


def cmd_analyze(args: argparse.Namespace) -> int:
    a = analysis_dict(_load(args.scenario, args.set))
    if args.json:
        drop = ("A", "B", "C", "K", "outputs", "units")  # the matrices: /api/analyze has them
        print(json.dumps({k: v for k, v in a.items() if k not in drop}, indent=2))
    else:
        print(summary.plain(summary.analysis_rows(a)))
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from quadcore.tune import fastest_safe

    from .runs import tune_dict

    sc = _load(args.scenario, args.set)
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


def cmd_change_search(args: argparse.Namespace) -> int:
    from quadcore.tune import shortest_safe_change

    from .runs import change_dict

    sc = _load(args.scenario, args.set)
    done = [0]

    def progress(trial) -> None:  # one line per flight on stderr
        done[0] += 1
        verdict = "safe" if trial.safe else "breaks " + ", ".join(trial.broken)
        print(f"  flight {done[0]:2d}: duration {trial.duration:.4g} s — {verdict}", file=sys.stderr)

    r = shortest_safe_change(sc, args.index, max_saturation=args.max_saturation, time_limit=args.time_limit, progress=progress)
    if args.json:
        print(json.dumps(change_dict(r), indent=2))
    else:
        print(summary.plain([("result", r.message), ("search", f"{len(r.trials)} nonlinear flights in {r.elapsed:.2f} s, judged "
                             f"from {r.window[0]:g} to {r.window[1]:g} s" + ("" if r.converged else " (stopped by its time limit)"))]))  # fmt: skip
    if args.out and r.scenario is not None:
        Path(args.out).write_text(r.scenario.to_json(), encoding="utf-8")
        print(f"wrote {args.out} (change {args.index + 1} lasting {r.duration:.4g} s)")
    return 0 if r.duration is not None else 3


def cmd_export(args: argparse.Namespace) -> int:
    from quadcore.errors import UnsafeExport
    from quadcore.export import ExportOptions, export

    options = ExportOptions.from_dict({"format": args.format, "pieces": args.pieces, "encoding": args.encoding,
                                       "drones_per_radio": args.drones_per_radio, "segment": args.segment, "csv_rate": args.csv_rate,
                                       "room": args.room, "max_speed": args.max_speed, "max_acceleration": args.max_acceleration,
                                       "ground": args.ground, "allow_unsafe": args.allow_unsafe})  # fmt: skip
    sc = _load(args.scenario, args.set)
    try:
        exp = export(sc, options)
    except UnsafeExport as exc:
        print(f"error: not exported, the flight is not safe{exc.with_added} (--allow-unsafe exports it anyway, saying so):", file=sys.stderr)
        for r in exc.reasons:
            print(f"  {r['code']}: {r['message']}", file=sys.stderr)
        return 4
    s = exp.summary
    fit = s["fit"]
    rows = [("export", f"{s['format']}: {s['n_drones']} drones, {s['duration']:.3f} s, {s['pieces_per_drone']} "
                       f"{'rows' if s['format'] == 'skybrush-csv' else 'pieces'} per drone"),
            ("largest deviation", f"{1000 * s['max_deviation']:.3f} mm from the planned paths")]  # fmt: skip
    if s["memory"] is not None:
        mem = s["memory"]
        rows.append(("Crazyflie memory", f"{mem['bytes']:,} of {mem['capacity']:,} bytes per drone at most ({mem['encoding']})"))
    for name, (t0, t1) in s["ground"].items():
        rows.append((f"added {name.replace('takeoff', 'take-off')}", f"{t0:g}-{t1:g} s (the design had none)"))
    if fit["room"] is not None:
        rows.append(("room fit", f"scale {fit['scale']:.4g}, time × {fit['time_scale']:.4g} into {fit['room']} m"))
    rows.append(("flight check", f"{s['flight']['model']}: {s['flight']['message']}"))
    rows += [("warning", w["message"]) for w in s["warnings"]]
    print(summary.plain(rows))
    out = Path(args.out)
    out.write_bytes(exp.zip_bytes())
    beside = out.with_name(out.stem + ".summary.json")
    beside.write_bytes(exp.summary_bytes())
    print(f"wrote {out} and {beside}")
    return 0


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
    from quadcore.sweep import Engine, TableFile, run_sweep

    if args.out and not args.out.lower().endswith((".parquet", ".pq", ".csv", ".json")):
        raise InputError("--out", f"name a .parquet, .csv or .json file, got {args.out!r}")
    if args.resume and not args.out:
        raise InputError("--resume", "needs --out: the table whose designs are not flown again")
    sweep = _load_sweep(args.sweep)
    out = TableFile(args.out, sweep, resume=args.resume) if args.out else None  # each block's rows written as it finishes
    if out is not None and out.rows:
        print(f"resuming: {len(out.rows)} of {sweep.n_designs} designs already in {args.out}", file=sys.stderr)
    engine = Engine(scheduler=args.scheduler, threads=args.threads)
    try:
        table = run_sweep(sweep, engine=engine, progress=None if args.quiet else _Bar(), time_limit=args.time_limit,
                          done_rows=list(out.rows) if out else (), on_rows=out.add if out else None)  # fmt: skip
    except KeyboardInterrupt:
        if out is not None:
            print(f"\ninterrupted: {len(out.rows)} rows in {args.out}; go on with --resume", file=sys.stderr)
        return 130
    finally:
        engine.close()
    print(summary.plain(summary.sweep_rows(table)))
    if out is not None:
        out.finish(table)
        print(f"wrote {args.out} ({len(table.rows)} rows)")
    return 0 if table.status == "done" else 3


def cmd_compile(args: argparse.Namespace) -> int:
    """Compile every loop the product can fly into numba's cache (``NUMBA_CACHE_DIR`` if set): one line each."""
    from quadcore.compile import compile_all

    for name, seconds in compile_all():
        print(f"{name}: {seconds:.2f} s", flush=True)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    if args.scenario:
        _load(args.scenario)  # a bad initial design is refused before anything starts
    from . import memory, warmup

    memory.configure()  # (before any of the server's threads starts: the warm-up's is the first)
    warmup.start()  # compiling starts before the servers' imports (serve's own call is then a no-op)
    from .launcher import serve

    serve(host=args.host, port=args.port, gui_port=args.gui_port, scenario=args.scenario, open_gui=not args.no_gui,
          scheduler=args.scheduler, sweep_seconds=args.sweep_seconds, data_dir=args.data_dir)  # fmt: skip
    return 0


def _search_args(p: argparse.ArgumentParser, share: str, out: str, route: str, fn) -> None:
    """The arguments a search command shares (tune, change-search)."""
    p.add_argument("scenario")
    p.add_argument("--max-saturation", type=float, default=0.05, help=f"largest share of {share} a rotor may saturate (default 0.05)")
    p.add_argument("--time-limit", type=float, default=5.0, help="s, wall time of the search (default 5)")
    p.add_argument("--out", help=f"write {out} JSON here")
    p.add_argument("--json", action="store_true", help=f"print the result as JSON (as POST {route})")
    p.add_argument("--set", action="append", metavar="PATH=VALUE", help="change a field of the scenario (repeatable), e.g. "
                   "--set environment.downwash=true --set limits.safety_ellipsoid=[0.3,0.3,0.8]")  # fmt: skip
    p.set_defaults(fn=fn)


def parser() -> argparse.ArgumentParser:
    from quadcore.export import FORMATS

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
    s.add_argument("--runs", type=int, help="override runs: fly that many turbulence/noise seeds of the design and report their spread")
    s.add_argument("--set", action="append", metavar="PATH=VALUE", help="change a field of the scenario (repeatable), e.g. "
                   "--set environment.downwash=true --set limits.safety_ellipsoid=[0.3,0.3,0.8]")  # fmt: skip
    s.set_defaults(fn=cmd_simulate)
    a = sub.add_parser("analyze", help="print the controller analysis (ranks, gains, poles, settling)")
    a.add_argument("scenario")
    a.add_argument("--json", action="store_true", help="print JSON instead of a summary")
    a.add_argument("--set", action="append", metavar="PATH=VALUE", help="change a field of the scenario (repeatable), e.g. "
                   "--set environment.downwash=true --set limits.safety_ellipsoid=[0.3,0.3,0.8]")  # fmt: skip
    a.set_defaults(fn=cmd_analyze)
    t = sub.add_parser("tune", help="find the fastest safe speed of the design's poles (nonlinear model)")
    _search_args(t, "the time", "the tuned scenario", "/api/tune", cmd_tune)
    c = sub.add_parser("change-search", help="find the shortest safe duration of a formation change (nonlinear model)")
    c.add_argument("--index", type=int, default=0, help="which of formation_changes, 0-based (default 0)")
    _search_args(c, "the change", "the scenario with the shortest safe duration", "/api/change-search", cmd_change_search)
    e = sub.add_parser("export", help="write the planned paths for a real fleet: Crazyflie, Skybrush show or CSV, or a VVIZ show file (a zip)")
    e.add_argument("scenario")
    e.add_argument("--format", required=True, help=" | ".join(FORMATS))
    e.add_argument("--out", required=True, help="the zip to write (a .skyc for skyc)")
    e.add_argument("--pieces", type=int, help="polynomial pieces per drone, crazyflie: 2 to 31 poly4d, to 90 compressed "
                   "(default: the most the Crazyflie's 4,096-byte memory holds)")
    e.add_argument("--encoding", default="poly4d", help="crazyflie: poly4d (Crazyswarm2's CSV) | compressed (the firmware's "
                   "compressed format, for cflib; long shows fit)")
    e.add_argument("--drones-per-radio", type=int, default=15, help="crazyflie: drones sharing one Crazyradio (default 15)")
    e.add_argument("--ground", default="add", help="a design without take-off or landing: add (them, stated; default) | refuse")
    e.add_argument("--allow-unsafe", action="store_true", help="export a design whose flight is not safe (refused otherwise: exit 4)")
    e.add_argument("--segment", type=float, default=1.0, help="s, longest Bézier segment, skyc (default 1)")
    e.add_argument("--csv-rate", type=float, default=25.0, help="Hz, rows per second, skybrush-csv; positions per second, vviz (default 25)")
    e.add_argument("--room", type=float, nargs=3, metavar=("X", "Y", "Z"), help="fit into a room of this size, m (box centred on the origin)")
    e.add_argument("--max-speed", type=float, help="m/s, the fitted design's largest speed (time stretches)")
    e.add_argument("--max-acceleration", type=float, help="m/s², the fitted design's largest acceleration (time stretches)")
    e.add_argument("--set", action="append", metavar="PATH=VALUE", help="change a field of the scenario (repeatable), e.g. "
                   "--set environment.downwash=true --set limits.safety_ellipsoid=[0.3,0.3,0.8]")  # fmt: skip
    e.set_defaults(fn=cmd_export)
    w = sub.add_parser("sweep", help="fly many variations of a design on Dask and write one row per design")
    w.add_argument("sweep", help="sweep JSON: {base, vary: [{path, values | min, max, count, scale}], mode, samples, seed}")
    w.add_argument("--out", help="write the table: .parquet, .csv or .json")
    w.add_argument("--scheduler", help=f"run on this Dask cluster (tcp://HOST:8786; default: ${SCHEDULER_ENV}, else an embedded one)")
    w.add_argument("--threads", type=int, help="the embedded cluster's worker threads (default: one per core)")
    w.add_argument("--time-limit", type=float, help="s; past it the sweep stops with the rows done (exit 3)")
    w.add_argument("--resume", action="store_true", help="keep the rows already in --out and fly only the designs not in it "
                   "(each row is written to --out as it finishes: a killed sweep goes on where it stopped)")  # fmt: skip
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(fn=cmd_sweep)
    k = sub.add_parser("compile", help="compile every loop the product can fly, once per machine (numba's cache, or $NUMBA_CACHE_DIR)")
    k.set_defaults(fn=cmd_compile)
    v = sub.add_parser("serve", help="start the REST API and the browser designer")
    v.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST})")
    v.add_argument("--port", type=int, default=DEFAULT_API_PORT, help=f"REST API and home page port (default {DEFAULT_API_PORT}; 0 = any free)")
    v.add_argument("--gui-port", type=int, default=DEFAULT_GUI_PORT, help=f"3-D designer port (default {DEFAULT_GUI_PORT}; 0 = any free)")
    v.add_argument("--scenario", help="initial design (default: scenarios/designer_default.json, the thesis's 21-drone 3-D V with normal offsets)")
    v.add_argument("--no-gui", action="store_true", help="serve the REST API only")
    v.add_argument("--scheduler", help=f"run sweeps on this Dask cluster (tcp://HOST:8786; default: ${SCHEDULER_ENV}, else embedded)")
    v.add_argument("--data-dir", help="where sweep jobs and the designer's designs (each browser's design in progress, shared "
                   "links) are kept across restarts (default: $FORMATION_DESIGNER_DATA, else ~/.local/share/formation-designer)")  # fmt: skip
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
