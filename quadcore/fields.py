"""One declaration per design field: unit, default, range, meaning — and everything read from it.

A scenario's dataclasses (``Formation``, each ``Track`` kind, ``Start``, ``Limits``,
``QuadParams``, ``ControllerConfig``, ``Scenario``) declare each field once with
:func:`declare`. From that declaration come

- the core's validation and its messages (:func:`validate`, called in ``__post_init__``),
- reading and writing JSON (:func:`build`, :func:`dump`),
- the catalog a client builds a form from (:func:`describe`),
- a JSON Schema of the whole scenario (:func:`json_schema`; the REST API's OpenAPI schema),
- the designer's labels, slider ranges and hints (``Spec.label``, ``Spec.ui``, ``Spec.doc``).

Numbers are finite; a range is ``[min, max]`` with either end open where ``min_exclusive`` /
``max_exclusive`` say so. Rules between fields (custom offsets need one row per drone, …) are
checked by the owning class and listed in its ``CROSS_RULES`` so that the schema can say them.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .errors import InputError

NUMBER, INTEGER, CHOICE, TEXT, ROWS, NESTED, CUSTOM = "number", "integer", "choice", "text", "rows", "nested", "custom"
BOOLEAN = "boolean"


@dataclass(frozen=True)
class Spec:
    """What a field is: its kind, unit, range and meaning, and how the designer shows it.

    ``ui`` is the designer's slider ``(min, max, step)``, a sub-range of ``[min, max]``;
    ``rows`` (for kind ``"rows"``) gives each row's column specs; ``nested`` (kind ``"nested"``)
    the dataclass the field holds; ``custom`` a ``(parse, dump, schema)`` triple for values
    with their own syntax (poles).
    """

    kind: str
    doc: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    choices: tuple[str, ...] = ()
    nullable: bool = False
    label: str = ""
    ui: tuple[float, float, float] | None = None
    rows: tuple[Spec, ...] = ()
    max_rows: int | None = None
    max_length: int | None = None
    nested: Any = None
    custom: tuple[Callable[[Any, str], Any], Callable[[Any], Any], dict[str, Any]] | None = None

    # --- checking ------------------------------------------------------------------
    def range_text(self) -> str:
        lo = "(" if self.min_exclusive else "["
        hi = ")" if self.max_exclusive else "]"
        a = "-inf" if self.min is None else f"{self.min:g}"
        b = "inf" if self.max is None else f"{self.max:g}"
        unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
        return f"{lo}{a}, {b}{hi}{unit}"

    def in_range(self, v: float) -> bool:
        if self.min is not None and (v <= self.min if self.min_exclusive else v < self.min):
            return False
        if self.max is not None and (v >= self.max if self.max_exclusive else v > self.max):
            return False
        return True

    def check(self, value: Any, where: str) -> Any:
        """The value, coerced (int → float for numbers, 3.0 → 3 for integers), or an InputError
        that names ``where`` and what is allowed."""
        if value is None and self.nullable:
            return None
        if self.kind in (NUMBER, INTEGER):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(where, f"must be a number in {self.range_text()}, got {value!r}")
            try:
                finite = math.isfinite(value)
            except OverflowError:  # an integer too large for a float
                finite = False
            if not finite:
                raise InputError(where, f"must be a finite number in {self.range_text()}, got {value!r:.40}")
            if self.kind == INTEGER:
                if isinstance(value, float):
                    if not value.is_integer():
                        raise InputError(where, f"must be an integer in {self.range_text()}, got {value!r}")
                    value = int(value)
            else:
                value = float(value)
            if not self.in_range(value):
                raise InputError(where, f"must be in {self.range_text()}, got {value:g}")
            return value
        if self.kind == BOOLEAN:
            if not isinstance(value, bool):
                raise InputError(where, f"must be true or false, got {value!r}")
            return value
        if self.kind == CHOICE:
            if not isinstance(value, str) or value not in self.choices:
                raise InputError(where, f"unknown value {value!r}; allowed: {list(self.choices)}")
            return value
        if self.kind == TEXT:
            if not isinstance(value, str) or (self.max_length is not None and len(value) > self.max_length):
                raise InputError(where, f"must be a string of at most {self.max_length} characters")
            return value
        if self.kind == ROWS:
            return self._check_rows(value, where)
        if self.kind == CUSTOM:
            assert self.custom is not None
            return self.custom[0](value, where)
        if self.kind == NESTED:
            if isinstance(value, self.nested):
                return value
            return build(self.nested, value, where)
        raise AssertionError(self.kind)  # pragma: no cover

    def _check_rows(self, value: Any, where: str) -> tuple[tuple[float, ...], ...]:
        cols = " ".join(f"{c.label} ({c.unit})" for c in self.rows)
        if not isinstance(value, (list, tuple)):
            raise InputError(where, f"must be a list of [{cols}] rows")
        if self.max_rows is not None and len(value) > self.max_rows:
            raise InputError(where, f"at most {self.max_rows} rows, got {len(value)}")
        rows = []
        for i, row in enumerate(value):
            if not isinstance(row, (list, tuple)) or len(row) != len(self.rows):
                raise InputError(f"{where}[{i}]", f"must be [{cols}], got {row!r}")
            rows.append(tuple(c.check(v, f"{where}[{i}][{k}]") for k, (c, v) in enumerate(zip(self.rows, row, strict=True))))
        return tuple(rows)

    # --- describing ----------------------------------------------------------------
    def schema(self) -> dict[str, Any]:
        """This field as JSON Schema (draft 2020-12, as OpenAPI 3.1 reads it)."""
        s: dict[str, Any]
        if self.kind in (NUMBER, INTEGER):
            s = {"type": self.kind}
            if self.min is not None:
                s["exclusiveMinimum" if self.min_exclusive else "minimum"] = self.min
            if self.max is not None:
                s["exclusiveMaximum" if self.max_exclusive else "maximum"] = self.max
        elif self.kind == BOOLEAN:
            s = {"type": "boolean"}
        elif self.kind == CHOICE:
            s = {"type": "string", "enum": list(self.choices)}
        elif self.kind == TEXT:
            s = {"type": "string"}
            if self.max_length is not None:
                s["maxLength"] = self.max_length
        elif self.kind == ROWS:
            row = {"type": "array", "prefixItems": [c.schema() for c in self.rows],
                   "minItems": len(self.rows), "maxItems": len(self.rows), "items": False}  # fmt: skip
            s = {"type": "array", "items": row}
            if self.max_rows is not None:
                s["maxItems"] = self.max_rows
        elif self.kind == CUSTOM:
            assert self.custom is not None
            s = dict(self.custom[2])
        elif self.kind == NESTED:
            s = json_schema(self.nested)
        else:  # pragma: no cover
            raise AssertionError(self.kind)
        if self.nullable:
            s = {"anyOf": [s, {"type": "null"}]}
        s["description"] = self.describe_text()
        return s

    def describe_text(self) -> str:
        unit = f" ({self.unit})" if self.unit and self.unit != "1" else ""
        rng = f" Range {self.range_text()}." if self.kind in (NUMBER, INTEGER) else ""
        return f"{self.doc}{unit}.{rng}"

    def catalog_entry(self, default: Any) -> dict[str, Any]:
        out: dict[str, Any] = {"description": self.doc, "unit": self.unit}
        if self.label:
            out["label"] = self.label
        if self.kind in (NUMBER, INTEGER):
            out.update(type=self.kind, min=self.min, max=self.max,
                       min_exclusive=self.min_exclusive, max_exclusive=self.max_exclusive)  # fmt: skip
        elif self.kind == CHOICE:
            out.update(type="choice", choices=list(self.choices))
        elif self.kind == ROWS:
            out.update(type="rows", columns=[c.catalog_entry(None) for c in self.rows])
        else:
            out["type"] = self.kind
        if self.nullable:
            out["nullable"] = True
        if self.ui is not None:
            out["ui"] = {"min": self.ui[0], "max": self.ui[1], "step": self.ui[2]}
        if default is not dataclasses.MISSING:
            out["default"] = plain(self.custom[1](default) if self.kind == CUSTOM and self.custom is not None else default)
        return out


def declare(default: Any = dataclasses.MISSING, *, kind: str = NUMBER, doc: str, unit: str = "",
            factory: Callable[[], Any] | None = None, **spec: Any) -> Any:  # fmt: skip
    """A dataclass field carrying its :class:`Spec` (the one declaration of that field)."""
    md = {"spec": Spec(kind=kind, doc=doc, unit=unit, **spec)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=md)
    return dataclasses.field(default=default, metadata=md)


def specs(cls: Any) -> dict[str, Spec]:
    """The declared fields of a dataclass (class or instance), in declaration order."""
    return {f.name: f.metadata["spec"] for f in dataclasses.fields(cls) if "spec" in f.metadata}


def defaults(cls: Any) -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(cls):
        if "spec" not in f.metadata:
            continue
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def validate(obj: Any, prefix: str) -> None:
    """Check (and coerce) every declared field of a frozen dataclass instance in place."""
    for name, spec in specs(obj).items():
        value = spec.check(getattr(obj, name), f"{prefix}{name}")
        object.__setattr__(obj, name, value)


def _obj(data: Any, where: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise InputError(where or "scenario", f"must be a JSON object, got {type(data).__name__}")
    return dict(data)


def refuse_unknown(data: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    extra = sorted(set(data) - set(allowed), key=str)
    if extra:
        key = str(extra[0])
        if key.isidentifier():
            name = f"{where}.{key}" if where else key
        else:  # "" or "a b": quoted, so that the field is never empty
            name = f"{where or 'scenario'}[{json.dumps(key)}]"
        raise InputError(name, f"unknown field; allowed: {list(allowed)}")


def build(cls: Any, data: Any, where: str) -> Any:
    """An instance of ``cls`` from JSON ``data``: unknown names refused, absent ones default.
    (A field whose class is chosen by a value, the track by its kind, is a ``custom`` field.)"""
    data = _obj(data, where)
    declared = specs(cls)
    refuse_unknown(data, list(declared), where)
    prefix = f"{where}." if where else ""
    values = {name: declared[name].check(v, f"{prefix}{name}") for name, v in data.items()}
    try:
        return cls(**values)
    except TypeError as exc:  # pragma: no cover - a declaration without a matching field
        raise InputError(where or "scenario", str(exc)) from None


def plain(value: Any) -> Any:
    """A default or value in its JSON form (enums by value, dataclasses dumped, tuples as lists)."""
    if isinstance(value, enum.Enum):
        return value.value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dump(value)
    if isinstance(value, tuple):
        return [plain(v) for v in value]
    return value


def dump(obj: Any) -> dict[str, Any]:
    """The JSON form of a declared dataclass instance (a nested class's own ``to_dict`` is used)."""
    out = {}
    for name, spec in specs(obj).items():
        v = getattr(obj, name)
        if spec.kind == CUSTOM and spec.custom is not None:
            out[name] = spec.custom[1](v)
        elif spec.kind == NESTED and hasattr(v, "to_dict"):
            out[name] = v.to_dict()
        else:
            out[name] = plain(v)
    return out


def json_schema(cls: Any) -> dict[str, Any]:
    """JSON Schema of a declared dataclass: an object with every field, none required, no
    others. A class may refine it with ``schema_extra()`` (rules between fields)."""
    declared = specs(cls)
    props = {name: spec.schema() for name, spec in declared.items()}
    for name, value in defaults(cls).items():
        spec = declared[name]
        if spec.kind == CUSTOM and spec.custom is not None:
            props[name]["default"] = spec.custom[1](value)
        elif spec.kind != NESTED:
            props[name]["default"] = plain(value)
    s: dict[str, Any] = {"type": "object", "properties": props, "additionalProperties": False}
    if cls.__doc__:
        s["description"] = cls.__doc__.strip().splitlines()[0]
    extra = getattr(cls, "schema_extra", None)
    if extra is not None:
        s = extra(s)
    return s


def describe(cls: Any) -> dict[str, dict[str, Any]]:
    """Catalog entries of a declared dataclass: field → unit, default, range, meaning, ui."""
    dflt = defaults(cls)
    return {name: spec.catalog_entry(dflt.get(name, dataclasses.MISSING)) for name, spec in specs(cls).items()}


def vector(element: Spec, names: Sequence[str] = ("x", "y", "z"), *, nullable: bool = False):
    """A ``custom`` triple for a fixed-length list of numbers, each checked by ``element``
    (``[x, y, z]`` of a wind, a drag, a room): parse to a tuple, dump to a list, its schema."""
    shape = "[" + ", ".join(names) + "]"

    def parse(value: Any, where: str) -> tuple[float, ...] | None:
        if value is None and nullable:
            return None
        if not isinstance(value, (list, tuple)) or len(value) != len(names):
            raise InputError(where, f"must be {shape}, each in {element.range_text()}, got {value!r:.60}")
        return tuple(element.check(v, f"{where}[{i}]") for i, v in enumerate(value))

    items: dict[str, Any] = {"type": "array", "items": element.schema(), "minItems": len(names), "maxItems": len(names)}
    return Vector((parse, lambda v: None if v is None else list(v), ({"anyOf": [items, {"type": "null"}]} if nullable else items)),
                  element, tuple(names))  # fmt: skip


class Vector(tuple):
    """A vector field's ``custom`` triple, which also says its element's declaration and its
    components' names: each component is a number a sweep may vary (``environment.wind.x``)."""

    element: Spec
    names: tuple[str, ...]

    def __new__(cls, triple: tuple[Any, Any, Any], element: Spec, names: tuple[str, ...]) -> Vector:
        out = super().__new__(cls, triple)
        out.element, out.names = element, names
        return out

    def components(self, spec: Spec, name: str, default: Sequence[float]) -> dict[str, tuple[Spec, float]]:
        """Each component of field ``name`` (declared ``spec``) as a number: its declaration (the
        element's range, the field's unit and words) and its default."""
        words = spec.label or name.replace("_", " ").capitalize()
        return {n: (dataclasses.replace(self.element, unit=spec.unit or self.element.unit, label=f"{words} {n}",
                            doc=f"the {n} component of {name}: {spec.doc}"), float(d))
                for n, d in zip(self.names, default, strict=True)}  # fmt: skip


COMPONENTS = ("x", "y", "z")
"""The names a dotted path may use for a vector's components (``environment.wind.z``)."""


def _index(seq: Any, key: str) -> int | None:
    """A key's place in a vector (a list of numbers), if it names a component."""
    if isinstance(seq, (list, tuple)) and key in COMPONENTS[: len(seq)]:
        return COMPONENTS.index(key)
    return None


def optional(cls: Any) -> tuple[Any, Any, dict[str, Any]]:
    """The (parse, dump, schema) of a field that holds ``cls`` or null (``fields.Spec.custom``)."""

    def parse(value: Any, where: str) -> Any:
        if value is None or isinstance(value, cls):
            return value
        return build(cls, value, where)

    return parse, (lambda v: None if v is None else v.to_dict()), {"anyOf": [json_schema(cls), {"type": "null"}]}


def get_path(data: Mapping[str, Any], path: str) -> Any:
    """The value at a dotted path of JSON data (``"formation.spacing"``); None where it is absent."""
    cur: Any = data
    for key in path.split("."):
        i = _index(cur, key)
        if i is not None:
            cur = cur[i]
        elif not isinstance(cur, Mapping) or key not in cur:
            return None
        else:
            cur = cur[key]
    return cur


def set_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set the value at a dotted path of JSON data, making the objects on the way; a path that
    ends in a vector's component (``environment.wind.x``) sets that component of the list there."""
    keys = path.split(".")
    cur = data
    for key in keys[:-2]:
        nxt = cur.get(key)
        if not isinstance(nxt, dict):
            nxt = cur[key] = {}
        cur = nxt
    if len(keys) > 1:
        vec = cur.get(keys[-2])
        i = _index(vec, keys[-1])
        if i is not None and isinstance(vec, (list, tuple)):
            cur[keys[-2]] = [value if k == i else v for k, v in enumerate(vec)]
            return
        if not isinstance(vec, dict):
            vec = cur[keys[-2]] = {}
        cur = vec
    cur[keys[-1]] = value


def loads(text: str, what: str) -> Any:
    """JSON text; malformed text is an InputError naming ``what``, the line and the column."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(what, f"malformed JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None


__all__ = ["Spec", "declare", "get_path", "set_path", "loads", "specs", "defaults", "validate", "build", "dump", "plain", "json_schema", "describe",
           "refuse_unknown", "vector", "Vector", "COMPONENTS", "optional",
           "NUMBER", "INTEGER", "BOOLEAN", "CHOICE", "TEXT", "ROWS", "NESTED", "CUSTOM"]  # fmt: skip
