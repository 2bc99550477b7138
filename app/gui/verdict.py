"""The verdict at a glance: one line (SAFE, or UNSAFE with the count of problems), one button per
problem (what, which drones, when, how far past the limit) that takes the view to it, the notes,
the comparison with a pinned design, and the warnings' whole text one click away.

A problem's button calls ``on_focus(problem)``; the session moves playback to its time, frames the
camera on its drones and labels them (``Session.focus``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from quadcore import Flight

from .. import summary
from ..summary import Problem

MAX_ROWS = 8  # problem buttons shown; the rest are counted (the text below has them all)


def deltas(flight: Flight, pinned: Flight) -> list[tuple[str, str]]:
    """The metrics of ``flight`` against the pinned design's, as (name, "0.642 m (Δ +0.054 m)")."""
    a, b = flight.metrics, pinned.metrics

    def d(x: float | None, y: float | None, unit: str, digits: int) -> str:
        if x is None:
            return "n/a"
        if y is None:
            return f"{x:.{digits}f} {unit} (pinned: n/a)"
        return f"{x:.{digits}f} {unit} (Δ {x - y:+.{digits}f} {unit})"

    return [
        ("min separation", d(a.min_separation, b.min_separation, "m", 3)),
        ("planned separation", d(a.planned_min_separation, b.planned_min_separation, "m", 3)),
        ("max tilt", d(a.max_tilt, b.max_tilt, "°", 1)),
        ("steady error", d(a.steady_error, b.steady_error, "m", 4)),
        ("settling time", d(a.settling_time, b.settling_time, "s", 2)),
        ("max rotor speed", d(a.max_rotor_speed, b.max_rotor_speed, "rad/s", 0)),
        ("problems", f"{len(summary.problems(flight))} (pinned: {len(summary.problems(pinned))})"),
    ]


class VerdictPanel:
    """The rows under the status line (``gui`` a viser GUI API)."""

    def __init__(self, gui: Any, on_focus: Callable[[Problem], None]) -> None:
        self.gui = gui
        self.on_focus = on_focus
        self.folder = gui.add_folder("Problems", expand_by_default=True, visible=False)
        self.buttons: list[Any] = []
        self.problems: list[Problem] = []
        self.more = gui.add_markdown("", visible=False)
        self.notes = gui.add_markdown("", visible=False)
        self.compare = gui.add_markdown("", visible=False)
        with gui.add_folder("All warnings, in full", expand_by_default=False):
            self.text = gui.add_markdown("")

    def show(self, flight: Flight, pinned: Flight | None = None) -> None:
        probs = summary.problems(flight)
        if [p.row() for p in probs] != [p.row() for p in self.problems]:
            for b in self.buttons:
                b.remove()
            self.buttons = []
            with self.folder:
                for p in probs[:MAX_ROWS]:
                    b = self.gui.add_button(p.row(), color="red", hint=p.message)
                    b.on_click(lambda _e, p=p: self.on_focus(p))
                    self.buttons.append(b)
        self.problems = probs
        self.folder.visible = bool(probs)
        self.more.content = f"and {len(probs) - MAX_ROWS} more (all below)" if len(probs) > MAX_ROWS else ""
        self.more.visible = len(probs) > MAX_ROWS
        notes = [w for w in flight.metrics.warnings if w.code not in {p.code for p in probs}]
        self.notes.content = "\n".join(f"- note, **{w.code.replace('_', ' ')}**: {w.message}" for w in notes)
        self.notes.visible = bool(notes)
        ws = flight.metrics.warnings
        self.text.content = "\n".join(f"- **{w.code}**: {w.message}" for w in ws) if ws else \
            "No warnings: separation, tilt and rotors within limits."  # fmt: skip
        if pinned is None:
            self.compare.visible = False
        else:
            rows = deltas(flight, pinned)
            self.compare.content = "**Against the pinned design** (ghost paths):\n\n" + summary.markdown(rows)
            self.compare.visible = True

    def hide(self) -> None:
        """A refusal is on screen: the last good flight's rows go (they are not this design's); the
        next flight brings its own."""
        for h in (self.folder, self.more, self.notes, self.compare):
            h.visible = False

    def focus(self, index: int) -> Problem:
        """Choose problem row ``index`` as a click would (the tests' way in)."""
        p = self.problems[index]
        self.on_focus(p)
        return p
