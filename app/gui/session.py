"""One designer session: controls → latest-wins re-simulation → scene and panels, playback.

A session draws into a *target* with ``.gui``, ``.scene`` and ``.atomic()``: a browser tab's
``ClientHandle`` in the app (each tab has its own design), or the ``ViserServer`` in tests.
Its parts: ``controls`` (widgets generated from the field declarations), ``worker`` (latest
wins), ``panels`` (text shared with the CLI), ``playback`` and ``files``.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadcore import Flight, InputError, Model, Scenario, prepare
from quadcore.controller import ControllerConfig
from quadcore.fields import specs
from quadcore.metrics import Limits
from quadcore.scenario import leaf_fields
from quadcore.sweep import Engine
from quadcore.tracks import TRACKS

from .. import sweeps, warmup
from ..analysis import analysis_dict
from ..outputs import OutputOptions
from ..runs import check_budget, fly
from . import files, panels
from . import poles as pole_patterns
from .air_tab import AirTab
from .controller_tab import ControllerTab
from .controls import Controls, NullableVector
from .explore_tab import ExploreTab
from .plan_tab import ExportPanel, PlanTab, timeline_html
from .playback import HIDDEN, Playback, ViewReport
from .scene import SceneDrawer
from .worker import LatestWins


@dataclass
class Timing:
    simulate_ms: float = 0.0
    send_ms: float = 0.0
    total_ms: float = 0.0  # from the value change to the scene sent


@dataclass(frozen=True)
class Job:
    scenario: Scenario
    show_other: bool
    started: float  # perf_counter at the change


@dataclass(frozen=True)
class Outcome:
    flight: Flight
    other: Flight | None
    analysis: dict[str, Any]
    simulate_s: float
    stand_in: str | None = None  # why the flight shown is the linear model's, not the design's (a first start)


DRAWN = OutputOptions(include=frozenset({"rotors"}))  # rotor speeds: the drones show saturation when it happens
STAND_IN_AFTER_S = 3.0  # s the nonlinear loop has been preparing before the linear flight is shown meanwhile (loading it from the cache takes ~1 s)
CUSTOM = "(your design)"  # the preset list's entry for a design that is not a shipped file
CHANGED = "(changed in the designer)"
ELLIPSOID_UI = (0.05, 3.0, 0.05)  # m: the safety ellipsoid's sliders
ELLIPSOID_START = (0.3, 0.3, 0.8)  # m: taller than wide, as swarm planners keep around a drone

LEAVES = leaf_fields()  # every scenario field by dotted path: declaration, default, track kinds
FIELD_DEFAULTS = {path: leaf.default for path, leaf in LEAVES.items()}
TRACK_PARAMS = [path.split(".", 1)[1] for path, leaf in LEAVES.items() if leaf.kinds]  # every kind's, in order


class Session:
    """The designer for one target (client tab or server)."""

    def __init__(self, target: Any, initial: dict[str, Any], preset: str | None = None, engine: Engine | None = None) -> None:
        self.target = target
        self._engine = engine  # where the Explore tab's sweeps run (None: the app's shared embedded engine)
        self.gui = target.gui
        # guards the drawn flight: the worker replaces it while playback and the time slider
        # (other threads) pose its drones; reentrant because drawing also poses
        self.lock = threading.RLock()
        self.flight: Flight | None = None
        self.other_flight: Flight | None = None  # the other model's flight, when shown
        self.scenario: Scenario | None = None
        self.timing = Timing()
        self.runs = 0  # completed re-simulations
        self.error: str | None = None
        self._closed = False
        sc = Scenario.from_dict(initial)
        self.controls = Controls(self.gui, sc.to_dict(), on_change=lambda _path: self.changed())
        self.drawer = SceneDrawer(target)
        self._build(sc)
        self.plan_tab.load(sc)
        self.plan_tab.set_duration(sc.duration)
        self.air_tab.load(sc)
        self.ellipsoid.load(sc.limits.safety_ellipsoid)
        with self.controls.suspended():
            self.preset.value = preset if preset in files.presets() else CUSTOM
        self._show_pole_source(sc)
        self.loaded = self._comparable(sc)
        self.drawer.size = self.drone_size.value
        self.worker: LatestWins[Job, Outcome] = LatestWins(self._simulate, self._show, self._failed, name="resim")
        self.playback = Playback(
            playing=lambda: bool(self.playing.value) and not self._closed,
            speed=lambda: float(self.play_speed.value),
            end=lambda: None if self.flight is None else float(self.flight.result.t[-1]),
            get_time=lambda: float(self.time.value),
            set_time=self._set_time,
            view=self.view,
        )
        self.changed()

    # --- controls ---------------------------------------------------------------------
    def control(self, path: str) -> Any:
        """The handle of the control for a scenario field (dotted path)."""
        return self.controls.handles[path]

    def _add(self, path: str, **kw: Any) -> Any:
        leaf = LEAVES[path]
        return self.controls.add(path, leaf.spec, leaf.default, **kw)

    def _build(self, sc: Scenario) -> None:
        g = self.gui
        self.status = g.add_markdown("**Starting…** the first flight is being computed.")
        g.add_markdown(panels.LEGEND)
        self.warnings = g.add_markdown("")
        tabs = g.add_tab_group()
        with tabs.add_tab("Formation"):
            self.n = self._add("n_drones")
            self.shape = self._add("formation.shape")
            for name in ("spacing", "lag", "height_step", "offset_mode"):
                self._add(f"formation.{name}")
            self._add("formation.offsets", visible=sc.formation.shape == "custom")
            self._add("start.kind")
        with tabs.add_tab("Track"):
            self.track = self._add("track.kind")
            own = set(specs(type(sc.track)))
            for name in TRACK_PARAMS:
                self._add(f"track.{name}", visible=name in own)
            self._add("duration")
        with tabs.add_tab("Poles"):
            self.pole_speed = g.add_slider("Pattern speed σ (rad/s)", min=0.3, max=30.0, step=0.1, initial_value=2.0,
                                           hint="magnitude of every pole")  # fmt: skip
            self.pole_angle = g.add_slider("Pattern spread (deg)", min=0.0, max=80.0, step=1.0, initial_value=0.0,
                                           hint="0: repeated real poles; more: a fan of complex pairs")  # fmt: skip
            self.use_pattern = g.add_button("Apply pattern to all chains")
            self.pole_source = g.add_markdown("")
            hint = specs(ControllerConfig)["poles"].doc
            self.pole_text = {
                name: g.add_text(_pole_label(name), initial_value=pole_patterns.format_poles(getattr(sc.poles, name)), hint=hint)
                for name in ("x", "y", "z", "yaw")
            }
            self._add("controller.cone_angle")
            self.analysis = g.add_markdown("")
        with tabs.add_tab("Controller"):
            self.ctl_tab = ControllerTab(g, self._add, self.pole_text, on_change=self.changed, set_pole_scale=self._set_pole_scale)
        with tabs.add_tab("Plan"):
            self.plan_tab = PlanTab(g, self.changed, lambda: float(self.time.value), self._valid_design, lambda d: self.set_design(d))
        with tabs.add_tab("Wind & sensing"):
            self.air_tab = AirTab(g, self.changed)
        with tabs.add_tab("Explore"):
            self.explore = ExploreTab(g, self._valid_design, lambda d: self.set_design(d), lambda: self._engine or sweeps.shared_engine())
        with tabs.add_tab("Model"):
            self._add("model")
            self._add("sample_rate")
            self.both = g.add_checkbox("Also show the other model's paths", initial_value=False)
            self.follow = g.add_checkbox("Camera follows the formation", initial_value=False,
                                         hint="during playback the view moves with the drones' centre")  # fmt: skip
            for name in ("safety_distance", "tilt_limit", "settle_tolerance"):
                self._add(f"limits.{name}")
            self.ellipsoid = NullableVector(g, "limits.safety_ellipsoid", specs(Limits)["safety_ellipsoid"], ("rx", "ry", "rz"),
                                            ELLIPSOID_UI, ELLIPSOID_START, self.changed)  # fmt: skip
            self._add("params.rotor_time_constant")
            self.drone_size = g.add_slider("Drone size × (display only)", min=1.0, max=10.0, step=0.5, initial_value=3.0)
        with tabs.add_tab("Results"):
            self.metrics = g.add_markdown("")
            self.plot = g.add_uplot(
                data=(np.zeros(2), np.zeros(2)),
                series=({"label": "t (s)"}, {"label": "leader", "stroke": "#d4a017", "width": 1}),
                title="Tracking error ‖r − p‖ (m)",
                scales={"x": {"time": False}},
                aspect=1.4,
            )
            self.wake_plot = g.add_uplot(
                data=(np.zeros(2), np.zeros(2)),
                series=({"label": "t (s)"}, {"label": "leader", "stroke": "#d4a017", "width": 1}),
                title="Wake speed at each drone (m/s): the downwash of the drones above it",
                scales={"x": {"time": False}},
                aspect=1.4,
                visible=False,
            )
            self.timing_md = g.add_markdown("")
        with tabs.add_tab("File"):
            self.preset = g.add_dropdown("Thesis preset", options=(CUSTOM, *files.presets()), initial_value=CUSTOM,
                                         hint="choosing one loads it")  # fmt: skip
            self.reset = g.add_button("Reset to preset")
            self.download = g.add_button("Download scenario JSON")
            self.download_csv = g.add_button("Download trajectories CSV")
            self.upload = g.add_upload_button("Upload scenario JSON", mime_type="application/json")
            self.export_panel = ExportPanel(g, self.target, self._valid_design, lambda: self.flight)
        with g.add_folder("Playback"):
            self.time = g.add_slider("Time (s)", min=0.0, max=float(sc.duration), step=0.05, initial_value=0.0)
            self.timeline = g.add_html(timeline_html(None, sc.duration))
            self.playing = g.add_checkbox("Play", initial_value=True)
            self.play_speed = g.add_slider("Speed ×", min=0.1, max=10.0, step=0.1, initial_value=1.0)
            # the tab reports the frames it draws (and when it is hidden) through a hidden control
            self.view = ViewReport()
            self.view_rate = g.add_number("Frames drawn per second", initial_value=0.0, visible=False)
            g.add_html(view_script(self.view_rate._impl.uuid))  # (viser 1.1 keeps a control's id in _impl.uuid)
            self.view_md = g.add_markdown("")

        for h in (self.both, *self.pole_text.values()):
            h.on_update(lambda _e: self.changed())
        self.shape.on_update(lambda _e: self._show_offsets())
        self.track.on_update(lambda _e: self._show_track_params())
        self.pole_speed.on_update(lambda _e: self.apply_pattern())
        self.pole_angle.on_update(lambda _e: self.apply_pattern())
        self.use_pattern.on_click(lambda _e: self.apply_pattern())
        self.time.on_update(lambda _e: self._show_time())
        self.view_rate.on_update(lambda _e: self._viewed(float(self.view_rate.value)))
        self.drone_size.on_update(lambda _e: self.drawer.set_size(self.drone_size.value))
        self.follow.on_update(lambda _e: setattr(self.drawer, "follow", bool(self.follow.value)))
        self.reset.on_click(lambda _e: self.load_preset(self.preset.value))
        self.preset.on_update(lambda _e: self.load_preset(self.preset.value) if not self.controls._suspended else None)
        self.download.on_click(lambda e: files.send(self.target, e, "scenario.json", self._scenario_bytes()))
        self.download_csv.on_click(lambda e: files.send(self.target, e, "flight.csv", self._csv_bytes()))
        self.upload.on_upload(lambda e: self.load_json(e.target.value.content))
        self.ctl_tab.tune.on_click(lambda _e: self.tune())

    def _show_offsets(self) -> None:
        self.control("formation.offsets").visible = self.shape.value == "custom"

    def _show_track_params(self) -> None:
        own = set(specs(TRACKS[self.track.value]))
        for name in TRACK_PARAMS:
            self.control(f"track.{name}").visible = name in own

    def apply_pattern(self) -> None:
        pats = pole_patterns.pattern(speed=self.pole_speed.value, spread_deg=self.pole_angle.value)
        if self.control("controller.integral").value:  # the integrator's pole: real, at the pattern's speed
            pats = {name: [*ps, complex(-self.pole_speed.value)] for name, ps in pats.items()}
        with self.controls.suspended():
            for name, h in self.pole_text.items():
                h.value = pole_patterns.format_poles(pats[name])
        self.changed()

    # --- design <-> GUI ------------------------------------------------------------
    def design_dict(self) -> dict[str, Any]:
        """The scenario the controls describe (may be invalid): the loaded design with every
        control's value at its path; the track keeps only its kind's parameters."""
        d = self.controls.read()
        kind = d["track"]["kind"]
        d["track"] = {k: v for k, v in d["track"].items() if k == "kind" or k in specs(TRACKS[kind])}
        d.setdefault("controller", {})["poles"] = {
            name: pole_patterns.parse_poles(h.value, f"controller.poles.{name}") for name, h in self.pole_text.items()
        }
        if d["formation"].get("shape") != "custom":
            d["formation"].pop("offsets", None)
        self.ctl_tab.read(d)
        self.plan_tab.read(d)
        self.air_tab.read(d)
        self.ellipsoid.read(d)
        return d

    def design(self) -> Scenario:
        """The scenario the controls describe (InputError if invalid); a design changed since it
        was loaded says so in its description."""
        sc = Scenario.from_dict(self.design_dict())
        if self._comparable(sc) == self.loaded or sc.description.endswith(CHANGED):
            return sc
        return sc.with_(description=f"{sc.description} {CHANGED}" if sc.description else CHANGED.strip("()"))

    def set_design(self, data: dict[str, Any], *, preset: str = CUSTOM) -> None:
        """Load a scenario into the controls (validated first: a bad file changes nothing)."""
        sc = Scenario.from_dict(data)
        design = sc.to_dict()
        with self.controls.suspended():
            self.controls.load(design, FIELD_DEFAULTS)
            for name, h in self.pole_text.items():
                h.value = pole_patterns.format_poles(getattr(sc.poles, name))
                h.label = _pole_label(name)
            self._show_offsets()
            self._show_track_params()
            self.preset.value = preset
            self._show_pole_source(sc)
            self.ctl_tab.load(sc)
            self.plan_tab.load(sc)
            self.air_tab.load(sc)
            self.ellipsoid.load(sc.limits.safety_ellipsoid)
        self.loaded = self._comparable(Scenario.from_dict(self.design_dict()))
        self.changed()

    @staticmethod
    def _comparable(sc: Scenario) -> str:
        """The design as it compares for "was it changed?" (the description aside)."""
        return json.dumps({k: v for k, v in sc.to_dict().items() if k != "description"}, sort_keys=True)

    def _show_pole_source(self, sc: Scenario) -> None:
        """Say whether the poles shown are a pattern of the two sliders or custom ones."""
        mags = [abs(p) for p in sc.poles.all()]
        speed = round(float(np.median(mags)), 1)
        pats = pole_patterns.pattern(speed=speed, spread_deg=self.pole_angle.value)
        same = all(np.allclose(sorted(getattr(sc.poles, k), key=lambda z: (z.real, z.imag)),
                               sorted(v, key=lambda z: (z.real, z.imag))) for k, v in pats.items())  # fmt: skip
        with self.controls.suspended():
            self.pole_speed.value = min(max(speed, self.pole_speed.min), self.pole_speed.max)
        lo, hi = min(p.real for p in sc.poles.all()), max(p.real for p in sc.poles.all())
        self.pole_source.content = (f"Poles: the pattern σ = {speed:g} rad/s." if same else
                                    f"Poles: custom (real parts {lo:g} … {hi:g} rad/s); the pattern sliders replace them when moved.")  # fmt: skip

    def _set_pole_scale(self, value: float) -> None:
        """Load a pole scale (the tune search's answer): the slider widens to show it."""
        h = self.control("controller.pole_scale")
        h.max = max(h.max, value)
        h.min = min(h.min, value)
        h.value = value

    def _valid_design(self) -> Scenario | None:
        try:
            return self.design()
        except InputError:
            return None

    def tune(self) -> threading.Thread | None:
        """Search the fastest safe pole speed of the design shown; its answer loads when found."""
        try:
            sc = self.design()
        except InputError:
            sc = None
        return self.ctl_tab.start_tune(sc)

    def load_preset(self, name: str) -> None:
        data = files.preset(name)
        if data is not None:
            self.set_design(data, preset=name)

    def load_json(self, content: bytes | str) -> None:
        try:
            raw = content.encode("utf-8") if isinstance(content, str) else content
            self.set_design(files.parse_upload(raw))
        except (InputError, json.JSONDecodeError, ValueError) as exc:
            self._show_error(f"The uploaded file was not loaded: {exc}")

    # --- re-simulation ----------------------------------------------------------------
    def changed(self) -> None:
        """A control moved: validate and hand the design to the worker (latest wins)."""
        t0 = time.perf_counter()
        try:
            sc = self.design()
            check_budget(sc)
        except InputError as exc:
            self._mark_poles(exc.field)
            self._show_error(f"{exc}. The last good flight stays on screen.")
            return
        self._mark_poles(None)
        self.worker.submit(Job(sc, bool(self.both.value), t0))

    def _mark_poles(self, field: str | None) -> None:
        """The pole box with unreadable or invalid poles says so in its label."""
        for name, h in self.pole_text.items():
            bad = field is not None and (field == f"controller.poles.{name}" or field.startswith(f"controller.poles.{name}["))
            label = _pole_label(name) + (" — INVALID" if bad else "")
            if h.label != label:
                h.label = label

    def _simulate(self, job: Job) -> Outcome:
        sc = job.scenario
        other_model = Model.LINEAR if sc.model is Model.NONLINEAR else Model.NONLINEAR
        waits = [w for w in (warmup.describe(sc.model), warmup.describe(other_model) if job.show_other else None) if w]
        if waits:  # a first start: say what the flight waits for (the loop compiled once for every option it has)
            words = prepare(sc).variant.words()
            with_what = f"This design's {words} are" if words else "Every option is"
            self.status.content = (f"**Computing the flight…** {' '.join(waits)} {with_what} switched inside that one loop: "
                                   "nothing more is compiled for them.")  # fmt: skip
        ts = time.perf_counter()
        def compiling() -> bool:  # the nonlinear loop compiles (a first start), not just loaded from the cache
            return warmup.preparing_for(Model.NONLINEAR) > STAND_IN_AFTER_S

        while (sc.model is Model.NONLINEAR and not warmup.ready(sc.model) and not (warmup.ready(Model.LINEAR) and compiling())
               and not self._closed):  # fmt: skip
            time.sleep(0.1)  # whichever is first: the nonlinear loop, or the linear one while the nonlinear compiles
        if sc.model is Model.NONLINEAR and not warmup.ready(sc.model) and warmup.ready(Model.LINEAR):
            # a first start: the linear flight at once, the nonlinear one as soon as its loop is compiled
            why = warmup.describe(sc.model)
            threading.Thread(target=self._when_compiled, daemon=True, name="designer-first-start").start()
            flight = fly(sc.with_(model=Model.LINEAR), DRAWN)
            return Outcome(flight, None, analysis_dict(sc), time.perf_counter() - ts, why)
        flight = fly(sc, DRAWN)
        other = None
        if job.show_other:
            other = fly(sc.with_(model=other_model))
        return Outcome(flight, other, analysis_dict(sc), time.perf_counter() - ts)

    def _when_compiled(self) -> None:
        """After the linear stand-in of a first start: fly the design again once its loop is ready."""
        if warmup.wait(Model.NONLINEAR) and not self._closed:
            self.changed()

    def _failed(self, job: Job, exc: BaseException) -> None:
        self._show_error(f"Simulation failed: {type(exc).__name__}: {exc}")

    def _show(self, job: Job, out: Outcome) -> None:
        tsend = time.perf_counter()
        with self.lock:
            self.flight, self.other_flight, self.scenario, self.error = out.flight, out.other, job.scenario, None
            with self.target.atomic():
                self.drawer.draw_flight(out.flight, out.other)
                self._update_panels(out.flight, out.analysis)
                if out.stand_in:  # said above the flight's own status: this is not yet the design's model
                    self.status.content = (f"**Linear model shown meanwhile** — the design flies the nonlinear model. {out.stand_in} "
                                           f"It replaces this flight when ready.\n\n{self.status.content}")  # fmt: skip
                self._show_time()
        t_end = time.perf_counter()
        self.timing = Timing(simulate_ms=1e3 * out.simulate_s, send_ms=1e3 * (t_end - tsend), total_ms=1e3 * (t_end - job.started))
        self.timing_md.content = (
            f"Last update: {self.timing.total_ms:.0f} ms from change to scene sent "
            f"(simulate {self.timing.simulate_ms:.0f} ms, draw/send {self.timing.send_ms:.0f} ms)."
        )
        self.runs += 1

    def _update_panels(self, flight: Flight, analysis: dict[str, Any]) -> None:
        r = flight.result
        self.status.content = panels.status_text(flight)
        self.warnings.content = panels.warnings_text(flight)
        self.metrics.content = panels.metrics_text(flight)
        self.analysis.content = panels.analysis_text(analysis)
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
        spread = flight.spread
        if spread is not None:  # the runs' 5-95 % band and median, on run 0's time axis
            pct = spread.error_percentiles[: len(r.t)]  # (the spread reaches the longest run's end: at least run 0's)
            for col, (lab, dash) in enumerate((("runs 5 %", [4, 4]), ("runs median", None), ("runs 95 %", [4, 4]))):
                data.append(pct[::stride, col])
                series.append({"label": lab, "stroke": "#444", "width": 2, **({"dash": dash} if dash else {})})
        self.air_tab.show(flight)
        self.plot.series = tuple(series)
        self.plot.data = tuple(np.ascontiguousarray(x, dtype=np.float64) for x in data)
        self._show_wakes(flight, stride)
        self.timeline.content = timeline_html(flight, flight.scenario.duration)
        self.plan_tab.set_duration(flight.scenario.duration)
        self.time.max = float(max(r.t[-1], 0.05))
        if self.time.value > self.time.max:
            self.time.value = 0.0

    def _show_wakes(self, flight: Flight, stride: int) -> None:
        """The Results tab's wake plot: each drone's wake speed (21 or fewer), else the mean and the
        strongest; hidden without downwash."""
        r = flight.result
        wake = r.wake_speeds
        self.wake_plot.visible = wake is not None
        if wake is None:
            return
        if r.n_drones <= 21:
            curves, labels = [wake[::stride, j] for j in range(r.n_drones)], ["leader"] + [f"#{j}" for j in range(1, r.n_drones)]
        else:
            curves, labels = [wake[::stride].mean(axis=1), wake[::stride].max(axis=1)], ["mean of all", "strongest"]
        self.wake_plot.series = ({"label": "t (s)"}, *({"label": lab, "stroke": "#d4a017" if lab == "leader" else
                                                        f"hsl({(37 * i) % 360},60%,45%)", "width": 1} for i, lab in enumerate(labels)))  # fmt: skip
        self.wake_plot.data = tuple(np.ascontiguousarray(x, dtype=np.float64) for x in [r.t[::stride], *curves])

    def _show_error(self, text: str) -> None:
        self.error = text
        self.status.content = panels.error_text(text)

    # --- playback ------------------------------------------------------------------
    def _viewed(self, fps: float) -> None:
        """The tab's report: playback paces itself by it (nothing while the tab is hidden)."""
        self.view.report(fps)
        text = ("Playback paused while this tab is hidden." if fps == HIDDEN else
                f"<small>Playback at the display's pace: {fps:.1f} frames/s drawn, a pose each at most.</small>")  # fmt: skip
        if self.view_md.content != text:
            self.view_md.content = text

    def _set_time(self, t: float) -> None:
        self.time.value = t

    def _show_time(self) -> None:
        with self.lock:
            if self.flight is not None:
                self.drawer.show_time(self.flight, self.time.value)

    # --- files ---------------------------------------------------------------------
    def _scenario_bytes(self) -> bytes:
        return files.scenario_bytes(self.scenario or self.design())

    def _csv_bytes(self) -> bytes:
        return b"" if self.flight is None else files.flight_bytes(self.flight, "csv")

    def close(self) -> None:
        self._closed = True
        self.worker.close(timeout=5.0)
        self.playback.stop(timeout=1.0)


def view_script(uuid: str) -> str:
    """HTML whose image runs a script in the tab (viser draws the HTML as it is; the empty image
    fails to load, and its error handler is the script): every 2 s, and
    when the tab is hidden or shown, it sends the frames the page drew per second (−1 while
    hidden) as the value of the hidden control ``uuid``, through viser's own websocket."""
    js = ("(function(){var U='" + uuid + "';if(window.__fdView===U)return;window.__fdView=U;"
          "var n=0,last=performance.now();function tick(){n++;requestAnimationFrame(tick);}requestAnimationFrame(tick);"
          "function report(){var m=window.__viserMutable,now=performance.now();"
          "var v=document.hidden?-1:Math.round(10000*n/Math.max(1,now-last))/10;n=0;last=now;"
          "if(m&&m.sendMessage)m.sendMessage({type:'GuiUpdateMessage',uuid:U,updates:{value:v}});}"
          "setInterval(report,2000);document.addEventListener('visibilitychange',report);})();")  # fmt: skip
    return f'<img alt="" src="data:," style="display:none" onerror="{js}">'


def _pole_label(chain: str) -> str:
    return f"{chain} poles (rad/s)"


__all__ = ["Session"]
