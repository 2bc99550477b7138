"""The one exception type for bad input: it names the field and what is allowed."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input. ``field`` is a dotted path into the scenario (``"track.radius"``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message
