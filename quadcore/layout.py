"""Named layouts of what the compiled flight engine (``quadcore.engine``) holds: the one place
where a state row, a parameter or a gain gets its index.

A block of drones is held as *structure of arrays*: quantity ``r`` of lane ``q`` (one drone) is
``A[r * LANES + q]`` in a flat array, so that every loop over lanes runs over contiguous memory
(numba's loops then vectorise). Every index below is a module constant, so numba compiles them
in as numbers.

State rows (``N_STATE`` of them; a flight integrates the first ``Variant.rows``):

==============  ===  =====================================================================
rows            n    what
==============  ===  =====================================================================
``BODY``        12   the Newton–Euler state (``model.STATE_NAMES``): x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇
``INTEGRALS``   4    integral action: ∫e₁, ∫e₅, ∫e₉, ∫e₁₁ (the x, y, z and yaw position errors)
``ROTORS``      4    rotor lag: the rotor speeds ω₁ … ω₄, rad/s
``ESTIMATE``    12   a state estimator's x̂, in the order of ``BODY``
==============  ===  =====================================================================

Reference rows (``N_REF``): channel c ∈ (x, y, z, ψ) derivative d ∈ 0 … 4 at row ``5 c + d``;
then the air velocity the drone meets (``AIR``: the wind plus the wakes of the drones above it).

Parameter vector (``N_PARAMS``, :func:`pack_params`): the drone's constants by ``P_*`` name; the
flown drone's and the controller's design drone's have the same layout. Gains (``N_GAINS``):
ε = −K e per chain (thesis eq. 43), ``G_X`` … ``G_YAW`` the chains' own, ``G_INT`` the
integrators' (integral action).
"""

from __future__ import annotations

import numpy as np

LANES = 128  # drones in a block (a block's working arrays, ~0.1 MB, stay in the L2 cache)

# --- state rows ---------------------------------------------------------------------------
X, VX, Y, VY, Z, VZ, PHI, DPHI, THETA, DTHETA, PSI, DPSI = range(12)
BODY = 0
N_BODY = 12
INTEGRALS = 12
ROTORS = 16
ESTIMATE = 20
N_STATE = 32

# --- reference rows -----------------------------------------------------------------------
N_DERIV = 5  # derivative orders 0 … 4
REF_X, REF_Y, REF_Z, REF_PSI = 0, 5, 10, 15  # channel c's value; + d for its d-th derivative
AIR = 20  # 3 rows: the air velocity at the drone (m/s, world frame)
N_REF = 23

# --- a block's scratch rows (one flat array ``WK``, LANES a row) ------------------------------
W_E = 0  # 16: the error states e₁ … e₁₂, then the 4 integrals the controller feeds back
W_FF = 16  # 16: the flat feedforward's reference state (BODY order) and input
W_U = 32  # 4: the input u = (T − m g, τφ, τθ, τψ)
W_W2 = 36  # 4: the commanded ω² of the rotors (unclipped)
W_W = 40  # 4: the ω² the rotors turn at
W_GE = 44  # 1: the ground's factor on the rotors' thrust (1 in free air)
W_CS = 45  # 6: cos and sin of φ, θ, ψ
W_SAT = 51  # 1: 1 where a rotor of the lane saturated
N_WORK = 52

# --- parameter vector ---------------------------------------------------------------------
P_G = 0  # m/s²
P_M = 1  # kg
P_IXX, P_IYY, P_IZZ = 2, 3, 4  # kg m²
P_IM = 5  # kg m², rotor inertia
P_WMAX = 6  # rad/s, rotor speed limit
P_DRAG = 7  # 3 entries: D/m per axis, 1/s
P_TAU = 10  # s, rotor time constant (0: the rotors follow their commands at once)
P_RADIUS = 11  # m, rotor radius
P_K = 12  # N s², thrust coefficient
P_RHO = 13  # kg/m³, air density
P_MIX = 14  # 16 entries: the mixer ω² → [T, τφ, τθ, τψ], row by row
P_MIXINV = 30  # 16 entries: its inverse
N_PARAMS = 46

# --- gains --------------------------------------------------------------------------------
G_X, G_Y, G_Z, G_YAW = 0, 4, 8, 10  # each chain's k₁ … kₙ
G_INT = 12  # 4 entries: the integrators' gains kx0, ky0, kz0, kψ0
N_GAINS = 16

# --- per-drone accumulators (the loops' ``acc`` columns) -----------------------------------
ACC_TILT = 0  # largest tilt, rad
ACC_TILT_SAMPLE = 1  # the sample it happened at
ACC_TOP_W2 = 2  # largest commanded ω², rad²/s²
ACC_SATURATED = 3  # samples with a command outside [0, ω_max]
ACC_STOPPED = 4  # first sample not reached (−1: flew to the end)
N_ACC = 5


def pack_params(params, *, air_density: float = 1.225) -> np.ndarray:
    """The parameter vector (N_PARAMS,) of a ``QuadParams`` (and the air's density, kg/m³)."""
    p = np.zeros(N_PARAMS)
    p[P_G], p[P_M], p[P_IXX], p[P_IYY], p[P_IZZ], p[P_IM] = params.g, params.m, params.Ixx, params.Iyy, params.Izz, params.I_M
    p[P_WMAX] = params.omega_limit
    p[P_DRAG : P_DRAG + 3] = params.drag_rates
    p[P_TAU] = params.rotor_time_constant or 0.0
    p[P_RADIUS] = params.rotor_radius
    p[P_K] = params.k
    p[P_RHO] = air_density
    p[P_MIX : P_MIX + 16] = params.mixer().ravel()
    p[P_MIXINV : P_MIXINV + 16] = params.mixer_inverse().ravel()
    return p
