"""A drone's downwash: the air its rotors push down onto the drones below it.

**At the rotors** (momentum theory): a drone of thrust T whose four rotors of radius R sweep the
disk area A = 4πR² gives the air through them the induced speed v_i = √(T / 2ρA) (ρ the air's
density). Below the rotors the slipstream contracts to half that area and reaches 2 v_i.

**Below** (the far wake): the slipstream is taken as a turbulent round jet of exit speed
U_J = 2 v_i and exit diameter d = √(2A/π) (the contracted area), which in its self-similar region
(Pope, *Turbulent Flows*, 2000, §5.1; the constants of Hussein, Capp and George 1994) has the
centreline speed and half-width, at a depth Δz below the rotors,

    U_c(Δz) = U_J · B d / (Δz + B d),        r_½(Δz) = S (Δz + B d),       B = 5.8, S = 0.094,

with the virtual origin B d above the rotors chosen so that U_c(0) = U_J, and the radial profile
U(Δz, r) = U_c exp(−ln 2 · (r / r_½)²). It states three laws, which the tests check: the
centreline speed decays as 1/(Δz + B d), the jet spreads linearly, and its momentum flux
∫ U² 2πr dr = π U_c² r_½² / (2 ln 2) is the same at every depth.

**What a drone meets**: the wakes of the drones above it combined as wind-farm wake models combine
turbines' wakes, by the root of the sum of their squares (Katić, Højstrup and Jensen 1986: the
momentum fluxes add, where a plain sum would let a column of ten drones push the bottom one at
ten jets' speed), as a downward air velocity (the wake taken vertical: the drones' tilts are a few degrees; quasi-steady: the wake of a drone
is a column under where it is now), at the positions and thrusts the drones have at each step of
the nonlinear model, which therefore flies its drones together (``engine.wake``); the linear
model takes the wakes at the reference positions and the hover thrust. It acts as wind through
``params.drag``. A wake is cut off (exactly zero) deeper than ``DEPTH`` B d (where U_c has fallen to
1/11 of U_J) and wider than ``WIDTH`` r_½ (a factor 2⁻⁶·²⁵ = 1.3 % of the centreline speed).
"""

from __future__ import annotations

import math

import numpy as np

B_DECAY = 5.8  # Pope 2000, Table 5.1 (Hussein et al. 1994): U_c = B U_J d / (x − x0)
S_SPREAD = 0.094  # r_½ = S (x − x0)
DEPTH = 10.0  # a wake reaches at most DEPTH · B d below its drone
WIDTH = 2.5  # and WIDTH half-widths to the side


def disk_area(rotor_radius: float) -> float:
    """A = 4πR², m²: the four rotors' swept area."""
    return 4.0 * math.pi * rotor_radius * rotor_radius


def induced_speed(thrust: float, rotor_radius: float, air_density: float) -> float:
    """v_i = √(T / 2ρA), m/s: the speed momentum theory gives the air through the rotors (T ≥ 0)."""
    return math.sqrt(max(thrust, 0.0) / (2.0 * air_density * disk_area(rotor_radius)))


def jet_diameter(rotor_radius: float) -> float:
    """d = √(2A/π), m: the diameter of the contracted slipstream, the jet's exit."""
    return math.sqrt(2.0 * disk_area(rotor_radius) / math.pi)


def wake_speed(depth: np.ndarray, radius: np.ndarray, thrust: float, rotor_radius: float, air_density: float) -> np.ndarray:
    """The downward speed of the air (m/s) at ``depth`` Δz below a drone of ``thrust`` (N) and
    ``radius`` r to the side of its axis (m; arrays alike): the jet of the module's text, zero above
    the drone and beyond the cut-off."""
    depth, radius = np.asarray(depth, dtype=float), np.asarray(radius, dtype=float)
    uj = 2.0 * induced_speed(thrust, rotor_radius, air_density)
    bd = B_DECAY * jet_diameter(rotor_radius)
    x = depth + bd
    half = S_SPREAD * x
    u = uj * bd / x * np.exp(-math.log(2.0) * (radius / half) ** 2)
    return np.where((depth > 0.0) & (depth <= DEPTH * bd) & (radius <= WIDTH * half), u, 0.0)


def wakes_at(positions: np.ndarray, thrusts: np.ndarray, rotor_radius: float, air_density: float) -> np.ndarray:
    """(n, 3): the air velocity of every drone's wake at every other drone, all pairs (the
    reference the engine's neighbour search is tested against)."""
    n = positions.shape[0]
    out = np.zeros((n, 3))
    for i in range(n):
        d = positions[i] - positions  # the source i above receiver j: d_z > 0
        r = np.hypot(d[:, 0], d[:, 1])
        u = wake_speed(d[:, 2], r, float(thrusts[i]), rotor_radius, air_density)
        u[i] = 0.0
        out[:, 2] += u * u
    out[:, 2] = -np.sqrt(out[:, 2])
    return out
