"""JSON: the summary, the arrays (nested lists) and their shapes; non-finite numbers as null."""

from __future__ import annotations

from typing import Any

import orjson

from quadcore import Flight

from ._data import SHAPES, OutputFormat, OutputOptions, arrays, summary


def payload(flight: Flight, opts: OutputOptions) -> dict[str, Any]:
    data = arrays(flight, opts)
    out: dict[str, Any] = summary(flight)
    out.update(data)
    out["shapes"] = {k: SHAPES[k] for k in data if k != "t"}
    return out


def to_json_bytes(obj: Any) -> bytes:
    """orjson with numpy arrays; it writes NaN and Infinity as null."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


def write(flight: Flight, opts: OutputOptions) -> bytes:
    return to_json_bytes(payload(flight, opts))


FORMAT = OutputFormat("json", "application/json", ".json", write, "one JSON object: summary, metrics and nested-list arrays")
