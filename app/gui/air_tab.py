"""The designer's "Air & sensing" tab: the mean wind, turbulence, drag, what the controller
measures and how it estimates the state, and the number of runs.

The wind is shown as speed, direction (the way it blows, degrees from +x) and a vertical part;
then the drones' own air: downwash, ground effect and the air's density.
``read`` writes ``environment``, ``params.drag``, ``sensing`` and ``runs`` into a design dict, ``load``
shows a scenario's. A value the sliders cannot show exactly (a drag that differs per axis, a
wind given to more digits) is kept as loaded until its slider is moved, so that loading a file
and reading it back changes nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from quadcore import Flight, Scenario
from quadcore.fields import specs
from quadcore.params import LUUKKONEN_DRAG, QuadParams
from quadcore.sensing import DEFAULT_OBSERVER_POLES, Estimator, Noise, Sensing
from quadcore.wind import Environment, Turbulence

from . import poles as pole_patterns
from .plan_tab import _control

EVERY = ("1", "2", "4", "5", "10", "20")  # samples per measurement the designer offers
CHAIN_NAMES = ("x", "y", "z", "yaw")

WIND_HINT = "the mean wind's speed, m/s; it pushes the drones through params.drag (none without drag)"


def _slider(gui: Any, name: str, label: str, initial: float) -> Any:
    """A slider for a nullable turbulence field (null is the checkbox "from height and wind")."""
    spec = specs(Turbulence)[name]
    assert spec.ui is not None
    lo, hi, step = spec.ui
    return gui.add_slider(label, min=lo, max=hi, step=step, initial_value=initial, hint=spec.describe_text())


KALMAN_NOISE = {"position": 0.02, "velocity": 0.05, "angles": 0.01, "rates": 0.02}
"""Working measurement noises (σ: m, m/s, rad, rad/s) a Kalman filter starts from when the design has none:
motion capture to GPS-less indoor positioning, a MEMS IMU's angles and rates."""


class AirTab:
    def __init__(self, gui: Any, on_change: Callable[[], None]) -> None:
        self.on_change = on_change
        self.suspended = False
        self.speed = gui.add_slider("Wind speed (m/s)", min=0.0, max=15.0, step=0.1, initial_value=0.0, hint=WIND_HINT)
        self.direction = gui.add_slider("Wind towards (° from +x)", min=0.0, max=359.0, step=1.0, initial_value=0.0,
                                        hint="the direction the air moves in, counter-clockwise from +x seen from above")  # fmt: skip
        self.vertical = gui.add_slider("Vertical wind (m/s)", min=-3.0, max=3.0, step=0.1, initial_value=0.0)
        self.drag = gui.add_slider("Drag A per axis (kg/s)", min=0.0, max=1.0, step=0.01, initial_value=0.0,
                                   hint=f"{specs(QuadParams)['drag'].doc}; {LUUKKONEN_DRAG} is Luukkonen's")  # fmt: skip
        self.turbulence = gui.add_checkbox("Dryden turbulence", initial_value=False, hint=specs(Turbulence)["intensity"].doc)
        self.auto = gui.add_checkbox("σ and L from height and wind (MIL-F-8785C)", initial_value=True,
                                     hint="the low-altitude form: σ_w = 0.1 × wind speed, L_w = height")  # fmt: skip
        self.intensity = _slider(gui, "intensity", "Turbulence σ (m/s)", 1.0)
        self.length = _slider(gui, "length_scale", "Length scale L (m)", 50.0)
        self.seed = gui.add_number("Seed", initial_value=0, min=0, max=2**31 - 1, step=1, hint=specs(Turbulence)["seed"].doc)
        gui.add_markdown("**The drones' own air** (close formations, take-off and landing)")
        env_specs = specs(Environment)
        self.downwash = gui.add_checkbox("Downwash", initial_value=False, hint=env_specs["downwash"].describe_text())
        self.ground_effect = gui.add_checkbox("Ground effect", initial_value=False, hint=env_specs["ground_effect"].describe_text())
        self.density = _control(gui, Environment, "air_density", "Air density (kg/m³)")
        self.own_air_md = gui.add_markdown("")
        gui.add_markdown("**Sensing** (what the controller measures and how it estimates the state)")
        self.kind = _control(gui, Estimator, "kind", "Estimator")
        self.outputs = _control(gui, Sensing, "outputs", "Measured")
        self.every = gui.add_dropdown("Measure every … samples", options=EVERY, initial_value="1",
                                      hint=specs(Sensing)["rate"].doc)  # fmt: skip
        self.noise = {name: _control(gui, Noise, name, specs(Noise)[name].label + f" ({specs(Noise)[name].unit})") for name in specs(Noise)}
        self.observer = {name: gui.add_text(f"Observer poles {name} (rad/s)", initial_value=pole_patterns.format_poles(DEFAULT_OBSERVER_POLES[name]),
                                            hint=specs(Estimator)["poles"].doc) for name in CHAIN_NAMES}  # fmt: skip
        self.process = _control(gui, Estimator, "process_noise", "Kalman process noise (m/s²/√Hz)")
        self.angular = _control(gui, Estimator, "angular_noise", "Kalman angular noise (rad/s²/√Hz)")
        self.filled_md = gui.add_markdown("")
        self.runs = _control(gui, Scenario, "runs", "Runs (seeds flown)")
        self.spread_md = gui.add_markdown("")
        self._loaded: dict[str, Any] = {}
        self._shown: dict[str, Any] = {}
        self.kind.on_update(lambda _e: self._fill_noise())  # (before _changed flies it: registered first)
        self.outputs.on_update(lambda _e: self._fill_noise())
        for h in (self.speed, self.direction, self.vertical, self.drag, self.turbulence, self.auto, self.intensity, self.length,
                  self.seed, self.downwash, self.ground_effect, self.density, self.runs, self.kind, self.outputs, self.every,
                  self.process, self.angular,
                  *self.noise.values(), *self.observer.values()):  # fmt: skip
            h.on_update(lambda _e: self._changed())
        self._show_state()

    def _fill_noise(self) -> None:
        """A Kalman filter chosen by the user with a measured noise at 0 (which it cannot weigh): those
        noises take working values (``KALMAN_NOISE``), said under the controls."""
        if self.suspended or self.kind.value != "kalman":
            return
        measured = ("position", "angles") if self.outputs.value == "position" else tuple(self.noise)
        filled = []
        for name in measured:
            h = self.noise[name]
            if float(h.value) <= 0.0:
                self.suspended = True  # one flight, after every value is in
                try:
                    h.value = KALMAN_NOISE[name]
                finally:
                    self.suspended = False
                filled.append(f"{name} {KALMAN_NOISE[name]:g} {specs(Noise)[name].unit}")
        self.filled_md.content = ("The Kalman filter weighs each measurement by its noise: filled working values, "
                                  + ", ".join(filled) + " (change them to your sensors').") if filled else ""  # fmt: skip

    def _changed(self) -> None:
        self._show_state()
        if not self.suspended:
            self.on_change()

    def _show_state(self) -> None:
        on = bool(self.turbulence.value)
        self.auto.disabled = not on
        self.intensity.disabled = self.length.disabled = not on or bool(self.auto.value)
        kind = self.kind.value
        self.seed.disabled = not on and kind == "perfect"
        for h in (self.outputs, self.every, *self.noise.values()):
            h.disabled = kind == "perfect"
        for h in self.observer.values():
            h.visible = kind == "observer"
        self.process.visible = self.angular.visible = kind == "kalman"
        self.density.disabled = not self.downwash.value
        self.own_air_md.content = (
            "<small>⚠ Downwash acts through drag: set the drag above 0 (0.25 kg/s is Luukkonen's) or the wakes push nothing.</small>"
            if self.downwash.value and float(self.drag.value) == 0.0 else "")  # fmt: skip

    # --- design <-> controls ---------------------------------------------------------------
    def _vectors(self) -> tuple[list[float], list[float]]:
        """The wind and the drag the sliders say (the loaded ones where their sliders were not moved)."""
        shown = (self.speed.value, self.direction.value, self.vertical.value)
        if shown == self._shown.get("wind"):
            wind = list(self._loaded["wind"])
        else:
            a = math.radians(float(self.direction.value))
            s = float(self.speed.value)
            wind = [round(s * math.cos(a), 6) + 0.0, round(s * math.sin(a), 6) + 0.0, float(self.vertical.value)]
        drag = list(self._loaded["drag"]) if self.drag.value == self._shown.get("drag") else [float(self.drag.value)] * 3
        return wind, drag

    def read(self, d: dict[str, Any]) -> None:
        """Write the air and the runs into design dict ``d``."""
        wind, drag = self._vectors()
        env: dict[str, Any] = {}
        if any(wind):
            env["wind"] = wind
        if self.turbulence.value:
            auto = bool(self.auto.value)
            env["turbulence"] = {"intensity": None if auto else float(self.intensity.value),
                                 "length_scale": None if auto else float(self.length.value), "seed": int(self.seed.value)}  # fmt: skip
        if self.downwash.value:
            env["downwash"] = True
        if self.ground_effect.value:
            env["ground_effect"] = True
        if float(self.density.value) != Environment().air_density:
            env["air_density"] = float(self.density.value) if self.density.value != self._shown.get("density") else self._loaded["density"]
        d["environment"] = env
        params = d.setdefault("params", {})
        if any(drag):
            params["drag"] = drag
        else:
            params.pop("drag", None)
        d["runs"] = int(self.runs.value)
        d["sensing"] = self._sensing(float(d.get("sample_rate", 100.0)))
        if self.seed.value == self._shown.get("seed"):  # not moved: each seed as loaded
            d["sensing"]["seed"] = self._loaded["sensing_seed"]
            if "turbulence" in env and self._loaded["turbulence_seed"] is not None:
                env["turbulence"]["seed"] = self._loaded["turbulence_seed"]

    def _sensing(self, sample_rate: float) -> dict[str, Any]:
        every = int(self.every.value)
        out: dict[str, Any] = {
            "noise": {name: float(h.value) for name, h in self.noise.items()},
            "rate": None if every == 1 else sample_rate / every,
            "outputs": self.outputs.value,
            "estimator": {"kind": self.kind.value, "process_noise": float(self.process.value), "angular_noise": float(self.angular.value),
                          "poles": {name: pole_patterns.parse_poles(h.value, f"sensing.estimator.poles.{name}")
                                    for name, h in self.observer.items()}},  # fmt: skip
            "seed": int(self.seed.value),
        }
        return out

    def load(self, sc: Scenario) -> None:
        """Show a scenario's air and runs."""
        env = sc.environment
        w = env.wind
        self.suspended = True
        try:
            horizontal = math.hypot(w[0], w[1])
            self.speed.value = min(round(horizontal, 1), self.speed.max)
            self.direction.value = round(math.degrees(math.atan2(w[1], w[0])) % 360.0) % 360 if horizontal else 0.0
            self.vertical.value = min(max(round(w[2], 1), self.vertical.min), self.vertical.max)
            drag = sc.params.drag
            self.drag.value = min(round(sum(drag) / 3, 2), self.drag.max)
            turb = env.turbulence
            self.turbulence.value = turb is not None
            if turb is not None:
                self.auto.value = turb.intensity is None and turb.length_scale is None
                if turb.intensity is not None:
                    self.intensity.value = min(max(turb.intensity, self.intensity.min), self.intensity.max)
                if turb.length_scale is not None:
                    self.length.value = min(max(turb.length_scale, self.length.min), self.length.max)
                self.seed.value = turb.seed
            self.downwash.value = env.downwash
            self.ground_effect.value = env.ground_effect
            self.density.min, self.density.max = min(self.density.min, env.air_density), max(self.density.max, env.air_density)
            self.density.value = env.air_density
            self.runs.value = sc.runs
            sen = sc.sensing
            self.kind.value = sen.estimator.kind
            self.outputs.value = sen.outputs
            every = sen.every(sc.sample_rate)
            if str(every) not in self.every.options:
                self.every.options = tuple(sorted({*EVERY, str(every)}, key=int))
            self.every.value = str(every)
            for name, h in self.noise.items():
                h.max = max(h.max, getattr(sen.noise, name))  # a file's value shown as it is
                h.value = getattr(sen.noise, name)
            for name, h in self.observer.items():
                h.value = pole_patterns.format_poles(sen.estimator.poles[name])
            for h, v in ((self.process, sen.estimator.process_noise), (self.angular, sen.estimator.angular_noise)):
                h.min, h.max = min(h.min, v), max(h.max, v)
                h.value = v
            if turb is None:
                self.seed.value = sen.seed
            self._loaded = {"wind": w, "drag": drag, "sensing_seed": sen.seed, "turbulence_seed": None if turb is None else turb.seed,
                            "density": env.air_density}  # fmt: skip
            self._shown = {"wind": (self.speed.value, self.direction.value, self.vertical.value), "drag": self.drag.value,
                           "seed": self.seed.value, "density": self.density.value}  # fmt: skip
            self._show_state()
        finally:
            self.suspended = False

    def show(self, flight: Flight) -> None:
        """What the runs said together (or nothing for one run)."""
        s = flight.spread
        if s is None:
            self.spread_md.content = ""
            return
        w = s.worst_run
        sep = "" if s.pairs[w] is None else f"; the closest pair {s.min_separation[w]:.3f} m (run {w}, seed {s.seeds[w]})"
        self.spread_md.content = (
            f"**{s.runs} runs** (seeds {s.seeds[0]}–{s.seeds[-1]}): within the safety distance in "
            f"**{int(s.close.sum())}**, diverged in {int(s.diverged.sum())}{sep}; worst tilt {s.max_tilt.max():.1f}°; "
            f"rotors saturated {100 * s.saturated_fraction.max():.1f} % at worst. The error plot shows the 5–95 % band."
        )
