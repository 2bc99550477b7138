"""The flight engine: the compiled loops every flight runs in (numba). Private: the public API is
``simulate.fly`` (a prepared flight in, ``FlightResult`` out) and ``model``.

How it fits together (read in this order)::

    layout.py (quadcore)   named rows of the state, references, parameters and gains
    variant.py (quadcore)  the options, as run-time flags; which loop flies a flight
    lanes.py               numba's options, sin/cos over lanes
    reference.py           a block's references at a time: track terms, a plan's blends, the air
    law.py                 the control law: errors, feedback, hover or flat feedforward, rotor command
    physics.py             the right-hand side, one function a term: actuators, ground, rigid body, air
    nonlinear.py           the nonlinear loop: RK4 (RK3) steps, Hermite samples, refined and diverged lanes
    linear.py              the linear loop: the exact step of the error dynamics
    separation.py          tracking-error norms and the closest pair of a whole flight

Both loops hold a block of up to ``layout.LANES`` drones as structure of arrays (quantity r of
lane q at ``r * LANES + q``), so that each step's arithmetic runs over the block's drones in
SIMD lanes, and call the same control law.
"""
