"""The command line: ``formation-designer simulate|analyze|serve``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadcore import InputError, Model, Scenario, run

from .analysis import analysis_dict
from .serialize import OutputOptions, flight_csv, flight_payload, to_json_bytes


def _load(path: str) -> Scenario:
    p = Path(path)
    if not p.is_file():
        raise InputError("SCENARIO", f"no such file: {path}")
    return Scenario.from_json(p.read_text(encoding="utf-8"))


def summary(flight) -> str:
    m, r = flight.metrics, flight.result
    sep = "n/a (one drone)" if m.min_separation is None else (
        f"{m.min_separation:.3f} m between #{m.min_separation_pair[0]} and #{m.min_separation_pair[1]} at t = {m.min_separation_time:.2f} s"
    )
    settle = "never (within the flight)" if m.settling_time is None else f"{m.settling_time:.2f} s"
    lines = [
        f"status:          {r.status} — {r.message}",
        f"model:           {r.model.value}, {r.n_drones} drones, {r.t[-1]:.1f} s",
        f"settling time:   {settle} (error ≤ {flight.scenario.limits.settle_tolerance:g} m)",
        f"steady error:    {m.steady_error:.3g} m (largest over the last 10 %)",
        f"min separation:  {sep}",
        f"max tilt:        {m.max_tilt:.1f}° (drone #{m.max_tilt_drone} at t = {m.max_tilt_time:.2f} s)",
        f"rotor speed:     up to {m.max_rotor_speed:.0f} rad/s commanded, limit {m.rotor_limit:.0f} rad/s; "
        f"saturated {100 * m.saturated_fraction:.1f} % of the time at worst",
    ]
    lines += [f"WARNING [{w.code}]: {w.message}" for w in m.warnings]
    return "\n".join(lines)


def cmd_simulate(args: argparse.Namespace) -> int:
    sc = _load(args.scenario)
    if args.model:
        sc = sc.with_(model=Model(args.model))
    if args.duration is not None:
        sc = sc.with_(duration=args.duration)
    flight = run(sc, record_states=args.states)
    print(summary(flight))
    if args.out:
        out = Path(args.out)
        opts = OutputOptions(include=frozenset({"states"} if args.states else ()))
        if out.suffix.lower() == ".csv":
            out.write_text(flight_csv(flight, opts), encoding="utf-8")
        else:
            out.write_bytes(to_json_bytes(flight_payload(flight, opts)))
        print(f"wrote {out}")
    return 0 if flight.result.status == "ok" else 3


def cmd_analyze(args: argparse.Namespace) -> int:
    a = analysis_dict(_load(args.scenario))
    print(json.dumps({k: a[k] for k in ("controllability_rank", "observability_rank", "gains", "closed_loop_eigenvalues", "in_cone", "settling_times")}, indent=2))
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from .serve import serve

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
    s.add_argument("--out", help="write the flight to this file: .json (full result) or .csv (one row per time and drone)")
    s.add_argument("--model", choices=[m.value for m in Model], help="override the scenario's model")
    s.add_argument("--duration", type=float, help="override the duration, s")
    s.add_argument("--states", action="store_true", help="include full 12-state trajectories in --out JSON")
    s.set_defaults(fn=cmd_simulate)
    a = sub.add_parser("analyze", help="print the controller analysis (ranks, gains, poles, settling)")
    a.add_argument("scenario")
    a.set_defaults(fn=cmd_analyze)
    v = sub.add_parser("serve", help="start the REST API and the browser designer")
    v.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    v.add_argument("--port", type=int, default=8000, help="REST API and home page port (default 8000; 0 = any free)")
    v.add_argument("--gui-port", type=int, default=8080, help="3-D designer port (default 8080; 0 = any free)")
    v.add_argument("--scenario", help="initial design (default: the thesis's 21-drone 3-D V)")
    v.add_argument("--no-gui", action="store_true", help="serve the REST API only")
    v.set_defaults(fn=cmd_serve)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.fn(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
