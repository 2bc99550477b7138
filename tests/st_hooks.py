"""schemathesis hooks for tests/test_api_schema.py (loaded through SCHEMATHESIS_HOOKS)."""

import cmath

import schemathesis

TEST_WORK = 60_000  # drone-samples: positive cases flying more than this are skipped (the test's time bound)


def _poles_pair(chain) -> bool:
    """A complex pole (|im| > 1e-12) has its conjugate in the chain (the documented rule)."""
    poles = [complex(p[0], p[1]) if isinstance(p, list) else complex(p) for p in chain]
    rest = [p for p in poles if abs(p.imag) > 1e-12]
    while rest:
        p = rest.pop()
        match = [i for i, q in enumerate(rest) if abs(q - p.conjugate()) <= 1e-9 * max(1, abs(p))]
        if not match:
            return False
        rest.pop(match[0])
    return True


def rules_between_fields_hold(body) -> bool:
    """The scenario's CROSS_RULES, written out here independently of the core, plus the API's
    work budget; positive cases that break one are not schema-valid in the sense the schema's
    description states, so they are not sent as such."""
    if not isinstance(body, dict):
        return True
    n = body.get("n_drones", 3)
    dur, rate = body.get("duration", 30.0), body.get("sample_rate", 100.0)
    samples = int(round(dur * rate)) + 1
    if dur * rate < 1 or n * samples > TEST_WORK:
        return False
    f = body.get("formation") or {}
    if f.get("shape") == "custom" and len(f.get("offsets") or ()) != n:
        return False
    if f.get("offset_mode") == "normal" and (body.get("track") or {}).get("kind") == "lemniscate":
        return False
    s = body.get("start") or {}
    if s.get("kind") == "positions" and len(s.get("positions") or ()) != n:
        return False
    poles = (body.get("controller") or {}).get("poles") or {}
    if not all(_poles_pair(chain) for chain in poles.values()):
        return False
    p = body.get("params") or {}
    if p.get("omega_max") is not None:
        hover = cmath.sqrt(p.get("m", 0.468) * p.get("g", 9.81) / (4 * p.get("k", 2.98e-6))).real
        if p["omega_max"] <= hover:
            return False
    return True


@schemathesis.hook
def filter_case(ctx, case):
    """Positive cases must keep the rules between fields that the schema's description states."""
    if case.meta is not None and case.meta.generation.mode.is_positive:
        return rules_between_fields_hold(case.body if isinstance(case.body, dict) else None)
    return True


@schemathesis.check
def every_4xx_names_its_field(ctx, response, case):
    """A refusal says which field is wrong and what is allowed ({detail: [{field, msg, …}]})."""
    if 400 <= response.status_code < 500 and response.status_code != 405:
        body = response.json()
        details = body.get("detail") if isinstance(body, dict) else None
        if not details or not all(isinstance(d, dict) and d.get("field") and d.get("msg") for d in details):
            raise AssertionError(f"{response.status_code} without a field: {response.text[:200]}")
    return None
