"""schemathesis hooks for tests/test_api_schema.py (loaded through SCHEMATHESIS_HOOKS)."""

import cmath
import json
import math
import os
from pathlib import Path

import numpy as np
import schemathesis

CHAIN_LENGTHS = {"x": 4, "y": 4, "z": 2, "yaw": 2}
THESIS_POLES = {"x": [-1.6, -1.8, -2.0, -2.2], "y": [-1.6, -1.8, -2.0, -2.2], "z": [-1.8, -2.2], "yaw": [-2.0, -2.5]}
OBSERVER_POLES = {"x": [-6.0, -7.0, -8.0, -9.0], "y": [-6.0, -7.0, -8.0, -9.0], "z": [-6.0, -8.0], "yaw": [-6.0, -8.0]}  # the default
THESIS_Q = {"x": [256.0, 64.0, 16.0, 4.0], "y": [256.0, 64.0, 16.0, 4.0], "z": [16.0, 4.0], "yaw": [16.0, 4.0]}

CHECKED = os.environ.get("FD_ST_CHECKED")  # where every_4xx_names_its_field lists the responses it read (or None)
TEST_WORK = 60_000  # drone-samples: positive cases flying more than this are skipped (the test's time bound)


def _pole(p) -> complex:
    """A pole as JSON gives it: a number or [re, im]."""
    return complex(p[0], p[1]) if isinstance(p, list) else complex(p)


def _poles_pair(chain) -> bool:
    """A complex pole (|im| > 1e-12) has its conjugate in the chain (the documented rule)."""
    poles = [_pole(p) for p in chain]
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
    tau = (body.get("params") or {}).get("rotor_time_constant")
    # a fast rotor lag shortens the nonlinear integrator's step (at most 0.1 τ, 40 ms without): a bound of
    # how many more steps a sample costs, counted in the work as the API's budget counts it
    factor = max(1.0, 0.4 / tau) if tau is not None and body.get("model", "nonlinear") == "nonlinear" else 1.0
    if dur * rate < 1 or n * samples * body.get("runs", 1) * factor > TEST_WORK:
        return False
    env = body.get("environment") or {}
    if env.get("turbulence") is not None and sum(v * v for v in env.get("wind") or (0, 0, 0)) < 0.1**2:
        return False  # turbulence needs a mean wind of at least 0.1 m/s to carry it
    if not _sensing_rules_hold(body.get("sensing") or {}, rate):
        return False
    f = body.get("formation") or {}
    if f.get("shape") == "custom" and len(f.get("offsets") or ()) != n:
        return False
    if f.get("offset_mode") == "normal" and (body.get("track") or {}).get("kind") == "lemniscate":
        return False
    s = body.get("start") or {}
    if s.get("kind") == "positions" and len(s.get("positions") or ()) != n:
        return False
    c = body.get("controller") or {}
    poles = c.get("poles") or {}
    if not all(_poles_pair(chain) for chain in poles.values()):
        return False
    if not _controller_rules_hold(c):
        return False
    for p in (body.get("params") or {}, c.get("design_params") or {}):
        if p.get("omega_max") is not None:
            hover = cmath.sqrt(p.get("m", 0.468) * p.get("g", 9.81) / (4 * p.get("k", 2.98e-6))).real
            if p["omega_max"] <= hover:
                return False
    if c.get("design_params") is not None and body.get("model") == "linear":
        return False  # the linear model flies only the drone the controller was designed for
    return _plan_rules_hold(body, n, dur)


def _sensing_rules_hold(sen, sample_rate) -> bool:
    """The measurement rate divides the sample rate; the Kalman filter needs noise on what it measures."""
    if sen.get("rate") is not None:
        ratio = sample_rate / sen["rate"]
        if not math.isfinite(ratio) or round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            return False
    est = sen.get("estimator") or {}
    if est.get("kind") == "kalman":
        noise = sen.get("noise") or {}
        measured = ("position", "angles") if sen.get("outputs", "position") == "position" else ("position", "velocity", "angles", "rates")
        if any(noise.get(k, 0.0) <= 0.0 for k in measured):
            return False
    poles = est.get("poles") or {}
    if est.get("kind") == "observer":  # the fastest pole at most 10 time constants between measurements
        every = round(sample_rate / sen["rate"]) if sen.get("rate") is not None else 1
        chains = {**OBSERVER_POLES, **poles}
        fastest = max(abs(_pole(p)) for ch in chains.values() for p in ch)
        if fastest > 10.0 * sample_rate / every:
            return False
    for chain in poles.values():  # distinct observer poles with their conjugates
        ps = [_pole(p) for p in chain]
        if any(abs(a - b) <= 1e-9 * max(1.0, abs(a)) for i, a in enumerate(ps) for b in ps[:i]) or not _poles_pair(chain):
            return False
    return True


def _plan_rules_hold(body, n, dur) -> bool:
    """Take-off, changes and landing in time order, none before the one before ends, all ending by
    the flight's end; each change's formation follows the formation's rules for N drones."""
    end = 0.0
    takeoff, landing = body.get("takeoff"), body.get("landing")
    if takeoff is not None:
        end = takeoff.get("duration", 4.0)
        if end > dur:
            return False
    kind = (body.get("track") or {}).get("kind")
    for ch in body.get("formation_changes") or []:
        at, d = ch.get("at", 10.0), ch.get("duration", 4.0)
        if at < end or at + d > dur:
            return False
        f = ch.get("formation") or {}
        if f.get("shape") == "custom" and len(f.get("offsets") or ()) != n:
            return False
        if f.get("offset_mode") == "normal" and kind == "lemniscate":
            return False
        end = at + d
    if landing is not None:
        at, d = landing.get("at", 25.0), landing.get("duration", 4.0)
        if at < end or at + d > dur:
            return False
    return True


def added_ground_fits(body) -> bool:
    """The take-off and landing an export adds (ground "add": from the highest drone at 0.5 m/s, at
    least 6 s; the landing from the later of the design's end and the take-off's) keep the plan's
    rules. Judged on a bound of the heights (the track's height, Viviani's radius, a helix's
    climb, each formation's largest step), so some designs that would fit are not sent."""
    n, dur = body.get("n_drones", 3), body.get("duration", 30.0)
    track = body.get("track") or {}
    forms = [body.get("formation") or {}] + [ch.get("formation") or {} for ch in body.get("formation_changes") or []]

    def top(f) -> tuple[float, float]:  # a bound of the formation's height above the leader's, and of its drones' lag
        offsets = f.get("offsets") or [[0.0, 0.0, 0.0]]
        if f.get("shape") == "custom":
            return max(abs(o[2]) for o in offsets), max(abs(o[1]) for o in offsets)
        return abs(f.get("height_step", 0.3)) * (n // 2), abs(f.get("lag", 0.5)) * n  # (the highest rank: n // 2)

    dz, lag = (max(b) for b in zip(*map(top, forms), strict=True))

    def secs(t) -> float:
        kind = track.get("kind", "circle")
        h = abs(track.get("height", 3.0)) + dz
        h += abs(track.get("radius", 8.0)) if kind == "viviani" else 0.0  # z = h + R sin ωτ
        h += abs(track.get("climb_rate", 0.1)) * (t + lag) if kind == "helix" else 0.0  # z = h + c τ
        return max(6.0, math.ceil(h / 0.5 * (1 + 1e-9)))

    takeoff, landing = body.get("takeoff"), body.get("landing")
    end = takeoff.get("duration", 4.0) if takeoff is not None else secs(0.0)
    if end > 600.0:
        return False
    if takeoff is None:  # the added climb ends before the first change, and before a landing the design has
        firsts = [ch.get("at", 10.0) for ch in body.get("formation_changes") or []]
        if landing is not None:
            firsts.append(landing.get("at", 25.0))
        if firsts and end > min(firsts):
            return False
    if landing is None:
        at = max(dur, end)
        down = secs(at)
        return at + down <= 600.0 and down <= 600.0
    return True


def compressed_coordinates_fit(body) -> bool:
    """Whether the compressed encodings' ±32.767 m surely holds the design without a room: a bound of
    every coordinate (the track's reach, each formation's widest offsets, the start's), so some designs
    that would fit are not sent."""
    n, dur = body.get("n_drones", 3), body.get("duration", 30.0)
    track = body.get("track") or {}
    kind = track.get("kind", "circle")
    forms = [body.get("formation") or {}] + [ch.get("formation") or {} for ch in body.get("formation_changes") or []]
    lag = max(abs(f.get("lag", 0.5)) for f in forms) * n
    if kind == "line":
        reach = abs(track.get("speed", 1.0)) * (dur + lag + 600.0)  # (an added landing lasts at most 600 s)
    else:
        reach = 2.0 * abs(track.get("radius", 8.0)) + abs(track.get("climb_rate", 0.1) if kind == "helix" else 0.0) * (dur + lag + 600.0)
    reach += abs(track.get("height", 3.0))

    def widest(f) -> float:  # a bound of the formation's offsets from the leader (each as a sum of its components)
        if f.get("shape") == "custom":
            return max((sum(abs(c) for c in o) for o in f.get("offsets") or []), default=0.0)
        return n * (abs(f.get("spacing", 0.6)) + abs(f.get("height_step", 0.3)))

    reach += max(map(widest, forms))
    start = body.get("start") or {}
    grid = abs(start.get("spacing", 1.0)) * (math.isqrt(max(n - 1, 0)) + 1)
    given = max((abs(c) for p in start.get("positions") or [] for c in p), default=0.0)
    return reach + grid + given <= 32.0


def export_rules_hold(query, body) -> bool:
    """The export's rules: a room is three sizes, each in [0.1, 10000] m; at most 31 poly4d pieces;
    the compressed encodings (skyc, crazyflie compressed) hold coordinates within ±32.767 m without a
    room (``compressed_coordinates_fit``). And the test's bound for those encodings: a show slowed by
    max_speed or max_acceleration below 1 may outlast what a Crazyflie's memory holds in pieces of at
    most 65.535 s (the export refuses it, naming the limit; how long depends on the flight), so such
    cases are not sent as positive."""
    q = query or {}
    compressed = q.get("format") == "skyc" or (q.get("format") == "crazyflie" and q.get("encoding") == "compressed")
    if compressed and any(q.get(k) not in (None, "") and float(q[k]) < 1.0 for k in ("max_speed", "max_acceleration")):
        return False
    if compressed and q.get("room") in (None, "") and not compressed_coordinates_fit(body):
        return False
    if q.get("format") == "crazyflie" and q.get("encoding", "poly4d") == "poly4d" and q.get("pieces") not in (None, ""):
        if int(q["pieces"]) > 31:
            return False
    room = q.get("room")
    if room in (None, ""):
        return True
    try:
        sizes = [float(x) for x in str(room).split(",")]
    except ValueError:
        return False
    return len(sizes) == 3 and all(0.1 <= x <= 10000.0 for x in sizes)


def _controller_rules_hold(c) -> bool:
    """One more pole (Q weight) per chain exactly with integral action (a chain left at the thesis's
    default gets the integrator's); the fastest pole times pole_scale, and LQR's poles, ≤ 200 rad/s."""
    integral = c.get("integral", False)
    scale = c.get("pole_scale", 1.0)
    if c.get("design", "poles") == "poles":
        given = c.get("poles") or {}
        chains = {k: given.get(k, THESIS_POLES[k]) for k in CHAIN_LENGTHS}
        for k, chain in chains.items():
            if integral and [complex(*p) if isinstance(p, list) else p for p in chain] == THESIS_POLES[k]:
                continue
            if len(chain) != CHAIN_LENGTHS[k] + integral:
                return False
        fastest = max(abs(_pole(p)) for ch in chains.values() for p in ch)
        return fastest * scale <= 200.0
    import control  # the LQR poles, computed here with python-control itself

    q = ((c.get("lqr") or {}).get("q")) or {}
    r = ((c.get("lqr") or {}).get("r")) or {}
    for k, n in CHAIN_LENGTHS.items():
        w = list(q.get(k, THESIS_Q[k]))
        if integral and w == THESIS_Q[k]:
            w = w + [4.0 ** (n + 1)]
        if len(w) != n + integral:
            return False
        N = n + integral
        A, B = np.eye(N, k=1), np.zeros((N, 1))
        B[-1, 0] = 1.0
        chain_order = w[-1:] + w[:-1] if integral else w
        try:
            _K, _S, E = control.lqr(A, B, np.diag(chain_order), np.array([[r.get(k, 1.0)]]))
        except Exception:  # noqa: BLE001 - an ill-conditioned weight set the core refuses too
            return False
        if np.max(np.abs(np.asarray(E).real)) * scale > 199.0 or np.max(np.abs(np.asarray(E).imag)) * scale > 199.0:
            return False
    return True


SWEEP_TEST_WORK = 2_000_000  # drone-samples over a sweep's designs: larger positive sweeps are skipped


def _in_range(x, f) -> bool:
    lo, hi = f.get("min"), f.get("max")
    if lo is not None and (x <= lo if f.get("min_exclusive") else x < lo):
        return False
    return not (hi is not None and (x >= hi if f.get("max_exclusive") else x > hi))


def sweep_rules_hold(body) -> bool:
    """The sweep's CROSS_RULES written out here (the fields' ranges read from their declarations,
    the catalog's source), plus the test's work bound."""
    if not isinstance(body, dict):
        return True
    from quadcore.sweep import sweepable

    fields = sweepable()
    base = body.get("base") or {}
    if isinstance(base, str):  # a shipped scenario's name
        base = json.loads((Path(__file__).resolve().parents[1] / "scenarios" / f"{base}.json").read_text())
    if not rules_between_fields_hold(base):
        return False
    kind = (base.get("track") or {}).get("kind", "circle")
    seen, designs = set(), 1
    n, dur, rate = base.get("n_drones", 3), base.get("duration", 30.0), base.get("sample_rate", 100.0)
    for v in body.get("vary") or [{}]:
        path = v.get("path", "formation.spacing")
        f = fields[path]
        if path in seen or ("kinds" in f and kind not in f["kinds"]):
            return False
        seen.add(path)
        values, lo, hi = v.get("values"), v.get("min"), v.get("max")
        if f["type"] in ("choice", "boolean"):  # values only, each one of the field's
            allowed = f.get("choices", [True, False])
            if values is None or lo is not None or hi is not None:
                return False
            if not all(any(x == a and type(x) is type(a) for a in allowed) for x in values):
                return False
            designs *= len(values)
            continue
        if values is not None:
            if lo is not None or hi is not None or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and _in_range(x, f)
                                                           for x in values):  # fmt: skip
                return False
            if f["type"] == "integer" and any(float(x) != int(x) for x in values):
                return False
            pts = list(values)
        else:
            if lo is None or hi is None or lo > hi or not _in_range(lo, f) or not _in_range(hi, f):
                return False
            if v.get("scale") == "log" and lo <= 0:
                return False
            if f["type"] == "integer" and np.floor(hi) < np.ceil(lo):
                return False
            pts = [lo, hi]
        designs *= len(values) if values is not None else v.get("count", 10)  # (≥ the distinct points of an integer range)
        big = max(abs(x) for x in pts)
        n = big if path == "n_drones" else n
        dur = big if path == "duration" else dur
        rate = big if path == "sample_rate" else rate
    if body.get("mode") == "random":
        designs = body.get("samples", 100)
    return designs <= 100_000 and designs * n * (dur * rate + 1) <= SWEEP_TEST_WORK


@schemathesis.hook
def filter_case(ctx, case):
    """Positive cases must keep the rules between fields that the schema's description states."""
    if case.meta is not None and case.meta.generation.mode.is_positive:
        body = case.body if isinstance(case.body, dict) else None
        if case.operation.path == "/api/sweeps" and case.method.upper() == "POST":
            return sweep_rules_hold(body)
        if not rules_between_fields_hold(body):
            return False
        if case.operation.path in ("/api/export", "/api/export/summary"):  # (ground refuse: the body must take off and land)
            grounded = isinstance(body, dict) and body.get("takeoff") is not None and body.get("landing") is not None
            refuse = (case.query or {}).get("ground") == "refuse"
            return export_rules_hold(case.query, body or {}) and (grounded or (not refuse and added_ground_fits(body or {})))
        if case.operation.path == "/api/change-search" and isinstance(body, dict):  # the index names one of the changes
            return int((case.query or {}).get("index", 0)) < len(body.get("formation_changes") or [])
        return True
    return True


@schemathesis.check
def every_4xx_names_its_field(ctx, response, case):
    """A refusal says which field is wrong and what is allowed ({detail: [{field, msg, …}]}).
    Each response it reads adds its status code to the file ``FD_ST_CHECKED`` names (the test
    counts them: schemathesis's report does not say which checks ran)."""
    if CHECKED:
        with open(CHECKED, "a", encoding="ascii") as f:
            f.write(f"{response.status_code}\n")
    if response.status_code == 409 and case.operation.path.startswith("/api/export"):  # unsafe: the flight's reasons
        body = response.json()
        if not body.get("reasons") or not all(r.get("code") and r.get("message") for r in body["reasons"]):
            raise AssertionError(f"409 without its reasons: {response.text[:200]}")
        return None
    if 400 <= response.status_code < 500 and response.status_code != 405:
        body = response.json()
        details = body.get("detail") if isinstance(body, dict) else None
        if not details or not all(isinstance(d, dict) and d.get("field") and d.get("msg") for d in details):
            raise AssertionError(f"{response.status_code} without a field: {response.text[:200]}")
    return None
