"""A flown scenario as a file: JSON, CSV or npz — one module per format, registered here.

Every format carries the same data, read from :func:`arrays` and :func:`summary` (``_data``);
numbers are never NaN or Infinity in JSON (they become null). A new format is one module with a
``FORMAT = OutputFormat(...)`` and one line in :data:`FORMATS`.
"""

from __future__ import annotations

from pathlib import Path

from quadcore import InputError

from . import csv_out, json_out, npz_out
from ._data import EXTRAS, SHAPES, OutputFormat, OutputOptions, arrays, metrics_dict, number, summary, warnings_list

FORMATS: dict[str, OutputFormat] = {f.name: f for f in (json_out.FORMAT, csv_out.FORMAT, npz_out.FORMAT)}
"""The registry: format name → OutputFormat. API (``format=``), CLI (``--out`` suffix) and GUI read it."""


def format_for_path(path: str | Path) -> OutputFormat:
    """The format a file name asks for, by its suffix (``.json``, ``.csv``, ``.npz``)."""
    suffix = Path(path).suffix.lower()
    for f in FORMATS.values():
        if f.suffix == suffix:
            return f
    raise InputError("--out", f"unknown file type {suffix or '(none)'!r}; allowed: {[f.suffix for f in FORMATS.values()]}")


__all__ = ["OutputOptions", "OutputFormat", "FORMATS", "EXTRAS", "SHAPES", "arrays", "summary", "metrics_dict",
           "warnings_list", "format_for_path", "number"]  # fmt: skip
