"""The default design and the thesis scenario files, found next to the package."""

from __future__ import annotations

import json
from pathlib import Path

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
STATIC_DIR = Path(__file__).resolve().parents[1] / "static"
DEFAULT_SCENARIO_FILE = SCENARIO_DIR / "fig14_viviani_v21.json"


def scenario_files() -> dict[str, Path]:
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.json"))}


def load_example(name: str) -> dict:
    return json.loads(scenario_files()[name].read_text(encoding="utf-8"))


DEFAULT_EXAMPLE: dict = json.loads(DEFAULT_SCENARIO_FILE.read_text(encoding="utf-8")) if DEFAULT_SCENARIO_FILE.exists() else {}
