"""Reading a scenario from a request body: bounded in size, parsed and checked by the core."""

from __future__ import annotations

import json

from fastapi import Request

from quadcore import InputError, Scenario

MAX_BODY_BYTES = 4_000_000  # a 5,000-drone custom formation with start positions is ≈ 0.5 MB


class BodyTooLarge(InputError):
    """The body exceeds MAX_BODY_BYTES (answered 413)."""


async def read_scenario(request: Request) -> Scenario:
    """The scenario in the body (JSON); InputError names the field on anything wrong."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY_BYTES:
            raise BodyTooLarge("scenario", f"the body is over {MAX_BODY_BYTES:,} bytes")
        chunks.append(chunk)
    try:  # the standard parser reads NaN and Infinity, so that the core can name their field
        data = json.loads(b"".join(chunks))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError("scenario", f"malformed JSON: {exc}") from None
    except RecursionError:
        raise InputError("scenario", "nested too deeply") from None
    return Scenario.from_dict(data)
