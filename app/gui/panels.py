"""The designer's text panels: status line, warnings, metrics and the controller analysis,
rendered from the same rows as the CLI's summary (``app.summary``)."""

from __future__ import annotations

import html
from typing import Any

import numpy as np

from quadcore import Flight
from quadcore.simulate import tilt_angles

from .. import summary

LEGEND = ("<small>Drones: gold = leader · navy = follower · <b>red = breaks a limit now</b> (too close, tilted past "
          "the limit, a rotor saturated) · magenta = breaks one at another time · cyan = in another's wake. Lines: grey = "
          "planned paths · light blue = flown paths · green = the other model · light grey = the pinned design · thin grey = "
          "drop lines to the ground</small>")  # fmt: skip


LENGTH_UNITS = (("m", 1.0), ("mm", 1e3), ("µm", 1e6))  # a plot's units of length, the largest first


def length_unit(lo: float, hi: float, log: bool = False) -> tuple[str, float]:
    """A plot's unit for lengths from ``lo`` to ``hi`` m (name, factor from metres). uPlot writes an
    axis's numbers with at most three decimals, so in metres a tracking error that stays below half
    a millimetre (the designer's first design: 21 µm at most) read "0" at every tick, and steady
    errors of 9-12 mm read 0.009, 0.01, 0.01, 0.011. The largest unit in which the span is at least
    0.01 keeps a tick's step (about a fifth of it) at 0.002 or coarser; a log scale (the error
    plot's, floored at 10 µm) is in mm, its lowest tick 0.01."""
    if log:
        return LENGTH_UNITS[1]
    span = hi - lo if hi > lo else abs(hi)
    return next((unit for unit in LENGTH_UNITS if span * unit[1] >= 0.01), LENGTH_UNITS[-1])


def status_text(flight: Flight) -> str:
    r = flight.result
    message = r.message[:1].upper() + r.message[1:]
    return f"**{summary.status_word(flight)}** — {summary.drones(r.n_drones)}, {summary.model_words(flight)}. {message}."


BADGE_COLOURS = {"safe": "#2e7d32", "unsafe": "#c62828", "busy": "#546e7a", "refused": "#ef6c00"}
"""The badge's background for each state: green safe, red unsafe, grey computing, orange not flown."""


def badge_html(state: str, words: str, run: int = 0) -> str:
    """The verdict's badge: fixed at the top of the window over the 3-D view, so that it stays in
    sight however far the panel is scrolled (``state`` one of BADGE_COLOURS; ``run`` the number of
    the flight it judges, for a page to tell one flight's verdict from the next)."""
    return (f'<div id="fd-verdict-badge" data-state="{state}" data-run="{run}" style="position:fixed;top:10px;left:50%;transform:translateX(-50%);'
            f"z-index:1000;background:{BADGE_COLOURS[state]};color:#fff;padding:4px 12px;border-radius:4px;font:bold 14px sans-serif;"
            f'pointer-events:none;white-space:nowrap">{html.escape(words)}</div>')  # fmt: skip


def flight_badge(flight: Flight, run: int = 0) -> str:
    """"SAFE — 21 drones, nonlinear" or "UNSAFE (3 problems) — 21 drones, nonlinear"."""
    word = summary.status_word(flight)
    state = "safe" if word.startswith("SAFE") else "unsafe"
    return badge_html(state, f"{word} — {summary.drones(flight.result.n_drones)}, {flight.result.model.value}", run)


def warnings_text(flight: Flight) -> str:
    ws = flight.metrics.warnings
    if not ws:
        return "No warnings: separation, tilt and rotors within limits."
    return "\n".join(f"- **{w.code}**: {w.message}" for w in ws)


def drone_text(flight: Flight, j: int) -> str:
    """One drone's own flight: its tracking error, tilt, rotor speeds, settling, closest neighbour."""
    r, m, lim = flight.result, flight.metrics, flight.scenario.limits
    err = r.tracking_error()[:, j]
    k = int(np.argmax(err))
    tilt = np.degrees(tilt_angles(r.attitudes[:, j]))
    kt = int(np.argmax(tilt))
    d = np.linalg.norm(r.positions[:, j, None, :] - r.positions, axis=2)
    d[:, j] = np.inf
    kn, other = np.unravel_index(int(np.argmin(d)), d.shape) if r.n_drones > 1 else (0, j)
    settle = m.settling_times[j]
    rows = [
        ("tracking error", f"up to {err[k]:.3f} m (t = {r.t[k]:.2f} s), at the end {err[-1]:.3f} m; "
                           + ("never settles" if not np.isfinite(settle) else f"settled from {settle:.2f} s")),
        ("tilt", f"up to {tilt[kt]:.1f}° (t = {r.t[kt]:.2f} s, limit {lim.tilt_limit:g}°)"),
        ("rotor speeds", f"up to {r.max_rotor_speed[j]:.0f} rad/s commanded (limit {r.rotor_limit:.0f}), saturated "
                         f"{100 * r.saturated_fraction[j]:.1f} % of the time"),
    ]  # fmt: skip
    if r.n_drones > 1:
        rows.append(("closest neighbour", f"#{other}, {d[kn, other]:.3f} m at t = {r.t[kn]:.2f} s"))
    return f"**Drone #{j}**" + (" (the leader)" if j == 0 else "") + "\n\n" + summary.markdown(rows)


def metrics_text(flight: Flight) -> str:
    rows = [row for row in summary.flight_rows(flight) if row[0] not in ("status", "model")]
    return summary.markdown(rows)


def analysis_text(a: dict[str, Any]) -> str:
    return "\n\n".join(f"**{k[0].upper() + k[1:]}**: {v}" for k, v in summary.analysis_rows(a))


def error_text(text: str) -> str:
    return f"**NOT SIMULATED** — {text}"
