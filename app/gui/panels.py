"""The designer's text panels: status line, warnings, metrics and the controller analysis,
rendered from the same rows as the CLI's summary (``app.summary``)."""

from __future__ import annotations

from typing import Any

from quadcore import Flight

from .. import summary

LEGEND = ("<small>Drones: gold = leader · blue = follower · <b>red = breaks a limit now</b> (too close, tilted past "
          "the limit, a rotor saturated) · orange = breaks one at another time. Lines: grey = references · "
          "blue = flown paths · orange = the other model · thin grey = drop lines to the ground</small>")  # fmt: skip


def status_text(flight: Flight) -> str:
    r = flight.result
    message = r.message[:1].upper() + r.message[1:]
    return f"**{summary.status_word(flight)}** — {summary.drones(r.n_drones)}, {summary.MODEL_WORDS[r.model]}. {message}."


def warnings_text(flight: Flight) -> str:
    ws = flight.metrics.warnings
    if not ws:
        return "No warnings: separation, tilt and rotors within limits."
    return "\n".join(f"- **{w.code}**: {w.message}" for w in ws)


def metrics_text(flight: Flight) -> str:
    rows = [row for row in summary.flight_rows(flight) if row[0] not in ("status", "model")]
    return summary.markdown(rows)


def analysis_text(a: dict[str, Any]) -> str:
    return "\n\n".join(f"**{k[0].upper() + k[1:]}**: {v}" for k, v in summary.analysis_rows(a))


def error_text(text: str) -> str:
    return f"**NOT SIMULATED** — {text}"
