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

    def __init__(self, reasons: list[dict[str, object]]) -> None:
        words = "; ".join(str(r["message"]) for r in reasons)
        super().__init__(f"not exported, the flight is not safe: {words} (allow_unsafe exports it anyway, saying so)")
        self.reasons = reasons
