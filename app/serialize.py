"""A flight as JSON-ready data or CSV. Never NaN or Infinity: those become null."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

from quadcore import Flight

INCLUDES = ("states", "inputs", "rotors")


@dataclass(frozen=True)
class OutputOptions:
    """What a response carries: extra arrays, and every ``stride``-th sample only."""

    include: frozenset[str] = frozenset()
    stride: int = 1


def _num(x: Any) -> Any:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def metrics_dict(flight: Flight) -> dict[str, Any]:
    m = flight.metrics
    return {
        "status": m.status,
        "settling_time": _num(m.settling_time),
        "settling_times": [_num(v) for v in m.settling_times],
        "steady_error": _num(m.steady_error),
        "final_error": _num(m.final_error),
        "min_separation": _num(m.min_separation),
        "min_separation_pair": list(m.min_separation_pair) if m.min_separation_pair else None,
        "min_separation_time": _num(m.min_separation_time),
        "too_close": list(m.too_close),
        "max_tilt_deg": _num(m.max_tilt),
        "max_tilt_drone": m.max_tilt_drone,
        "max_tilt_time": _num(m.max_tilt_time),
        "max_rotor_speed": _num(m.max_rotor_speed),
        "rotor_limit": _num(m.rotor_limit),
        "saturated_fraction": _num(m.saturated_fraction),
        "saturated_drones": list(m.saturated_drones),
        "limits": flight.scenario.limits.to_dict(),
        "units": {"time": "s", "distance": "m", "angle": "deg", "rotor_speed": "rad/s"},
    }


def warnings_list(flight: Flight) -> list[dict[str, Any]]:
    return [{"code": w.code, "message": w.message, "drones": list(w.drones)} for w in flight.metrics.warnings]


def _contiguous(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 copy-if-needed; orjson writes any non-finite value as null."""
    return np.ascontiguousarray(a, dtype=np.float64)


def inputs_from_rotors(flight: Flight, rotors: np.ndarray) -> np.ndarray:
    """u = [T − m g, τφ, τθ, τψ] (N, N·m) realised by the rotor speeds (n_t, n, 4)."""
    p = flight.scenario.params
    u = (rotors**2) @ p.mixer().T
    u[..., 0] -= p.m * p.g
    return u


def flight_payload(flight: Flight, opts: OutputOptions) -> dict[str, Any]:
    r = flight.result
    s = slice(None, None, opts.stride)
    out: dict[str, Any] = {
        "status": r.status,
        "message": r.message,
        "model": r.model.value,
        "warnings": warnings_list(flight),
        "diverged_at": _num(r.diverged_at),
        "n_drones": r.n_drones,
        "t": _contiguous(r.t[s]),
        "positions": _contiguous(r.positions[s]),
        "references": _contiguous(r.references[s]),
        "attitudes": _contiguous(r.attitudes[s]),
        "tracking_error": _contiguous(r.tracking_error()[s]),
        "metrics": metrics_dict(flight),
        "integrator_step": r.step,
        "shapes": {
            "positions": "n_times x n_drones x 3 (m)",
            "attitudes": "n_times x n_drones x 3 (phi, theta, psi; rad)",
            "tracking_error": "n_times x n_drones (m)",
        },
    }
    if "states" in opts.include and r.states is not None:
        out["states"] = _contiguous(r.states[s])
    if r.rotor_speeds is not None:
        if "rotors" in opts.include:
            out["rotor_speeds"] = _contiguous(r.rotor_speeds[s])
        if "inputs" in opts.include:
            out["inputs"] = _contiguous(inputs_from_rotors(flight, r.rotor_speeds[s]))
    return out


def to_json_bytes(payload: Any) -> bytes:
    return orjson.dumps(payload, option=orjson.OPT_SERIALIZE_NUMPY)


def flight_csv(flight: Flight, opts: OutputOptions) -> str:
    """One row per (time, drone): t, drone, x, y, z, x_ref, y_ref, z_ref, error, phi, theta, psi."""
    r = flight.result
    s = slice(None, None, opts.stride)
    t = r.t[s]
    n_t, n = len(t), r.n_drones
    cols = [
        np.repeat(t, n),
        np.tile(np.arange(n), n_t),
        *(r.positions[s].reshape(-1, 3).T),
        *(r.references[s].reshape(-1, 3).T),
        r.tracking_error()[s].reshape(-1),
        *(r.attitudes[s].reshape(-1, 3).T),
    ]
    header = "t,drone,x,y,z,x_ref,y_ref,z_ref,error,phi,theta,psi"
    data = np.column_stack(cols)
    buf = io.StringIO()
    buf.write(f"# status={r.status}; model={r.model.value}; units: s, m, rad\n")
    buf.write(header + "\n")
    fmt = ["%.4f", "%d"] + ["%.6g"] * 10
    np.savetxt(buf, data, fmt=fmt, delimiter=",")
    return buf.getvalue()


__all__ = ["OutputOptions", "flight_payload", "flight_csv", "to_json_bytes", "metrics_dict", "INCLUDES"]
