"""What a flight and a design say, in words: one text for the CLI and the designer's panels.

Each function returns ``(label, value)`` rows; :func:`plain` and :func:`markdown` render them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from quadcore import Flight, Model
from quadcore.metrics import SAFETY_CODES

Rows = list[tuple[str, str]]

MODEL_WORDS = {Model.NONLINEAR: "nonlinear Newton–Euler model with rotor limits", Model.LINEAR: "thesis's linear hover model"}


def lag_words(tau: float) -> str:
    """The rotors' time constant in words: "τ = 50 ms"."""
    return f"τ = {1e3 * tau:g} ms"


def model_words(flight: Flight) -> str:
    """The model flown in words, with the rotors' lag where the drone has one (the linear model leaves it out)."""
    r, tau = flight.result, flight.scenario.params.rotor_time_constant
    if tau is None:
        return MODEL_WORDS[r.model]
    lag = lag_words(tau)
    return f"{MODEL_WORDS[r.model]} and rotor lag {lag}" if r.model == Model.NONLINEAR else f"{MODEL_WORDS[r.model]} (without the rotor lag {lag})"


def drones(n: int) -> str:
    """"1 drone", "21 drones"."""
    return "1 drone" if n == 1 else f"{n} drones"


def status_word(flight: Flight) -> str:
    """The verdict: SAFE (with its notes counted), UNSAFE (n problems), or UNSAFE — DIVERGED (n
    problems): the safety warnings (``metrics.SAFETY_CODES``) are problems, the others notes."""
    probs = problems(flight)
    notes = len(flight.metrics.warnings) - len(probs)
    if not probs:
        return "SAFE" + (f" ({notes} note{'s' if notes > 1 else ''})" if notes else "")
    count = f"{len(probs)} problem{'s' if len(probs) > 1 else ''}"
    return f"UNSAFE — DIVERGED ({count})" if flight.result.status != "ok" else f"UNSAFE ({count})"


@dataclass(frozen=True)
class Problem:
    """One row of the verdict: what (a warning code), which drones, when (s; None: no one moment),
    how far past its limit (words), the drones to look at (the closest pair, the worst drone) and
    the warning's whole text."""

    code: str
    drones: tuple[int, ...]
    time: float | None
    past: str
    focus: tuple[int, ...]
    message: str

    def row(self) -> str:
        """"separation · #1 #2 +18 · 26.70 s · 0.004 < 0.5 m": short enough for a button (the
        drones to look at first, then how many more)."""
        when = "" if self.time is None else f" · {self.time:.2f} s"
        return f"{self.code.replace('_', ' ')} · {_short(self.focus, self.drones)}{when} · {self.past}"


def _short(focus: tuple[int, ...], drones: tuple[int, ...]) -> str:
    shown = " ".join(f"#{d}" for d in focus[:3]) or "all"
    more = len(set(drones) - set(focus[:3]))
    return shown + (f" +{more}" if more else "")


def problems(flight: Flight) -> list[Problem]:
    """The flight's safety warnings as verdict rows, in the order the warnings come."""
    m, lim, r = flight.metrics, flight.scenario.limits, flight.result
    out = []
    for w in m.warnings:
        if w.code not in SAFETY_CODES:
            continue
        focus = w.drones
        if w.code == "separation":
            if m.min_clearance is not None and m.clearance_pair is not None:
                past, focus = f"{m.min_clearance:.2f} × ellipsoid", m.clearance_pair
            else:
                past, focus = f"{m.min_separation:.3f} < {lim.safety_distance:g} m", m.min_separation_pair or w.drones
        elif w.code == "tilt":
            past, focus = f"{m.max_tilt:.1f}° > {lim.tilt_limit:g}°", (m.max_tilt_drone,)
        elif w.code == "saturation":
            past = f"{m.max_rotor_speed:.0f} > {m.rotor_limit:.0f} rad/s"
            focus = (int(np.argmax(r.saturated_fraction)),)
        elif w.code == "transition":
            tc = next((tc for tc in m.transitions if tc.pair == w.drones and tc.time == w.time), None)
            past = f"{tc.min_separation:.3f} m in {tc.name}" if tc and tc.min_separation is not None else "too close"
        elif w.code == "plan_separation":
            past = f"planned {m.planned_min_separation:.3f} m: no controller fixes it"
        elif w.code == "ground":
            past = f"z = {float(r.positions[:, :, 2].min()):.2f} m"
        elif w.code == "diverged":
            past = "tilt past 90°"
        else:
            past = w.message
        out.append(Problem(w.code, w.drones, w.time, past, tuple(int(d) for d in focus), w.message))
    return out


def flight_rows(flight: Flight) -> Rows:
    m, r, lim = flight.metrics, flight.result, flight.scenario.limits
    if m.min_separation is None or m.min_separation_pair is None:
        sep = "n/a (one drone)"
    else:
        a, b = m.min_separation_pair
        sep = f"{m.min_separation:.3f} m between #{a} and #{b} at t = {m.min_separation_time:.2f} s (safety {lim.safety_distance:g} m)"
    settle = "never (within the flight)" if m.settling_time is None else f"{m.settling_time:.2f} s"
    return [
        ("status", f"{status_word(flight)} — {r.message}"),
        ("model", f"{model_words(flight)}, {drones(r.n_drones)}, {r.t[-1]:.1f} s"),
        ("settling time", f"{settle} (error ≤ {lim.settle_tolerance:g} m)"),
        ("steady error", f"{m.steady_error:.3g} m (largest over the last 10 %), final {m.final_error:.3g} m"),
        ("min separation", sep),
        *planned_rows(flight),
        *clearance_rows(flight),
        ("max tilt", f"{m.max_tilt:.1f}° (drone #{m.max_tilt_drone} at t = {m.max_tilt_time:.2f} s, limit {lim.tilt_limit:g}°)"),
        ("rotor speed", f"up to {m.max_rotor_speed:.0f} rad/s commanded, limit {m.rotor_limit:.0f} rad/s; "
                        f"saturated {100 * m.saturated_fraction:.1f} % of the time at worst"),  # fmt: skip
        *air_rows(flight),
    ]


def planned_rows(flight: Flight) -> Rows:
    """The planned paths' own closest approach (what no controller changes)."""
    m = flight.metrics
    if m.planned_min_separation is None or m.planned_separation_pair is None:
        return []
    a, b = m.planned_separation_pair
    verdict = " — THE PLAN ITSELF IS TOO CLOSE: no controller can fix it" if m.plan_breaks else ""
    return [("planned separation", f"{m.planned_min_separation:.3f} m between #{a} and #{b} at t = {m.planned_separation_time:.2f} s "
                                   f"(the planned paths){verdict}")]  # fmt: skip


def clearance_rows(flight: Flight) -> Rows:
    """The safety ellipsoid's check, where one is set."""
    m, lim = flight.metrics, flight.scenario.limits
    if lim.safety_ellipsoid is None or m.min_clearance is None or m.clearance_pair is None:
        return []
    a, b = m.clearance_pair
    verdict = "TOO CLOSE: one inside the other's ellipsoid" if m.min_clearance < 1.0 else "clear"
    return [("safety ellipsoid", f"{lim.words()}: closest #{a} and #{b} at t = {m.clearance_time:.2f} s, "
                                 f"{m.min_clearance:.2f} × the ellipsoid (below 1: inside) — {verdict}")]  # fmt: skip


def close_air_rows(flight: Flight) -> Rows:
    """The drones' own air: downwash (the strongest wake a drone met) and ground effect."""
    sc, r = flight.scenario, flight.result
    env = sc.environment
    rows: Rows = []
    if env.downwash:
        if r.wake_speeds is None or not r.wake_speeds.size or r.wake_speeds.max() == 0.0:
            rows.append(("downwash", f"on (air density {env.air_density:g} kg/m³): no drone flew in another's wake"))
        else:
            k, j = divmod(int(r.wake_speeds.argmax()), r.wake_speeds.shape[1])
            inside = int((r.wake_speeds > 0).any(axis=0).sum())
            rows.append(("downwash", f"{drones(inside)} flew in another's wake; the strongest: {r.wake_speeds[k, j]:.2f} m/s "
                                     f"at #{j}, t = {r.t[k]:.2f} s (air density {env.air_density:g} kg/m³)"))  # fmt: skip
    if env.ground_effect:
        rows.append(("ground effect", "on: T / (1 − (R/4z)²), R = params.rotor_radius "
                                      f"{sc.params.rotor_radius:g} m, z taken no lower than R/2 (at most 4/3)"))  # fmt: skip
    return rows


def air_rows(flight: Flight) -> Rows:
    """The air the flight met and, with several runs, what they say together."""
    sc = flight.scenario
    env, drag = sc.environment, sc.params.drag
    rows: Rows = []
    if not env.calm or any(drag):
        wind = ", ".join(f"{v:g}" for v in env.wind)
        turb = env.turbulence
        gusts = "no turbulence" if turb is None else (
            f"Dryden turbulence σ {'low-altitude' if turb.intensity is None else f'{turb.intensity:g} m/s'}, "
            f"L {'low-altitude' if turb.length_scale is None else f'{turb.length_scale:g} m'}, seed {turb.seed}")  # fmt: skip
        rows.append(("air", f"wind [{wind}] m/s, {gusts}; drag [{', '.join(f'{v:g}' for v in drag)}] kg/s"))
    rows += close_air_rows(flight)
    sen = sc.sensing
    if not sen.perfect:
        units = {"position": "m", "velocity": "m/s", "angles": "rad", "rates": "rad/s"}
        noise = ", ".join(f"{k} {getattr(sen.noise, k):g} {u}" for k, u in units.items() if getattr(sen.noise, k))
        every = sen.every(sc.sample_rate)
        rows.append(("sensing", f"{sen.estimator.kind} from {'x, y, z, ψ' if sen.outputs == 'position' else 'every state'} "
                                f"every {1e3 * every / sc.sample_rate:g} ms; noise σ {noise or 'none'}; seed {sen.seed}"))  # fmt: skip
    s = flight.spread
    if s is not None:
        w = s.worst_run
        sep = "n/a (one drone)" if not s.min_separation.size or s.pairs[w] is None else (
            f"{s.min_separation[w]:.3f} m in run {w} (seed {s.seeds[w]})")  # fmt: skip
        p95 = float(s.error_percentiles[:, 2].max())
        rows.append(("runs", f"{s.runs} (seeds {s.seeds[0]}–{s.seeds[-1]}): within the safety distance in {int(s.close.sum())}, "
                             f"diverged {int(s.diverged.sum())}; worst separation {sep}; worst tilt {s.max_tilt.max():.1f}°; "
                             f"saturated {100 * s.saturated_fraction.max():.1f} % at worst; 95th-percentile error up to {p95:.3g} m"))  # fmt: skip
    return rows


def warning_rows(flight: Flight) -> Rows:
    return [(f"warning [{w.code}]", w.message) for w in flight.metrics.warnings]


def format_pole(p: complex, *, digits: int = 6, drop_imag_below: float = 0.0) -> str:
    """A pole as text. ``drop_imag_below`` (relative to |p|) shows a tiny imaginary part as 0:
    computed eigenvalues of a k-fold pole scatter by ~eps^(1/k)."""
    p = complex(p)
    if abs(p.imag) < 1e-12 or abs(p.imag) <= drop_imag_below * abs(p):
        return f"{p.real:.{digits}g}"
    return f"{p.real:.{digits}g}{p.imag:+.{digits}g}j"


def _settle_words(t: float | None) -> str:
    return "never" if t is None or t == float("inf") else f"{t:.2f} s"


def analysis_rows(a: dict[str, Any]) -> Rows:
    """The controller analysis in the field's words: per chain its poles (and whether they keep to
    the cone), gains, gain margins up and down in dB, phase and delay margins, settling."""
    eig = ", ".join(format_pole(complex(re, im), digits=4, drop_imag_below=1e-3) for re, im in a["closed_loop_eigenvalues"])
    design = {"poles": "placed poles", "lqr": "LQR"}[a["design"]]
    extras = [w for w, on in (("integral action", a["integral"]), (f"poles × {a['pole_scale']:g}", a["pole_scale"] != 1),
                              ("flat feedforward", a["feedforward"] == "flat")) if on]  # fmt: skip
    outside = [k for k, ok in a["chain_in_cone"].items() if not ok]
    rows = [
        ("design", ", ".join([design, *extras]) + ("" if a["designed_for_flown_drone"] else "; designed for other parameters than the drone flown")),
        ("ranks", f"controllability {a['controllability_rank']}, observability {a['observability_rank']}"),
    ]
    for name, poles in a["poles"].items():
        ps = ", ".join(format_pole(complex(*p) if isinstance(p, list) else complex(p), digits=4, drop_imag_below=1e-3) for p in poles)
        cone = "in" if a["chain_in_cone"][name] else "OUTSIDE"
        settle_words = _settle_words(a["settling_times"][name])
        gains = ", ".join(f"{g:.3g}" for g in a["gains"][name])
        rows.append((f"{name} chain", f"poles {ps} rad/s ({cone} the {a['cone_angle']:g}° cone); gains [{gains}]; "
                                      f"{margin_words(a['margins'][name])}; settles (2 %) in {settle_words}"))  # fmt: skip
    rows.append(("closed-loop poles", f"(eig of A′ − B′K, 4 digits): {eig}"))
    rows.append((f"in the {a['cone_angle']:g}° cone", "yes" if a["in_cone"] else f"NO: the {', '.join(outside)} chain's poles leave it "
                                                                                  "(less damped than the cone's half-angle allows)"))  # fmt: skip
    tau = a.get("rotor_time_constant")
    if not a["designed_for_flown_drone"] or tau is not None:  # (else the flown poles are the design's)
        flown = ", ".join(format_pole(complex(re, im), digits=4, drop_imag_below=1e-3) for re, im in a["flown_closed_loop_eigenvalues"])
        lag = "" if tau is None else f" (with the rotors' lag {lag_words(tau)}: one more pole per chain)"
        rows.append(("flown drone's poles", f"{flown}{lag}" + ("" if a["flown_stable"] else " — UNSTABLE")))
        settle = ", ".join(f"{name} {_settle_words(t)}" for name, t in a["flown_settling_times"].items())
        rows.append(("flown drone settles", f"(2 %) {settle}"))
    est = a.get("estimator")
    if est and est["kind"] != "perfect":
        poles = "; ".join(f"{k}: " + ", ".join(format_pole(complex(re, im), digits=4, drop_imag_below=1e-6) for re, im in v)
                          for k, v in est["poles"].items())  # fmt: skip
        rows.append(("estimator", f"{est['kind']} from {', '.join(est['measured'])} every {1e3 * est['period']:g} ms; "
                                  f"observability rank {est['observability_rank']}; error poles {poles}"))  # fmt: skip
        if "predicted_std" in est:
            rows.append(("predicted error σ", ", ".join(f"{k} {v:.3g}" for k, v in est["predicted_std"].items())))
    return rows


def margin_words(m: dict[str, float | None]) -> str:
    """One chain's margins: "gain margin +∞ / −14.1 dB, phase 68.7° at 7.66 rad/s, delay 156 ms"
    (the loop gain may rise by the first and drop by the second before the loop goes unstable)."""
    up, low = m.get("upper_gain_margin_db"), m.get("lower_gain_margin_db")
    gain = f"gain margin {'+∞' if up is None else f'+{up:.1f}'} / {'−∞' if low is None else f'{low:.1f}'} dB"
    pm, wgc, dm = m["phase_margin"], m["gain_crossover"], m["delay_margin"]
    phase = "phase margin ∞" if pm is None else f"phase margin {pm:.1f}°" + ("" if wgc is None else f" at {wgc:.3g} rad/s")
    delay = "" if dm is None else f", delay margin {1e3 * dm:.0f} ms"
    return f"{gain}, {phase}{delay}"


def plain(rows: Rows) -> str:
    width = max((len(k) for k, _ in rows), default=0) + 1
    return "\n".join(f"{k + ':':<{width}} {v}" for k, v in rows)


def markdown(rows: Rows) -> str:
    return "\n".join(f"- {k}: **{v}**" for k, v in rows)


def tune_rows(r: Any) -> Rows:
    """What the fastest-safe-design search found (``quadcore.tune.TuneResult``)."""
    rows = [("result", r.message)]
    if r.pole_scale is not None and r.scenario is not None:
        poles = ", ".join(format_pole(p, digits=4) for p in r.scenario.controller.designed().poles.all())
        rows.append(("poles at the answer", poles))
    rows.append(("search", f"{len(r.trials)} nonlinear flights in {r.elapsed:.2f} s" + ("" if r.converged else " (stopped by its time limit)")))
    return rows


def sweep_rows(t: Any) -> Rows:
    """What a sweep found (``quadcore.sweep.SweepTable``): how many designs are safe, the best safe
    one (settled soonest, then the smallest steady error), where it ran and how fast."""
    n = len(t.rows)
    status = "" if t.status == "done" else f" (stopped: {t.status}, {n} of {t.total})"
    counts: dict[str, int] = {}
    for r in t.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    rows = [("designs", f"{n} flown{status}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))]
    safe = [r for r in t.rows if r["safe"]]
    rows.append(("safe", f"{len(safe)} of {n}"))
    best = t.best_safe()
    if best is not None:
        values = ", ".join(f"{p} = {best[p]:g}" if isinstance(best[p], float) else f"{p} = {best[p]}" for p in t.paths)
        st = "does not settle" if best["settling_time"] != best["settling_time"] else f"settles in {best['settling_time']:.2f} s"
        rows.append(("best safe", f"design {best['design']} ({values}): {st}, steady error {best['steady_error']:.3f} m, "
                                  f"closest pair {best['min_separation']:.3f} m, tilt {best['max_tilt']:.1f}°"))  # fmt: skip
    least = t.least_unsafe()
    if least is not None:
        values = ", ".join(f"{p} = {least[p]:g}" if isinstance(least[p], float) else f"{p} = {least[p]}" for p in t.paths)
        plan = ""
        if least["planned_min_separation"] == least["planned_min_separation"] and "plan_separation" in least["broken"]:
            plan = f"; its planned paths meet ({least['planned_min_separation']:.3f} m apart): no controller fixes that"
        rows.append(("least unsafe", f"design {least['design']} ({values}): {100 * least['excess']:.0f} % past its limits "
                                     f"({least['broken'].replace(';', ', ')}), closest pair {least['min_separation']:.3f} m, "
                                     f"tilt {least['max_tilt']:.1f}°{plan}"))  # fmt: skip
    broken: dict[str, int] = {}
    for r in t.rows:
        for b in filter(None, r["broken"].split(";")):
            broken[b] = broken.get(b, 0) + 1
    if broken:
        rows.append(("limits broken", ", ".join(f"{k} in {v}" for k, v in sorted(broken.items(), key=lambda kv: -kv[1]))))
    rate = n / t.elapsed if t.elapsed > 0 else float("nan")
    rows.append(("engine", f"{t.engine}; {t.elapsed:.2f} s, {rate:.0f} designs/s"))
    return rows
