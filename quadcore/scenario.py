"""A scenario: one serialisable description of a whole design, and running it.

JSON names (kept stable for scripts)::

    {"n_drones": 21,
     "formation": {"shape": "v", "spacing": 0.6, "lag": 0.5, "height_step": 0.3, "offsets": null},
     "track": {"kind": "viviani", "radius": 8, "angular_speed": 0.3, "height": 3},
     "controller": {"poles": {"x": [...], "y": [...], "z": [...], "yaw": [...]}, "cone_angle": 45},
     "model": "nonlinear", "start": {"kind": "ground", "positions": null, "spacing": 1.0},
     "duration": 30, "sample_rate": 100, "params": {"m": 0.468},
     "limits": {"safety_distance": 0.5, "tilt_limit": 30, "settle_tolerance": 0.05}}

SI units throughout; a pole is a number or [re, im].
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from .controller import ControllerDesign, Poles, design
from .errors import InputError
from .formations import MAX_DRONES, Formation
from .metrics import FlightMetrics, Limits, flight_metrics
from .params import QuadParams
from .simulate import FlightResult, Model, simulate
from .start import Start
from .tracks import TRACKS, Circle, Track, evaluate, make_track

MAX_DURATION = 600.0  # s
MAX_SAMPLE_RATE = 1000.0  # Hz


def _obj(data: Any, where: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise InputError(where, f"must be a JSON object, got {type(data).__name__}")
    return dict(data)


def _no_extra(data: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(data) - allowed)
    if extra:
        prefix = f"{where}." if where else ""
        raise InputError(f"{prefix}{extra[0]}", f"unknown field; allowed: {sorted(allowed)}")


def _number(data: Mapping[str, Any], name: str, where: str, default: float) -> float:
    v = data.get(name, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}{name}", f"must be a finite number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Scenario:
    """A whole design: what to fly, how, and for how long."""

    n_drones: int = 3
    formation: Formation = field(default_factory=Formation)
    track: Track = field(default_factory=Circle)
    poles: Poles = field(default_factory=Poles)
    cone_angle: float = 45.0  # deg, half-angle of the pole cone (Fig. 7)
    model: Model = Model.NONLINEAR
    start: Start = field(default_factory=Start)
    duration: float = 30.0  # s
    sample_rate: float = 100.0  # Hz
    params: QuadParams = field(default_factory=QuadParams)
    limits: Limits = field(default_factory=Limits)
    description: str = ""  # free text, e.g. which thesis figure this reproduces

    def __post_init__(self) -> None:
        if not isinstance(self.description, str) or len(self.description) > 2000:
            raise InputError("description", "must be a string of at most 2000 characters")
        if isinstance(self.n_drones, bool) or not isinstance(self.n_drones, int):
            raise InputError("n_drones", f"must be an integer, got {self.n_drones!r}")
        if not 1 <= self.n_drones <= MAX_DRONES:
            raise InputError("n_drones", f"must be in [1, {MAX_DRONES}], got {self.n_drones}")
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and 0 < self.duration <= MAX_DURATION):
            raise InputError("duration", f"must be in (0, {MAX_DURATION:g}] s, got {self.duration!r}")
        if not (
            isinstance(self.sample_rate, (int, float))
            and math.isfinite(self.sample_rate)
            and 0 < self.sample_rate <= MAX_SAMPLE_RATE
        ):
            raise InputError("sample_rate", f"must be in (0, {MAX_SAMPLE_RATE:g}] Hz, got {self.sample_rate!r}")
        if self.duration * self.sample_rate < 1:
            raise InputError("sample_rate", "duration × sample_rate must be ≥ 1 (at least two samples)")
        if not (isinstance(self.cone_angle, (int, float)) and 0 < self.cone_angle < 90):
            raise InputError("controller.cone_angle", f"must be in (0, 90) deg, got {self.cone_angle!r}")
        object.__setattr__(self, "model", Model(self.model))
        # cross-field checks: custom offsets and start positions must match N
        self.formation.drone_offsets(self.n_drones)
        if self.start.kind == "positions" and len(self.start.positions or ()) != self.n_drones:
            raise InputError(
                "start.positions",
                f"needs exactly n_drones = {self.n_drones} rows, got {len(self.start.positions or ())}",
            )

    @property
    def n_samples(self) -> int:
        return int(round(self.duration * self.sample_rate)) + 1

    # --- JSON ---------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any) -> "Scenario":
        """Validate and build; any error names its field (``InputError.field``)."""
        data = _obj(data, "scenario")
        _no_extra(
            data,
            {"n_drones", "formation", "track", "controller", "model", "start", "duration", "sample_rate", "params", "limits", "description"},
            "",
        )
        d = cls()
        kwargs: dict[str, Any] = {}
        if "description" in data:
            kwargs["description"] = data["description"]
        if "n_drones" in data:
            kwargs["n_drones"] = data["n_drones"]
            if isinstance(data["n_drones"], float) and data["n_drones"].is_integer():
                kwargs["n_drones"] = int(data["n_drones"])
        if "formation" in data:
            f = _obj(data["formation"], "formation")
            _no_extra(f, {"shape", "spacing", "lag", "height_step", "offsets"}, "formation")
            offsets = f.get("offsets")
            if offsets is not None and not isinstance(offsets, (list, tuple)):
                raise InputError("formation.offsets", "must be a list of [Δχ, Δt, Δh] rows")
            kwargs["formation"] = Formation(
                shape=f.get("shape", d.formation.shape),
                spacing=f.get("spacing", d.formation.spacing),
                lag=f.get("lag", d.formation.lag),
                height_step=f.get("height_step", d.formation.height_step),
                offsets=tuple(offsets) if offsets is not None else None,
            )
        if "track" in data:
            tr = _obj(data["track"], "track")
            kind = tr.pop("kind", d.track.kind)
            if not isinstance(kind, str):
                raise InputError("track.kind", f"must be one of {sorted(TRACKS)}")
            kwargs["track"] = make_track(kind, **tr)
        if "controller" in data:
            c = _obj(data["controller"], "controller")
            _no_extra(c, {"poles", "cone_angle"}, "controller")
            if "poles" in c:
                kwargs["poles"] = Poles.from_dict(c["poles"])
            if "cone_angle" in c:
                kwargs["cone_angle"] = _number(c, "cone_angle", "controller.", d.cone_angle)
        if "model" in data:
            m = data["model"]
            if m not in [x.value for x in Model]:
                raise InputError("model", f"unknown model {m!r}; allowed: {[x.value for x in Model]}")
            kwargs["model"] = Model(m)
        if "start" in data:
            s = _obj(data["start"], "start")
            _no_extra(s, {"kind", "positions", "spacing"}, "start")
            pos = s.get("positions")
            if pos is not None and not isinstance(pos, (list, tuple)):
                raise InputError("start.positions", "must be a list of [x, y, z] rows")
            kwargs["start"] = Start(
                kind=s.get("kind", "reference"),
                positions=tuple(pos) if pos is not None else None,
                spacing=s.get("spacing", 1.0),
            )
        for name in ("duration", "sample_rate"):
            if name in data:
                kwargs[name] = _number(data, name, "", getattr(d, name))
        if "params" in data:
            kwargs["params"] = QuadParams.from_overrides(_obj(data["params"], "params"))
        if "limits" in data:
            lim = _obj(data["limits"], "limits")
            _no_extra(lim, {"safety_distance", "tilt_limit", "settle_tolerance"}, "limits")
            kwargs["limits"] = Limits(**lim)
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        defaults = QuadParams()
        overrides = {
            k: v for k, v in self.params.to_dict().items() if v != getattr(defaults, k)
        }
        return {
            "description": self.description,
            "n_drones": self.n_drones,
            "formation": self.formation.to_dict(),
            "track": self.track.to_dict(),
            "controller": {"poles": self.poles.to_dict(), "cone_angle": self.cone_angle},
            "model": self.model.value,
            "start": self.start.to_dict(),
            "duration": self.duration,
            "sample_rate": self.sample_rate,
            "params": overrides,
            "limits": self.limits.to_dict(),
        }

    @classmethod
    def from_json(cls, text: str) -> "Scenario":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError("scenario", f"malformed JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
        return cls.from_dict(data)

    def to_json(self, *, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, ensure_ascii=False)

    @classmethod
    def load(cls, path: str | Path) -> "Scenario":
        return cls.from_json(Path(path).read_text(encoding="utf-8"))

    def with_(self, **changes: Any) -> "Scenario":
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class Flight:
    """A scenario that was flown: its controller design, the result and the metrics."""

    scenario: Scenario
    design: ControllerDesign
    result: FlightResult
    metrics: FlightMetrics


def prepare(scenario: Scenario):
    """The reference terms, lags and start states of a scenario's drones."""
    offsets = scenario.formation.drone_offsets(scenario.n_drones)
    terms = scenario.track.terms(offsets.lateral)
    terms.poly[:, 2, 0] += offsets.height
    ref0 = evaluate(terms, [0.0], offsets.lag)[0, :, :3, 0]
    s0 = scenario.start.states(scenario.n_drones, ref0)
    return terms, offsets.lag, s0


def run(scenario: Scenario, *, record_states: bool = False, record_rotors: bool = False) -> Flight:
    """Fly a scenario: design the controller, simulate, and measure."""
    ctl = design(scenario.poles)
    terms, lag, s0 = prepare(scenario)
    result = simulate(
        model=scenario.model,
        params=scenario.params,
        design=ctl,
        terms=terms,
        lag=lag,
        start_states=s0,
        duration=scenario.duration,
        sample_rate=scenario.sample_rate,
        record_states=record_states,
        record_rotors=record_rotors,
    )
    return Flight(scenario=scenario, design=ctl, result=result, metrics=flight_metrics(result, scenario.limits))
