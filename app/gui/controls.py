"""Designer controls generated from the core's field declarations (label, unit, slider range,
hint): a slider for a number with a ``ui`` range (with a checkbox before it where the field may be
null: off is null), a dropdown for a choice, a checkbox for a yes/no, a text box for rows.

A :class:`Controls` keeps the scenario's JSON form (``design``) and maps each control to its
dotted path in it; a control changes only its own path, so everything without a control
(parameters, start positions, …) stays as loaded — nothing is held on the side.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from typing import Any

from quadcore import InputError
from quadcore.fields import BOOLEAN, CHOICE, INTEGER, NUMBER, ROWS, Spec, get_path, set_path

Handle = Any  # a viser GUI handle (slider, dropdown, text)


def label_of(spec: Spec, name: str) -> str:
    label = spec.label or name
    return f"{label} ({spec.unit})" if spec.unit and spec.unit != "1" and spec.kind in (NUMBER, INTEGER) else label


def slider_range(spec: Spec, value: float) -> tuple[float, float, float]:
    """The slider's (min, max, step): the declared ``ui`` range, widened to show a loaded value
    (never past the field's own range)."""
    assert spec.ui is not None
    lo, hi, step = spec.ui
    if value < lo and spec.in_range(value):
        lo = value
    if value > hi and spec.in_range(value):
        hi = value
    return lo, hi, step


class Controls:
    """Controls bound to paths of a scenario's JSON form."""

    def __init__(self, gui: Any, design: dict[str, Any], on_change: Callable[[str], None]) -> None:
        self.gui = gui
        self.design = copy.deepcopy(design)
        self.handles: dict[str, Handle] = {}
        self.specs: dict[str, Spec] = {}
        self.toggles: dict[str, Handle] = {}  # a nullable number's checkbox: off is null
        self._on_change = on_change
        self._suspended = 0

    # --- building --------------------------------------------------------------------
    def add(self, path: str, spec: Spec, default: Any, *, visible: bool = True) -> Handle:
        """A control for the field at ``path`` declared by ``spec``."""
        name = path.rsplit(".", 1)[-1]
        value = get_path(self.design, path)
        value = default if value is None else value
        hint = spec.describe_text()
        g = self.gui
        if spec.kind in (NUMBER, INTEGER) and spec.ui is not None:
            if spec.nullable:  # off: null (the field's meaning without it); on: the slider's value
                toggle = g.add_checkbox(spec.label or name, initial_value=value is not None, hint=hint, visible=visible)
                self.toggles[path] = toggle
                toggle.on_update(lambda _e, p=path: self._changed(p))
                value = spec.ui[0] if value is None else value
            lo, hi, step = slider_range(spec, float(value))
            h = g.add_slider(label_of(spec, name), min=lo, max=hi, step=step, initial_value=value, hint=hint, visible=visible)
        elif spec.kind == BOOLEAN:
            h = g.add_checkbox(label_of(spec, name), initial_value=bool(value), hint=hint, visible=visible)
        elif spec.kind == CHOICE:
            h = g.add_dropdown(label_of(spec, name), options=spec.choices, initial_value=value, hint=hint, visible=visible)
        elif spec.kind == ROWS:
            h = g.add_text(label_of(spec, name), initial_value=json.dumps([list(r) for r in value or ()]), hint=hint, visible=visible)
        else:  # pragma: no cover - a field kind the designer has no control for
            raise ValueError(f"no control for {path} ({spec.kind})")
        self.handles[path] = h
        self.specs[path] = spec
        h.on_update(lambda _e, p=path: self._changed(p))
        return h

    # --- reading and writing -----------------------------------------------------------
    def value(self, path: str) -> Any:
        """The control's value in the scenario's JSON form (InputError for unreadable text)."""
        h, spec = self.handles[path], self.specs[path]
        if spec.kind == ROWS:
            text = h.value.strip() or "[]"
            try:
                rows = json.loads(text)
            except json.JSONDecodeError:
                raise InputError(path, "is not valid JSON: write [[…], …], one row per drone") from None
            return rows if rows else None
        if path in self.toggles and not self.toggles[path].value:
            return None
        if spec.kind == INTEGER:
            return int(h.value)
        return h.value

    def read(self) -> dict[str, Any]:
        """The design with every control's value written to its path (may be invalid)."""
        for path in self.handles:
            if self.handles[path].visible:
                set_path(self.design, path, self.value(path))
        return copy.deepcopy(self.design)

    def load(self, design: dict[str, Any], defaults: dict[str, Any]) -> None:
        """Show ``design`` (already validated): every control takes its path's value."""
        self.design = copy.deepcopy(design)
        with self.suspended():
            for path, h in self.handles.items():
                spec = self.specs[path]
                v = get_path(design, path)  # (not self.design: a callback may read the controls meanwhile)
                v = defaults.get(path) if v is None else v
                if path in self.toggles:
                    self.toggles[path].value = v is not None
                if v is None:
                    if spec.kind == ROWS:
                        h.value = "[]"
                    continue
                if spec.kind == ROWS:
                    h.value = json.dumps([list(r) for r in v or ()])
                elif spec.kind in (NUMBER, INTEGER) and spec.ui is not None:
                    lo, hi, _ = slider_range(spec, float(v))
                    h.min, h.max = min(h.min, lo), max(h.max, hi)
                    h.value = v
                else:
                    h.value = v

    # --- change handling -----------------------------------------------------------------
    def suspended(self) -> _Suspend:
        return _Suspend(self)

    @property
    def is_suspended(self) -> bool:
        """Whether controls are being loaded (their callbacks must not act as the user's)."""
        return self._suspended > 0

    def _changed(self, path: str) -> None:
        if not self._suspended:
            self._on_change(path)


class _Suspend:
    def __init__(self, c: Controls) -> None:
        self.c = c

    def __enter__(self) -> None:
        self.c._suspended += 1

    def __exit__(self, *exc: object) -> None:
        self.c._suspended -= 1


class NullableVector:
    """A nullable [a, b, c] field (``limits.safety_ellipsoid``): a checkbox (off: null) and a slider
    per entry, over ``ui`` (min, max, step); ``read`` writes the field's path of a design dict."""

    def __init__(self, gui: Any, path: str, spec: Spec, names: tuple[str, ...], ui: tuple[float, float, float], initial: tuple[float, ...],
                 on_change: Callable[[], None]) -> None:  # fmt: skip
        self.path = path
        self.toggle = gui.add_checkbox(spec.label or path.rsplit(".", 1)[-1], initial_value=False, hint=spec.describe_text())
        lo, hi, step = ui
        self.sliders = [gui.add_slider(f"{name} ({spec.unit})", min=lo, max=hi, step=step, initial_value=v, hint=spec.describe_text())
                        for name, v in zip(names, initial, strict=True)]  # fmt: skip
        self._loaded: list[float] | None = None
        self._shown: tuple[float, ...] = ()
        self.suspended = False
        for h in (self.toggle, *self.sliders):
            h.on_update(lambda _e: self._changed(on_change))
        self._show()

    def _changed(self, on_change: Callable[[], None]) -> None:
        self._show()
        if not self.suspended:
            on_change()

    def _show(self) -> None:
        for h in self.sliders:
            h.disabled = not self.toggle.value

    def read(self, d: dict[str, Any]) -> None:
        if not self.toggle.value:
            value = None
        elif self._loaded is not None and tuple(h.value for h in self.sliders) == self._shown:
            value = list(self._loaded)  # as loaded, until a slider moves
        else:
            value = [float(h.value) for h in self.sliders]
        set_path(d, self.path, value)

    def load(self, value: Any) -> None:
        self.suspended = True
        try:
            self.toggle.value = value is not None
            self._loaded = None if value is None else list(value)
            for h, v in zip(self.sliders, value or (), strict=False):
                h.min, h.max = min(h.min, v), max(h.max, v)
                h.value = v
            self._shown = tuple(h.value for h in self.sliders)
            self._show()
        finally:
            self.suspended = False
