"""What every output format carries: options, the arrays and the summary of a flight."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadcore import Flight, InputError
from quadcore.metrics import PERCENTILES
from quadcore.model import INPUT_NAMES, STATE_NAMES, STATE_UNITS

EXTRAS: dict[str, int] = {"states": 12, "rotors": 4, "inputs": 4}
"""Optional arrays a client may ask for → numbers per drone and sample."""
BASE_NUMBERS = 10  # positions, references, attitudes (3 each) and the tracking error


@dataclass(frozen=True)
class OutputOptions:
    """What an output carries: extra arrays, and every ``stride``-th sample only."""

    include: frozenset[str] = frozenset()
    stride: int = 1

    @classmethod
    def parse(cls, include: str = "", *, stride: int = 1) -> OutputOptions:
        chosen = frozenset(x.strip() for x in include.split(",") if x.strip())
        unknown = chosen - set(EXTRAS)
        if unknown:
            raise InputError("include", f"unknown {sorted(unknown)}; allowed: {list(EXTRAS)}")
        return cls(include=chosen, stride=stride)

    def numbers_per_sample(self) -> int:
        return BASE_NUMBERS + sum(EXTRAS[k] for k in self.include)

    @property
    def needs_states(self) -> bool:
        return "states" in self.include

    @property
    def needs_rotors(self) -> bool:
        return bool({"rotors", "inputs"} & self.include)


@dataclass(frozen=True)
class OutputFormat:
    """A file format: its name, media type, file suffix and writer."""

    name: str
    media_type: str
    suffix: str
    write: Callable[[Flight, OutputOptions], bytes]
    description: str


def number(x: Any) -> float | None:
    """A finite float, or None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def transition_dict(tc: Any) -> dict[str, Any]:
    """One blend's closest approach (``metrics.TransitionCheck``) as JSON."""
    return {"kind": tc.kind, "index": tc.index, "name": tc.name, "start": tc.start, "end": tc.end,
            "min_separation": number(tc.min_separation), "pair": None if tc.pair is None else list(tc.pair),
            "time": number(tc.time), "safe": tc.safe, "flown": tc.flown}  # fmt: skip


def metrics_dict(flight: Flight) -> dict[str, Any]:
    m = flight.metrics
    return {
        "status": m.status,
        "settling_time": number(m.settling_time),
        "settling_times": [number(v) for v in m.settling_times],
        "steady_error": number(m.steady_error),
        "final_error": number(m.final_error),
        "min_separation": number(m.min_separation),
        "min_separation_pair": list(m.min_separation_pair) if m.min_separation_pair else None,
        "min_separation_time": number(m.min_separation_time),
        "too_close": list(m.too_close),
        "max_tilt_deg": number(m.max_tilt),
        "max_tilt_drone": m.max_tilt_drone,
        "max_tilt_time": number(m.max_tilt_time),
        "max_rotor_speed": number(m.max_rotor_speed),
        "rotor_limit": number(m.rotor_limit),
        "saturated_fraction": number(m.saturated_fraction),
        "saturated_drones": list(m.saturated_drones),
        "transitions": [transition_dict(tc) for tc in m.transitions],
        "min_clearance": number(m.min_clearance),
        "clearance_pair": list(m.clearance_pair) if m.clearance_pair else None,
        "clearance_time": number(m.clearance_time),
        "planned_min_separation": number(m.planned_min_separation),
        "planned_separation_pair": list(m.planned_separation_pair) if m.planned_separation_pair else None,
        "planned_separation_time": number(m.planned_separation_time),
        "plan_breaks": m.plan_breaks,
        "limits": flight.scenario.limits.to_dict(),
        "units": {"time": "s", "distance": "m", "angle": "deg", "rotor_speed": "rad/s"},
    }


def warnings_list(flight: Flight) -> list[dict[str, Any]]:
    return [{"code": w.code, "message": w.message, "drones": list(w.drones), "time": number(w.time)} for w in flight.metrics.warnings]


def spread_dict(flight: Flight) -> dict[str, Any] | None:
    """What the runs say together (``metrics.RunSpread``) without its per-time percentiles
    (the arrays ``error_percentiles``, ``spread_t``); None for one run."""
    s = flight.spread
    if s is None:
        return None
    w = s.worst_run
    return {
        "runs": s.runs,
        "seeds": list(s.seeds),
        "close_share": s.close_share,
        "close_runs": int(s.close.sum()),
        "diverged_runs": int(s.diverged.sum()),
        "min_separation": [number(v) for v in s.min_separation],
        "pairs": [None if p is None else list(p) for p in s.pairs],
        "min_separation_worst": number(s.min_separation[w]),
        "worst_run": w,
        "max_tilt_deg": [number(v) for v in s.max_tilt],
        "max_tilt_worst_deg": number(s.max_tilt.max()),
        "saturated_fraction": [number(v) for v in s.saturated_fraction],
        "saturated_worst": number(s.saturated_fraction.max()),
        "percentiles": list(PERCENTILES),
    }


def summary(flight: Flight) -> dict[str, Any]:
    """Everything but the arrays: status, message, model, warnings, metrics, the runs' spread."""
    r = flight.result
    return {
        "status": r.status,
        "message": r.message,
        "model": r.model.value,
        "warnings": warnings_list(flight),
        "diverged_at": number(r.diverged_at),
        "n_drones": r.n_drones,
        "metrics": metrics_dict(flight),
        "integrator_step": r.step,
        "spread": spread_dict(flight),
    }


SHAPES = {
    "t": "n_times (s)",
    "positions": "n_times x n_drones x 3 (m)",
    "references": "n_times x n_drones x 3 (m)",
    "attitudes": "n_times x n_drones x 3 (phi, theta, psi; rad)",
    "tracking_error": "n_times x n_drones (m)",
    "states": f"n_times x n_drones x 12 ({', '.join(f'{n} {u}' for n, u in zip(STATE_NAMES, STATE_UNITS, strict=True))})",
    "rotor_speeds": "n_times x n_drones x 4 (rad/s)",
    "inputs": f"n_times x n_drones x 4 ({', '.join(INPUT_NAMES)}; N, N m)",
    "spread_t": "n_spread_times (s): the times of error_percentiles, up to the last sample any run reached",
    "error_percentiles": "n_spread_times x 3 (m): the 5th, 50th and 95th percentile of the tracking error over the runs' drones",
    "wake_speeds": "n_times x n_drones (m/s): the speed of the wakes each drone stands in (environment.downwash)",
}


def inputs_from_rotors(flight: Flight, rotors: np.ndarray) -> np.ndarray:
    """u = [T − m g, τφ, τθ, τψ] (N, N·m) realised by the rotor speeds (n_t, n, 4)."""
    p = flight.scenario.params
    u = (rotors**2) @ p.mixer().T
    u[..., 0] -= p.m * p.g
    return u


def arrays(flight: Flight, opts: OutputOptions) -> dict[str, np.ndarray]:
    """The flight's arrays, thinned, C-contiguous float64 (shapes in :data:`SHAPES`)."""
    r = flight.result
    s = slice(None, None, opts.stride)

    def c(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.float64)

    out = {
        "t": c(r.t[s]),
        "positions": c(r.positions[s]),
        "references": c(r.references[s]),
        "attitudes": c(r.attitudes[s]),
        "tracking_error": c(r.tracking_error()[s]),
    }
    if "states" in opts.include and r.states is not None:
        out["states"] = c(r.states[s])
    if r.rotor_speeds is not None:
        if "rotors" in opts.include:
            out["rotor_speeds"] = c(r.rotor_speeds[s])
        if "inputs" in opts.include:
            out["inputs"] = c(inputs_from_rotors(flight, r.rotor_speeds[s]))
    if r.wake_speeds is not None:
        out["wake_speeds"] = c(r.wake_speeds[s])
    if flight.spread is not None:
        out["spread_t"] = c(flight.spread.t[s])
        out["error_percentiles"] = c(flight.spread.error_percentiles[s])
    return out
