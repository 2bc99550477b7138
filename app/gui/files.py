"""Files in the designer: download the scenario and the flight, upload a scenario, presets."""

from __future__ import annotations

import json
from typing import Any

from quadcore import Flight, Scenario

from ..outputs import FORMATS, OutputOptions
from ..resources import load_example, scenario_files


def scenario_bytes(sc: Scenario) -> bytes:
    return sc.to_json().encode("utf-8")


def flight_bytes(flight: Flight, fmt: str = "csv") -> bytes:
    return FORMATS[fmt].write(flight, OutputOptions())


def presets() -> tuple[str, ...]:
    return tuple(scenario_files()) or ("none",)


def preset(name: str) -> dict[str, Any] | None:
    return load_example(name) if name in scenario_files() else None


def parse_upload(content: bytes) -> dict[str, Any]:
    """The uploaded file as scenario data (validated by the caller)."""
    data = json.loads(content.decode("utf-8", "replace"))
    if not isinstance(data, dict):
        raise ValueError("the file holds no JSON object")
    return data


def send(target: Any, event: Any, name: str, content: bytes) -> None:
    """Offer a file to the tab that clicked (or to every tab when driven from Python)."""
    client = getattr(event, "client", None) or target
    client.send_file_download(name, content, save_immediately=True)  # one click: the browser saves it
