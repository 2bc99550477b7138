"""Designs kept on disk under the server's data folder, so that none is lost.

``designs/<id>.json``: the design in progress of one browser (an id the page keeps in its
localStorage) and of one tab (an id in its sessionStorage), written after every flight; a page
reload opens the tab's again, a new tab the browser's latest, also after a server restart.
``shared/<id>.json``: a design shared as a link (``?design=<id>``); the id is the first 16 hex
digits of the SHA-256 of its JSON, so sharing the same design twice gives the same link.
Ids are checked against a pattern before they name a file; a design file is at most
``MAX_BYTES`` (a scenario's custom rows included).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any

BROWSER_ID = re.compile(r"^[0-9a-f]{16,64}$")
SHARE_ID = re.compile(r"^[0-9a-f]{16}$")
MAX_BYTES = 2_000_000


class DesignStore:
    """The designs of every browser and the shared ones, under ``root`` (made when first written)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def _write(self, path: Path, data: dict[str, Any]) -> None:
        text = json.dumps(data, indent=1, sort_keys=True)
        if len(text) > MAX_BYTES:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
        with os.fdopen(fd, "w") as f:  # written whole, then renamed: a crash leaves the old file or the new one
            f.write(text)
        os.replace(tmp, path)

    def _read(self, path: Path) -> dict[str, Any] | None:
        try:
            if path.stat().st_size > MAX_BYTES:
                return None
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def save(self, browser: str, design: dict[str, Any]) -> None:
        """Keep ``design`` as browser ``browser``'s design in progress (an id off the pattern: nothing)."""
        if BROWSER_ID.match(browser):
            self._write(self.root / "designs" / f"{browser}.json", design)

    def load(self, browser: str) -> dict[str, Any] | None:
        """Browser ``browser``'s design in progress, None if it has none (or the id is off the pattern)."""
        return self._read(self.root / "designs" / f"{browser}.json") if BROWSER_ID.match(browser) else None

    def share(self, design: dict[str, Any]) -> str:
        """Keep ``design`` for a link; returns its id."""
        key = hashlib.sha256(json.dumps(design, sort_keys=True).encode()).hexdigest()[:16]
        self._write(self.root / "shared" / f"{key}.json", design)
        return key

    def shared(self, key: str) -> dict[str, Any] | None:
        """The design shared as ``key``, None if there is none."""
        return self._read(self.root / "shared" / f"{key}.json") if SHARE_ID.match(key) else None
