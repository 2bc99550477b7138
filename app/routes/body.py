"""Reading a scenario from a request body: bounded in size, parsed and checked by the core."""

from __future__ import annotations

import json
from typing import Any

from fastapi import Request

from quadcore import InputError, Scenario

MAX_BODY_BYTES = 4_000_000  # a 5,000-drone custom formation with start positions is ≈ 0.5 MB


class BodyTooLarge(InputError):
    """The body exceeds MAX_BODY_BYTES (answered 413)."""


async def read_json(request: Request, what: str = "scenario") -> Any:
    """The JSON body, bounded in size; InputError names ``what`` when it is not JSON."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY_BYTES:
            raise BodyTooLarge(what, f"the body is over {MAX_BODY_BYTES:,} bytes")
        chunks.append(chunk)
    try:  # the standard parser reads NaN and Infinity, so that the core can name their field
        return json.loads(b"".join(chunks))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(what, f"malformed JSON: {exc}") from None
    except RecursionError:
        raise InputError(what, "nested too deeply") from None


async def read_scenario(request: Request) -> Scenario:
    """The scenario in the body (JSON); InputError names the field on anything wrong."""
    return Scenario.from_dict(await read_json(request))
