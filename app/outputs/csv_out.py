"""CSV: one row per (time, drone) — t, drone, x, y, z, x_ref, y_ref, z_ref, error, phi, theta, psi."""

from __future__ import annotations

import io

import numpy as np

from quadcore import Flight

from ._data import OutputFormat, OutputOptions, arrays

HEADER = "t,drone,x,y,z,x_ref,y_ref,z_ref,error,phi,theta,psi"


def write(flight: Flight, opts: OutputOptions) -> bytes:
    a = arrays(flight, OutputOptions(stride=opts.stride))
    t = a["t"]
    n_t, n = len(t), flight.result.n_drones
    cols = [
        np.repeat(t, n),
        np.tile(np.arange(n), n_t),
        *(a["positions"].reshape(-1, 3).T),
        *(a["references"].reshape(-1, 3).T),
        a["tracking_error"].reshape(-1),
        *(a["attitudes"].reshape(-1, 3).T),
    ]
    buf = io.StringIO()
    buf.write(f"# status={flight.result.status}; model={flight.result.model.value}; units: s, m, rad\n")
    buf.write(HEADER + "\n")
    np.savetxt(buf, np.column_stack(cols), fmt=["%.4f", "%d"] + ["%.6g"] * 10, delimiter=",")
    return buf.getvalue().encode("utf-8")


FORMAT = OutputFormat("csv", "text/csv", ".csv", write, "one row per time and drone (positions, references, error, attitude)")
