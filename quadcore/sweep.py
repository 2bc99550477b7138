"""Design sweeps: many variations of one scenario, flown on a Dask cluster, one table row each.

A sweep (JSON names kept stable for scripts)::

    {"base": SCENARIO,
     "vary": [{"path": "formation.spacing", "values": [0.4, 0.6, 0.8]},
              {"path": "controller.pole_scale", "min": 0.5, "max": 4, "count": 8, "scale": "log"}],
     "mode": "grid" | "random", "samples": 200, "seed": 0, "max_saturation": 0.05}

A path names a number, a choice or a switch of a scenario (:func:`quadcore.scenario.leaf_fields`,
the one declaration of the fields; ``controller.pole_scale`` scales every pole;
``controller.feedforward``, ``model``, ``controller.integral`` take ``values``). ``grid`` flies
every combination (the first path varies slowest); ``random`` draws ``samples`` designs, each
field independently: uniform in [min, max] (``log``: uniform in its logarithm), or one of ``values``.

The pieces: :class:`Sweep` (the declaration, checked like a scenario), :func:`designs` (the
enumeration), :func:`fly_rows` (a block of designs in one worker thread, the task the cluster
runs) and :func:`run_sweep` (the Dask driver: embedded or an existing cluster). Dask is imported
only when a sweep runs.
"""

from __future__ import annotations

import copy
import csv
import functools
import io
import itertools
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InputError
from .fields import BOOLEAN, CHOICE, CUSTOM, INTEGER, NUMBER, build, declare, defaults, dump, get_path, json_schema, set_path, validate
from .flight import Flight, run
from .scenario import Leaf, Scenario, component_fields, leaf_fields
from .simulate import Workspace, flights_in_this_thread
from .tune import excess, judge

MAX_FLIGHTS = 100_000  # designs in one sweep
MAX_DRONE_SAMPLES = 5_000_000_000  # Σ drones × samples over a sweep's designs (≈ 6 min of 21-drone flights on 2 cores)
MAX_VARY = 8  # fields varied together
CHUNK_DRONE_SAMPLES = 750_000  # per task: ≈ 0.15 s of nonlinear flight (scheduling a task costs ~1 ms; the last ones even out)
TASKS_PER_THREAD = 4  # at least this many tasks per worker thread, so that the load evens out
SCHEDULER_ENV = "FORMATION_DESIGNER_SCHEDULER"  # tcp://HOST:8786: run sweeps on that cluster

SCALES = ("linear", "log")
MODES = ("grid", "random")


NUMERIC = (NUMBER, INTEGER)
NOT_SWEPT = ("track.kind",)  # a track's kind decides which parameters it has: sweep a kind's own parameters instead


@functools.cache
def _leaves() -> dict[str, Leaf]:
    """The fields a sweep may vary: numbers (a range or values), choices and switches (values)."""
    return {path: leaf for path, leaf in {**leaf_fields(), **component_fields()}.items()
            if leaf.spec.kind in (*NUMERIC, CHOICE, BOOLEAN) and path not in NOT_SWEPT}  # fmt: skip


def sweepable() -> dict[str, dict[str, Any]]:
    """The fields a sweep may vary, by path: their catalog entries (type, unit, range or choices, default)."""
    return {path: {**leaf.spec.catalog_entry(leaf.default), **({"kinds": list(leaf.kinds)} if leaf.kinds else {})}
            for path, leaf in _leaves().items()}  # fmt: skip


def _kind(path: str) -> str:
    return _leaves()[path].spec.kind


def _plain(path: str, v: Any) -> Any:
    """A design's value in its field's JSON type (the enumeration holds floats for numbers)."""
    kind = _kind(path)
    if kind == INTEGER:
        return int(v)
    if kind == NUMBER:
        return float(v)
    return bool(v) if kind == BOOLEAN else str(v)


def _parse_values(value: Any, where: str) -> tuple[Any, ...] | None:
    """A list of values (each checked against its field's declaration by the sweep)."""
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or not value or len(value) > MAX_FLIGHTS:
        raise InputError(where, f"must be a list of 1 to {MAX_FLIGHTS:,} values")
    for i, v in enumerate(value):
        if not isinstance(v, (int, float, str)):  # (bool is an int)
            raise InputError(f"{where}[{i}]", f"must be a number, a string or true/false, got {v!r}")
    return tuple(value)


_VALUES_SCHEMA = {"anyOf": [{"type": "array", "items": {"type": ["number", "string", "boolean"]}, "minItems": 1,
                             "maxItems": MAX_FLIGHTS}, {"type": "null"}]}  # fmt: skip


def _parse_path(value: Any, where: str) -> str:
    leaves = _leaves()
    if not isinstance(value, str) or value not in leaves:
        name = value.split(".")[-1] if isinstance(value, str) else None
        near = [p for p in leaves if p.split(".")[-1] == name]
        hint = f" (did you mean {near[0]}?)" if near else ""
        raise InputError(where, f"{value!r} is not a field a sweep can vary{hint}; allowed: {sorted(leaves)}")
    return value


@dataclass(frozen=True)
class Vary:
    """One field varied: a list of values, or a range [min, max] (``count`` points on a grid)."""

    path: str = declare("formation.spacing", kind=CUSTOM, doc="dotted path of a scenario field (a number, choice or switch), "
                                                              "e.g. formation.spacing",
                        custom=(_parse_path, str, {"type": "string", "enum": sorted(_leaves())}))  # fmt: skip
    values: tuple[float, ...] | None = declare(None, kind=CUSTOM, doc="the values to fly (instead of min/max)",
                                               custom=(_parse_values, lambda v: None if v is None else list(v), _VALUES_SCHEMA))  # fmt: skip
    min: float | None = declare(None, doc="smallest value of the range", nullable=True)
    max: float | None = declare(None, doc="largest value of the range", nullable=True)
    count: int = declare(10, kind=INTEGER, doc="grid points across the range (the grid mode)", min=1, max=MAX_FLIGHTS)
    scale: str = declare("linear", kind=CHOICE, choices=SCALES, doc="linear: evenly spaced; log: evenly spaced in the logarithm")

    def __post_init__(self) -> None:
        validate(self, "")

    def to_dict(self) -> dict[str, Any]:
        out = dump(self)
        return {k: v for k, v in out.items() if v is not None}


def _parse_vary(value: Any, where: str) -> tuple[Vary, ...]:
    if not isinstance(value, (list, tuple)) or not 1 <= len(value) <= MAX_VARY:
        raise InputError(where, f"must be a list of 1 to {MAX_VARY} fields to vary")
    return tuple(v if isinstance(v, Vary) else build(Vary, v, f"{where}[{i}]") for i, v in enumerate(value))


def _parse_base(value: Any, where: str) -> Scenario:
    if isinstance(value, Scenario):
        return value
    try:
        return Scenario.from_dict(value)
    except InputError as exc:
        raise InputError(f"{where}.{exc.field}" if exc.field else where, exc.message) from None


def _vary_schema() -> dict[str, Any]:
    """A vary entry's schema with the rules JSON Schema can say that a test generator can also
    follow: by the kind of field the path names, values of its type (a number's values are
    numbers, an integer's integers, a switch's true or false, a choice's strings), or for a number min and max (min > 0
    on a log scale), not both; a switch or choice gives values. Each value's own range or choice,
    min ≤ max and a track's own parameters are listed in the sweep's description (a branch per
    path would say the ranges too, but more than ~30 branches are past what schemathesis's
    generator takes)."""
    item = json_schema(Vary)
    unset = {"type": "null"}  # absent, or null
    leaves = _leaves()

    def named(kinds: tuple[str, ...]) -> dict[str, Any]:
        paths = sorted(p for p, leaf in leaves.items() if leaf.spec.kind in kinds)
        out: dict[str, Any] = {"required": ["path"], "properties": {"path": {"enum": paths}}}
        return {"anyOf": [out, {"not": {"required": ["path"]}}]} if defaults(Vary)["path"] in paths else out

    def values(item_schema: dict[str, Any]) -> dict[str, Any]:
        return {"type": "array", "items": item_schema, "minItems": 1, "maxItems": MAX_FLIGHTS}

    def numbers(kind: str) -> dict[str, Any]:
        ends = {"values": unset, "min": {"type": "number"}, "max": {"type": "number"}}
        return {"anyOf": [{"required": ["values"], "properties": {"values": values({"type": kind}), "min": unset, "max": unset}},
                          {"required": ["min", "max"], "properties": ends}]}  # fmt: skip

    no_range = {"min": unset, "max": unset}
    item["allOf"] = [
        {"if": named((NUMBER,)), "then": numbers(NUMBER)},
        {"if": named((INTEGER,)), "then": numbers(INTEGER)},
        {"if": named((BOOLEAN,)), "then": {"required": ["values"], "properties": {"values": values({"type": "boolean"}), **no_range}}},
        {"if": named((CHOICE,)), "then": {"required": ["values"], "properties": {"values": values({"type": "string"}), **no_range}}},
        {"if": {"required": ["scale"], "properties": {"scale": {"const": "log"}}},
         "then": {"properties": {"min": {"anyOf": [{"type": "number", "exclusiveMinimum": 0}, unset]}}}},
    ]  # fmt: skip
    return {"type": "array", "items": item, "minItems": 1, "maxItems": MAX_VARY}


@dataclass(frozen=True)
class Sweep:
    """Many variations of one design: what is varied, how the designs are chosen."""

    base: Scenario = declare(kind=CUSTOM, factory=Scenario, doc="the design every variation starts from",
                             custom=(_parse_base, Scenario.to_dict, {"type": "object", "description": "a scenario"}))  # fmt: skip
    vary: tuple[Vary, ...] = declare(kind=CUSTOM, factory=lambda: (Vary("controller.pole_scale", min=0.5, max=2.0),),
                                     doc="the fields varied", custom=(_parse_vary, lambda v: [x.to_dict() for x in v], _vary_schema()))  # fmt: skip
    mode: str = declare("grid", kind=CHOICE, choices=MODES, doc="grid: every combination; random: independent random draws")
    samples: int = declare(100, kind=INTEGER, doc="designs drawn (the random mode)", min=1, max=MAX_FLIGHTS)
    seed: int = declare(0, kind=INTEGER, doc="seed of the random draws", min=0, max=2**32 - 1)
    max_saturation: float = declare(0.05, unit="1", doc="largest share of samples a rotor may saturate in a safe design", min=0.0, max=1.0)

    CROSS_RULES = (
        "vary[i].path names a number, choice or switch of a scenario (for a track parameter, one the base's track has); each once",
        "each vary entry gives values, or for a number min and max (min ≤ max; min > 0 on a log scale), inside the field's range "
        "or choices (GET /api/catalog → sweeps.paths: each path's type, range or choices)",
        f"at most {MAX_FLIGHTS:,} designs and {MAX_DRONE_SAMPLES:.0e} drone-samples (drones × samples) in all",
    )

    def __post_init__(self) -> None:
        validate(self, "")
        leaves = _leaves()
        seen: set[str] = set()
        for i, v in enumerate(self.vary):
            where = f"vary[{i}]"
            leaf = leaves[v.path]  # (a Vary holds only paths its parse accepted)
            if leaf.kinds and self.base.track.kind not in leaf.kinds:
                raise InputError(f"{where}.path", f"the base's {self.base.track.kind!r} track has no {v.path.split('.', 1)[1]!r}; "
                                                  f"tracks that have it: {list(leaf.kinds)}")  # fmt: skip
            if v.path in seen:
                raise InputError(f"{where}.path", f"{v.path!r} is varied twice")
            seen.add(v.path)
            spec = leaf.spec
            if spec.kind not in NUMERIC and v.values is None:
                raise InputError(f"{where}.values", f"{v.path} is a {spec.kind}: give its values (allowed: "
                                                    f"{list(spec.choices) if spec.kind == CHOICE else [True, False]})")  # fmt: skip
            if v.values is not None:
                if v.min is not None or v.max is not None:
                    raise InputError(f"{where}.values", "give values or min and max, not both")
                for k, x in enumerate(v.values):
                    spec.check(x, f"{where}.values[{k}]")  # the field's own type and range or choices, naming the entry
                continue
            if v.min is None or v.max is None:
                raise InputError(f"{where}.{'min' if v.min is None else 'max'}", "give values, or both min and max")
            for end in ("min", "max"):
                x = getattr(v, end)
                if not math.isfinite(x) or not spec.in_range(x):
                    raise InputError(f"{where}.{end}", f"{v.path} must be in {spec.range_text()}, got {x:g}")
            if v.min > v.max:
                raise InputError(f"{where}.max", f"must be ≥ min = {v.min:g}, got {v.max:g}")
            if v.scale == "log" and v.min <= 0:
                raise InputError(f"{where}.min", f"must be > 0 on a log scale, got {v.min:g}")
            if spec.kind == INTEGER and math.floor(v.max) < math.ceil(v.min):
                raise InputError(f"{where}.max", f"{v.path} is an integer: [{v.min:g}, {v.max:g}] holds none")
        n = self.n_designs
        if n > MAX_FLIGHTS:
            raise InputError("vary" if self.mode == "grid" else "samples", f"{n:,} designs; at most {MAX_FLIGHTS:,} in one sweep")
        work = self.drone_samples()
        if work > MAX_DRONE_SAMPLES:
            raise InputError("vary" if self.mode == "grid" else "samples",
                             f"{work:.3g} drone-samples (drones × samples over all designs); at most {MAX_DRONE_SAMPLES:.3g}")  # fmt: skip

    # --- the designs ----------------------------------------------------------------------
    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(v.path for v in self.vary)

    @functools.cached_property
    def axes(self) -> tuple[np.ndarray, ...]:
        """Each varied field's grid points (read-only; computed once)."""
        out = tuple(_grid_values(v) for v in self.vary)
        for a in out:
            a.flags.writeable = False
        return out

    @functools.cached_property
    def table(self) -> np.ndarray:
        """The designs (:func:`designs`; read-only, drawn or enumerated once)."""
        out = _enumerate(self)
        out.flags.writeable = False
        return out

    @property
    def n_designs(self) -> int:
        if self.mode == "random":
            return self.samples
        return math.prod(len(a) for a in self.axes)

    def drone_samples(self) -> float:
        """Σ drones × samples over the designs (the work; ``n_drones``, ``duration`` and
        ``sample_rate`` may be varied)."""
        b = self.base
        table = designs(self) if {"n_drones", "duration", "sample_rate"} & set(self.paths) else None
        if table is None:
            return float(self.n_designs) * b.n_drones * b.n_samples
        col = {p: table[:, i].astype(float) for i, p in enumerate(self.paths) if p in ("n_drones", "duration", "sample_rate")}
        n = col.get("n_drones", b.n_drones)
        samples = np.round(col.get("duration", b.duration) * col.get("sample_rate", b.sample_rate)) + 1
        return float(np.sum(n * samples))

    # --- JSON -------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any) -> Sweep:
        return build(cls, data, "")

    def to_dict(self) -> dict[str, Any]:
        return dump(self)

    @classmethod
    def schema(cls) -> dict[str, Any]:
        s = json_schema(cls)
        s["title"] = "Sweep"
        s["properties"]["base"] = {**Scenario.schema(), "description": "the design every variation starts from (a scenario)"}
        s["description"] = "Many variations of one design. Rules: " + "; ".join(cls.CROSS_RULES) + "."
        return s


def _is_integer(path: str) -> bool:
    return _kind(path) == INTEGER


def _grid_values(v: Vary) -> np.ndarray:
    """The grid points of one varied field: evenly spaced (on a log scale: in the logarithm) and
    rounded to 15 significant digits; an integer field's range: its distinct rounded points."""
    if v.values is not None:
        return np.asarray(v.values, dtype=float if _kind(v.path) in NUMERIC else object)
    assert v.min is not None and v.max is not None
    if v.scale == "log":
        pts = np.geomspace(v.min, v.max, v.count)
    else:
        pts = np.linspace(v.min, v.max, v.count)
    if _is_integer(v.path):
        return np.unique(np.clip(np.round(pts), math.ceil(v.min), math.floor(v.max)))
    # to 15 significant digits: 0.2 … 1.0 in 5 points gives 0.6, not linspace's 0.6000000000000001
    return np.array([float(f"{x:.15g}") for x in pts])


def designs(sweep: Sweep) -> np.ndarray:
    """(n_designs, n_fields) values, one row per design, columns in ``sweep.paths`` order (floats;
    objects where a choice or switch is varied).

    grid: the Cartesian product, the first field varying slowest (``itertools.product``).
    random: ``numpy.random.default_rng(seed)`` draws each field in turn, ``samples`` values
    each: ``uniform(min, max)``, on a log scale ``exp(uniform(ln min, ln max))``, an integer
    field ``integers(ceil min, floor max + 1)``, a list of values ``choice(values)``.
    """
    return sweep.table


def _enumerate(sweep: Sweep) -> np.ndarray:
    if sweep.mode == "grid":
        axes = sweep.axes
        numeric = all(a.dtype != object for a in axes)
        return np.array(list(itertools.product(*axes)), dtype=float if numeric else object).reshape(-1, len(axes))
    rng = np.random.default_rng(sweep.seed)
    cols = []
    for v in sweep.vary:
        n = sweep.samples
        if v.values is not None:
            cols.append(rng.choice(_grid_values(v), size=n))
            continue
        assert v.min is not None and v.max is not None
        if _is_integer(v.path):
            cols.append(rng.integers(math.ceil(v.min), math.floor(v.max) + 1, size=n).astype(float))
        elif v.scale == "log":
            cols.append(np.exp(rng.uniform(math.log(v.min), math.log(v.max), size=n)))
        else:
            cols.append(rng.uniform(v.min, v.max, size=n))
    numeric = all(c.dtype != object for c in cols)
    return np.stack(cols, axis=1) if numeric else np.stack([c.astype(object) for c in cols], axis=1)


def design_dict(base: dict[str, Any], paths: Sequence[str], values: Sequence[float]) -> dict[str, Any]:
    """The JSON of one design: ``base`` with each dotted path set (an integer field as an int)."""
    d = copy.deepcopy(base)
    for path, v in zip(paths, values, strict=True):
        vector = path.rsplit(".", 1)[0]
        if vector in _vectors() and get_path(d, vector) is None:  # a vector's component: the vector first, at its default
            set_path(d, vector, list(_vectors()[vector]))
        set_path(d, path, _plain(path, v))
    return d


@functools.cache
def _vectors() -> dict[str, tuple[Any, ...]]:
    """Each vector field whose components a sweep may vary, by path: its default."""
    out: dict[str, tuple[Any, ...]] = {}
    for path, leaf in component_fields().items():
        vector = path.rsplit(".", 1)[0]
        out[vector] = (*out.get(vector, ()), leaf.default)
    return out


def design_scenario(sweep: Sweep, index: int) -> Scenario:
    """Design number ``index`` of a sweep as a scenario (what a row's values mean)."""
    return Scenario.from_dict(design_dict(sweep.base.to_dict(), sweep.paths, designs(sweep)[index]))


# --- one row per design -----------------------------------------------------------------------
COLUMNS: dict[str, str] = {
    "design": "the design's number in the enumeration",
    "status": "ok | diverged | invalid (the values break a rule between fields: see message)",
    "safe": "no divergence, tilt within limits.tilt_limit, no pair within limits.safety_distance (or inside limits.safety_ellipsoid), "
            "saturation ≤ max_saturation",
    "broken": "the limits broken, ';'-separated (tune.LIMITS names)",
    "settling_time": "s, when every drone's error stays below limits.settle_tolerance (NaN: never)",
    "steady_error": "m, largest tracking error over the last 10 % of the flight",
    "min_separation": "m, the closest any two drones came (NaN: one drone)",
    "min_separation_i": "the closer pair's first drone (-1: none)",
    "min_separation_j": "the closer pair's second drone (-1: none)",
    "min_separation_time": "s, when they were closest",
    "planned_min_separation": "m, the closest the planned paths bring two drones (below the safety distance: no controller "
                              "can fix it; NaN: one drone)",
    "excess": "how far past its limits: the largest share by which the separation fell short, the tilt or the saturated share "
              "went past its limit (0: every limit kept; inf: diverged; the least unsafe design has the smallest)",
    "max_tilt": "deg, the largest tilt of any drone",
    "saturated_fraction": "largest share of samples any drone's rotors spent saturated",
    "diverged_at": "s, when the flight diverged (NaN: it did not)",
    "message": "why a design is invalid, or what diverged",
}
"""The result columns after the varied fields (named by their paths), with their meaning."""

INT_COLUMNS = ("design", "min_separation_i", "min_separation_j")
TEXT_COLUMNS = ("status", "broken", "message")
BOOL_COLUMNS = ("safe",)

_local = threading.local()


def _nan(v: float | None) -> float:
    return math.nan if v is None else float(v)


def fly_rows(base: dict[str, Any], paths: Sequence[str], values: Sequence[Sequence[float]], first: int,
             max_saturation: float, nice: int = 0) -> list[dict[str, Any]]:  # fmt: skip
    """Fly designs ``first``, ``first + 1``, … (``values``: one row of field values each) and
    return their result rows: the task a cluster's worker runs. The task keeps its output memory
    from one flight to the next (:class:`~quadcore.simulate.Workspace`) and lets it go when it
    ends (kept by the thread, it stayed after the sweep: the size of its largest flight's outputs,
    per worker thread); ``nice`` > 0 lowers the worker thread's CPU priority (Linux), so that a
    server's requests come first."""
    ws = Workspace()
    if nice > 0 and getattr(_local, "nice", 0) < nice and hasattr(os, "setpriority"):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)  # this thread only (Linux)
            _local.nice = nice
        except OSError:  # pragma: no cover - not permitted
            pass
    rows = []
    with flights_in_this_thread():  # the cluster's threads fly the designs side by side already
        for k, vals in enumerate(values):
            rows.append(_fly_row(base, paths, vals, first + k, max_saturation, ws))
    return rows


def _fly_row(base: dict[str, Any], paths: Sequence[str], vals: Sequence[float], design: int, max_saturation: float,
             ws: Workspace) -> dict[str, Any]:  # fmt: skip
    """The result row of one design."""
    row: dict[str, Any] = {"design": design}
    row.update({p: _plain(p, v) for p, v in zip(paths, vals, strict=True)})
    try:
        sc = Scenario.from_dict(design_dict(base, paths, vals))
    except InputError as exc:
        row.update(_empty_result("invalid", str(exc)))
        return row
    row.update(result_row(run(sc, workspace=ws), max_saturation))
    return row


def _empty_result(status: str, message: str) -> dict[str, Any]:
    return {"status": status, "safe": False, "broken": "", "settling_time": math.nan, "steady_error": math.nan,
            "min_separation": math.nan, "min_separation_i": -1, "min_separation_j": -1, "min_separation_time": math.nan,
            "planned_min_separation": math.nan, "excess": math.nan,
            "max_tilt": math.nan, "saturated_fraction": math.nan, "diverged_at": math.nan, "message": message}  # fmt: skip


def result_row(flight: Flight, max_saturation: float) -> dict[str, Any]:
    """The result columns of one flown design."""
    m, r = flight.metrics, flight.result
    broken, _ = judge(flight, max_saturation)
    i, j = m.min_separation_pair or (-1, -1)
    return {"status": r.status, "safe": not broken, "broken": ";".join(broken), "settling_time": _nan(m.settling_time),
            "steady_error": m.steady_error, "min_separation": _nan(m.min_separation), "min_separation_i": i,
            "min_separation_j": j, "min_separation_time": _nan(m.min_separation_time),
            "planned_min_separation": _nan(m.planned_min_separation), "excess": excess(flight, max_saturation), "max_tilt": m.max_tilt,
            "saturated_fraction": m.saturated_fraction, "diverged_at": _nan(r.diverged_at),
            "message": "" if r.status == "ok" else r.message}  # fmt: skip


# --- the table ----------------------------------------------------------------------------------
@dataclass
class SweepTable:
    """The rows of a sweep as columns: the varied fields (by path), then :data:`COLUMNS`."""

    paths: tuple[str, ...]
    rows: list[dict[str, Any]]
    status: str = "done"  # done | cancelled | timed_out
    elapsed: float = 0.0  # s
    engine: str = ""  # where it ran, in words
    total: int = 0  # designs the sweep has (rows may be fewer when cancelled)

    @property
    def columns(self) -> list[str]:
        return ["design", *self.paths, *[c for c in COLUMNS if c != "design"]]

    def column(self, name: str) -> np.ndarray:
        return np.array([r[name] for r in self.rows])

    def best_safe(self) -> dict[str, Any] | None:
        """The safe row that settled soonest (then: the smallest steady error); None if none is safe."""
        safe = [r for r in self.rows if r["safe"]]
        if not safe:
            return None
        return min(safe, key=lambda r: (r["settling_time"] if r["settling_time"] == r["settling_time"] else math.inf, r["steady_error"]))

    def least_unsafe(self) -> dict[str, Any] | None:
        """When no design is safe: the flown row least past its limits (smallest ``excess``), None if
        every design diverged or was invalid, or some design is safe."""
        if any(r["safe"] for r in self.rows):
            return None
        flown = [r for r in self.rows if r["excess"] == r["excess"] and not math.isinf(r["excess"])]
        return min(flown, key=lambda r: r["excess"]) if flown else None

    def records(self) -> list[dict[str, Any]]:
        """The rows as JSON-ready dicts (NaN and inf as None)."""
        return [{c: (None if isinstance(r[c], float) and not math.isfinite(r[c]) else r[c]) for c in self.columns} for r in self.rows]

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow(["" if isinstance(r[c], float) and math.isnan(r[c]) else (repr(r[c]) if isinstance(r[c], float) else r[c])
                        for c in self.columns])  # fmt: skip
        return buf.getvalue()

    def to_arrow(self) -> Any:
        import pyarrow as pa  # noqa: PLC0415 - only when a Parquet table is asked for

        data: dict[str, Any] = {}
        for c in self.columns:
            vals = [r[c] for r in self.rows]
            kind = _kind(c) if c in self.paths else None
            if c in INT_COLUMNS or kind == INTEGER:
                data[c] = pa.array(vals, type=pa.int64())
            elif c in TEXT_COLUMNS or kind == CHOICE:
                data[c] = pa.array(vals, type=pa.string())
            elif c in BOOL_COLUMNS or kind == BOOLEAN:
                data[c] = pa.array(vals, type=pa.bool_())
            else:
                data[c] = pa.array(vals, type=pa.float64())
        meta = {"status": self.status, "total": str(self.total), "engine": self.engine}
        return pa.table(data).replace_schema_metadata({f"formation_designer.{k}": v for k, v in meta.items()})

    def to_parquet(self) -> bytes:
        import pyarrow.parquet as pq  # noqa: PLC0415

        buf = io.BytesIO()
        pq.write_table(self.to_arrow(), buf)
        return buf.getvalue()

    def write(self, path: str) -> None:
        """To ``path``: Parquet for ``.parquet``/``.pq``, JSON for ``.json``, otherwise CSV."""
        low = path.lower()
        if low.endswith((".parquet", ".pq")):
            data = self.to_parquet()
        elif low.endswith(".json"):
            import json  # noqa: PLC0415

            data = json.dumps({"columns": self.columns, "rows": self.records(), "status": self.status}, allow_nan=False).encode()
        else:
            data = self.to_csv().encode()
        with open(path, "wb") as f:
            f.write(data)


def _typed(path_kinds: dict[str, str], column: str, text: str) -> Any:
    """A CSV cell read back as the row held it (the writer's ``repr`` of a float reads back exactly)."""
    kind = path_kinds.get(column)
    if column in INT_COLUMNS or kind == INTEGER:
        return int(text)
    if column in BOOL_COLUMNS or kind == BOOLEAN:
        if text not in ("True", "False"):
            raise ValueError(f"{text!r} is not True or False")
        return text == "True"
    if column in TEXT_COLUMNS or kind == CHOICE:
        return text
    return math.nan if text == "" else float(text)


def read_rows(path: str, sweep: Sweep) -> list[dict[str, Any]]:
    """The rows of ``sweep`` in a table file that :class:`TableFile` (or :meth:`SweepTable.write`)
    wrote, as the sweep made them. A CSV's last line cut short by a kill is left out; a table of
    another sweep (other columns, or a design's values not this sweep's) is refused, naming
    ``--resume``."""
    columns = SweepTable(sweep.paths, []).columns
    kinds = {p: _kind(p) for p in sweep.paths}
    low = path.lower()
    try:
        if low.endswith((".parquet", ".pq")):
            import pyarrow.parquet as pq  # noqa: PLC0415

            t = pq.read_table(path)
            got, rows = t.column_names, t.to_pylist()
            for r in rows:
                for c in columns:
                    if r.get(c) is None and c not in INT_COLUMNS and c not in TEXT_COLUMNS and c not in BOOL_COLUMNS:
                        r[c] = math.nan
        elif low.endswith(".json"):
            import json  # noqa: PLC0415

            with open(path, encoding="utf-8") as f:
                data = json.load(f)
            got = data["columns"]
            rows = [{c: (math.nan if v is None else v) for c, v in r.items()} for r in data["rows"]]
        else:
            with open(path, encoding="utf-8", newline="") as f:
                text = f.read()
            if text and not text.endswith("\n"):  # the last line was being written when the sweep was killed
                text = text[: text.rfind("\n") + 1]
            lines = list(csv.reader(io.StringIO(text)))
            got = lines[0] if lines else columns
            rows = [{c: _typed(kinds, c, v) for c, v in zip(got, line, strict=True)} for line in lines[1:]]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError("--resume", f"cannot read the rows of {path}: {exc}") from None
    if list(got) != columns:
        raise InputError("--resume", f"{path} holds another sweep's table: columns {list(got)}, this sweep's are {columns}")
    table = designs(sweep)
    for r in rows:
        d = r["design"]
        if not 0 <= d < sweep.n_designs or [r[p] for p in sweep.paths] != [_plain(p, v) for p, v in zip(sweep.paths, table[d], strict=True)]:
            raise InputError("--resume", f"{path} holds another sweep's table: its design {d} is not this sweep's")
    return rows


class TableFile:
    """A sweep's table at ``path`` (``.csv``, ``.parquet``/``.pq`` or ``.json``), written as its rows
    finish, so that a sweep killed at any moment leaves every finished row, readable.

    A CSV gets each block's rows appended and flushed to the disk. A Parquet or JSON table cannot
    be appended to: it is written whole into a temporary file beside it that then replaces it (a
    kill leaves the last whole table), at most as often as keeps that writing under a tenth of
    the time (a 100,000-row Parquet table takes 0.2 s to write); the blocks' rows in between go
    to a journal beside it, ``<path>.rows.csv``, appended like a CSV and removed once the table
    holds them. ``resume``: the rows already in the table (and its journal) are kept
    (:func:`read_rows`) and their designs are not flown again; else the table starts empty."""

    SHARE = 0.1  # of the time, at most, spent writing a whole Parquet or JSON table

    def __init__(self, path: str, sweep: Sweep, resume: bool = False) -> None:
        self.path, self.sweep = path, sweep
        self.csv = not path.lower().endswith((".parquet", ".pq", ".json"))
        self.journal = None if self.csv else f"{path}.rows.csv"
        rows: dict[int, dict[str, Any]] = {}
        for f in (path, self.journal) if resume else ():
            if f is not None and os.path.exists(f):
                rows.update((r["design"], r) for r in read_rows(f, sweep))
        self.rows = [rows[d] for d in sorted(rows)]
        self._last_end, self._last_took = 0.0, 0.0
        self._write()  # the rows read back, whole lines only (a kill may have cut a CSV's last one)

    def done(self) -> set[int]:
        return {r["design"] for r in self.rows}

    def add(self, rows: list[dict[str, Any]]) -> None:
        """A finished block's rows, on the disk (in the table or its journal) before this returns."""
        self.rows.extend(rows)
        if not self.csv and time.perf_counter() - self._last_end >= self._last_took * (1 - self.SHARE) / self.SHARE:
            self.rows.sort(key=lambda r: r["design"])
            self._write()
            return
        target = self.path if self.journal is None else self.journal
        text = SweepTable(self.sweep.paths, rows).to_csv()
        fresh = not os.path.exists(target)
        with open(target, "a", encoding="utf-8", newline="") as f:
            f.write(text if fresh else text[text.index("\n") + 1 :])  # (the header once)
            f.flush()
            os.fsync(f.fileno())

    def finish(self, table: SweepTable) -> None:
        """The whole table in design order, with its status (``done``, ``cancelled``, ``timed_out``)."""
        self.rows = list(table.rows)
        self._write(table.status)

    def _write(self, status: str = "running") -> None:
        t0 = time.perf_counter()
        t = SweepTable(self.sweep.paths, self.rows, status, total=self.sweep.n_designs)
        if self.csv:
            data = t.to_csv().encode()
        elif self.path.lower().endswith(".json"):
            import json  # noqa: PLC0415

            data = json.dumps({"columns": t.columns, "rows": t.records(), "status": t.status}, allow_nan=False).encode()
        else:
            data = t.to_parquet()
        tmp = f"{self.path}.{os.getpid()}.tmp"
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        if self.journal is not None and os.path.exists(self.journal):
            os.remove(self.journal)  # the table holds its rows now
        self._last_end = time.perf_counter()
        self._last_took = self._last_end - t0


# --- the engine ------------------------------------------------------------------------------------
@dataclass
class Progress:
    done: int  # designs flown
    total: int
    elapsed: float  # s


EMBEDDED_LOGS = {"distributed.admin.low-level-log-length": 10, "distributed.admin.system-monitor.log-length": 120}
"""The embedded cluster's own logs kept short (Dask's defaults: 1,000 and 7,200 entries): an entry
of its worker's log of events holds a task and so its block of designs (a long-running server
held more megabytes at each sweep, up to tens), and its system monitors keep a sample every
0.5 s (an hour of them, by default)."""


def _cores() -> int:
    """The cores this process may run on (its affinity, which a container may narrow)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@dataclass
class Engine:
    """Where sweeps run: an embedded Dask cluster of threads in this process (the default, sized
    to the machine), or an existing cluster at ``scheduler`` (``tcp://HOST:8786``; the
    environment variable ``FORMATION_DESIGNER_SCHEDULER`` sets it too). The client is made on
    first use and kept; :meth:`close` ends it (and the embedded cluster)."""

    scheduler: str | None = None
    threads: int | None = None  # the embedded cluster's worker threads (None: one per core)
    connect_timeout: float = 10.0  # s, waiting for an existing cluster's scheduler to answer
    _client: Any = field(default=None, repr=False)
    _cluster: Any = field(default=None, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def address(self) -> str | None:
        return self.scheduler or os.environ.get(SCHEDULER_ENV) or None

    def client(self) -> Any:
        with self._lock:
            if self._client is None:
                import dask  # noqa: PLC0415 - Dask only when a sweep runs
                from distributed import Client, LocalCluster  # noqa: PLC0415

                if self.address:
                    try:
                        self._client = Client(self.address, timeout=self.connect_timeout, set_as_default=False)
                    except OSError as exc:
                        raise InputError("scheduler", f"no Dask scheduler answers at {self.address}: {exc}") from None
                else:
                    # threads: the flights release the GIL, and a thread needs no second copy of the
                    # compiled kernels (a process loads them again: see benchmarks/bench_sweep.py)
                    # our own cluster's bookkeeping (a cancelled block's "ended with CancelledError") is not the user's news
                    logging.getLogger("distributed").setLevel(logging.ERROR)
                    # in-process (inproc:// transport); the scheduler's and the worker's HTTP servers on loopback, any free port
                    with dask.config.set(EMBEDDED_LOGS):
                        self._cluster = LocalCluster(processes=False, n_workers=1, threads_per_worker=self.threads or _cores(),
                                                     dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0")  # fmt: skip
                        self._client = Client(self._cluster, set_as_default=False)
            return self._client

    def _workers(self) -> tuple[int, int]:
        """(workers, threads) the cluster has now."""
        workers = self.client().scheduler_info().get("workers", {})
        return len(workers), sum(w.get("nthreads", 0) for w in workers.values())

    def describe(self) -> str:
        n, threads = self._workers()
        return f"{self.address or 'embedded'}: {n} worker(s), {threads} thread(s)"

    def threads_total(self) -> int:
        return max(1, self._workers()[1])

    def close(self) -> None:
        with self._lock:
            if self._client is not None:
                self._client.close()
            if self._cluster is not None:
                self._cluster.close()
            self._client = self._cluster = None


def chunks(sweep: Sweep, threads: int) -> list[tuple[int, int]]:
    """[start, stop) blocks of designs, one task each: about CHUNK_DRONE_SAMPLES of work, and at
    least TASKS_PER_THREAD tasks per thread where there are designs enough."""
    n = sweep.n_designs
    per_design = max(1.0, sweep.drone_samples() / n)
    size = max(1, min(int(CHUNK_DRONE_SAMPLES // per_design), n // (TASKS_PER_THREAD * threads)))
    return [(a, min(n, a + size)) for a in range(0, n, size)]


def _runs(flags: list[bool]) -> list[tuple[int, int]]:
    """The [start, stop) runs of True in ``flags``."""
    out, start = [], None
    for k, f in enumerate([*flags, False]):
        if f and start is None:
            start = k
        elif not f and start is not None:
            out.append((start, k))
            start = None
    return out


def run_sweep(
    sweep: Sweep,
    *,
    engine: Engine | None = None,
    progress: Callable[[Progress], None] | None = None,
    cancel: threading.Event | None = None,
    time_limit: float | None = None,
    nice: int = 0,
    done_rows: Sequence[dict[str, Any]] = (),
    on_rows: Callable[[list[dict[str, Any]]], None] | None = None,
) -> SweepTable:
    """Fly every design of ``sweep`` on ``engine`` (None: an embedded cluster made for this call
    and closed after it) and return the table, rows in design order.

    Work goes out in blocks of designs (:func:`chunks`); a worker that dies loses nothing, since
    the scheduler gives its blocks to another. ``cancel`` (set from any thread) or ``time_limit``
    (s) stops the sweep: blocks not started are cancelled, the table holds the rows done and says
    ``cancelled`` / ``timed_out``. ``done_rows``: rows flown before (a resumed sweep): their
    designs are not flown again, and the table holds them. ``on_rows``: called with each block's
    rows as it finishes (in this thread), to keep them (:class:`TableFile`).
    """
    from distributed import as_completed  # noqa: PLC0415

    t0 = time.perf_counter()
    own = engine is None
    eng = engine or Engine()
    try:
        client = eng.client()
        table = designs(sweep)
        blocks = chunks(sweep, eng.threads_total())
        skip = {r["design"] for r in done_rows}
        if skip:  # the blocks' designs not flown yet, each block split into its runs of them
            blocks = [(a + k0, a + k1) for a, b in blocks for k0, k1 in _runs([d not in skip for d in range(a, b)])]
        base = sweep.base.to_dict()
        futures = [client.submit(fly_rows, base, sweep.paths, table[a:b].tolist(), a, sweep.max_saturation, nice, pure=False)
                   for a, b in blocks]  # fmt: skip
        index = {f.key: i for i, f in enumerate(futures)}
        got: dict[int, list[dict[str, Any]]] = {}
        done = len(skip)
        status = "done"
        ac = as_completed(futures, loop=client.loop)
        while len(got) < len(futures):
            if cancel is not None and cancel.is_set():
                status = "cancelled"
            elif time_limit is not None and time.perf_counter() - t0 > time_limit:
                status = "timed_out"
            if status != "done":
                client.cancel([f for f in futures if index[f.key] not in got])
                break
            batch = ac.next_batch(block=False)
            if not batch:
                time.sleep(0.01)
                continue
            for f in batch:
                rows = f.result()  # a block's own error (a bug, not bad input) ends the sweep with it
                got[index[f.key]] = rows
                done += len(rows)
                if on_rows is not None:
                    on_rows(rows)
            if progress is not None:
                progress(Progress(done, sweep.n_designs, time.perf_counter() - t0))
        rows = sorted([*done_rows, *(r for i in sorted(got) for r in got[i])], key=lambda r: r["design"])
        return SweepTable(sweep.paths, rows, status, time.perf_counter() - t0, eng.describe(), sweep.n_designs)
    finally:
        if own:
            eng.close()


__all__ = ["COLUMNS", "sweepable", "Engine", "MAX_DRONE_SAMPLES", "MAX_FLIGHTS", "Progress", "Sweep", "SweepTable", "TableFile", "Vary",
           "design_scenario", "designs", "fly_rows", "read_rows", "run_sweep"]  # fmt: skip
