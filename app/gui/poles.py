"""Pole patterns from two sliders, and poles as text a person can edit."""

from __future__ import annotations

import math

from quadcore import CHAINS, InputError

from ..summary import format_pole


def pattern(*, speed: float, spread_deg: float) -> dict[str, list[complex]]:
    """Poles of magnitude ``speed`` (rad/s) fanned ±spread about the negative real axis.

    A chain of n poles gets angles spread·(2k − n + 1)/(n − 1), k = 0..n−1, paired as
    conjugates; spread 0 gives one repeated real pole (the thesis's cone, Fig. 7).
    """
    out = {}
    for name, n in CHAINS.items():
        poles: list[complex] = []
        for k in range(n // 2):
            frac = (n - 1 - 2 * k) / (n - 1)  # 1, 1/3 for n = 4; 1 for n = 2
            a = math.radians(spread_deg) * frac
            p = complex(-speed * math.cos(a), speed * math.sin(a))
            poles += [p, p.conjugate()] if abs(p.imag) > 1e-12 else [complex(p.real), complex(p.real)]
        out[name] = poles
    return out


def format_poles(poles) -> str:
    return ", ".join(format_pole(p) for p in poles)


def parse_poles(text: str, field: str) -> list[float | list[float]]:
    """"-1, -2+1j, -2-1j" → [-1, [-2, 1], [-2, -1]] (the scenario's JSON form)."""
    out: list[float | list[float]] = []
    for i, tok in enumerate(t.strip() for t in text.replace(";", ",").split(",")):
        if not tok:
            continue
        try:
            p = complex(tok.replace(" ", "").replace("i", "j"))
        except ValueError:
            raise InputError(f"{field}[{i}]", f"cannot read {tok!r} as a number (write -2 or -1+2j)") from None
        out.append(p.real if p.imag == 0 else [p.real, p.imag])
    return out
