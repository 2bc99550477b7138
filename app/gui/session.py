"""One designer session: the controls, a latest-wins re-simulation worker, and playback.

A session draws into a *target* with ``.gui``, ``.scene`` and ``.atomic()``: a browser tab's
``ClientHandle`` in the app (each tab has its own design), or the ``ViserServer`` in tests.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadcore import SHAPES, START_KINDS, TRACKS, Flight, InputError, Model, Scenario

from ..analysis import analysis_dict
from ..examples import load_example, scenario_files
from ..serialize import OutputOptions, flight_csv
from ..service import check_budget, fly
from . import poles as pole_patterns
from .scene import SceneDrawer

GUI_MAX_DRONES = 500


@dataclass
class Timing:
    simulate_ms: float = 0.0
    send_ms: float = 0.0
    total_ms: float = 0.0  # from the value change to the scene sent


class Session:
    """The designer for one target (client tab or server)."""

    def __init__(self, target: Any, initial: dict[str, Any]) -> None:
        self.target = target
        self.gui = target.gui
        # guards the drawn flight: the worker replaces it while playback and the time slider
        # (other threads) pose its drones; reentrant because drawing also poses
        self.lock = threading.RLock()
        self.flight: Flight | None = None
        self.linear_flight: Flight | None = None
        self.scenario: Scenario | None = None
        self.timing = Timing()
        self.runs = 0  # completed re-simulations
        self.error: str | None = None
        self._pending: tuple[Scenario, float] | None = None
        self._cv = threading.Condition()
        self._closed = False
        self._suspend = False
        self.drawer = SceneDrawer(target)
        self._build(initial)
        self.drawer.size = self.drone_size.value
        self._worker = threading.Thread(target=self._work, daemon=True, name="resim")
        self._worker.start()
        self._player = threading.Thread(target=self._play, daemon=True, name="playback")
        self._player.start()
        self.changed()

    # --- controls ---------------------------------------------------------------------
    def _build(self, d: dict[str, Any]) -> None:
        g = self.gui
        sc = Scenario.from_dict(d)
        self.status = g.add_markdown("**Starting…**")
        g.add_markdown("<small>gold = leader · blue = follower · red = named in a warning · grey lines = references · "
                       "blue lines = flown paths · orange = the other model</small>")  # fmt: skip
        self.warnings = g.add_markdown("")
        tabs = g.add_tab_group()
        with tabs.add_tab("Formation"):
            self.n = g.add_slider("N drones", min=1, max=GUI_MAX_DRONES, step=1, initial_value=sc.n_drones, hint="1 to 500")
            self.shape = g.add_dropdown("Shape", options=tuple(SHAPES), initial_value=sc.formation.shape,
                                        hint="; ".join(f"{k}: {v}" for k, (_, v) in SHAPES.items()))  # fmt: skip
            self.spacing = g.add_slider("Δχ spacing (m)", min=-3.0, max=3.0, step=0.05, initial_value=sc.formation.spacing)
            self.lag = g.add_slider("Δt lag (s)", min=0.0, max=5.0, step=0.05, initial_value=sc.formation.lag)
            self.height_step = g.add_slider("Δh step (m)", min=-2.0, max=2.0, step=0.05, initial_value=sc.formation.height_step)
            self.offsets = g.add_text("Custom offsets JSON", initial_value=json.dumps([list(r) for r in sc.formation.offsets or ()]),
                                      hint="custom shape: [[Δχ m, Δt s, Δh m], …] one per drone")  # fmt: skip
            self.start = g.add_dropdown("Start", options=tuple(START_KINDS), initial_value=sc.start.kind)
        with tabs.add_tab("Track"):
            self.track = g.add_dropdown("Track", options=tuple(TRACKS), initial_value=sc.track.kind)
            self.radius = g.add_slider("χ radius (m)", min=0.5, max=30.0, step=0.1, initial_value=sc.track.radius)
            self.omega = g.add_slider("ω (rad/s)", min=0.02, max=2.0, step=0.01, initial_value=sc.track.angular_speed)
            self.height = g.add_slider("Height h (m)", min=0.0, max=40.0, step=0.1, initial_value=sc.track.height)
            self.climb = g.add_slider("Helix climb (m/s)", min=-2.0, max=2.0, step=0.05, initial_value=sc.track.climb_rate)
            self.speed = g.add_slider("Line speed (m/s)", min=0.1, max=10.0, step=0.1, initial_value=sc.track.speed)
            self.duration = g.add_slider("Duration (s)", min=1.0, max=120.0, step=1.0, initial_value=sc.duration)
        with tabs.add_tab("Poles"):
            self.pole_speed = g.add_slider("Pattern speed σ (rad/s)", min=0.3, max=30.0, step=0.1, initial_value=2.0,
                                           hint="magnitude of every pole")  # fmt: skip
            self.pole_angle = g.add_slider("Pattern spread (deg)", min=0.0, max=80.0, step=1.0, initial_value=0.0,
                                           hint="0: repeated real poles; more: a fan of complex pairs")  # fmt: skip
            self.use_pattern = g.add_button("Apply pattern to all chains")
            self.pole_text = {
                name: g.add_text(f"{name} poles", initial_value=pole_patterns.format_poles(getattr(sc.poles, name)),
                                 hint="comma-separated, complex as -1+2j; real part < 0")  # fmt: skip
                for name in ("x", "y", "z", "yaw")
            }
            self.cone = g.add_slider("Cone half-angle (deg)", min=5.0, max=85.0, step=1.0, initial_value=sc.cone_angle)
            self.analysis = g.add_markdown("")
        with tabs.add_tab("Model"):
            self.model = g.add_dropdown("Model shown", options=("nonlinear", "linear"), initial_value=sc.model.value)
            self.both = g.add_checkbox("Also show the other model's paths", initial_value=False)
            self.drone_size = g.add_slider("Drone size × (display only)", min=1.0, max=10.0, step=0.5, initial_value=3.0)
            self.legend = g.add_markdown(
                "**Colours**: gold = leader, blue = followers, red = drone named in a warning. "
                "Thin grey lines = reference tracks, blue lines = flown paths, orange = the other model."
            )
        with tabs.add_tab("Results"):
            self.metrics = g.add_markdown("")
            self.plot = g.add_uplot(
                data=(np.zeros(2), np.zeros(2)),
                series=({"label": "t (s)"}, {"label": "leader", "stroke": "#d4a017", "width": 1}),
                title="Tracking error ‖r − p‖ (m)",
                scales={"x": {"time": False}},
                aspect=1.4,
            )
            self.timing_md = g.add_markdown("")
        with tabs.add_tab("File"):
            self.preset = g.add_dropdown("Thesis preset", options=tuple(scenario_files()) or ("none",))
            self.reset = g.add_button("Reset to preset")
            self.download = g.add_button("Download scenario JSON")
            self.download_csv = g.add_button("Download trajectories CSV")
            self.upload = g.add_upload_button("Upload scenario JSON", mime_type="application/json")
        with g.add_folder("Playback"):
            self.time = g.add_slider("Time (s)", min=0.0, max=float(sc.duration), step=0.05, initial_value=0.0)
            self.playing = g.add_checkbox("Play", initial_value=True)
            self.play_speed = g.add_slider("Speed ×", min=0.1, max=10.0, step=0.1, initial_value=1.0)

        for h in (self.n, self.shape, self.spacing, self.lag, self.height_step, self.offsets, self.start, self.track,
                  self.radius, self.omega, self.height, self.climb, self.speed, self.duration, self.cone, self.model,
                  self.both, *self.pole_text.values()):  # fmt: skip
            h.on_update(lambda _e: self.changed())
        self.pole_speed.on_update(lambda _e: self.apply_pattern())
        self.pole_angle.on_update(lambda _e: self.apply_pattern())
        self.use_pattern.on_click(lambda _e: self.apply_pattern())
        self.time.on_update(lambda _e: self._show_time())
        self.drone_size.on_update(lambda _e: self.drawer.set_size(self.drone_size.value))
        self.reset.on_click(lambda _e: self.load_preset(self.preset.value))
        self.download.on_click(lambda e: self._send(e, "scenario.json", self._scenario_bytes()))
        self.download_csv.on_click(lambda e: self._send(e, "flight.csv", self._csv_bytes()))
        self.upload.on_upload(lambda e: self.load_json(e.target.value.content.decode("utf-8", "replace")))
        self._extra = dict(params=sc.params.to_dict(), limits=sc.limits.to_dict(), description=sc.description,
                           start_spacing=sc.start.spacing, positions=sc.start.positions)  # fmt: skip

    def apply_pattern(self) -> None:
        pats = pole_patterns.pattern(speed=self.pole_speed.value, spread_deg=self.pole_angle.value)
        self._suspend = True
        try:
            for name, h in self.pole_text.items():
                h.value = pole_patterns.format_poles(pats[name])
        finally:
            self._suspend = False
        self.changed()

    # --- design <-> GUI ------------------------------------------------------------
    def design_dict(self) -> dict[str, Any]:
        """The scenario the controls describe (may be invalid)."""
        poles = {name: pole_patterns.parse_poles(h.value, f"controller.poles.{name}") for name, h in self.pole_text.items()}
        shape = self.shape.value
        offsets = None
        if shape == "custom":
            try:
                offsets = json.loads(self.offsets.value or "[]")
            except json.JSONDecodeError:
                raise InputError("formation.offsets", "is not valid JSON: write [[Δχ, Δt, Δh], …]") from None
        params = {k: v for k, v in self._extra["params"].items() if v is not None}  # omega_max None = derived
        return {
            "description": self._extra["description"],
            "n_drones": int(self.n.value),
            "formation": {"shape": shape, "spacing": self.spacing.value, "lag": self.lag.value,
                          "height_step": self.height_step.value, "offsets": offsets},  # fmt: skip
            "track": {"kind": self.track.value, "radius": self.radius.value, "angular_speed": self.omega.value,
                      "height": self.height.value, "climb_rate": self.climb.value, "speed": self.speed.value},  # fmt: skip
            "controller": {"poles": poles, "cone_angle": self.cone.value},
            "model": self.model.value,
            "start": {"kind": self.start.value, "spacing": self._extra["start_spacing"],
                      "positions": [list(p) for p in self._extra["positions"]] if self._extra["positions"] else None},  # fmt: skip
            "duration": self.duration.value,
            "sample_rate": 100.0 if self.n.value <= 100 else 50.0,
            "params": params,
            "limits": self._extra["limits"],
        }

    def set_design(self, data: dict[str, Any]) -> None:
        """Load a scenario into the controls (validated first: a bad file changes nothing)."""
        sc = Scenario.from_dict(data)
        self._suspend = True
        try:
            self.n.value = min(sc.n_drones, GUI_MAX_DRONES)
            self.shape.value = sc.formation.shape
            self.spacing.value = sc.formation.spacing
            self.lag.value = sc.formation.lag
            self.height_step.value = sc.formation.height_step
            self.offsets.value = json.dumps([list(r) for r in sc.formation.offsets or ()])
            self.start.value = sc.start.kind
            self.track.value = sc.track.kind
            self.radius.value, self.omega.value, self.height.value = sc.track.radius, sc.track.angular_speed, sc.track.height
            self.climb.value, self.speed.value = sc.track.climb_rate, sc.track.speed
            self.duration.value = sc.duration
            for name, h in self.pole_text.items():
                h.value = pole_patterns.format_poles(getattr(sc.poles, name))
            self.cone.value = sc.cone_angle
            self.model.value = sc.model.value
            self._extra = dict(params=sc.params.to_dict(), limits=sc.limits.to_dict(), description=sc.description,
                               start_spacing=sc.start.spacing, positions=sc.start.positions)  # fmt: skip
        finally:
            self._suspend = False
        self.changed()

    def load_preset(self, name: str) -> None:
        if name in scenario_files():
            self.set_design(load_example(name))

    def load_json(self, text: str) -> None:
        try:
            self.set_design(json.loads(text))
        except (InputError, json.JSONDecodeError, ValueError) as exc:
            self._show_error(f"The uploaded file was not loaded: {exc}")

    # --- re-simulation ----------------------------------------------------------------
    def changed(self) -> None:
        """A control moved: validate and hand the design to the worker (latest wins)."""
        if self._suspend:
            return
        t0 = time.perf_counter()
        try:
            sc = Scenario.from_dict(self.design_dict())
            check_budget(sc)
        except InputError as exc:
            self._show_error(f"Not simulated — {exc}. The last good flight stays on screen.")
            return
        with self._cv:
            self._pending = (sc, t0)
            self._cv.notify()

    def _work(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                sc, t0 = self._pending
                self._pending = None
            try:
                self._simulate_and_draw(sc, t0)
            except Exception as exc:  # never let one bad design kill the session
                self._show_error(f"Simulation failed: {type(exc).__name__}: {exc}")

    def _simulate_and_draw(self, sc: Scenario, t0: float) -> None:
        ts = time.perf_counter()
        flight = fly(sc)
        other = None
        if self.both.value:
            other_model = Model.LINEAR if sc.model is Model.NONLINEAR else Model.NONLINEAR
            other = fly(sc.with_(model=other_model))
        analysis = analysis_dict(sc)
        t_sim = time.perf_counter() - ts
        with self._cv:
            if self._pending is not None:  # a newer design is waiting: drop this picture
                return
        tsend = time.perf_counter()
        with self.lock:
            self.flight, self.linear_flight, self.scenario, self.error = flight, other, sc, None
            with self.target.atomic():
                self.drawer.draw_flight(flight, other)
                self._update_panels(flight, analysis)
                self._show_time()
        t_end = time.perf_counter()
        self.timing = Timing(simulate_ms=1e3 * t_sim, send_ms=1e3 * (t_end - tsend), total_ms=1e3 * (t_end - t0))
        self.timing_md.content = (
            f"Last update: {self.timing.total_ms:.0f} ms from change to scene sent "
            f"(simulate {self.timing.simulate_ms:.0f} ms, draw/send {self.timing.send_ms:.0f} ms)."
        )
        self.runs += 1

    def _update_panels(self, flight: Flight, analysis: dict[str, Any]) -> None:
        r, m = flight.result, flight.metrics
        shown = "nonlinear Newton–Euler model with rotor limits" if r.model is Model.NONLINEAR else "thesis's linear hover model"
        icon = "✅" if r.status == "ok" and not m.warnings else ("⛔" if r.status != "ok" else "⚠️")
        self.status.content = f"{icon} **{r.status.upper()}** — {r.n_drones} drones, {shown}. {r.message}."
        if m.warnings:
            self.warnings.content = "\n".join(f"- ⚠️ **{w.code}**: {w.message}" for w in m.warnings)
        else:
            self.warnings.content = "No warnings: separation, tilt and rotors within limits."
        settle = "never" if m.settling_time is None else f"{m.settling_time:.2f} s"
        sep = "—" if m.min_separation is None else f"{m.min_separation:.3f} m (#{m.min_separation_pair[0]}–#{m.min_separation_pair[1]} at {m.min_separation_time:.1f} s)"
        self.metrics.content = "\n".join([
            f"- settling time (≤ {flight.scenario.limits.settle_tolerance:g} m): **{settle}**",
            f"- steady error: **{m.steady_error:.3g} m**, final {m.final_error:.3g} m",
            f"- minimum separation: **{sep}** (safety {flight.scenario.limits.safety_distance:g} m)",
            f"- max tilt: **{m.max_tilt:.1f}°** (#{m.max_tilt_drone} at {m.max_tilt_time:.1f} s, limit {flight.scenario.limits.tilt_limit:g}°)",
            f"- rotors: up to **{m.max_rotor_speed:.0f} rad/s** commanded (limit {m.rotor_limit:.0f}); "
            f"saturated {100 * m.saturated_fraction:.1f} % of the time at worst",
        ])  # fmt: skip
        a = analysis
        eig = ", ".join(pole_patterns.format_pole(complex(re, im), digits=4, drop_imag_below=1e-3) for re, im in a["closed_loop_eigenvalues"])
        self.analysis.content = "\n\n".join([
            f"**Ranks**: controllability {a['controllability_rank']}, observability {a['observability_rank']}",
            f"**Closed-loop poles** (eig of A′ − B′K, 4 digits): {eig}",
            f"**In the {a['cone_angle']:g}° cone**: {'yes' if a['in_cone'] else 'NO'}",
            "**Gains**: " + "; ".join(f"{k}: [{', '.join(f'{g:.3g}' for g in v)}]" for k, v in a["gains"].items()),
            "**Settling (2 %)**: " + ", ".join(f"{k} {v:.2f} s" for k, v in a["settling_times"].items()),
        ])  # fmt: skip
        err = r.tracking_error()
        stride = max(1, len(r.t) // 600)
        if r.n_drones <= 21:  # every drone, as in the thesis's Figs. 10, 13, 15
            curves = [err[::stride, j] for j in range(r.n_drones)]
            labels = ["leader"] + [f"#{j}" for j in range(1, r.n_drones)]
        else:  # too many to tell apart: the leader, the mean and the worst drone
            curves = [err[::stride, 0], err[::stride].mean(axis=1), err[::stride].max(axis=1)]
            labels = ["leader", "mean of all", "worst drone"]
        data = [r.t[::stride]] + curves
        series = [{"label": "t (s)"}] + [
            {"label": lab, "stroke": "#d4a017" if i == 0 else f"hsl({(37 * i) % 360},60%,45%)", "width": 1}
            for i, lab in enumerate(labels)
        ]
        self.plot.series = tuple(series)
        self.plot.data = tuple(np.ascontiguousarray(x, dtype=np.float64) for x in data)
        self.time.max = float(max(r.t[-1], 0.05))
        if self.time.value > self.time.max:
            self.time.value = 0.0

    def _show_error(self, text: str) -> None:
        self.error = text
        self.status.content = f"⛔ **{text}**"

    # --- playback ------------------------------------------------------------------
    def _show_time(self) -> None:
        with self.lock:
            if self.flight is not None:
                self.drawer.show_time(self.flight, self.time.value)

    def _play(self) -> None:
        last = time.perf_counter()
        while not self._closed:
            time.sleep(0.05)
            now = time.perf_counter()
            if self.playing.value and self.flight is not None:
                t = self.time.value + (now - last) * self.play_speed.value
                end = float(self.flight.result.t[-1])
                try:
                    self.time.value = round(t % end if end > 0 else 0.0, 3)
                except Exception:
                    pass
            last = now

    # --- files ---------------------------------------------------------------------
    def _scenario_bytes(self) -> bytes:
        sc = self.scenario or Scenario.from_dict(self.design_dict())
        return sc.to_json().encode("utf-8")

    def _csv_bytes(self) -> bytes:
        if self.flight is None:
            return b""
        return flight_csv(self.flight, OutputOptions()).encode("utf-8")

    def _send(self, event: Any, name: str, content: bytes) -> None:
        """Offer a file to the tab that clicked (or to every tab when driven from Python)."""
        client = getattr(event, "client", None) or self.target
        client.send_file_download(name, content)

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify()


def wait_until(pred, timeout: float = 30.0) -> bool:
    """Poll ``pred`` until true (tests and scripts)."""
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.02)
    return bool(pred())


__all__ = ["Session", "wait_until"]
