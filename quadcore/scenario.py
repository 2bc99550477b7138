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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from .controller import ControllerConfig, InputWeights, Poles
from .errors import InputError
from .fields import (
    CHOICE,
    CUSTOM,
    INTEGER,
    NESTED,
    TEXT,
    Spec,
    Vector,
    build,
    declare,
    defaults,
    dump,
    json_schema,
    loads,
    optional,
    plain,
    specs,
    validate,
)
from .formations import MAX_DRONES, Formation
from .metrics import Limits
from .params import QuadParams
from .plan import FormationChange, Landing, Plan, Takeoff, build_plan, changes_schema, parse_changes
from .sensing import Estimator, EstimatorDesign, Noise, Sensing, design_estimator
from .simulate import Model
from .start import Start, ground_grid
from .tracks import DEFAULT_TRACK, KIND, NO_NORMAL, TRACKS, Circle, Track, evaluate, track_from_dict, tracks_schema
from .wind import Environment, Turbulence

MAX_DURATION = 600.0  # s
MAX_SAMPLE_RATE = 1000.0  # Hz
MAX_RUNS = 100


def _parse_track(value: Any, where: str) -> Track:
    return value if isinstance(value, Track) else track_from_dict(value, where)


def _parse_params(value: Any, where: str) -> QuadParams:
    return value if isinstance(value, QuadParams) else build(QuadParams, value, where)


@dataclass(frozen=True)
class Scenario:
    """A whole design: what to fly, how, and for how long."""

    description: str = declare("", kind=TEXT, max_length=2000, doc="free text, e.g. which thesis figure this reproduces")
    n_drones: int = declare(3, kind=INTEGER, doc="number of drones; drone 0 leads", min=1, max=MAX_DRONES,
                            label="N drones", ui=(1, 500, 1))  # fmt: skip
    formation: Formation = declare(kind=NESTED, nested=Formation, factory=Formation, doc="the formation: shape and offsets")
    track: Track = declare(kind=CUSTOM, factory=Circle, doc="the leader's track",
                           custom=(_parse_track, Track.to_dict, tracks_schema()))  # fmt: skip
    controller: ControllerConfig = declare(kind=NESTED, nested=ControllerConfig, factory=ControllerConfig,
                                           doc="the controller: poles per chain and the pole cone")  # fmt: skip
    model: Model = declare(Model.NONLINEAR, kind=CHOICE, choices=tuple(m.value for m in Model), label="Model shown",
                           doc="linear: the thesis's hover model, solved exactly; nonlinear: Newton–Euler with rotor limits")  # fmt: skip
    start: Start = declare(kind=NESTED, nested=Start, factory=Start, doc="where the drones start")
    duration: float = declare(30.0, unit="s", doc="length of the flight", min=0.0, max=MAX_DURATION, min_exclusive=True,
                              label="Duration", ui=(1.0, 120.0, 1.0))  # fmt: skip
    sample_rate: float = declare(100.0, unit="Hz", doc="output samples per second", min=0.0, max=MAX_SAMPLE_RATE,
                                 min_exclusive=True, label="Sample rate", ui=(10.0, 200.0, 10.0))  # fmt: skip
    params: QuadParams = declare(kind=CUSTOM, factory=QuadParams, doc="quadcopter parameters that differ from Table 1",
                                 custom=(_parse_params, QuadParams.overrides, json_schema(QuadParams)))  # fmt: skip
    limits: Limits = declare(kind=NESTED, nested=Limits, factory=Limits, doc="the safety limits a flight is judged by")
    formation_changes: tuple[FormationChange, ...] = declare(
        (), kind=CUSTOM, doc="changes to other formations in flight, in time order (none: one formation throughout)",
        custom=(parse_changes, lambda v: [c.to_dict() for c in v], changes_schema()),
    )  # fmt: skip
    takeoff: Takeoff | None = declare(None, kind=CUSTOM, nullable=True, doc="a climb from the ground positions into the "
                                      "first formation at the start (none: the references start in the formation)",
                                      custom=optional(Takeoff))  # fmt: skip
    landing: Landing | None = declare(None, kind=CUSTOM, nullable=True, doc="a descent of every drone to its ground position",
                                      custom=optional(Landing))  # fmt: skip
    environment: Environment = declare(kind=NESTED, nested=Environment, factory=Environment,
                                       doc="the air: mean wind and turbulence (they act through params.drag)")  # fmt: skip
    sensing: Sensing = declare(kind=NESTED, nested=Sensing, factory=Sensing,
                               doc="what the controller measures, with what noise and how often, and its state estimator")
    runs: int = declare(1, kind=INTEGER, min=1, max=MAX_RUNS, label="Runs", ui=(1, MAX_RUNS, 1),
                        doc="flights of the same design with turbulence seeds seed, seed + 1, …: the metrics give their spread")  # fmt: skip

    CROSS_RULES: ClassVar[tuple[str, ...]] = (
        "duration × sample_rate ≥ 1 (at least two samples)",
        *Formation.CROSS_RULES, *Start.CROSS_RULES, *Environment.CROSS_RULES, *Sensing.CROSS_RULES,
        *ControllerConfig.CROSS_RULES, *QuadParams.CROSS_RULES,
        "take-off, formation changes and landing in time order, none overlapping the one before, all ending by the flight's end",
        "formation_changes[i].formation: the same rules as formation (custom offsets: n_drones rows)",
    )  # fmt: skip
    """Rules between fields that a JSON Schema cannot say; the schema's description lists them."""

    def __post_init__(self) -> None:
        validate(self, "")
        object.__setattr__(self, "model", Model(self.model))
        if self.duration * self.sample_rate < 1:
            raise InputError("sample_rate", "duration × sample_rate must be ≥ 1 (at least two samples)")
        # cross-field checks: custom offsets and start positions must match N; normal offsets need a track that has them
        self.formation.drone_offsets(self.n_drones)
        if self.formation.offset_mode == "normal" and not self.track.normal_offsets:
            raise InputError("formation.offset_mode", NO_NORMAL.format(kind=self.track.kind))
        if self.start.kind == "positions" and len(self.start.positions or ()) != self.n_drones:
            raise InputError(
                "start.positions",
                f"needs exactly n_drones = {self.n_drones} rows, got {len(self.start.positions or ())}",
            )
        self._check_plan()
        self.sensing.check_rates(self.sample_rate)

    def _check_plan(self) -> None:
        """Take-off, changes and landing in time order, each inside the flight; each change's formation valid for N."""
        end, what = 0.0, "the flight's start"
        if self.takeoff is not None:
            end, what = self.takeoff.duration, "the take-off"
            if end > self.duration:
                raise InputError("takeoff.duration", f"the take-off ends at {end:g} s, after the flight's end ({self.duration:g} s)")
        for i, change in enumerate(self.formation_changes):
            where = f"formation_changes[{i}]"
            try:
                change.formation.drone_offsets(self.n_drones)
            except InputError as exc:
                raise InputError(f"{where}.{exc.field}", exc.message) from None
            if change.formation.offset_mode == "normal" and not self.track.normal_offsets:
                raise InputError(f"{where}.formation.offset_mode", NO_NORMAL.format(kind=self.track.kind))
            end, what = _after(where, change.at, change.duration, end, what, self.duration), f"change {i + 1}"
        if self.landing is not None:
            _after("landing", self.landing.at, self.landing.duration, end, what, self.duration)

    @property
    def planned(self) -> bool:
        """Whether the flight has a plan: formation changes, a take-off or a landing."""
        return bool(self.formation_changes) or self.takeoff is not None or self.landing is not None

    @property
    def seed(self) -> int:
        """The seed of run 0: the turbulence's, else the sensing noise's (runs count from it)."""
        turb = self.environment.turbulence
        return self.sensing.seed if turb is None else turb.seed

    def estimator(self) -> EstimatorDesign | None:
        """The state estimator of ``sensing`` for the drone the controller was designed for (None: perfect)."""
        return design_estimator(self.sensing, self.controller.design_params or self.params, self.sample_rate)

    @property
    def poles(self) -> Poles:
        return self.controller.poles

    @property
    def cone_angle(self) -> float:
        return self.controller.cone_angle

    @property
    def n_samples(self) -> int:
        return int(round(self.duration * self.sample_rate)) + 1

    # --- JSON ---------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any) -> Scenario:
        """Validate and build; any error names its field (``InputError.field``)."""
        return build(cls, data, "")

    def to_dict(self) -> dict[str, Any]:
        out = dump(self)
        out["model"] = self.model.value
        for name in ("formation_changes", "takeoff", "landing"):  # absent: files keep their form
            if not out[name]:
                del out[name]
        if self.environment == Environment():
            del out["environment"]
        if self.sensing == Sensing():
            del out["sensing"]
        if self.runs == 1:
            del out["runs"]
        return out

    @classmethod
    def schema(cls) -> dict[str, Any]:
        """JSON Schema of a scenario, read from the field declarations."""
        s = json_schema(cls)
        s["title"] = "Scenario"
        s["description"] = ("A whole design. SI units; absent fields take their defaults. Rules between fields: "
                            + "; ".join(cls.CROSS_RULES) + ".")  # fmt: skip
        return s

    @classmethod
    def from_json(cls, text: str) -> Scenario:
        return cls.from_dict(loads(text, "scenario"))

    def to_json(self, *, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, ensure_ascii=False)

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        return cls.from_json(Path(path).read_text(encoding="utf-8"))

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)


def _after(where: str, at: float, duration: float, end: float, what: str, flight: float) -> float:
    if at < end:
        raise InputError(f"{where}.at", f"starts at {at:g} s, before {what} ends at {end:g} s; allowed: [{end:g}, {flight:g}] s")
    if at + duration > flight:
        raise InputError(f"{where}.duration", f"ends at {at + duration:g} s, after the flight's end ({flight:g} s); "
                                              f"allowed: (0, {flight - at:g}] s")  # fmt: skip
    return at + duration


def formation_terms(scenario: Scenario, formation: Formation):
    """The reference terms and lags of a formation's slots on the scenario's track."""
    offsets = formation.drone_offsets(scenario.n_drones)
    terms = scenario.track.terms(offsets.lateral, formation.offset_mode)
    terms.poly[:, 2, 0] += offsets.height
    return terms, offsets.lag


def ground_positions(scenario: Scenario) -> np.ndarray:
    """(n, 3) m: where each drone stands before a take-off and after a landing: its start on
    the ground grid or at the given positions, else below its first reference at t = 0."""
    if scenario.start.kind == "ground":
        return ground_grid(scenario.n_drones, scenario.start.spacing)
    if scenario.start.kind == "positions":
        return np.array(scenario.start.positions, dtype=float).reshape(scenario.n_drones, 3)
    terms, lag = formation_terms(scenario, scenario.formation)
    xyz = evaluate(terms, np.zeros(1), lag)[0, :, :3, 0].copy()
    xyz[:, 2] = 0.0
    return xyz


def plan(scenario: Scenario) -> Plan | None:
    """The plan of a flight with formation changes, a take-off or a landing (None without)."""
    if not scenario.planned:
        return None
    phases = [formation_terms(scenario, f) for f in (scenario.formation, *(c.formation for c in scenario.formation_changes))]
    return build_plan(phases, scenario.formation_changes, ground_positions(scenario), scenario.takeoff, scenario.landing)


class Leaf(NamedTuple):
    """A scenario field that holds a value: its declaration, its default (JSON form) and, for a
    track parameter, the track kinds that have it."""

    spec: Spec
    default: Any
    kinds: tuple[str, ...] = ()


def leaf_fields() -> dict[str, Leaf]:
    """Every value-holding field of a scenario by dotted path (``formation.spacing``,
    ``track.radius``, …), read from the declarations: the one walk the catalog and the designer share."""
    out: dict[str, Leaf] = {}
    for prefix, cls in _sections():
        dflt = defaults(cls)
        for name, spec in specs(cls).items():
            if spec.kind not in (NESTED, CUSTOM):
                out[prefix + name] = Leaf(spec, plain(dflt[name]))
    out["track.kind"] = Leaf(KIND, DEFAULT_TRACK)
    for kind, track_cls in TRACKS.items():
        dflt = defaults(track_cls)
        for name, spec in specs(track_cls).items():
            path = f"track.{name}"
            leaf = out.get(path) or Leaf(spec, plain(dflt[name]))
            out[path] = leaf._replace(kinds=(*leaf.kinds, kind))
    return out


def _sections() -> tuple[tuple[str, Any], ...]:
    """Each declared part of a scenario (tracks aside) with its path's prefix."""
    return (("", Scenario), ("formation.", Formation), ("start.", Start), ("controller.", ControllerConfig),
            ("controller.lqr.r.", InputWeights), ("params.", QuadParams), ("limits.", Limits),
            ("environment.", Environment), ("environment.turbulence.", Turbulence), ("sensing.", Sensing), ("sensing.noise.", Noise),
            ("sensing.estimator.", Estimator))  # fmt: skip


def component_fields() -> dict[str, Leaf]:
    """Each component of a vector field that always holds a vector (``environment.wind.x``,
    ``params.drag.z``) as a number: what a sweep may vary besides ``leaf_fields``."""
    out: dict[str, Leaf] = {}
    for prefix, cls in _sections():
        dflt = defaults(cls)
        for name, spec in specs(cls).items():
            if isinstance(spec.custom, Vector) and not spec.nullable:
                for n, (element, d) in spec.custom.components(spec, name, dflt[name]).items():
                    out[f"{prefix}{name}.{n}"] = Leaf(element, d)
    return out


def field_catalog() -> dict[str, dict[str, Any]]:
    """Every field of a scenario by dotted path, with its unit, default, range and meaning (read
    from the declarations); track parameters list the kinds that have them."""
    return {path: {**leaf.spec.catalog_entry(leaf.default), **({"kinds": list(leaf.kinds)} if leaf.kinds else {})}
            for path, leaf in leaf_fields().items()}  # fmt: skip
