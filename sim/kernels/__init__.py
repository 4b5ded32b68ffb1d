"""Compiled loops of the simulator's step (numba ``@njit(cache=True)``).

The batched state is component-first (:mod:`sim.vec3`); a kernel walks it once per (env, satellite)
instead of the dozens of numpy calls, each with its own (B, N) temporary, that the same physics takes
as array expressions. Each kernel evaluates the expressions of the model it implements in the same
order as their array form, with IEEE arithmetic (no ``fastmath``) and one core (no ``parallel``), so
the trajectories are those of the array code bit for bit. Transcendentals are libm's inside the kernels
(``atan2`` included: numpy's vector loop differs from it in the last bit for a few per cent of arguments on
machines with AVX-512 and not elsewhere, so a trajectory that took numpy's between two kernels depended on
the machine); the array forms take the same ``atan2`` (:func:`sim.kernels.pointing.atan2`).
The access-window kernel (:mod:`sim.kernels.access`) and the Sun kernel (:mod:`sim.kernels.ephemeris`)
replaced array code outright rather than mirroring it: their ``arctan`` is libm's, not numpy's SIMD loop,
and formation members share one set of crossing seeds, so window edges moved by up to ~1e-10 s against
the array form they replaced (its tests pin them against a brute-force scan instead).
The pointing, rotation, slew-timing and wheel-energy cores (:mod:`sim.kernels.pointing`,
:mod:`sim.kernels.slew`) are the one implementation of their formulas: the array functions of
:mod:`sim.attitude` and :mod:`sim.wheel_power` call them elementwise (``numba.vectorize``) or in loops
over flat columns. :mod:`sim.kernels.steering` integrates BSK-RL's closed attitude loop through a slew
whose wheels saturate (the task-start kernel calls it for those slews only). :mod:`sim.kernels.observe`
writes the observations and action masks straight from the state, the interfaces encoder's expressions
of the telemetry in their order (the encoder stays the one definition; a test holds the two bit for
bit). The compiled code is cached
next to each module (``__pycache__``): the first import in a fresh checkout compiles it once.
"""
