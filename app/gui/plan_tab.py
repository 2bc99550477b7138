"""The designer's plan: formation changes in flight, take-off and landing, the timeline under the
playback slider, the search for the shortest safe change, and the export for a real fleet.

The tab holds the changes in their JSON form; ``read`` writes them (and the take-off and
landing) into a design dict, ``load`` shows a scenario's. Adding a change puts it at the
playback time; the timeline draws every take-off, change and landing as a bar on the flight's
time axis, green where the flown paths kept the safety distance, red where two drones came
closer (the pair and time in its tooltip and in the line under it).
"""

from __future__ import annotations

import html
import threading
from collections.abc import Callable
from typing import Any

from quadcore import Flight, InputError, Scenario
from quadcore.errors import UnsafeExport
from quadcore.export import ENCODINGS, FORMATS, ExportOptions, export
from quadcore.fields import CHOICE, Spec, defaults, specs
from quadcore.formations import SHAPES, Formation
from quadcore.plan import FormationChange, Landing, Takeoff
from quadcore.tune import ChangeTrial, shortest_safe_change

from .. import summary
from . import files
from .worker import one_at_a_time

SEARCH_SECONDS = 5.0
SHAPE_CHOICES = tuple(s for s in SHAPES if s != "custom")  # (a custom formation needs its rows: load a file)
NONE = "(no changes)"
COLOURS = {"safe": "#2e7d32", "unsafe": "#c62828", "unflown": "#9e9e9e"}
PROBLEM = "#b00020"  # a problem's mark on the timeline


TAKEOFF_HINT = specs(Scenario)["takeoff"].doc + "."
LANDING_HINT = specs(Scenario)["landing"].doc + "."


def _control(gui: Any, cls: Any, name: str, label: str) -> Any:
    """A control for field ``name`` of ``cls`` read from its declaration (designer range, default
    and hint), under the tab's own label."""
    spec: Spec = specs(cls)[name]
    default = defaults(cls)[name]
    if spec.kind == CHOICE:
        return gui.add_dropdown(label, options=spec.choices, initial_value=default, hint=spec.describe_text())
    assert spec.ui is not None
    lo, hi, step = spec.ui
    return gui.add_slider(label, min=lo, max=hi, step=step, initial_value=default, hint=spec.describe_text())


def timeline_html(flight: Flight | None, duration: float) -> str:
    """The flight's time axis with a bar per take-off, change and landing (coloured by safety) and
    a red mark at each problem's time (``summary.problems``: the verdict's rows)."""
    checks = flight.metrics.transitions if flight is not None else ()
    end = max(duration, 1e-9)
    diverged = None if flight is None else flight.result.diverged_at
    bars, notes = [], []
    for tc in checks:
        state = "unflown" if not tc.flown else ("safe" if tc.safe else "unsafe")
        if not tc.flown:
            said = f"not flown to its end: the flight diverged at t = {diverged:.2f} s" if diverged is not None else "not flown"
        elif tc.pair is None:
            said = "one drone"
        elif tc.safe:
            said = f"closest {tc.min_separation:.2f} m"
        else:
            said = f"#{tc.pair[0]} and #{tc.pair[1]} {tc.min_separation:.3f} m apart at t = {tc.time:.2f} s"
        title = html.escape(f"{tc.name}, {tc.start:g}–{tc.end:g} s: {said}")
        left, width = 100 * tc.start / end, max(0.8, 100 * (tc.end - tc.start) / end)
        bars.append(f'<div class="fd-window" data-kind="{tc.kind}" data-index="{tc.index}" data-safe="{str(tc.safe).lower()}" '
                    f'title="{title}" style="position:absolute;left:{left:.2f}%;width:{width:.2f}%;top:0;bottom:0;'
                    f'background:{COLOURS[state]};border-radius:2px"></div>')  # fmt: skip
        mark = "–" if not tc.flown else ("✓" if tc.safe else "✗")
        notes.append(f'<span style="color:{COLOURS[state]}">{mark} {html.escape(tc.name)} {tc.start:g}–{tc.end:g} s: {html.escape(said)}</span>')
    marks = []
    for p in summary.problems(flight) if flight is not None else []:
        if p.time is None:
            continue
        marks.append(f'<div class="fd-problem" data-code="{p.code}" data-time="{p.time:.3f}" title="{html.escape(p.row())}" '
                     f'style="position:absolute;left:calc({100 * min(p.time, end) / end:.2f}% - 1px);width:3px;top:-3px;bottom:-3px;'
                     f'background:{PROBLEM}"></div>')  # fmt: skip
    ticks = "".join(f'<span style="position:absolute;left:{100 * t / end:.2f}%;transform:translateX({_shift(t / end)}%);'
                    f'font-size:9px;color:#666">{t:g}</span>' for t in _ticks(end))  # fmt: skip
    empty = "" if bars else '<div style="font-size:11px;color:#666">No take-off, formation change or landing: one formation throughout.</div>'
    return ('<div class="fd-timeline" style="margin:2px 0 4px 0">'
            f'<div style="position:relative;height:14px;background:#e8e8e8;border-radius:3px">{"".join(bars)}{"".join(marks)}</div>'
            f'<div style="position:relative;height:11px">{ticks}</div>'
            f'<div style="font-size:11px;line-height:1.35">{"<br>".join(notes)}</div>{empty}</div>')  # fmt: skip


def _shift(x: float) -> int:
    """A tick label's shift (% of its width): centred on its tick, inside the bar at the ends."""
    return 0 if x < 0.03 else (-100 if x > 0.97 else -50)


def _ticks(end: float) -> list[float]:
    step = next(s for s in (1, 2, 5, 10, 20, 30, 60, 120, 300) if end / s <= 6)
    return [k * step for k in range(int(end // step) + 1)]


class PlanTab:
    """Take-off, landing and formation changes; ``read`` / ``load`` as the controller tab's."""

    def __init__(self, gui: Any, on_change: Callable[[], None], playback_time: Callable[[], float],
                 design: Callable[[], Scenario | None], set_design: Callable[[dict[str, Any]], None]) -> None:  # fmt: skip
        self.gui = gui
        self.on_change = on_change
        self.playback_time = playback_time
        self.design = design
        self.set_design = set_design
        self.changes: list[dict[str, Any]] = []
        self.suspended = False
        self.takeoff = gui.add_checkbox("Take off from the ground", initial_value=False, hint=TAKEOFF_HINT)
        self.takeoff_duration = _control(gui, Takeoff, "duration", "Take-off duration (s)")
        self.landing = gui.add_checkbox("Land at the end", initial_value=False, hint=LANDING_HINT)
        self.landing_at = _control(gui, Landing, "at", "Landing at (s)")
        self.landing_duration = _control(gui, Landing, "duration", "Landing duration (s)")
        gui.add_markdown("**Formation changes** (each blends the references into the next formation)")
        self.add = gui.add_button("Add a change at the playback time")
        self.pick = gui.add_dropdown("Change", options=(NONE,), initial_value=NONE)
        self.at = _control(gui, FormationChange, "at", "Starts at (s)")
        self.duration = _control(gui, FormationChange, "duration", "Lasts (s)")
        self.shape = gui.add_dropdown("To formation", options=SHAPE_CHOICES, initial_value="line", hint=specs(Formation)["shape"].describe_text())
        self.spacing = _control(gui, Formation, "spacing", "Its Δχ spacing (m)")
        self.lag = _control(gui, Formation, "lag", "Its Δt lag (s)")
        self.height_step = _control(gui, Formation, "height_step", "Its Δh step (m)")
        self.offset_mode = _control(gui, Formation, "offset_mode", "Its offset mode")
        self.assignment = _control(gui, FormationChange, "assignment", "Assignment")
        self.remove = gui.add_button("Remove this change")
        self.search = gui.add_button("Find the shortest safe duration", hint="the shortest blend whose nonlinear flight keeps "
                                     "the safety distance and tilt limit, with the rotors saturated at most 5 %")  # fmt: skip
        self.search_md = gui.add_markdown("")
        self._editors = (self.at, self.duration, self.shape, self.spacing, self.lag, self.height_step, self.offset_mode, self.assignment)
        for h in (self.takeoff, self.takeoff_duration, self.landing, self.landing_at, self.landing_duration):
            h.on_update(lambda _e: self._changed())
        for h in self._editors:
            h.on_update(lambda _e: self._edited())
        self.pick.on_update(lambda _e: self._show_pick())
        self.add.on_click(lambda _e: self.add_change(self.playback_time()))
        self.remove.on_click(lambda _e: self.remove_change())
        self.search.on_click(lambda _e: self.start_search())
        self._busy = threading.Lock()
        self._show_pick()

    # --- design <-> controls -------------------------------------------------------------
    def read(self, d: dict[str, Any]) -> None:
        """Write the plan into design dict ``d``."""
        if self.changes:
            d["formation_changes"] = [dict(c, formation=dict(c["formation"])) for c in self.changes]
        else:
            d.pop("formation_changes", None)
        d["takeoff"] = {"duration": self.takeoff_duration.value} if self.takeoff.value else None
        d["landing"] = {"at": self.landing_at.value, "duration": self.landing_duration.value} if self.landing.value else None

    def load(self, sc: Scenario) -> None:
        """Show a scenario's plan."""
        self.suspended = True
        try:
            self.changes = [c.to_dict() for c in sc.formation_changes]
            self.takeoff.value = sc.takeoff is not None
            if sc.takeoff is not None:
                self.takeoff_duration.value = min(max(sc.takeoff.duration, self.takeoff_duration.min), 600.0)
            self.landing.value = sc.landing is not None
            if sc.landing is not None:
                self.landing_at.max = max(self.landing_at.max, sc.duration)
                self.landing_at.value = sc.landing.at
                self.landing_duration.value = min(max(sc.landing.duration, self.landing_duration.min), 600.0)
            self._refresh_pick(0 if self.changes else None)
        finally:
            self.suspended = False

    def set_duration(self, duration: float) -> None:
        """The flight's length: the time sliders reach it."""
        for h in (self.at, self.landing_at):
            h.max = max(1.0, float(duration))

    # --- editing ----------------------------------------------------------------------------
    def add_change(self, t: float) -> None:
        """A change starting at ``t`` (s, the playback time): to a line from a V, else to a V."""
        sc = self.design()
        base = sc.formation.to_dict() if sc is not None else {"shape": "v"}
        before = [c for c in self.changes if c["at"] <= t]
        current = before[-1]["formation"] if before else base
        new_formation = {**{k: v for k, v in current.items() if k != "offsets"}, "shape": "line" if current.get("shape") == "v" else "v"}
        change = {"at": round(float(t), 1), "duration": 4.0, "formation": new_formation, "assignment": "optimal"}
        self.changes.append(change)
        self.changes.sort(key=lambda c: c["at"])
        self._refresh_pick(self.changes.index(change))
        self._changed()

    def remove_change(self) -> None:
        i = self._index()
        if i is None:
            return
        del self.changes[i]
        self._refresh_pick(min(i, len(self.changes) - 1) if self.changes else None)
        self._changed()

    def _index(self) -> int | None:
        names = self._names()
        return names.index(self.pick.value) if self.pick.value in names else None

    def _names(self) -> list[str]:
        return [f"{i + 1}: at {c['at']:g} s → {c['formation'].get('shape', 'v')}" for i, c in enumerate(self.changes)]

    def _refresh_pick(self, index: int | None) -> None:
        names = self._names()
        self.suspended, was = True, self.suspended
        try:
            self.pick.options = tuple(names) or (NONE,)
            self.pick.value = names[index] if index is not None and names else NONE
        finally:
            self.suspended = was
        self._show_pick()

    def _show_pick(self) -> None:
        i = self._index()
        for h in (*self._editors, self.remove, self.search):
            h.disabled = i is None
        if i is None:
            return
        c = self.changes[i]
        f = c["formation"]
        self.suspended, was = True, self.suspended
        try:
            self.at.max = max(self.at.max, c["at"])
            self.at.value = c["at"]
            self.duration.max = max(self.duration.max, c["duration"])
            self.duration.value = c["duration"]
            self.shape.value = f.get("shape", "v") if f.get("shape", "v") in SHAPE_CHOICES else "v"
            for name, h in (("spacing", self.spacing), ("lag", self.lag), ("height_step", self.height_step)):
                if name in f:
                    h.min, h.max = min(h.min, f[name]), max(h.max, f[name])
                    h.value = f[name]
            self.offset_mode.value = f.get("offset_mode", "radius")
            self.assignment.value = c.get("assignment", "optimal")
        finally:
            self.suspended = was

    def _edited(self) -> None:
        if self.suspended:
            return
        i = self._index()
        if i is None:
            return
        c = self.changes[i]
        c["at"], c["duration"], c["assignment"] = float(self.at.value), float(self.duration.value), self.assignment.value
        c["formation"] = {**c["formation"], "shape": self.shape.value, "spacing": self.spacing.value, "lag": self.lag.value,
                          "height_step": self.height_step.value, "offset_mode": self.offset_mode.value}  # fmt: skip
        c["formation"].pop("offsets", None)
        self.changes.sort(key=lambda x: x["at"])
        self._refresh_pick(self.changes.index(c))
        self._changed()

    def _changed(self) -> None:
        if not self.suspended:
            self.on_change()

    # --- the shortest safe change ------------------------------------------------------------
    def start_search(self) -> threading.Thread | None:
        """Search the picked change's shortest safe duration in a thread; the answer loads itself."""
        sc, i = self.design(), self._index()
        if sc is None or i is None:
            self.search_md.content = "Pick a change of a valid design first."
            return None
        self.search_md.content = "**Searching…** flying the change shorter and longer."

        def progress(t: ChangeTrial) -> None:
            verdict = "safe" if t.safe else "breaks " + ", ".join(t.broken)
            self.search_md.content = f"**Searching…** {t.duration:.3g} s: {verdict}."

        def work() -> None:
            r = shortest_safe_change(sc, i, time_limit=SEARCH_SECONDS, progress=progress)
            self.search_md.content = f"**Result**: {r.message}.\n\n**Search**: {len(r.trials)} nonlinear flights in {r.elapsed:.2f} s."
            if r.scenario is not None:
                self.set_design(r.scenario.to_dict())

        return one_at_a_time(self._busy, self.search, self.search_md, work, name="change-search",
                             enabled_after=lambda: self._index() is not None)  # fmt: skip


class ExportPanel:
    """The Files tab's export: format, an optional room fit, the button and what it reported. A
    design whose flight is not safe is refused in a dialog naming why, unless "Export even if
    unsafe" is ticked (the summary then says so)."""

    def __init__(self, gui: Any, target: Any, design: Callable[[], Scenario | None], flight: Callable[[], Flight | None]) -> None:
        self.target = target
        self.design = design
        self.flight = flight
        gui.add_markdown("**Export for a real fleet** (the planned paths; the simulation is their safety check)")
        self.format = gui.add_dropdown("Export format", options=tuple(FORMATS), initial_value="crazyflie",
                                       hint="; ".join(f"{k}: {v}" for k, v in FORMATS.items()))  # fmt: skip
        self.encoding = gui.add_dropdown("Crazyflie encoding", options=tuple(ENCODINGS), initial_value="poly4d",
                                         hint="; ".join(f"{k}: {v}" for k, v in ENCODINGS.items()))  # fmt: skip
        self.fit = gui.add_checkbox("Fit into a room", initial_value=False, hint="scale the design into the box and stretch "
                                    "time so that speeds stay within the limit")  # fmt: skip
        self.room = gui.add_vector3("Room size x, y, z (m)", initial_value=(4.0, 4.0, 2.0), min=(0.1, 0.1, 0.1), step=0.1)
        self.max_speed = gui.add_number("Largest speed (m/s)", initial_value=1.0, min=0.05, max=100.0, step=0.05)
        self.allow_unsafe = gui.add_checkbox("Export even if unsafe", initial_value=False,
                                             hint="export a design whose flight diverges, comes too close or breaks a limit "
                                                  "(refused otherwise); the summary says it is unsafe")  # fmt: skip
        self.button = gui.add_button("Export")
        self.result = gui.add_markdown("")
        self.last: dict[str, Any] | None = None
        self._exported: Scenario | None = None  # the design the result text is about
        self.refused: list[dict[str, Any]] = []  # the reasons of the last refusal (none: it was not refused)
        self.button.on_click(lambda e: self.export(e))

    def flown(self, flight: Flight) -> None:
        """A new flight on screen: the last export's text goes unless it is about this design (a text
        is true of the flight shown, or not shown)."""
        if self._exported is not None and flight.scenario != self._exported:
            self.result.content, self._exported = "", None

    def export(self, event: Any = None) -> bytes | None:
        """Export the design shown; the zip goes to the tab, the summary to the panel."""
        sc = self.design()
        self.refused = []
        self._exported = sc
        if sc is None:
            self.result.content = "**Not exported**: the design is not valid (see the status line)."
            return None
        try:
            opts = ExportOptions.from_dict({"format": self.format.value, "encoding": self.encoding.value,
                                            "room": list(self.room.value) if self.fit.value else None,
                                            "max_speed": float(self.max_speed.value) if self.fit.value else None,
                                            "allow_unsafe": bool(self.allow_unsafe.value)})  # fmt: skip
            exp = export(sc, opts, flight=self.flight())  # (flown again unless it is this design's)
        except InputError as exc:
            self.result.content = f"**Not exported**: {exc}"
            return None
        except UnsafeExport as exc:
            self.refused = exc.reasons
            words = (f"Flown with the {exc.added_words} the export adds (the design has none):\n" if exc.added else "") + "\n".join(
                f"- **{r['code']}**: {r['message']}" for r in exc.reasons)
            self.result.content = f"**Not exported: the flight is not safe.**\n{words}\n\nTick *Export even if unsafe* to export it anyway."
            client = getattr(event, "client", None)
            if client is not None:  # (a dialog on the tab that clicked)
                with client.gui.add_modal("Not exported: the flight is not safe") as modal:
                    client.gui.add_markdown(words + "\n\nChange the design, or tick *Export even if unsafe* in the Files tab.")
                    client.gui.add_button("Close").on_click(lambda _: modal.close())
            return None
        s = exp.summary
        self.last = s
        self._exported = sc
        name = "show.skyc" if opts.format == "skyc" else f"formation-{opts.format}.zip"
        body = exp.zip_bytes()
        files.send(self.target, event, name, body)
        if opts.format == "skybrush-csv":  # (the summary beside the zip: Studio reads every member as a drone)
            files.send(self.target, event, "formation-skybrush-csv.summary.json", exp.summary_bytes())
        fit = s["fit"]
        lines = [f"**Exported** {name}: {s['n_drones']} drones, {s['duration']:.1f} s; largest deviation from the planned paths "
                 f"**{1000 * s['max_deviation']:.2f} mm**."]  # fmt: skip
        if s["memory"] is not None:
            lines.append(f"Crazyflie memory: {s['memory']['bytes']:,} of {s['memory']['capacity']:,} bytes ({s['memory']['encoding']}).")
        for what, (t0, t1) in s["ground"].items():
            lines.append(f"Added a {what.replace('takeoff', 'take-off')} {t0:g}-{t1:g} s (the design had none).")
        if fit["room"] is not None:
            lines.append(f"Fitted: scale {fit['scale']:.3g}, time × {fit['time_scale']:.3g}.")
        lines += [f"- {w['message']}" for w in s["warnings"]]
        head = [x for x in lines if not x.startswith("- ")]
        self.result.content = "\n\n".join(head) + ("\n" + "\n".join(x for x in lines if x.startswith("- ")) if len(head) < len(lines) else "")
        return body
