"""The one exception type for bad input: it names the field and what is allowed."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input. ``field`` is a dotted path into the scenario (``"track.radius"``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class UnsafeExport(Exception):
    """An export refused because the design's flight is not safe (it diverges, two drones come too
    close, or it breaks a limit). ``reasons``: those warnings as ``{code, message, drones}``;
    ``allow_unsafe`` exports it anyway."""

    def __init__(self, reasons: list[dict[str, object]], added: dict[str, list[float]] | None = None) -> None:
        words = "; ".join(str(r["message"]) for r in reasons)
        self.added = added or {}  # the take-off and landing the export added (s), flown in the check
        self.added_words = " and the ".join(f"{k.replace('takeoff', 'take-off')} {v[0]:g}-{v[1]:g} s" for k, v in self.added.items())
        self.with_added = f" (flown with the {self.added_words} the export adds)" if self.added else ""
        super().__init__(f"not exported, the flight is not safe{self.with_added}: {words} (allow_unsafe exports it anyway, saying so)")
        self.reasons = reasons
