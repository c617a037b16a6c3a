"""Emulated onboard autopilot of the Parrot Bebop 2 (the attitude/velocity block of Fig. 2).

The position controller sends, per the bebop_autonomy driver, a command ``u = (u_x, u_y, u_z)``
in [-1, 1]^3: ``u_x`` is the desired pitch and ``u_y`` the desired roll, each as a fraction of
the configured maximum tilt, ``u_z`` the desired vertical speed as a fraction of the configured
maximum vertical speed; yaw is held at 0. With eq. (2) at psi = 0, a positive pitch
accelerates +x and a positive roll accelerates -y, so

    theta* = u_x * tilt_max,   phi* = -u_y * tilt_max,   v_z* = u_z * vz_max,   psi* = 0.

The Bebop's firmware is closed; this emulation is built so that its closed loops match the
published identifications of the real vehicle:

- Attitude: a PD law on the Euler angles with body-rate damping and gyroscopic
  cancellation, ``tau_phi = I_x (w^2 (phi* - phi) - 2 z w p) - (I_y - I_z) q r`` (same for
  pitch), which makes ``phi* -> phi`` the second-order system ``w^2 / (s^2 + 2 z w s + w^2)``
  for small angles. Defaults ``w = 7.8 rad/s, z = 0.9`` are the Bebop 2 roll/pitch
  identification of [Diep19] (``BebopODE.m``: ``omega_0 = 7.8``, ``eta = 2 z = 1.8``). The
  motor lag (12.5 ms) adds a small extra phase lag; the step test in ``tests`` bounds the
  deviation.
- Yaw: the same structure with ``w = 3 rad/s, z = 1`` (no identification was found; a
  placeholder slower than roll/pitch, as on most small quadcopters).
- Vertical speed: thrust ``T = m (g + (v_z* - v_z) / tau_vz + i_vz) / (cos phi cos theta)``
  (the tilt compensation of the paper's geometric thrust controller) with a small integral
  ``i_vz' = k_i (v_z* - v_z)``; ``tau_vz = 0.3367 s`` is the first-order vertical-speed time
  constant identified by [Zhu19] (``vz_time_constant``).
- Model of the vehicle: the laws use the firmware's own nominal mass and inertia (fields
  ``mass`` and ``inertia``, the Bebop 2's by default), not the simulated vehicle's, so a sweep
  of the vehicle's mass or inertia is a real model mismatch the loops have to absorb (the
  vertical integrator removes a steady thrust offset).
- Mixer and rotors: (T, tau) are mapped to four rotor thrusts of an X layout, each clipped to
  [0, rotor_thrust_max] (the actuator limits), and the actual rotor thrusts follow the
  commands with the motor time constant (state ``rotor``).

Defaults for the configurable limits: ``tilt_max = 15 deg`` and ``vz_max = 1 m/s``, the
settings used with the Bebop 2 by [Diep19] and [Zhu19] (the driver allows 5-30 deg and
0.5-2.5 m/s). Sources are listed in ``fpid_jax.vehicle``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp

from .dynamics import RigidBodyState
from .fastmath import sincos
from .layout import per_flight
from .vehicle import BEBOP2_INERTIA_KGM2, BEBOP2_MASS_KG, Vehicle

__all__ = ["Autopilot", "bebop2_autopilot", "commanded_rotor_thrusts", "mix", "setpoints"]

TILT_MAX_DEG = 15.0  # [Diep19], [Zhu19]; driver range 5-30 deg
VZ_MAX_MPS = 1.0  # [Zhu19]; driver range 0.5-2.5 m/s
ATT_OMEGA = 7.8  # rad/s [Diep19]
ATT_ZETA = 0.9  # [Diep19] (eta = 1.8 = 2 zeta)
YAW_OMEGA = 3.0  # rad/s, placeholder (no identification found)
YAW_ZETA = 1.0
VZ_TAU_S = 0.3367  # s [Zhu19]
VZ_KI = 1.0  # 1/s^2, integral gain of the vertical-speed loop (removes drag/mass offsets)
VZ_INT_LIMIT = 3.0  # m/s^2, anti-windup bound on the integral term


class Autopilot(NamedTuple):
    """Parameters of the emulated Bebop 2 autopilot (all dynamic leaves).

    Attributes:
      tilt_max: () rad, maximum tilt; a roll/pitch command of 1 asks for this angle.
      vz_max: () m/s, maximum vertical speed; a vertical command of 1 asks for this speed.
      att_omega: () rad/s, natural frequency of the closed roll/pitch loop.
      att_zeta: () damping ratio of the closed roll/pitch loop.
      yaw_omega: () rad/s, natural frequency of the closed yaw loop.
      yaw_zeta: () damping ratio of the closed yaw loop.
      vz_tau: () s, time constant of the closed vertical-speed loop.
      vz_ki: () 1/s^2, integral gain of the vertical-speed loop.
      mass: () kg, the vehicle mass the firmware assumes (hover thrust feed-forward).
      inertia: (3,) kg m^2, the inertia the firmware's attitude law assumes.
    """

    tilt_max: jnp.ndarray
    vz_max: jnp.ndarray
    att_omega: jnp.ndarray
    att_zeta: jnp.ndarray
    yaw_omega: jnp.ndarray
    yaw_zeta: jnp.ndarray
    vz_tau: jnp.ndarray
    vz_ki: jnp.ndarray
    mass: jnp.ndarray
    inertia: jnp.ndarray


def bebop2_autopilot(
    dtype=jnp.float32, tilt_max_deg: float = TILT_MAX_DEG, vz_max_mps: float = VZ_MAX_MPS
) -> Autopilot:
    """The default emulated autopilot (values and sources in the module docstring)."""
    f = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return Autopilot(
        tilt_max=f(math.radians(tilt_max_deg)),
        vz_max=f(vz_max_mps),
        att_omega=f(ATT_OMEGA),
        att_zeta=f(ATT_ZETA),
        yaw_omega=f(YAW_OMEGA),
        yaw_zeta=f(YAW_ZETA),
        vz_tau=f(VZ_TAU_S),
        vz_ki=f(VZ_KI),
        mass=f(BEBOP2_MASS_KG),
        inertia=f(BEBOP2_INERTIA_KGM2),
    )


def setpoints(command, ap: Autopilot):
    """Driver mapping of a command in [-1, 1]^3 to (phi*, theta*, v_z*) in rad, rad, m/s."""
    return -command[1] * ap.tilt_max, command[0] * ap.tilt_max, command[2] * ap.vz_max


def mix(thrust, torque, vehicle: Vehicle):
    """Rotor thrusts (4,) N of an X quadcopter giving total thrust and body torques.

    Rotors 1..4 sit at (+ax, +ay), (+ax, -ay), (-ax, -ay), (-ax, +ay); rotors 1 and 3 spin
    one way, 2 and 4 the other. Inverse of :func:`unmix`.
    """
    a = thrust
    b = torque[0] / vehicle.arm_y
    c = torque[1] / vehicle.arm_x
    d = torque[2] / vehicle.yaw_moment
    return 0.25 * jnp.stack([a + b - c + d, a - b - c - d, a - b + c + d, a + b + c - d])


def unmix(rotor, vehicle: Vehicle):
    """Total thrust () N and body torques (3,) N m from rotor thrusts (4,) N."""
    f1, f2, f3, f4 = rotor[0], rotor[1], rotor[2], rotor[3]
    thrust = f1 + f2 + f3 + f4
    torque = jnp.stack(
        [
            vehicle.arm_y * (f1 - f2 - f3 + f4),
            -vehicle.arm_x * (f1 + f2 - f3 - f4),
            vehicle.yaw_moment * (f1 - f2 + f3 - f4),
        ]
    )
    return thrust, torque


def commanded_rotor_thrusts(
    command, body: RigidBodyState, vz_int, ap: Autopilot, vehicle: Vehicle, trig=None
):
    """The autopilot's rotor thrust commands and the vertical integrator's derivative.

    Args:
      command: (3,) position-controller command in [-1, 1] (see module docstring).
      body: current rigid-body state (the autopilot's own estimate is taken as exact).
      vz_int: () m/s^2, vertical-speed integrator state.
      ap: autopilot parameters.
      vehicle: the true vehicle (rotor geometry and limits for the mixer).
      trig: optional ``fpid_jax.dynamics.euler_trig(body.euler)``, for a caller that already
        has it (only the cosines of roll and pitch are used).

    Returns:
      ``(rotor_cmd (4,) N clipped to [0, rotor_thrust_max], d vz_int / dt)``.
    """
    phi_ref, theta_ref, vz_ref = setpoints(command, ap)
    phi, theta, psi = body.euler[0], body.euler[1], body.euler[2]
    p, q, r = body.rate[0], body.rate[1], body.rate[2]
    ix, iy, iz = ap.inertia[0], ap.inertia[1], ap.inertia[2]
    w2, zw2 = ap.att_omega**2, 2.0 * ap.att_zeta * ap.att_omega
    torque = jnp.stack(
        [
            ix * (w2 * (phi_ref - phi) - zw2 * p) - (iy - iz) * q * r,
            iy * (w2 * (theta_ref - theta) - zw2 * q) - (iz - ix) * p * r,
            iz * (-(ap.yaw_omega**2) * psi - 2.0 * ap.yaw_zeta * ap.yaw_omega * r)
            - (ix - iy) * p * q,
        ]
    )
    vz_err = vz_ref - body.vel[2]
    cphi, cth = (sincos(phi)[1], sincos(theta)[1]) if trig is None else (trig[1], trig[3])
    tilt = jnp.maximum(cphi * cth, 0.5)
    thrust = ap.mass * (vehicle.gravity + vz_err / ap.vz_tau + vz_int) / tilt
    rotor_cmd = mix(thrust, torque, vehicle)
    rotor_cmd = jnp.clip(rotor_cmd, 0.0, per_flight(vehicle.rotor_thrust_max, rotor_cmd))
    # Anti-windup: the integrator stops at its bound.
    d_int = ap.vz_ki * vz_err
    d_int = jnp.where((vz_int >= VZ_INT_LIMIT) & (d_int > 0), 0.0, d_int)
    d_int = jnp.where((vz_int <= -VZ_INT_LIMIT) & (d_int < 0), 0.0, d_int)
    return rotor_cmd, d_int
