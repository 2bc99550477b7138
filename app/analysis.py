"""The controller analysis a designer reads, as JSON-ready data (shared by API and GUI)."""

from __future__ import annotations

from typing import Any

from quadcore import CHAINS, Scenario, design, hover_linearization


def analysis_dict(sc: Scenario) -> dict[str, Any]:
    ctl = design(sc.poles)
    lin = hover_linearization(sc.params)
    eig = ctl.closed_loop_eigenvalues()
    return {
        "A": lin.A.tolist(),
        "B": lin.B.tolist(),
        "C": lin.C.tolist(),
        "controllability_rank": lin.controllability_rank,
        "observability_rank": lin.observability_rank,
        "poles": sc.poles.to_dict(),
        "gains": {name: ctl.gains[name].tolist() for name in CHAINS},
        "K": ctl.K.tolist(),
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
        "cone_angle": sc.cone_angle,
        "in_cone": ctl.in_cone(sc.cone_angle),
        "settling_times": ctl.settling_times(),
        "units": {"poles": "rad/s", "settling_times": "s", "cone_angle": "deg"},
    }
