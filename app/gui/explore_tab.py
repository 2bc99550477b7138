"""The designer's Explore tab: sweep one or two fields of the design shown over a range, flown on
the Dask engine in the background, and see a metric as a curve (one field) or a heat map (two)
with the safe designs marked; pick a point and load that design."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from quadcore import InputError, Scenario
from quadcore.fields import get_path, specs
from quadcore.sweep import Engine, Progress, Sweep, SweepTable, design_scenario, designs, run_sweep, sweepable
from quadcore.tracks import TRACKS

from .. import memory
from .panels import length_unit

NONE = "(none)"
METRICS: dict[str, str] = {
    "min_separation": "closest pair (m)",
    "max_tilt": "largest tilt (deg)",
    "steady_error": "steady error (m)",
    "settling_time": "settling time (s)",
    "saturated_fraction": "rotor saturation (share)",
}
"""The metrics the tab can show: result columns of a sweep → label."""
FIRST_FIELDS = ("formation.spacing", "controller.pole_scale", "formation.lag", "n_drones")  # the dropdowns' first entries
MAX_POINTS = 40  # per field: up to 40 × 40 = 1,600 designs from the designer
SWEEP_SECONDS = 300.0
HEAT_WIDTH = 320  # px: a heat map about the panel's width (cells of 8 to 32 px)
MAX_TICKS = 8  # numbered ticks per axis (every tick is drawn)
FONT_PX, TICK_PX = 11, 4
AXIS_INK = (40, 40, 40)
# a perceptually ordered map (viridis' anchors): low → high
_MAP = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float)


def colour(v: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 colours of values in [0, 1] (NaN: grey)."""
    x = np.clip(np.nan_to_num(v, nan=0.0), 0.0, 1.0) * (len(_MAP) - 1)
    i = np.minimum(x.astype(int), len(_MAP) - 2)
    f = (x - i)[..., None]
    out = (_MAP[i] * (1 - f) + _MAP[i + 1] * f).astype(np.uint8)
    out[np.isnan(v)] = (128, 128, 128)
    return out


def colour_bar(width: int = HEAT_WIDTH, height: int = 12) -> np.ndarray:
    """The heat map's colour scale, low (left) to high (right), as an RGB image."""
    return np.ascontiguousarray(np.repeat(colour(np.linspace(0.0, 1.0, width))[None], height, axis=0))


def cell_size(n_a: int) -> int:
    return max(8, min(32, HEAT_WIDTH // max(1, n_a)))


def heat_map(values: np.ndarray, safe: np.ndarray, pick: tuple[int, int] | None = None,
             diverged: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """An RGB image of ``values`` (n_a, n_b): field A across, field B up; unsafe cells hatched
    dark, safe ones framed in white; a diverged design (``diverged``, its metric not a
    measure of it) grey with a black cross; the picked cell outlined in red."""
    if diverged is not None:
        values = np.where(diverged, np.nan, values)
    n_a, n_b = values.shape
    px = cell_size(n_a)
    finite = values[np.isfinite(values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    norm = (values - lo) / (hi - lo) if hi > lo else np.where(np.isfinite(values), 0.5, np.nan)
    img = np.repeat(np.repeat(colour(norm.T[::-1]), px, axis=0), px, axis=1)  # rows: B from the top (high) down
    yy, xx = np.mgrid[0:px, 0:px]
    hatch = ((xx + yy) % 6) < 2  # dark stripes
    border = (xx == 0) | (yy == 0) | (xx == px - 1) | (yy == px - 1)
    for a in range(n_a):
        for b in range(n_b):
            r, c = (n_b - 1 - b) * px, a * px
            cell = img[r:r + px, c:c + px]
            if safe[a, b]:
                cell[border] = (255, 255, 255)
            elif diverged is not None and diverged[a, b]:
                cell[(np.abs(xx - yy) <= 1) | (np.abs(xx + yy - (px - 1)) <= 1)] = (0, 0, 0)
            else:
                cell[hatch] = (cell[hatch] * 0.35).astype(np.uint8)
    if pick is not None:
        a, b = pick
        r, c = (n_b - 1 - b) * px, a * px
        ring = (xx <= 1) | (yy <= 1) | (xx >= px - 2) | (yy >= px - 2)
        img[r:r + px, c:c + px][ring] = (230, 30, 30)
    return img


def with_axes(img: np.ndarray, a_values: Sequence[str], b_values: Sequence[str], a_name: str, b_name: str) -> np.ndarray:
    """The heat map ``img`` (n_b cells high, n_a across) on a white frame with its axes: a tick
    under each column and left of each row at the cell's centre, field A's values under the
    columns and field B's left of the rows (at most MAX_TICKS of them numbered, evenly), each
    field's name at its axis's end."""
    n_a, n_b = len(a_values), len(b_values)
    px = img.shape[1] // n_a
    font = ImageFont.load_default(size=FONT_PX)
    step_a, step_b = _tick_step(n_a), _tick_step(n_b)
    width = max(_text_width(font, v) for v in b_values)
    left, top, right, bottom = width + 10, FONT_PX + 8, max(_text_width(font, v) for v in a_values) // 2 + 4, 2 * FONT_PX + 14
    a_title, b_title = f"{a_name} (across)", f"{b_name} (up)"
    wide = max(left + img.shape[1] + right, _text_width(font, a_title) + 4, _text_width(font, b_title) + 4)
    frame = Image.new("RGB", (wide, top + img.shape[0] + bottom), (255, 255, 255))
    frame.paste(Image.fromarray(img), (left, top))
    draw = ImageDraw.Draw(frame)
    y0 = top + img.shape[0]
    for a, v in enumerate(a_values):
        x = left + a * px + px // 2
        draw.line([(x, y0), (x, y0 + TICK_PX)], fill=AXIS_INK)
        if a % step_a == 0:
            draw.text((x, y0 + TICK_PX + 1), v, fill=AXIS_INK, font=font, anchor="ma")
    for b, v in enumerate(b_values):
        y = top + (n_b - 1 - b) * px + px // 2
        draw.line([(left - TICK_PX, y), (left - 1, y)], fill=AXIS_INK)
        if b % step_b == 0:
            draw.text((left - TICK_PX - 2, y), v, fill=AXIS_INK, font=font, anchor="rm")
    draw.text((max(left + img.shape[1], _text_width(font, a_title) + 2), frame.height - 2), a_title, fill=AXIS_INK, font=font, anchor="rd")
    draw.text((2, 2), b_title, fill=AXIS_INK, font=font, anchor="la")
    return np.asarray(frame).copy()


def bar_with_ticks(lo: float, hi: float, width: int = HEAT_WIDTH) -> np.ndarray:
    """The colour bar with its scale under it: the lowest value at the left, the middle, the highest at the right."""
    bar = colour_bar(width)
    font = ImageFont.load_default(size=FONT_PX)
    frame = Image.new("RGB", (width, bar.shape[0] + TICK_PX + FONT_PX + 4), (255, 255, 255))
    frame.paste(Image.fromarray(bar), (0, 0))
    draw = ImageDraw.Draw(frame)
    for x, v, anchor in ((0, lo, "la"), (width // 2, (lo + hi) / 2, "ma"), (width - 1, hi, "ra")):
        draw.line([(x, bar.shape[0]), (x, bar.shape[0] + TICK_PX - 1)], fill=AXIS_INK)
        draw.text((x, bar.shape[0] + TICK_PX), f"{v:.3g}", fill=AXIS_INK, font=font, anchor=anchor)
    return np.asarray(frame).copy()


def _tick_step(n: int) -> int:
    return max(1, math.ceil(n / MAX_TICKS))


def _text_width(font: Any, text: str) -> int:
    box = font.getbbox(text)
    return int(box[2] - box[0])


def curve(values: np.ndarray, safe: np.ndarray) -> tuple[list[float], np.ndarray, np.ndarray]:
    """The y range of a curve and its two series (every design; the safe ones): uPlot draws no
    NaN (one poisons its scale), so a point with no value, or not safe, sits below the range."""
    finite = values[np.isfinite(values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
    lo, hi = lo - pad, hi + pad
    off = lo - 1e3 * (hi - lo)
    all_ = np.where(np.isfinite(values), values, off)
    return [lo, hi], np.ascontiguousarray(all_, dtype=np.float64), np.ascontiguousarray(np.where(safe, all_, off), dtype=np.float64)


class ExploreTab:
    """Controls, the run in its own thread (progress, stop), the plot and the pick.
    ``design`` gives the design shown (None if invalid), ``load`` loads a scenario dict."""

    def __init__(self, gui: Any, design: Callable[[], Scenario | None], load: Callable[[dict[str, Any]], None],
                 engine: Callable[[], Engine]) -> None:  # fmt: skip
        self.gui = gui
        self.design = design
        self.load = load
        self.engine = engine
        # numbers and integers over a range; choices and switches (seeds are integers: their distinct values) over
        # every value they take, as discrete axes
        fields = {p: f for p, f in sweepable().items() if f["type"] in ("number", "integer", "choice", "boolean")}
        order = [*FIRST_FIELDS, *sorted(p for p in fields if p not in FIRST_FIELDS)]
        self.fields = fields
        self.order = order
        # each field by its declaration's words and unit, then its path: "Δχ spacing (m) · formation.spacing"
        self.labels = {p: field_label(p, fields[p]) for p in order}
        self.paths = {v: k for k, v in self.labels.items()}
        gui.add_markdown("Fly the design shown over a range of one or two fields (on the Dask engine) and see where it is safe.")
        self.a = gui.add_dropdown("Field A", options=[self.labels[p] for p in order], initial_value=self.labels[FIRST_FIELDS[0]],
                                  hint="varied across")  # fmt: skip
        self.a_min = gui.add_number("A from", initial_value=0.3)
        self.a_max = gui.add_number("A to", initial_value=1.5)
        self.a_count = gui.add_slider("A points", min=2, max=MAX_POINTS, step=1, initial_value=12)
        self.b = gui.add_dropdown("Field B", options=(NONE, *(self.labels[p] for p in order)), initial_value=NONE,
                                  hint="varied up (a heat map); (none): a curve")  # fmt: skip
        self.b_min = gui.add_number("B from", initial_value=0.5, visible=False)
        self.b_max = gui.add_number("B to", initial_value=2.0, visible=False)
        self.b_count = gui.add_slider("B points", min=2, max=MAX_POINTS, step=1, initial_value=8, visible=False)
        self.metric = gui.add_dropdown("Metric", options=tuple(METRICS), initial_value="min_separation")
        self.run_button = gui.add_button("Explore", hint="fly every combination (grid) in the background")
        self.stop_button = gui.add_button("Stop", visible=False)
        self.progress = gui.add_progress_bar(0.0, visible=False)
        self.status = gui.add_markdown("")
        self.plot = gui.add_uplot(data=(np.zeros(2), np.zeros(2), np.zeros(2)),
                                  series=({"label": "A"}, {"label": "all", "stroke": "#4477aa", "width": 1},
                                          {"label": "safe", "stroke": "#22aa44", "width": 3}),
                                  scales={"x": {"time": False}}, aspect=1.4, visible=False)  # fmt: skip
        self.image = gui.add_image(np.zeros((8, 8, 3), dtype=np.uint8), label="heat map", visible=False)
        self.bar = gui.add_image(colour_bar(), label="colour bar", visible=False)
        self.bar_ticks = gui.add_markdown("", visible=False)
        self.legend = gui.add_markdown("")
        self.pick_a = gui.add_slider("Pick: point along A", min=0, max=1, step=1, initial_value=0, visible=False)
        self.pick_b = gui.add_slider("Pick: point along B", min=0, max=1, step=1, initial_value=0, visible=False)
        self.picked = gui.add_markdown("")
        self.load_button = gui.add_button("Load the picked design", visible=False)
        self.best_button = gui.add_button("Load the best safe design", visible=False,
                                          hint="of the safe designs, the one that settles soonest (then: the smallest steady error)")  # fmt: skip
        self.sweep: Sweep | None = None
        self.table: SweepTable | None = None
        self.thread: threading.Thread | None = None
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self.a.on_update(lambda _e: self._default_range(self.a, self.a_min, self.a_max))
        self.b.on_update(lambda _e: self._b_changed())
        self.metric.on_update(lambda _e: self._draw())
        self.pick_a.on_update(lambda _e: self._draw())
        self.pick_b.on_update(lambda _e: self._draw())
        self.run_button.on_click(lambda _e: self.start())
        self.stop_button.on_click(lambda _e: self._cancel.set())
        self.load_button.on_click(lambda _e: self.load_picked())
        self.best_button.on_click(lambda _e: self.load_best())

    # --- controls ------------------------------------------------------------------------------
    def path(self, field: Any) -> str:
        """The dotted path a field dropdown (A or B) shows, or NONE."""
        return NONE if field.value == NONE else self.paths[field.value]

    def choose(self, field: Any, path: str) -> None:
        """Show ``path`` in a field dropdown (A or B; NONE for none)."""
        field.value = NONE if path == NONE else self.labels[path]

    def discrete(self, path: str) -> tuple[Any, ...] | None:
        """Every value a choice or switch field takes (its axis), None for a number."""
        entry = self.fields[path]
        if entry["type"] == "choice":
            return tuple(entry["choices"])
        return (False, True) if entry["type"] == "boolean" else None

    def _b_changed(self) -> None:
        on = self.b.value != NONE
        ranged = on and self.discrete(self.path(self.b)) is None
        for h in (self.b_min, self.b_max, self.b_count):
            h.visible = ranged
        if ranged:
            self._default_range(self.b, self.b_min, self.b_max)

    def _default_range(self, field: Any, lo: Any, hi: Any) -> None:
        """Half to twice the design's value, inside the field's range."""
        path = self.path(field)
        ranged = path == NONE or self.discrete(path) is None
        if field is self.a:  # (B's range shows with B: _b_changed)
            for h in (self.a_min, self.a_max, self.a_count):
                h.visible = ranged
        if path == NONE or not ranged:
            return
        entry = self.fields[path]
        sc = self.design()
        v = get_path(sc.to_dict(), path) if sc else None
        v = entry.get("default") if v is None else v
        a, b = (v / 2, v * 2) if isinstance(v, (int, float)) and v > 0 else (0.0, 1.0)
        if entry.get("min") is not None:
            a = max(a, entry["min"])
        if entry.get("max") is not None:
            b = min(b, entry["max"])
        lo.value, hi.value = float(f"{a:.4g}"), float(f"{b:.4g}")

    def spec(self) -> dict[str, Any]:
        """The sweep the controls describe (its base: the design shown)."""
        sc = self.design()
        if sc is None:
            raise InputError("design", "the design shown is invalid: mend it before exploring")
        vary = [self._vary(self.path(self.a), self.a_min, self.a_max, self.a_count)]
        if self.b.value != NONE:
            vary.append(self._vary(self.path(self.b), self.b_min, self.b_max, self.b_count))
        return {"base": sc.to_dict(), "vary": vary, "mode": "grid"}

    def _vary(self, path: str, lo: Any, hi: Any, count: Any) -> dict[str, Any]:
        values = self.discrete(path)
        if values is not None:
            return {"path": path, "values": list(values)}
        return {"path": path, "min": float(lo.value), "max": float(hi.value), "count": int(count.value)}

    # --- running --------------------------------------------------------------------------------
    def start(self) -> threading.Thread | None:
        """Fly the sweep in a thread (one at a time per tab); the plot shows it when done."""
        if not self._lock.acquire(blocking=False):
            return None
        try:
            sweep = Sweep.from_dict(self.spec())
        except InputError as exc:
            self.status.content = f"⚠️ **Not explored:** {exc}"
            self._lock.release()
            return None
        self._cancel.clear()
        self.sweep = sweep
        self.progress.value, self.progress.visible, self.stop_button.visible = 0.0, True, True
        self.status.content = f"**Exploring…** {sweep.n_designs} designs: starting the engine."
        self.thread = threading.Thread(target=self._run, args=(sweep,), name="explore", daemon=True)
        self.thread.start()
        return self.thread

    def _run(self, sweep: Sweep) -> None:
        def progress(p: Progress) -> None:
            self.progress.value = 100.0 * p.done / max(1, p.total)
            self.status.content = f"**Exploring…** {p.done} of {p.total} designs, {p.elapsed:.1f} s"

        try:
            with memory.working():
                table = run_sweep(sweep, engine=self.engine(), progress=progress, cancel=self._cancel, time_limit=SWEEP_SECONDS)
            self.table = table
            stopped = "" if table.status == "done" else f" (stopped: {table.status})"
            n_safe = sum(r["safe"] for r in table.rows)
            self.status.content = (f"**Explored** {len(table.rows)} of {table.total} designs in {table.elapsed:.1f} s{stopped}: "
                                   f"{n_safe} safe{least_words(table)}. {table.engine}.")  # fmt: skip
            self._setup_pick()
            self._draw()
        except Exception as exc:  # noqa: BLE001 - shown, the designer goes on
            self.status.content = f"⚠️ **Explore failed:** {type(exc).__name__}: {exc}"
        finally:
            self.progress.visible, self.stop_button.visible = False, False
            self._lock.release()

    # --- showing ---------------------------------------------------------------------------------
    def _axes(self) -> tuple[np.ndarray, ...]:
        assert self.sweep is not None
        return self.sweep.axes

    def _setup_pick(self) -> None:
        axes = self._axes()
        self.pick_a.max, self.pick_a.value, self.pick_a.visible = max(1, len(axes[0]) - 1), 0, True
        two = len(axes) > 1
        self.pick_b.visible = two
        if two:
            self.pick_b.max, self.pick_b.value = max(1, len(axes[1]) - 1), 0
        self.load_button.visible = True
        best = None if self.table is None else self.table.best_safe()
        least = None if self.table is None else self.table.least_unsafe()
        self.best_button.label = "Load the best safe design" if best is not None else "Load the least unsafe design"
        self.best_button.visible = best is not None or least is not None

    def grid(self, metric: str) -> tuple[np.ndarray, np.ndarray]:
        """The metric and the safe flags on the sweep's grid, (n_a,) or (n_a, n_b); NaN where a
        design was not flown (a stopped sweep) or has no value."""
        assert self.sweep is not None and self.table is not None
        shape = tuple(len(x) for x in self._axes())
        values = np.full(math.prod(shape), np.nan)
        safe = np.zeros(math.prod(shape), dtype=bool)
        for r in self.table.rows:
            values[r["design"]] = r[metric]
            safe[r["design"]] = r["safe"]
        return values.reshape(shape), safe.reshape(shape)

    def diverged(self) -> np.ndarray:
        """Which designs of the grid diverged (their metrics measure the flight up to the divergence)."""
        assert self.sweep is not None and self.table is not None
        shape = tuple(len(x) for x in self._axes())
        out = np.zeros(math.prod(shape), dtype=bool)
        for r in self.table.rows:
            out[r["design"]] = r["status"] == "diverged"
        return out.reshape(shape)

    def picked_cell(self) -> tuple[int, ...]:
        """The picked point's index along each field (the sliders, inside the grid)."""
        axes = self._axes()
        return tuple(min(int(h.value), len(x) - 1) for h, x in zip((self.pick_a, self.pick_b), axes, strict=False))

    def picked_index(self) -> int:
        """The picked design's number (the grid's designs run with the last field fastest)."""
        return int(np.ravel_multi_index(self.picked_cell(), tuple(len(x) for x in self._axes())))

    def _draw(self) -> None:
        if self.sweep is None or self.table is None:
            return
        metric = self.metric.value
        axes = self._axes()
        values, safe = self.grid(metric)
        label = METRICS[metric]
        if label.endswith("(m)"):  # a length, in a unit the plot's ticks and the colour bar can show (steady errors in mm)
            lengths = values[np.isfinite(values)]
            name, factor = length_unit(float(lengths.min()), float(lengths.max())) if lengths.size else ("m", 1.0)
            values, label = values * factor, f"{label[:-3]}({name})"
        finite = values[np.isfinite(values)]
        rng = f"{finite.min():.3g} … {finite.max():.3g}" if finite.size else "no values"
        if len(axes) == 1:
            self.image.visible = self.bar.visible = self.bar_ticks.visible = False
            y_range, all_, safe_only = curve(values, safe)
            gaps = bool(np.isnan(values).any())  # points alone where some designs have no value (no line into the gap)
            (pick,) = self.picked_cell()
            picked = np.full_like(all_, safe_only.min())
            picked[pick] = all_[pick]
            dot = {"show": True, "size": 11, "fill": "#22aa44"}
            self.plot.series = ({"label": self.sweep.paths[0]},
                                {"label": label, "stroke": "#4477aa", "width": 0 if gaps else 1, "points": {"show": True, "size": 5}},
                                {"label": "safe", "stroke": "#22aa44", "width": 0, "points": dot},
                                {"label": "picked", "stroke": "#e61e1e", "width": 0, "points": {**dot, "size": 7, "fill": "#e61e1e"}})  # fmt: skip
            self.plot.scales = {"x": {"time": False}, "y": {"range": y_range}}
            self.plot.data = (_positions(axes[0]), all_, safe_only, picked)
            self.plot.title = f"{label} against {self.sweep.paths[0]}"
            self.plot.visible = True
            self.legend.content = (f"{label}: {rng}. Large green dots: the safe designs; red: the picked one."
                                   + _discrete_words(axes[0], "along"))  # fmt: skip
        else:
            self.plot.visible = False
            a_cell, b_cell = self.picked_cell()
            diverged = self.diverged()
            self.image.image = with_axes(heat_map(values, safe, (a_cell, b_cell), diverged), [_v(x, ".3g") for x in axes[0]],
                                         [_v(x, ".3g") for x in axes[1]], *self.sweep.paths)  # fmt: skip
            self.image.visible = self.bar.visible = self.bar_ticks.visible = True
            kept = values[np.isfinite(values) & ~diverged]  # the colour scale: the designs that flew to the end
            lo, hi = (float(kept.min()), float(kept.max())) if kept.size else (math.nan, math.nan)
            self.bar.image = bar_with_ticks(lo, hi) if kept.size else colour_bar()
            self.bar_ticks.content = (f"<small>{label}: {lo:.3g} (left) · {(lo + hi) / 2:.3g} · {hi:.3g} (right)</small>"
                                      if kept.size else "<small>no values to colour</small>")  # fmt: skip
            a, b = self.sweep.paths
            self.legend.content = (f"Across, column by column: **{a}** {', '.join(_v(x) for x in axes[0])}; up, row by row from the "
                                   f"bottom: **{b}** {', '.join(_v(x) for x in axes[1])}. Colour: {label} (the bar below; diverged "
                                   "designs left out). White frame: safe; hatched: unsafe; black cross: diverged; grey: no value; "
                                   "red ring: the picked design.")  # fmt: skip
        self._show_picked()

    def show_track(self, kind: str) -> None:
        """Offer only the fields that apply to the design shown: its track kind's parameters."""
        own = set(specs(TRACKS[kind]))
        order = [self.labels[p] for p in self.order if not p.startswith("track.") or p.split(".", 1)[1] in own]
        for h, extra in ((self.a, ()), (self.b, (NONE,))):
            options = (*extra, *order)
            if tuple(h.options) != options:
                keep = h.value if h.value in options else options[0]
                h.options = options
                h.value = keep

    def _show_picked(self) -> None:
        assert self.table is not None and self.sweep is not None
        i = self.picked_index()
        row = next((r for r in self.table.rows if r["design"] == i), None)
        values = ", ".join(f"{p} = {_v(x)}" for p, x in zip(self.sweep.paths, _design_values(self.sweep, i), strict=True))
        if row is None:
            self.picked.content = f"Picked: {values} (not flown)"
            return
        verdict = "safe" if row["safe"] else f"unsafe ({row['broken'].replace(';', ', ')})" if row["broken"] else row["status"]
        if row["status"] == "diverged":
            verdict += f": {row['message']}"
        elif "plan_separation" in row["broken"]:
            verdict += f" — its planned paths come {row['planned_min_separation']:.3f} m apart: no controller fixes that"
        sep = "—" if row["min_separation"] != row["min_separation"] else f"{row['min_separation']:.3f} m"
        self.picked.content = (f"Picked: {values}: **{verdict}**; closest pair {sep}, tilt {row['max_tilt']:.1f}°, "
                               f"steady error {row['steady_error']:.3f} m.")  # fmt: skip

    def load_best(self) -> None:
        """The best safe design, or when none is safe the least unsafe one."""
        best = None if self.table is None or self.sweep is None else (self.table.best_safe() or self.table.least_unsafe())
        if best is not None and self.sweep is not None:
            self.load(design_scenario(self.sweep, best["design"]).to_dict())

    def load_picked(self) -> None:
        if self.sweep is None:
            return
        self.load(design_scenario(self.sweep, self.picked_index()).to_dict())


def _v(x: Any, digits: str = "g") -> str:
    """A grid value in words: numbers as %g (``digits`` ".3g" on an axis: the legend lists them in full),
    choices and switches as they are."""
    return f"{x:{digits}}" if isinstance(x, (int, float, np.floating)) and not isinstance(x, bool) else str(x)


def _positions(axis: np.ndarray) -> np.ndarray:
    """A curve's x: the values of a number field, the positions 0, 1, … of a choice's values."""
    if axis.dtype == object:
        return np.arange(len(axis), dtype=np.float64)
    return np.ascontiguousarray(axis, dtype=np.float64)


def _discrete_words(axis: np.ndarray, where: str) -> str:
    """" Points along: 0 = hover, 1 = flat." for a choice's axis."""
    if axis.dtype != object:
        return ""
    return f" Points {where}: " + ", ".join(f"{k} = {_v(x)}" for k, x in enumerate(axis)) + "."


def field_label(path: str, entry: dict[str, Any]) -> str:
    """A field as the dropdowns name it: its label and unit from the declaration, then its path."""
    unit = f" ({entry['unit']})" if entry.get("unit") else ""
    return f"{entry.get('label') or path}{unit} · {path}"


def least_words(table: Any) -> str:
    """"; none safe: the least unsafe is design 7 (separation, 12 % past its limits; its plan meets)"."""
    least = table.least_unsafe()
    if least is None:
        return ""
    plan = "; its planned paths meet: no controller fixes that" if "plan_separation" in least["broken"] else ""
    return (f"; none safe: the least unsafe is design {least['design']} ({least['broken'].replace(';', ', ')}, "
            f"{100 * least['excess']:.0f} % past its limits{plan})")


def _design_values(sweep: Sweep, index: int) -> list[float]:
    return list(designs(sweep)[index])



__all__ = ["ExploreTab", "METRICS", "bar_with_ticks", "cell_size", "curve", "heat_map", "with_axes"]
