"""Files the app ships: the home page (``static/``) and the thesis scenarios (``scenarios/``).

Both live at the top of the source tree and are installed as the packages ``app.static`` and
``app.scenarios`` (pyproject.toml), so a wheel carries them; they are read through
``importlib.resources`` and found the same way from a wheel, an editable install or a checkout.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

DEFAULT_SCENARIO = "designer_default"  # the designer's first design: the thesis's 3-D V, flying without a separation warning


def _dir(package: str, fallback: str) -> Path:
    try:
        return Path(str(resources.files(package)))
    except ModuleNotFoundError:  # a source tree on sys.path without an install
        return Path(__file__).resolve().parents[1] / fallback


@lru_cache(maxsize=1)
def static_dir() -> Path:
    return _dir("app.static", "static")


@lru_cache(maxsize=1)
def scenario_dir() -> Path:
    return _dir("app.scenarios", "scenarios")


def scenario_files() -> dict[str, Path]:
    """Thesis scenario name → file."""
    return {p.stem: p for p in sorted(scenario_dir().glob("*.json"))}


def load_example(name: str) -> dict[str, Any]:
    return json.loads(scenario_files()[name].read_text(encoding="utf-8"))


@lru_cache(maxsize=1)
def _default() -> str:
    return json.dumps(load_example(DEFAULT_SCENARIO))


def default_example() -> dict[str, Any]:
    """The designer's starting design, as JSON data (a fresh copy each call)."""
    return json.loads(_default())
