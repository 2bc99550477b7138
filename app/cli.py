"""The command line: ``formation-designer simulate|analyze|serve``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadcore import InputError, Model, Scenario, run

from . import summary
from .analysis import analysis_dict
from .outputs import OutputOptions, format_for_path
from .settings import DEFAULT_API_PORT, DEFAULT_GUI_PORT, DEFAULT_HOST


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


def cmd_serve(args: argparse.Namespace) -> int:
    from .launcher import serve

    if args.scenario:
        _load(args.scenario)  # a bad initial design is refused before anything starts

    serve(host=args.host, port=args.port, gui_port=args.gui_port, scenario=args.scenario, open_gui=not args.no_gui)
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
    v = sub.add_parser("serve", help="start the REST API and the browser designer")
    v.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST})")
    v.add_argument("--port", type=int, default=DEFAULT_API_PORT, help=f"REST API and home page port (default {DEFAULT_API_PORT}; 0 = any free)")
    v.add_argument("--gui-port", type=int, default=DEFAULT_GUI_PORT, help=f"3-D designer port (default {DEFAULT_GUI_PORT}; 0 = any free)")
    v.add_argument("--scenario", help="initial design (default: scenarios/designer_default.json, the thesis's 21-drone 3-D V with normal offsets)")
    v.add_argument("--no-gui", action="store_true", help="serve the REST API only")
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
