"""The plant below the position controller (Fig. 2): the Bebop 2's autopilot, its rotors and
the rigid body of eq. (2), integrated over one controller tick under the held command.

Written for one flight; every formula is elementwise over trailing flight axes, so the same
code flies a batch whose leaves carry the flights last (``fpid_jax.rollout``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .autopilot import commanded_rotor_thrusts, unmix
from .dynamics import RigidBodyState, euler_trig, rigid_body_derivative
from .integrators import INTEGRATORS
from .layout import per_flight

__all__ = ["N_TRIG", "FlightState", "advance", "plant_derivative", "plant_init"]


class FlightState(NamedTuple):
    """The true plant state of one flight.

    Attributes:
      body: rigid-body state of eq. (2).
      rotor: (4,) N, actual rotor thrusts (after the motor lag).
      vz_int: () m/s^2, the autopilot's vertical-speed integrator.
    """

    body: RigidBodyState
    rotor: jnp.ndarray
    vz_int: jnp.ndarray


def plant_init(pos, vel, vehicle, dtype) -> FlightState:
    """At ``pos`` with velocity ``vel``, level, rotors at hover thrust, integrator empty.
    ``pos`` and ``vel`` are (3,) (or (3, B) with the vehicle's leaves (B,))."""
    zeros = jnp.zeros(jnp.shape(pos), dtype)
    body = RigidBodyState(jnp.asarray(pos, dtype), jnp.asarray(vel, dtype), zeros, zeros)
    rotor = jnp.broadcast_to(
        vehicle.mass * vehicle.gravity / 4.0, (4,) + jnp.shape(pos)[1:]
    ).astype(dtype)
    return FlightState(body, rotor, jnp.zeros(jnp.shape(pos)[1:], dtype))


def plant_derivative(x: FlightState, command, wind, vehicle, autopilot, trig=None) -> FlightState:
    """Time derivative of the plant (rigid body + autopilot + rotors) under a held command.

    ``trig``: None, or the sines and cosines of the Euler angles (``euler_trig``), shared by
    eq. (2) and the autopilot, when the caller has computed them already."""
    if trig is None:
        trig = euler_trig(x.body.euler)
    rotor_cmd, d_int = commanded_rotor_thrusts(command, x.body, x.vz_int, autopilot, vehicle, trig)
    thrust, torque = unmix(x.rotor, vehicle)
    body_dot = rigid_body_derivative(x.body, thrust, torque, wind, vehicle, trig)
    return FlightState(
        body_dot, (rotor_cmd - x.rotor) / per_flight(vehicle.motor_tau, x.rotor), d_int
    )


# The trig scratch (a speed trick, ``python -m lab hlo`` counts its effect): each stage
# writes the Euler angles' sines and cosines, shared by eq. (2) and the autopilot, into a
# buffer carried through the RK4 stages, with one spare row so the write stays a
# dynamic-update-slice of part of it. XLA's CPU compiler never splits such an in-place fusion
# over its thread pool, whose threads the devices of one process share (a split hands half a
# kernel to the thread busy with the other device), and the values are computed once per
# stage instead of copied into every fusion that reads them.
N_TRIG = 6  # sin and cos of roll, pitch and yaw


def _stored_trig(scratch, euler):
    scratch = jax.lax.dynamic_update_slice(
        scratch, jnp.stack(euler_trig(euler)).astype(scratch.dtype), (0, 0)
    )
    return scratch, tuple(scratch[i] for i in range(N_TRIG))


def advance(sc, x: FlightState, command, wind, scratch=None):
    """The plant at the end of the tick: ``sc.substeps`` steps of ``sc.integrator`` under
    the held ``command`` (3,) and ``wind`` (3,) m/s.

    ``scratch``: None, or an (N_TRIG + 1, B) buffer for the stages' sines and cosines (see
    the note above); returns ``(state, scratch)`` then, else the state alone.
    """
    step = INTEGRATORS[sc.integrator]
    h = sc.dt / sc.substeps
    if scratch is None:

        def f(y):
            return plant_derivative(y, command, wind, sc.vehicle, sc.autopilot)

        for _ in range(sc.substeps):
            x = step(f, x, h)
        return x

    def f_scratch(y, buf):
        buf, trig = _stored_trig(buf, y.body.euler)
        return plant_derivative(y, command, wind, sc.vehicle, sc.autopilot, trig), buf

    for _ in range(sc.substeps):
        x, scratch = step(f_scratch, x, h, scratch)
    return x, scratch
