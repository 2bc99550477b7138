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
import urllib.parse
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
from ..summary import Problem
from . import files, panels
from . import poles as pole_patterns
from .air_tab import AirTab
from .controller_tab import ControllerTab
from .controls import Controls, NullableVector
from .explore_tab import ExploreTab
from .plan_tab import ExportPanel, PlanTab, timeline_html
from .playback import HIDDEN, Playback, ViewReport
from .scene import SceneDrawer
from .store import DesignStore
from .verdict import VerdictPanel
from .worker import LatestWins


@dataclass
class Timing:
    simulate_ms: float = 0.0
    send_ms: float = 0.0
    total_ms: float = 0.0  # from the value change to the scene sent


def design_text(sc: Scenario) -> str:
    """A design as one canonical text (two designs are the same when their texts are)."""
    return json.dumps(sc.to_dict(), sort_keys=True)


@dataclass(frozen=True)
class Job:
    scenario: Scenario
    show_other: bool
    started: float  # perf_counter at the change
    save: bool = False  # keep the design as the browser's design in progress once flown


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
MAX_HISTORY = 100  # design edits kept for undo
COALESCE_S = 1.0  # s: moves of one control this close together are one edit (a slider's drag)
NO_DRONE = "(none)"
LOG_FLOOR = 1e-5  # m: the error plot's floor on a log scale
TAB_STYLE = '<style>[role="tab"]{padding-left:3px !important;padding-right:3px !important}</style>'  # (viser draws HTML as it is)

LEAVES = leaf_fields()  # every scenario field by dotted path: declaration, default, track kinds
FIELD_DEFAULTS = {path: leaf.default for path, leaf in LEAVES.items()}
TRACK_PARAMS = [path.split(".", 1)[1] for path, leaf in LEAVES.items() if leaf.kinds]  # every kind's, in order


class Session:
    """The designer for one target (client tab or server)."""

    def __init__(self, target: Any, initial: dict[str, Any], preset: str | None = None, engine: Engine | None = None,
                 store: DesignStore | None = None) -> None:  # fmt: skip
        self.target = target
        self.store = store  # where designs in progress and shared designs are kept (None: nowhere)
        self.browser: str | None = None  # the page's browser id, once it has said it (client_info)
        self.tab = ""  # the page's tab id
        self.page_url = ""  # the page's address, as the browser sees it (for shared links)
        self.pinned: Flight | None = None  # the design pinned as the reference, as flown
        self.history: list[str] = []  # the designs edited, as JSON, oldest first (undo / redo)
        self.history_at = -1
        self._restoring = False  # undo, redo or a restore is loading a design: not an edit
        self._last_edit: tuple[str | None, float] = (None, 0.0)
        self.focused: tuple[int, ...] = ()  # the drones of the problem row chosen last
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
        self.controls = Controls(self.gui, sc.to_dict(), on_change=lambda path: self.changed(path))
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
        camera = getattr(target, "camera", None)  # a browser tab's: drones keep a readable size at any zoom
        if camera is not None:
            camera.on_update(lambda cam: self.drawer.camera_moved(cam.position, cam.fov))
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
        self.badge = g.add_html(panels.badge_html("busy", "Computing the first flight…"))  # the verdict, always in sight
        self.notice = g.add_markdown("", visible=False)  # a design opened again, or from a link
        self.verdict = VerdictPanel(g, self.focus)
        self.warnings = self.verdict.text
        self.design_buttons = g.add_button_group("Design", ("Undo", "Redo", "Pin", "Unpin"),
                                                 hint="undo or redo an edit; pin the design shown as the reference the next "
                                                      "ones are compared with")  # fmt: skip
        with g.add_folder("Colours", expand_by_default=False):
            g.add_markdown(panels.LEGEND)
        # one tab per task, in the order a design is made; narrower tab padding keeps the row on one line
        g.add_html(TAB_STYLE)
        tabs = g.add_tab_group()
        with tabs.add_tab("Formation"):  # the formation and its track
            self.n = self._add("n_drones")
            self.shape = self._add("formation.shape")
            for name in ("spacing", "lag", "height_step", "offset_mode"):
                self._add(f"formation.{name}")
            self._add("formation.offsets", visible=sc.formation.shape == "custom")
            self._add("start.kind")
            g.add_markdown("**Track** (the leader's)")
            self.track = self._add("track.kind")
            own = set(specs(type(sc.track)))
            for name in TRACK_PARAMS:
                self._add(f"track.{name}", visible=name in own)
            self._add("duration")
        with tabs.add_tab("Control"):  # the poles, the controller and the model flown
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
            with g.add_folder("Controller design"):
                self.ctl_tab = ControllerTab(g, self._add, self.pole_text, on_change=self.changed, set_pole_scale=self._set_pole_scale)
            with g.add_folder("Model flown"):
                self._add("model")
                self._add("sample_rate")
                self._add("params.rotor_time_constant")
                self.both = g.add_checkbox("Also show the other model's paths", initial_value=False)
            with g.add_folder("Analysis (the hover linearisation)"):
                self.analysis = g.add_markdown("")
        with tabs.add_tab("Air & sensing"):
            self.air_tab = AirTab(g, self.changed)
        with tabs.add_tab("Plan"):
            self.plan_tab = PlanTab(g, self.changed, lambda: float(self.time.value), self._valid_design, lambda d: self.set_design(d))
        with tabs.add_tab("Explore"):
            self.explore = ExploreTab(g, self._valid_design, lambda d: self.set_design(d), lambda: self._engine or sweeps.shared_engine())
        with tabs.add_tab("Results"):
            self.drone = g.add_dropdown("Drone", options=(NO_DRONE,), initial_value=NO_DRONE, hint="its own tracking error, tilt and rotors; "
                                        "its number is shown beside it")  # fmt: skip
            self.drone_md = g.add_markdown("")
            self.metrics = g.add_markdown("")
            self.plot = g.add_uplot(
                data=(np.zeros(2), np.zeros(2)),
                series=({"label": "t (s)"}, {"label": "leader", "stroke": "#d4a017", "width": 1}),
                title="Tracking error ‖r − p‖ (m)",
                scales={"x": {"time": False}},
                aspect=1.4,
            )
            self.error_unit = panels.LENGTH_UNITS[0]  # the plot's (name, factor from metres): ``panels.length_unit``
            self.wake_plot = g.add_uplot(
                data=(np.zeros(2), np.zeros(2)),
                series=({"label": "t (s)"}, {"label": "leader", "stroke": "#d4a017", "width": 1}),
                title="Wake speed at each drone (m/s): the downwash of the drones above it",
                scales={"x": {"time": False}},
                aspect=1.4,
                visible=False,
            )
            self.plot_log = g.add_checkbox("Error plot on a log scale", initial_value=False,
                                           hint="the start's transient (metres) and the steady error (millimetres) both readable")  # fmt: skip
            self.plot_big = g.add_checkbox("Enlarge the plots", initial_value=False)
            with g.add_folder("Limits (what the verdict judges by)"):
                for name in ("safety_distance", "tilt_limit", "settle_tolerance"):
                    self._add(f"limits.{name}")
                self.ellipsoid = NullableVector(g, "limits.safety_ellipsoid", specs(Limits)["safety_ellipsoid"], ("rx", "ry", "rz"),
                                                ELLIPSOID_UI, ELLIPSOID_START, self.changed)  # fmt: skip
            with g.add_folder("View"):
                self.follow = g.add_checkbox("Camera follows the formation", initial_value=False,
                                             hint="during playback the view moves with the drones' centre")  # fmt: skip
                self.drone_size = g.add_slider("Drone size × (display only)", min=1.0, max=10.0, step=0.5, initial_value=3.0)
                self.path_detail = g.add_slider("Path detail (share of the lines drawn)", min=0.05, max=1.0, step=0.05, initial_value=1.0,
                                                hint="fewer segments per path: a lighter scene for big formations")  # fmt: skip
                self.show_lines = {kind: g.add_checkbox(label, initial_value=True) for kind, label in (
                    ("references", "Show the planned paths"), ("paths", "Show the flown paths"), ("pinned", "Show the pinned design's paths"))}
            self.timing_md = g.add_markdown("")
        with tabs.add_tab("Files"):
            self.preset = g.add_dropdown("Thesis preset", options=(CUSTOM, *files.presets()), initial_value=CUSTOM,
                                         hint="choosing one loads it")  # fmt: skip
            self.reset = g.add_button("Reset to preset")
            self.download = g.add_button("Download scenario JSON")
            self.download_csv = g.add_button("Download trajectories CSV")
            self.upload = g.add_upload_button("Upload scenario JSON", mime_type="application/json")
            self.share = g.add_button("Share this design as a link", disabled=self.store is None)
            self.share_md = g.add_markdown("")
            with g.add_folder("Export for a real fleet"):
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
            # and acknowledges each pose it applied (``ViewReport.ready``): the token back in a hidden control
            self.pose_ack = g.add_number("Pose taken in", initial_value=0.0, visible=False)
            self.pose_ask = g.add_html("")
            # the page says which browser and tab it is (outside the tabs: a tab's HTML is drawn only when shown)
            self.client_info = g.add_text("Page", initial_value="", visible=False)
            g.add_html(client_script(self.client_info._impl.uuid))
            self.view_md = g.add_markdown("")

        for h in (self.both, *self.pole_text.values()):
            h.on_update(lambda _e: self.changed())
        self.shape.on_update(lambda _e: self._show_offsets())
        self.track.on_update(lambda _e: self._show_track_params())
        # (the sliders also move when a design is loaded, to show its poles: that must not apply the pattern)
        self.pole_speed.on_update(lambda _e: None if self.controls.is_suspended else self.apply_pattern())
        self.pole_angle.on_update(lambda _e: None if self.controls.is_suspended else self.apply_pattern())
        self.use_pattern.on_click(lambda _e: self.apply_pattern())
        self.time.on_update(lambda _e: self._show_time())
        self.view_rate.on_update(lambda _e: self._viewed(float(self.view_rate.value)))
        self.pose_ack.on_update(lambda _e: self.view.acked(float(self.pose_ack.value)))
        self.drone_size.on_update(lambda _e: self.drawer.set_size(self.drone_size.value))
        self.follow.on_update(lambda _e: setattr(self.drawer, "follow", bool(self.follow.value)))
        self.reset.on_click(lambda _e: self.load_preset(self.preset.value))
        self.preset.on_update(lambda _e: self.load_preset(self.preset.value) if not self.controls.is_suspended else None)
        self.download.on_click(lambda e: files.send(self.target, e, "scenario.json", self._scenario_bytes()))
        self.download_csv.on_click(lambda e: files.send(self.target, e, "flight.csv", self._csv_bytes()))
        self.upload.on_upload(lambda e: self.load_json(e.target.value.content))
        self.ctl_tab.tune.on_click(lambda _e: self.tune())
        self.design_buttons.on_click(lambda e: {"Undo": self.undo, "Redo": self.redo, "Pin": self.pin, "Unpin": self.unpin}[e.target.value]())
        for kind, h in self.show_lines.items():
            h.on_update(lambda _e, kind=kind, h=h: self.drawer.show_kind(kind, bool(h.value)))
        self.drone.on_update(lambda _e: self._show_drone())
        self.plot_log.on_update(lambda _e: self._replot())
        self.path_detail.on_update(lambda _e: self._redraw_paths())
        self.plot_big.on_update(lambda _e: self._replot())
        self.share.on_click(lambda _e: self.share_link())
        self.client_info.on_update(lambda _e: self.page_said(self.client_info.value))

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
        """A design loaded: the pattern slider shows its poles' speed (the median magnitude), and the
        text says whether they are that pattern or custom ones."""
        speed = round(float(np.median([abs(p) for p in sc.poles.all()])), 1)
        with self.controls.suspended():
            self.pole_speed.value = min(max(speed, self.pole_speed.min), self.pole_speed.max)
        self._pole_source_text(sc)

    def _pole_source_text(self, sc: Scenario) -> None:
        """Whether the poles flown are a pattern of the two sliders or custom ones, and their span."""
        speed = round(float(np.median([abs(p) for p in sc.poles.all()])), 1)
        pats = pole_patterns.pattern(speed=speed, spread_deg=self.pole_angle.value)
        if sc.controller.integral:  # the pattern's integrator pole, as apply_pattern adds it
            pats = {name: [*ps, complex(-speed)] for name, ps in pats.items()}
        key = lambda z: (z.real, z.imag)  # noqa: E731
        same = all(len(getattr(sc.poles, k)) == len(v) and np.allclose(sorted(getattr(sc.poles, k), key=key), sorted(v, key=key))
                   for k, v in pats.items())  # fmt: skip
        lo, hi = min(p.real for p in sc.poles.all()), max(p.real for p in sc.poles.all())
        text = (f"Poles: the pattern σ = {speed:g} rad/s." if same else
                f"Poles: custom (real parts {lo:g} … {hi:g} rad/s); the pattern sliders replace them when moved.")  # fmt: skip
        if self.pole_source.content != text:
            self.pole_source.content = text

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
            self._show_error(f"The uploaded file was not loaded: {exc}", stale=False)

    # --- re-simulation ----------------------------------------------------------------
    def changed(self, path: str | None = None) -> None:
        """A control moved (``path``: which field, when one control says): validate, remember the
        edit for undo, and hand the design to the worker (latest wins). Ignored while a design is
        being loaded into the controls (a control's callback then is not the user's edit, and reading
        half-loaded controls would mix two designs); the load flies it once done."""
        if self.controls.is_suspended:
            return
        t0 = time.perf_counter()
        try:
            sc = self.design()
            check_budget(sc)
        except InputError as exc:
            self._mark_poles(exc.field)
            self._show_error(f"{exc}. The last good flight stays on screen.")
            return
        self._mark_poles(None)
        if not self._restoring:
            self._remember(sc, path, t0)
        self.worker.submit(Job(sc, bool(self.both.value), t0, save=self.browser is not None))

    # --- undo, redo, pin ---------------------------------------------------------------
    def _remember(self, sc: Scenario, path: str | None, now: float) -> None:
        """The design edited joins the history (moves of one control within COALESCE_S are one edit)."""
        text = design_text(sc)
        if self.history and self.history[self.history_at] == text:
            return
        last_path, last_t = self._last_edit
        self._last_edit = (path, now)
        del self.history[self.history_at + 1 :]  # an edit after an undo drops the redo steps
        if path is not None and path == last_path and now - last_t < COALESCE_S and len(self.history) > 1:
            self.history[-1] = text
        else:
            self.history.append(text)
            del self.history[: max(0, len(self.history) - MAX_HISTORY)]
        self.history_at = len(self.history) - 1

    def _restore(self, text: str) -> None:
        self._restoring = True
        try:
            self.set_design(json.loads(text))
        finally:
            self._restoring = False
        self._last_edit = (None, 0.0)

    def undo(self) -> bool:
        """Load the design before the last edit; False when there is none."""
        if self.history_at <= 0:
            return False
        self.history_at -= 1
        self._restore(self.history[self.history_at])
        return True

    def redo(self) -> bool:
        """Load the design the last undo left; False when there is none."""
        if self.history_at >= len(self.history) - 1:
            return False
        self.history_at += 1
        self._restore(self.history[self.history_at])
        return True

    def pin(self) -> None:
        """Keep the flight shown as the reference: its paths stay drawn as ghosts, the verdict shows
        every metric's difference from it."""
        with self.lock:
            self.pinned = self.flight
            self._show_comparison()

    def unpin(self) -> None:
        with self.lock:
            self.pinned = None
            self._show_comparison()

    def _show_comparison(self) -> None:
        self.drawer.draw_pinned(self.pinned)
        if self.flight is not None:
            self.verdict.show(self.flight, self.pinned)

    # --- problems, drones ----------------------------------------------------------------
    def focus(self, p: Problem) -> None:
        """A problem row chosen: playback stops at its time, the camera frames its drones, their
        numbers are shown and the first is the selected drone."""
        with self.lock:
            f = self.flight
            if f is None:
                return
            r = f.result
            self.playing.value = False
            t = float(r.t[-1]) if p.time is None else min(float(p.time), float(r.t[-1]))
            self.time.value = t
            k = int(np.clip(round(t * r.sample_rate), 0, len(r.t) - 1))
            drones = [d for d in p.focus if d < r.n_drones] or list(range(r.n_drones))
            self.drawer.frame(r.positions[k, drones])
            self.focused = tuple(drones)
            name = f"#{drones[0]}"
            if name in self.drone.options and self.drone.value != name:
                self.drone.value = name  # (its callback shows the drone and the labels)
            else:
                self._show_drone()

    def _label_drones(self) -> None:
        """Numbers beside the drones in a problem (each problem's focus) and the selected one."""
        f = self.flight
        if f is None:
            return
        r = f.result
        drones = set(getattr(self, "focused", ()))
        for p in self.verdict.problems:
            drones.update(p.focus)
        if self.drone.value != NO_DRONE:
            drones.add(int(self.drone.value[1:]))
        k = int(np.clip(round(float(self.time.value) * r.sample_rate), 0, len(r.t) - 1))
        self.drawer.set_labels(tuple(sorted(drones)), r.positions[k])

    def _show_drone(self) -> None:
        """The selected drone's own tracking error, tilt and rotor speeds."""
        with self.lock:
            f = self.flight
            if f is None:
                return
            self.drone_md.content = "" if self.drone.value == NO_DRONE else panels.drone_text(f, int(self.drone.value[1:]))
            self._label_drones()

    # --- designs kept and shared ---------------------------------------------------------
    def page_said(self, value: str) -> None:
        """The page's own report (``client_script``): its browser and tab ids, its address and query.
        A shared link (``?design=<id>``) opens that design; otherwise this tab's design in progress
        (a reload), else the browser's latest (a new tab), if the store keeps one."""
        try:
            info = json.loads(value)
        except ValueError:
            return
        if not isinstance(info, dict) or not isinstance(info.get("browser"), str):
            return
        self.page_url = str(info.get("page", ""))[:2000]
        if self.store is None:
            return
        self.browser = info["browser"][:64]
        self.tab = str(info.get("tab", ""))[:64]
        query = urllib.parse.parse_qs(str(info.get("search", "")).lstrip("?"))
        shared = query.get("design", [""])[0]
        data = self.store.shared(shared) if shared else None
        said = f"Opened the shared design {shared}." if data is not None else ""
        if shared and data is None:
            said = f"No shared design {shared!r} is kept on this server."
        if data is None:
            data = self.store.load(self.tab) or self.store.load(self.browser)
            said = said or ("Your design in progress was opened again (kept on the server)." if data is not None else "")
        if data is not None:
            try:
                self.set_design(data)
            except InputError as exc:
                said = f"The kept design was not loaded: {exc}"
        else:
            self._keep_shown()  # the design shown is kept from now on
        self.notice.content, self.notice.visible = (f"<small>{said}</small>", True) if said else ("", False)

    def _keep(self, design: dict[str, Any]) -> None:
        assert self.store is not None and self.browser is not None
        self.store.save(self.browser, design)  # the browser's latest (a new tab opens it)
        self.store.save(self.tab, design)  # this tab's (a reload opens it)

    def _keep_shown(self) -> None:
        """Keep the design on screen as the page's design in progress. It is flown again (and kept
        once flown) only when the controls hold another design than the flight shown, or none is
        shown yet: a new tab flew its design twice, sending the page its whole scene again."""
        with self.lock:
            shown = self.scenario
        sc = self._valid_design()
        if shown is not None and sc is not None and design_text(sc) == design_text(shown):
            self._keep(sc.to_dict())
        else:
            self.changed()

    def share_link(self) -> str | None:
        """Keep the design shown for a link and show the link; returns its id (None: no store)."""
        if self.store is None:
            return None
        sc = self.scenario or self._valid_design()
        if sc is None:
            return None
        key = self.store.share(sc.to_dict())
        url = f"{self.page_url or ''}?design={key}"
        self.share_md.content = f"Link to this design: [{url}]({url}) (it opens the design in any browser that reaches this server)"
        return key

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
        if job.save and self.store is not None and self.browser is not None:
            self._keep(job.scenario.to_dict())
        with self.lock:
            self.flight, self.other_flight, self.scenario, self.error = out.flight, out.other, job.scenario, None
            with self.target.atomic():
                self.drawer.draw_flight(out.flight, out.other)
                self._update_panels(out.flight, out.analysis)
                if out.stand_in:  # said above the flight's own status: this is not yet the design's model
                    self.status.content = (f"**Linear model shown meanwhile** — the design flies the nonlinear model. {out.stand_in} "
                                           f"It replaces this flight when ready.\n\n{self.status.content}")  # fmt: skip
                    self.badge.content = panels.badge_html("busy", "Linear model shown meanwhile: the nonlinear flight is computing")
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
        self.badge.content = panels.flight_badge(flight, self.runs + 1)  # (runs counts the flight once it is shown)
        self.verdict.show(flight, self.pinned)
        self._pole_source_text(flight.scenario)  # (of the poles flown: a pattern applied since the load says so)
        self.export_panel.flown(flight)
        self.explore.show_track(flight.scenario.track.kind)
        options = (NO_DRONE, *(f"#{j}" for j in range(r.n_drones)))
        if tuple(self.drone.options) != options:
            keep = self.drone.value if self.drone.value in options else NO_DRONE
            self.drone.options = options
            self.drone.value = keep
        self.focused = ()
        self._show_drone()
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
        bands: tuple[dict[str, Any], ...] = ()
        if spread is not None:  # the runs' 5-95 % band (filled) and median, on run 0's time axis
            pct = spread.error_percentiles[: len(r.t)]  # (the spread reaches the longest run's end: at least run 0's)
            first = len(series)
            for col, (lab, width) in enumerate((("runs 5 %", 1), ("runs median", 2), ("runs 95 %", 1))):
                data.append(pct[::stride, col])
                series.append({"label": lab, "stroke": "#444", "width": width})
            bands = ({"series": [first + 2, first], "fill": "rgba(60, 60, 60, 0.18)"},)
        self.air_tab.show(flight)
        self._plot_errors(series, data, bands)
        self._show_wakes(flight, stride)
        self.timeline.content = timeline_html(flight, flight.scenario.duration)
        self.plan_tab.set_duration(flight.scenario.duration)
        self.time.max = float(max(r.t[-1], 0.05))
        if self.time.value > self.time.max:
            self.time.value = 0.0

    def _plot_errors(self, series: list[dict[str, Any]], data: list[np.ndarray], bands: tuple[dict[str, Any], ...]) -> None:
        """The tracking-error plot in a unit its ticks can show (``panels.length_unit``), on a log scale
        when asked (errors floored at 1e-5 m there: log 0 is not drawn)."""
        log = bool(self.plot_log.value)
        finite = [y[np.isfinite(y)] for y in data[1:]]
        lo = min((float(y.min()) for y in finite if y.size), default=0.0)
        hi = max((float(y.max()) for y in finite if y.size), default=0.0)
        self.error_unit = panels.length_unit(lo, hi, log)
        name, factor = self.error_unit
        self.plot.title = f"Tracking error ‖r − p‖ ({name})"
        self.plot.scales = {"x": {"time": False}, "y": {"distr": 3} if log else {"auto": True}}
        ys = [(np.maximum(y, LOG_FLOOR) if log else y) * factor for y in data[1:]]
        self.plot.series = tuple(series)
        self.plot.bands = bands
        self.plot.data = tuple(np.ascontiguousarray(x, dtype=np.float64) for x in [data[0], *ys])
        self.plot.aspect = self.wake_plot.aspect = 0.8 if self.plot_big.value else 1.4

    def _redraw_paths(self) -> None:
        with self.lock:
            self.drawer.detail = float(self.path_detail.value)
            self.drawer.reference_key = None  # the planned paths too
            if self.flight is not None:
                self.drawer.draw_flight(self.flight, self.other_flight)
                self._show_time()

    def _replot(self) -> None:
        with self.lock:
            if self.flight is not None:
                self._update_panels(self.flight, analysis_dict(self.flight.scenario))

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

    def _show_error(self, text: str, stale: bool = True) -> None:
        """A refusal (or a failure) replaces the verdict: the rows below it were the last good flight's
        (``stale``: not when the design shown is still the one flown, as after a file not loaded)."""
        self.error = text
        self.status.content = panels.error_text(text)
        self.badge.content = panels.badge_html("refused", "NOT SIMULATED: see the panel" if stale else
                                               "NOT LOADED: see the panel (the design shown is unchanged)")  # fmt: skip
        if stale:
            self.verdict.hide()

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
                # (after the poses, and after the scene where a new flight is shown: the tab applies them in order)
                self.pose_ask.content = ack_script(self.pose_ack._impl.uuid, self.view.expect())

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


def ack_script(uuid: str, token: int) -> str:
    """HTML whose image runs a script in the tab (as :func:`view_script`) once the tab has applied
    everything sent before it: it sends ``token`` as the value of the hidden number control ``uuid``."""
    js = (f"(function(){{var m=window.__viserMutable;if(m&&m.sendMessage)m.sendMessage({{type:'GuiUpdateMessage',"
          f"uuid:'{uuid}',updates:{{value:{int(token)}}}}});}})();")  # fmt: skip
    return f'<img alt="" src="data:,{int(token)}" style="display:none" onerror="{js}">'


def client_script(uuid: str) -> str:
    """HTML whose image runs a script in the tab (as :func:`view_script`): it sends, once, the page's
    browser id (random, kept in localStorage: every tab of the browser), its tab id (kept in
    sessionStorage: this tab, across reloads), its address and its query string as JSON, the
    value of the hidden text control ``uuid``."""
    js = ("(function(){var U='" + uuid + "';if(window.__fdInfo===U)return;window.__fdInfo=U;"
          "var k='formation-designer-browser',id=null;try{id=localStorage.getItem(k);}catch(e){}"
          "if(!id||!/^[0-9a-f]{32}$/.test(id)){var a=new Uint8Array(16);crypto.getRandomValues(a);"
          "id=Array.prototype.map.call(a,function(b){return ('0'+b.toString(16)).slice(-2);}).join('');"
          "try{localStorage.setItem(k,id);}catch(e){}}"
          "var t=null;try{t=sessionStorage.getItem(k);}catch(e){}"
          "if(!t||!/^[0-9a-f]{32}$/.test(t)){var b=new Uint8Array(16);crypto.getRandomValues(b);"
          "t=Array.prototype.map.call(b,function(x){return ('0'+x.toString(16)).slice(-2);}).join('');"
          "try{sessionStorage.setItem(k,t);}catch(e){}}"
          "var v=JSON.stringify({browser:id,tab:t,search:location.search,page:location.origin+location.pathname});"
          "function send(){var m=window.__viserMutable;if(m&&m.sendMessage){m.sendMessage({type:'GuiUpdateMessage',uuid:U,"
          "updates:{value:v}});}else{setTimeout(send,200);}}send();})();")  # fmt: skip
    return f'<img alt="" src="data:," style="display:none" onerror="{js}">'


def _pole_label(chain: str) -> str:
    return f"{chain} poles (rad/s)"


__all__ = ["Session"]
