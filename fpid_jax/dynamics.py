"""Quadcopter rigid-body dynamics, paper eq. (2), with linear drag on the air velocity.

World frame W with z up, Euler angles (roll phi, pitch theta, yaw psi), body rates
(p, q, r); inputs are the total thrust T along z_B and the body torques (tau_phi, tau_theta,
tau_psi), paper eq. (1). Eq. (2) is implemented term by term; the only addition is the
linear aerodynamic drag ``-drag * (v - wind)`` on the translational accelerations (the paper
has none; it is how the wind pushes the vehicle, and its coefficients are identified for the
Bebop 2, see ``fpid_jax.vehicle``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .fastmath import sincos
from .vehicle import Vehicle

__all__ = ["RigidBodyState", "euler_trig", "hover_state", "rigid_body_derivative"]


class RigidBodyState(NamedTuple):
    """State of eq. (2) for one vehicle (its time derivative has the same structure).

    Attributes:
      pos: (3,) m, position (x, y, z) of the centre of mass in W.
      vel: (3,) m/s, velocity in W.
      euler: (3,) rad, (phi, theta, psi).
      rate: (3,) rad/s, body angular velocity (p, q, r).
    """

    pos: jnp.ndarray
    vel: jnp.ndarray
    euler: jnp.ndarray
    rate: jnp.ndarray


def hover_state(pos, dtype=None) -> RigidBodyState:
    """At rest at ``pos`` (3,) m, level, zero yaw."""
    pos = jnp.asarray(pos, dtype)
    z = jnp.zeros_like(pos)
    return RigidBodyState(pos, z, z, z)


def euler_trig(euler):
    """``(sin phi, cos phi, sin theta, cos theta, sin psi, cos psi)`` of ``euler`` (3, ...)."""
    return (*sincos(euler[0]), *sincos(euler[1]), *sincos(euler[2]))


def rigid_body_derivative(
    state: RigidBodyState, thrust, torque, wind, vehicle: Vehicle, trig=None
) -> RigidBodyState:
    """Time derivative of the rigid-body state, paper eq. (2) plus linear drag.

    Args:
      state: current state.
      thrust: () N, total thrust T along z_B.
      torque: (3,) N m, (tau_phi, tau_theta, tau_psi) about the body axes.
      wind: (3,) m/s, air velocity in W at the vehicle.
      vehicle: physical parameters.
      trig: optional ``(sin phi, cos phi, sin theta, cos theta, sin psi, cos psi)`` of
        ``state.euler``, for a caller that already has them (computed here if None).

    Returns:
      ``RigidBodyState`` of derivatives (m/s, m/s^2, rad/s, rad/s^2).
    """
    p, q, r = state.rate[0], state.rate[1], state.rate[2]
    if trig is None:
        trig = euler_trig(state.euler)
    sphi, cphi, sth, cth, spsi, cpsi = trig
    tth = sth / cth
    m = vehicle.mass
    ix, iy, iz = vehicle.inertia[0], vehicle.inertia[1], vehicle.inertia[2]
    drag = -vehicle.drag * (state.vel - wind)
    acc = (
        jnp.stack(
            [
                (cphi * cpsi * sth + sphi * spsi) * thrust / m,
                (cphi * spsi * sth - cpsi * sphi) * thrust / m,
                cphi * cth * thrust / m - vehicle.gravity,
            ]
        )
        + drag
    )
    euler_dot = jnp.stack(
        [
            p + sphi * tth * q + cphi * tth * r,
            cphi * q - sphi * r,
            (sphi * q + cphi * r) / cth,
        ]
    )
    rate_dot = jnp.stack(
        [
            (iy - iz) / ix * q * r + torque[0] / ix,
            (iz - ix) / iy * p * r + torque[1] / iy,
            (ix - iy) / iz * p * q + torque[2] / iz,
        ]
    )
    return RigidBodyState(state.vel, acc, euler_dot, rate_dot)
