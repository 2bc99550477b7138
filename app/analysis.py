"""The controller analysis a designer reads, as JSON-ready data (shared by API, CLI and GUI)."""

from __future__ import annotations

import copy
from functools import lru_cache
from typing import Any

import numpy as np

from quadcore import CHAINS, QuadParams, Scenario, hover_linearization
from quadcore.controller import ControllerConfig
from quadcore.model import OUTPUT_NAMES, STATE_NAMES
from quadcore.robustness import flown_eigenvalues, flown_settling_times, margins
from quadcore.sensing import CHAIN_STATES


@lru_cache(maxsize=128)
def _analysis(controller: ControllerConfig, params: QuadParams) -> dict[str, Any]:
    """Depends only on the controller and the parameters: the GUI re-simulates on every
    slider move, most of which leave these alone."""
    ctl = controller.designed()
    lin = hover_linearization(params)
    eig = ctl.closed_loop_eigenvalues()
    flown = flown_eigenvalues(ctl, params, controller.design_params)
    same_drone = controller.design_params is None or controller.design_params == params
    flown_margins = {k: m.to_dict() for k, m in margins(ctl, params, controller.design_params).items()}
    return {
        "design": controller.design,
        "integral": controller.integral,
        "feedforward": controller.feedforward,
        "pole_scale": controller.pole_scale,
        "designed_for_flown_drone": same_drone,
        "A": lin.A.tolist(),
        "B": lin.B.tolist(),
        "C": lin.C.tolist(),
        "controllability_rank": lin.controllability_rank,
        "observability_rank": lin.observability_rank,
        "poles": ctl.poles.to_dict(),
        "gains": {name: ctl.gains[name].tolist() for name in CHAINS},
        "K": ctl.K.tolist(),
        "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
        "flown_closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in flown],
        "flown_stable": bool(np.all(flown.real < 0)),
        "rotor_time_constant": params.rotor_time_constant,
        "margins": flown_margins,
        "nominal_margins": flown_margins if same_drone else {k: m.to_dict() for k, m in margins(ctl, controller.design_params or params).items()},
        "cone_angle": controller.cone_angle,
        "in_cone": ctl.in_cone(controller.cone_angle),
        "chain_in_cone": {name: ctl.in_cone(controller.cone_angle, name) for name in CHAINS},
        "settling_times": ctl.settling_times(),
        "flown_settling_times": flown_settling_times(ctl, params, controller.design_params),
        "outputs": list(OUTPUT_NAMES),
        "units": {"poles": "rad/s", "settling_times": "s", "cone_angle": "deg", "phase_margin": "deg",
                  "delay_margin": "s", "gain_crossover": "rad/s", "phase_crossover": "rad/s"},
    }


def estimator_dict(sc: Scenario) -> dict[str, Any]:
    """The state estimator of ``sensing``: kind, outputs, period, its error poles per chain
    (continuous time, rad/s), the observability rank of the output map used, and for the
    Kalman filter the predicted (updated) standard deviation of each state's estimate."""
    est = sc.estimator()
    out: dict[str, Any] = {"kind": sc.sensing.estimator.kind, "outputs": sc.sensing.outputs}
    if est is None:
        return out
    out.update(
        measured=[STATE_NAMES[i] for i in est.outputs],
        period=est.period,
        observability_rank=est.observability_rank,
        poles={name: [[float(p.real), float(p.imag)] for p in ps] for name, ps in est.poles().items()},
    )
    if sc.sensing.estimator.kind == "kalman":
        std = {}
        for name, ch in est.chains.items():
            assert ch.P_updated is not None
            for i, state in enumerate(CHAIN_STATES[name]):
                std[STATE_NAMES[state]] = float(np.sqrt(max(ch.P_updated[i, i], 0.0)))
        out["predicted_std"] = std
    return out


def analysis_dict(sc: Scenario) -> dict[str, Any]:
    """A, B, C, ranks, gains, K, closed-loop eigenvalues, cone check, settling times, the estimator."""
    out = copy.deepcopy(_analysis(sc.controller, sc.params))
    out["estimator"] = estimator_dict(sc)
    return out
