"""The designer's controller section: gain design, LQR weights on log-scale sliders, integral
action, feedforward, pole speed, the drone the controller was designed for, and the search for
the fastest safe design (run in its own thread, with progress, loading its answer)."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

from quadcore import CHAINS, Scenario
from quadcore.controller import DEFAULT_Q_INTEGRAL, INTEGRAL_POLE, MAX_WEIGHT, MIN_WEIGHT
from quadcore.tune import Trial, TuneResult, fastest_safe

from .. import summary
from . import poles as pole_patterns
from .worker import one_at_a_time

STATE_WORDS = {"x": ("position", "velocity", "acceleration", "jerk", "integral"),
               "y": ("position", "velocity", "acceleration", "jerk", "integral"),
               "z": ("height", "climb rate", "integral"), "yaw": ("yaw", "yaw rate", "integral")}  # fmt: skip
LOG_LO, LOG_HI = math.log10(1e-3), math.log10(1e6)  # the sliders' range of a weight (the field allows wider)
TUNE_SECONDS = 5.0


class ControllerTab:
    """The controls beyond the poles. ``read`` writes them into a design dict, ``load`` shows a
    scenario; ``pole_text`` are the session's pole boxes (integral action adds a pole to each)."""

    def __init__(self, gui: Any, add: Callable[..., Any], pole_text: dict[str, Any], on_change: Callable[[], None],
                 set_pole_scale: Callable[[float], None]) -> None:  # fmt: skip
        self.gui = gui
        self.pole_text = pole_text
        self.on_change = on_change
        self.set_pole_scale = set_pole_scale
        self.suspended = False
        self.design = add("controller.design")
        self.integral = add("controller.integral")
        self.feedforward = add("controller.feedforward")
        self.pole_scale = add("controller.pole_scale")
        with gui.add_folder("LQR weights (log₁₀)", expand_by_default=False):
            self.q: dict[str, list[Any]] = {}
            for name, n in CHAINS.items():
                self.q[name] = [
                    gui.add_slider(f"log Q {name} {STATE_WORDS[name][i] if i < n else 'integral'}", min=LOG_LO, max=LOG_HI,
                                   step=0.05, initial_value=math.log10(DEFAULT_Q_INTEGRAL[name][i]), visible=i < n,
                                   hint=f"weight of the {name} chain's {STATE_WORDS[name][i] if i < n else 'integral'} error (Q, log₁₀)")  # fmt: skip
                    for i in range(n + 1)
                ]
            self.r = {name: gui.add_slider(f"log R {name}", min=-3.0, max=3.0, step=0.05, initial_value=0.0,
                                           hint=f"weight of the {name} chain's input (R, log₁₀)")  # fmt: skip
                      for name in CHAINS}  # fmt: skip
        with gui.add_folder("Designed for another drone", expand_by_default=False):
            self.mass_error = gui.add_slider("Design mass error (%)", min=-50.0, max=50.0, step=1.0, initial_value=0.0,
                                             hint="the controller assumes this much more mass than the drone flown has")  # fmt: skip
            self.inertia_error = gui.add_slider("Design inertia error (%)", min=-50.0, max=50.0, step=1.0, initial_value=0.0,
                                                hint="the controller assumes this much more inertia (all axes)")  # fmt: skip
        self.max_saturation = gui.add_slider("Tune: rotors saturated at most (%)", min=0.0, max=50.0, step=0.5, initial_value=5.0,
                                             hint="the share of the flight a tuned design may saturate a rotor")  # fmt: skip
        self.tune = gui.add_button("Find the fastest safe pole speed", hint="scale every pole together as fast as the "
                                   "limits allow (tilt, safety distance, the saturation share above), nonlinear model")  # fmt: skip
        self.tune_md = gui.add_markdown("")
        for h in (*[s for v in self.q.values() for s in v], *self.r.values(), self.mass_error, self.inertia_error):
            h.on_update(lambda _e: self._changed())
        self.integral.on_update(lambda _e: self._integral_toggled())
        self.design.on_update(lambda _e: self._show_kind())
        self._busy = threading.Lock()
        self.last_tune: TuneResult | None = None
        self._show_kind()

    # --- design <-> controls --------------------------------------------------------------
    def read(self, d: dict[str, Any]) -> None:
        """Write the weights and the design parameters into design dict ``d``."""
        ctl = d.setdefault("controller", {})
        integral = bool(self.integral.value)
        if ctl.get("design") == "lqr":  # sliders in the JSON order: the chain's states, then the integrator
            q = {name: [min(max(round(10.0 ** s.value, 6), MIN_WEIGHT), MAX_WEIGHT) for s in sliders[: CHAINS[name] + integral]]
                 for name, sliders in self.q.items()}  # fmt: skip
            ctl["lqr"] = {"q": q, "r": {name: round(10.0 ** s.value, 6) for name, s in self.r.items()}}
        m, i = self.mass_error.value / 100.0, self.inertia_error.value / 100.0
        if m == 0 and i == 0:
            ctl.pop("design_params", None)
        else:
            p = d.get("params") or {}
            base = Scenario.from_dict({"params": p}).params
            ctl["design_params"] = {**p, "m": base.m * (1 + m), "Ixx": base.Ixx * (1 + i), "Iyy": base.Iyy * (1 + i),
                                    "Izz": base.Izz * (1 + i)}  # fmt: skip

    def load(self, sc: Scenario) -> None:
        """Show a scenario's weights and design parameters (the declared controls load themselves)."""
        c = sc.controller
        self.suspended = True
        try:
            for name, sliders in self.q.items():
                for sl, w in zip(sliders, getattr(c.lqr.q, name), strict=False):  # without integral action the last keeps its value
                    sl.value = min(max(math.log10(w), LOG_LO), LOG_HI)
            for name, s in self.r.items():
                s.value = min(max(math.log10(getattr(c.lqr.r, name)), -3.0), 3.0)
            dp = c.design_params
            self.mass_error.value = 0.0 if dp is None else round(100.0 * (dp.m / sc.params.m - 1.0))
            self.inertia_error.value = 0.0 if dp is None else round(100.0 * (dp.Ixx / sc.params.Ixx - 1.0))
        finally:
            self.suspended = False
        self._show_kind()

    def _show_kind(self) -> None:
        integral = bool(self.integral.value)
        for sliders in self.q.values():
            sliders[-1].visible = integral

    def _changed(self) -> None:
        if not self.suspended:
            self.on_change()

    def _integral_toggled(self) -> None:
        """Integral action adds a pole to each chain (the integrator's default) or drops it."""
        on = bool(self.integral.value)
        self.suspended = True
        try:
            for name, h in self.pole_text.items():
                poles = pole_patterns.parse_poles(h.value, f"controller.poles.{name}")
                n = CHAINS[name]
                if on and len(poles) == n:
                    poles.append(INTEGRAL_POLE[name])
                elif not on and len(poles) == n + 1:
                    poles = poles[:n]
                h.value = pole_patterns.format_poles([complex(*p) if isinstance(p, list) else complex(p) for p in poles])
        finally:
            self.suspended = False
        self._show_kind()
        self.on_change()

    # --- the fastest safe design --------------------------------------------------------------
    def start_tune(self, sc: Scenario | None) -> threading.Thread | None:
        """Search in a thread (one at a time); progress in the panel; the answer loads itself."""
        if sc is None:
            self.tune_md.content = "The design is not valid: mend it first."
            return None
        self.tune_md.content = "**Searching…** flying the design at faster and slower pole speeds."

        def progress(t: Trial) -> None:
            verdict = "safe" if t.safe else "breaks " + ", ".join(t.broken)
            self.tune_md.content = f"**Searching…** pole scale {t.pole_scale:.3g}: {verdict}."

        def work() -> None:
            r = fastest_safe(sc, max_saturation=self.max_saturation.value / 100.0, time_limit=TUNE_SECONDS, progress=progress)
            self.last_tune = r
            self.tune_md.content = "\n\n".join(f"**{k[0].upper() + k[1:]}**: {v}" for k, v in summary.tune_rows(r))
            if r.pole_scale is not None:
                self.set_pole_scale(r.pole_scale)

        return one_at_a_time(self._busy, self.tune, self.tune_md, work, name="tune")
