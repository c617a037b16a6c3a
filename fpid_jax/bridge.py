"""The authors' ROS bridge between the position controller and the Bebop driver (``safeBebop``
of andriyukr/FLC, 2017, and andriyukr/controllers, 2019), and the driver's truncation.

The paper's Fig. 2 draws the position controller's output as the drone's set-points. The
authors' published code puts a node between the two; what it does, per axis, at the 100 Hz
controller rate (facts read from that code):

1. bound the controller's output ``u`` to ``+-max_v`` (``MAX_V = 0.3`` in the 2019 header; the
   2017 header is not published, the same value is assumed);
2. divide x and y by the tilt reference in radians (``MAX_TILT = 20`` deg), z unchanged:
   the desired "velocity" ``v_d``;
3. a PI per axis on ``e = v_d - f v`` with gains ``kp = (0.2, 0.2, 0.6)``, ``ki = (0.5, 0.5,
   0)``, the integral of ``e`` bounded to ``+-max_i`` (``MAX_I = 0.01``); ``f = 0`` in 2017 (a
   line marked for a demo overrides the velocity feedback), ``f = 1`` in 2019, ``v`` the
   bridge's own single-sample differenced motion-capture velocity (not its averaged one);
4. clip to [-1, 1]: ``cmd_vel``, the fractions of the drone's maximum tilt and vertical speed;
5. the driver truncates each axis to whole percent (``quantum = 0.01``; ``0`` turns it off).
   The truncation has zero derivative almost everywhere, so gradients pass through it as the
   identity (a straight-through estimate); the values are truncated.

Not modelled, each for a stated reason: the bridge's 3 m geofence (the paper's flights stay
inside it), the zero command when the controller's output is exactly zero and the driver's
hover flag below 0.001 (both are the zero command the truncation already gives; what the
firmware does in hover mode is not published), the SDK resending the latest command at 40 Hz
(the command is held over each 10 ms tick; a 40 Hz resend only repeats it), and the yaw
channel (held at 0).

The velocity the controller sees (a moving average of the last 10 differenced samples,
doubled by the 2017 odometry topic) belongs to the sensing chain: ``fpid_jax.sensing``
(``Sensing.vel_gain``, ``Scenario.velocity_estimate``). :func:`with_chain` sets all of it
for a named variant of :data:`CHAINS`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .layout import per_flight
from .surrogates import soft_clip

__all__ = [
    "CHAINS",
    "Bridge",
    "bridge_init",
    "bridge_step",
    "chain_settings",
    "safebebop",
    "with_chain",
]

MAX_V = 0.3  # bound on the controller's output (safeBebop.h, 2019)
TILT_REF_DEG = 20.0  # MAX_TILT of safeBebop.h: x/y are divided by it in radians
BRIDGE_KP = (0.2, 0.2, 0.6)  # safeBebop.cpp k_p (x, y, z)
BRIDGE_KI = (0.5, 0.5, 0.0)  # safeBebop.cpp k_i (x, y, z)
MAX_I = 0.01  # bound on the bridge's integral (safeBebop.h MAX_I)
QUANTUM = 0.01  # the driver truncates commands to whole percent

# The named control chains between the controller and the drone: (the bridge's velocity
# feedback, or None without a bridge; velocity gain of the odometry the controller reads;
# velocity estimate; the signal eq. (11) sums). With a bridge, the total variation is taken
# of the position controller's output, which the paper's Fig. 2 draws as the set-points
# (roll*, pitch*, vz*); the command after the bridge is a scaled and bounded copy of it.
# Inferred, and measured: fitted on Tables I-II, the controller's output gives a calibration
# objective 0.24 against 0.38 for the bridge's command (safebebop-2017-feedback, one fit of
# 128 + 64 candidates). The 2017 code also
# normalises the errors by 3 m instead of the paper's 2 m; that is the controller's k_e and
# k_de, which the paper states, so the chain leaves it to the controller.
CHAINS = {
    # The paper's Fig. 2: the controller's output, clipped, is the set-point; the velocity is
    # a low-pass of the differenced motion capture (this project's model before the chain).
    "direct": (None, 1.0, "lowpass", "command"),
    # andriyukr/FLC (2017) as published: the odometry topic the controllers read doubles the
    # velocity, the bridge's PI sees the desired value alone.
    "safebebop-2017": (0.0, 2.0, "moving_average", "controller"),
    # The same 2017 code without the line marked "FOR DEMO", which overrides the velocity
    # feedback line above it: doubled velocity and the bridge's velocity feedback. Inferred:
    # a demo override suggests the line was added after the experiments; no published
    # version has this combination.
    "safebebop-2017-feedback": (1.0, 2.0, "moving_average", "controller"),
    # andriyukr/controllers (2019): no doubling, velocity feedback in the bridge.
    "safebebop-2019": (1.0, 1.0, "moving_average", "controller"),
}


class Bridge(NamedTuple):
    """Parameters of the bridge stage (dynamic leaves; the per-axis ones (3,)).

    Attributes:
      max_v: () bound on the controller's output.
      tilt_ref: () rad, the x/y parts are divided by it.
      kp: (3,) proportional gains of the bridge's PI.
      ki: (3,) integral gains of the bridge's PI.
      max_i: () bound on the PI's integral.
      vel_feedback: () weight of the measured velocity in the PI's error (0 in 2017, 1 in 2019).
      quantum: () the driver's command resolution (0: no truncation).
    """

    max_v: jnp.ndarray
    tilt_ref: jnp.ndarray
    kp: jnp.ndarray
    ki: jnp.ndarray
    max_i: jnp.ndarray
    vel_feedback: jnp.ndarray
    quantum: jnp.ndarray


def safebebop(vel_feedback: float = 1.0, dtype=jnp.float32) -> Bridge:
    """The authors' bridge with its published constants and the velocity feedback weight
    ``vel_feedback`` (1 as the 2019 code, 0 as the 2017 code with its demo line)."""
    f = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return Bridge(
        max_v=f(MAX_V),
        tilt_ref=f(math.radians(TILT_REF_DEG)),
        kp=f(BRIDGE_KP),
        ki=f(BRIDGE_KI),
        max_i=f(MAX_I),
        vel_feedback=f(vel_feedback),
        quantum=f(QUANTUM),
    )


def chain_settings(name: str):
    """``(bridge velocity feedback or None, vel_gain, velocity_estimate, tv_signal)`` of a
    named chain."""
    if name not in CHAINS:
        raise ValueError(f"chain {name!r} is not one of {', '.join(CHAINS)}")
    return CHAINS[name]


def bridge_init(u_like):
    """The bridge's integral state, zero, shaped like the command ``u_like`` (3, ...)."""
    return jnp.zeros_like(u_like)


def _truncate(x, quantum):
    # Toward zero to the quantum, as the driver's integer percent; straight-through gradient.
    q = per_flight(jnp.where(quantum > 0, quantum, 1.0), x)
    t = jnp.where(per_flight(quantum > 0, x), jnp.trunc(x / q) * q, x)
    return x + jax.lax.stop_gradient(t - x)


def bridge_step(b: Bridge, integral, u, v_meas, dt, soft_bound: bool = False):
    """One bridge update.

    Args:
      b: the bridge's parameters.
      integral: (3,) the PI's integral from the previous tick.
      u: (3,) the position controller's raw output.
      v_meas: (3,) m/s, the bridge's differenced motion-capture velocity.
      dt: () s, the bridge's period (the controller's).
      soft_bound: the bound's derivative that of ``max_v tanh(u / max_v)`` (its value
        unchanged; ``fpid_jax.surrogates``).

    Returns:
      ``(integral (3,), cmd (3,) in [-1, 1], saturated ())``: the new integral, the command
      sent to the drone and whether a bound or the clip was active on some axis.
    """
    scale = jnp.stack([1.0 / b.tilt_ref, 1.0 / b.tilt_ref, jnp.ones_like(b.tilt_ref)])
    bound = per_flight(b.max_v, u)
    u_b = soft_clip(u, bound) if soft_bound else jnp.clip(u, per_flight(-b.max_v, u), bound)
    err = u_b * scale - per_flight(b.vel_feedback, v_meas) * v_meas
    integral = jnp.clip(integral + err * dt, per_flight(-b.max_i, err), per_flight(b.max_i, err))
    out = b.kp * err + b.ki * integral
    cmd = _truncate(jnp.clip(out, -1.0, 1.0), b.quantum)
    mag_u, mag_o = jnp.abs(u), jnp.abs(out)
    saturated = (
        (mag_u[0] > b.max_v)
        | (mag_u[1] > b.max_v)
        | (mag_u[2] > b.max_v)
        | (mag_o[0] > 1.0)
        | (mag_o[1] > 1.0)
        | (mag_o[2] > 1.0)
    )
    return integral, cmd, saturated


def with_chain(sc, chain: str):
    """``sc`` with the control chain ``chain`` (a name of ``fpid_jax.bridge.CHAINS``): its
    bridge (default parameters of that code version), the velocity gain of the odometry, the
    velocity estimate and the total variation's signal; the rest of the scenario is kept. A
    batched velocity gain or bridge is replaced by the chain's unbatched one."""
    feedback, vel_gain, estimate, tv_signal = chain_settings(chain)
    dtype = sc.reference.p.dtype
    bridge = None if feedback is None else safebebop(feedback, dtype)
    sensing = sc.sensing._replace(vel_gain=jnp.asarray(vel_gain, dtype))
    return sc.replace(
        bridge=bridge, sensing=sensing, velocity_estimate=estimate, tv_signal=tv_signal, chain=chain
    )
