"""Pose sensing (motion capture) and the velocity estimate the controller uses.

The motion-capture system samples the true position at its own rate (default 120 Hz, the
paper's OptiTrack Prime 13 array), adds seeded Gaussian noise, and delivers each sample after
an optional latency; the 100 Hz controller uses the latest delivered sample, which is held
between samples. The sample instants generally fall between controller ticks: the true
position there is a cubic Hermite interpolation of the stored tick states (positions and
velocities), exact to O(dt^4). Which sample is the latest at each tick depends only on the
rates and the latency, so the schedule is computed once, in NumPy, as static arrays.

The derivative input of the controller needs the velocity, which motion capture does not
measure: it is estimated by differencing successive samples and smoothing them, in one of two
ways (``Scenario.velocity_estimate``):

- ``'lowpass'``: a first-order low-pass of the differences (cutoff ``vel_cutoff_hz``);
- ``'moving_average'``: the mean of the last 10 differences, as the authors' bridge computes
  it (``fpid_jax.bridge``). A mean of successive differences telescopes to the difference of
  two samples over the window, so it is computed from the measured position ``W``
  (:func:`ma_window_ticks`) controller ticks back (8 ticks: 9 or 10 samples at 120 Hz, 9.6 on
  average, against the bridge's 10; the lag is 40 ms against 42 ms) over the sample times
  between them. This is an approximation of ours: the simulator keeps the samples the
  controller reads, one per tick, not every 120 Hz sample.

``vel_gain`` scales the estimate the controller reads: 2 reproduces the 2017 odometry topic
that adds the velocity to itself.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .layout import per_flight

__all__ = [
    "SENSOR_RATE_HZ",
    "History",
    "SampleSchedule",
    "SensorState",
    "Sensing",
    "default_sensing",
    "hermite",
    "history_init",
    "history_length",
    "history_push",
    "ma_window_ticks",
    "sample_position",
    "sample_schedule",
    "sensor_init",
    "sensor_update",
    "window_spans",
]

SENSOR_RATE_HZ = 120.0  # OptiTrack Prime 13 rate used in the paper (Section IV.B)
POS_NOISE_STD_M = 3e-4  # m; OptiTrack's stated sub-millimetre precision (assumption)
VEL_CUTOFF_HZ = 15.0  # Hz; low-pass of the differenced velocity (assumption, calibratable)
MA_SAMPLES = 10  # the bridge's moving average of differenced samples (safeBebop.cpp)
VELOCITY_ESTIMATES = ("lowpass", "moving_average")


class Sensing(NamedTuple):
    """Dynamic parameters of the sensing chain.

    Attributes:
      pos_noise_std: () m, standard deviation of the position noise per axis and sample.
      vel_cutoff_hz: () Hz, cutoff of the low-pass on the differenced velocity.
      vel_gain: () factor on the velocity estimate the controller reads (1; 2 in the 2017
        code).
    """

    pos_noise_std: jnp.ndarray
    vel_cutoff_hz: jnp.ndarray
    vel_gain: jnp.ndarray


def default_sensing(dtype=jnp.float32, vel_gain: float = 1.0) -> Sensing:
    """Motion capture as in the paper's lab (see the module constants)."""
    return Sensing(
        jnp.asarray(POS_NOISE_STD_M, dtype),
        jnp.asarray(VEL_CUTOFF_HZ, dtype),
        jnp.asarray(vel_gain, dtype),
    )


def ma_window_ticks(dt: float, rate_hz: float) -> int:
    """Controller ticks spanned by the bridge's moving average (at least 1)."""
    return max(1, round(MA_SAMPLES / (rate_hz * dt)))


def window_spans(n_steps: int, dt: float, rate_hz: float, latency_s: float) -> np.ndarray:
    """(n,) s, per tick the time between the sample the controller reads and the one it read
    ``ma_window_ticks`` ticks earlier (the nominal window before the flight's first ticks)."""
    w = ma_window_ticks(dt, rate_hz)
    k = np.arange(n_steps)
    j = np.maximum(np.floor((k * dt - latency_s) * rate_hz + 1e-9), 0)
    span = np.full(n_steps, MA_SAMPLES / rate_hz)
    span[w:] = (j[w:] - j[:-w]) / rate_hz
    return np.where(span > 0, span, MA_SAMPLES / rate_hz)


class SampleSchedule(NamedTuple):
    """Per controller tick k (arrays of length n), which sample the controller sees.

    Attributes:
      back_ticks: (n,) int32, m: the sample lies in tick interval [k - m - 1, k - m].
      frac: (n,) float, position of the sample instant inside that interval, in [0, 1].
      new: (n,) bool, whether a new sample arrived since the previous tick.
      gap: (n,) float s, time between this sample and the previously used one.
    """

    back_ticks: np.ndarray
    frac: np.ndarray
    new: np.ndarray
    gap: np.ndarray


def sample_schedule(n_steps: int, dt: float, rate_hz: float, latency_s: float) -> SampleSchedule:
    """The static sensing schedule for ``n_steps`` controller ticks of ``dt`` seconds."""
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise ValueError(f"sensor_rate_hz={rate_hz!r} must be a finite number > 0")
    if not (latency_s >= 0 and np.isfinite(latency_s)):
        raise ValueError(f"latency_s={latency_s!r} must be a finite number >= 0")
    k = np.arange(n_steps)
    t = k * dt
    j = np.maximum(np.floor((t - latency_s) * rate_hz + 1e-9), 0).astype(np.int64)
    delta = np.maximum(t - j / rate_hz, 0.0)
    back = delta / dt
    m = np.floor(back + 1e-12).astype(np.int64)
    frac = np.clip(1.0 - (back - m), 0.0, 1.0)
    new = np.ones(n_steps, bool)
    new[1:] = j[1:] != j[:-1]
    prev_j = np.concatenate([[j[0] - 1], j[:-1]])
    # The previously *used* sample is the one held at the previous tick.
    gap = np.where(new, (j - prev_j) / rate_hz, 1.0 / rate_hz)
    return SampleSchedule(m.astype(np.int32), frac, new, gap)


def history_length(dt: float, rate_hz: float, latency_s: float) -> int:
    """Number of tick states to keep so every sample instant can be interpolated."""
    return int(np.ceil((latency_s + 1.0 / rate_hz) / dt + 1e-9)) + 2


def hermite(p0, v0, p1, v1, s, h):
    """Cubic Hermite interpolation on [t0, t0 + h] at fraction ``s`` in [0, 1]."""
    s2, s3 = s * s, s * s * s
    return (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * h * v0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * h * v1
    )


class History(NamedTuple):
    """The true states of the last H controller ticks, oldest first: what the motion capture
    interpolates its samples from.

    Attributes:
      pos: (H, 3) m, true positions at ticks k - H + 1 .. k.
      vel: (H, 3) m/s, true velocities at the same ticks.
    """

    pos: jnp.ndarray
    vel: jnp.ndarray


def history_init(pos, vel, length: int) -> History:
    """A history of ``length`` ticks all at ``(pos, vel)`` (the flight's start)."""
    return History(
        jnp.broadcast_to(pos, (length,) + jnp.shape(pos)),
        jnp.broadcast_to(vel, (length,) + jnp.shape(vel)),
    )


def history_push(h: History, pos, vel) -> History:
    """The history one tick later: the oldest state dropped, ``(pos, vel)`` appended."""
    return History(jnp.concatenate([h.pos[1:], pos[None]]), jnp.concatenate([h.vel[1:], vel[None]]))


def sample_position(h: History, back, frac, dt, static: bool):
    """True position at the sample instant: the Hermite interpolation on the tick interval
    ``back`` intervals before the newest, at fraction ``frac`` of it.

    ``static``: every sample of the flight lies in the newest interval (no latency), so the
    two states are static slices; a per-tick index into the history would be a gather in
    the flight loop.
    """
    if static:
        a, b = -2, -1
    else:
        n = h.pos.shape[0]
        a, b = n - 2 - back, n - 1 - back
    return hermite(h.pos[a], h.vel[a], h.pos[b], h.vel[b], frac, dt)


class SensorState(NamedTuple):
    """What the controller knows of the position.

    Attributes:
      pos: (3,) m, the latest delivered (noisy) position sample.
      vel: (3,) m/s, the velocity estimate (before ``vel_gain``).
      raw: (3,) m/s, the last single-sample difference (what the 2019 bridge feeds back), or
        None when nothing reads it.
      past: (W, 3) m, the positions read at the last W ticks, oldest first (the moving
        average's window), or None with the low-pass estimate.
    """

    pos: jnp.ndarray
    vel: jnp.ndarray
    raw: jnp.ndarray | None = None
    past: jnp.ndarray | None = None


def sensor_init(pos, vel, window: int = 0, keep_raw: bool = False) -> SensorState:
    """The sensor at the flight's start: at ``pos`` moving at ``vel``; a moving-average
    window of ``window`` ticks (0: the low-pass) filled with ``pos``."""
    past = jnp.broadcast_to(pos, (window,) + jnp.shape(pos)) if window else None
    return SensorState(pos, vel, vel if keep_raw else None, past)


def sensor_update(
    sensing: Sensing,
    state: SensorState,
    true_pos_at_sample,
    noise,
    new,
    gap,
    span=None,
    jitter=None,
):
    """Take in the sample of this tick (if a new one arrived) and update the estimate.

    Args:
      sensing: noise and filter parameters.
      state: previous sensor state.
      true_pos_at_sample: (3,) m, true position at the sample instant.
      noise: (3,) standard normals for this sample.
      new: () bool, whether a new sample arrived.
      gap: () s, time since the previously used sample.
      span: () s, the moving average's window (:func:`window_spans`); used when the state
        has a window.
      jitter: None, or () m, the std of the airframe's buffeting at the sample
        (``fpid_jax.fan``), added in quadrature to the motion capture's noise.
    """
    std = sensing.pos_noise_std
    if jitter is not None:  # the inner where keeps sqrt's derivative finite at 0 jitter
        j2 = jitter * jitter
        std = jnp.where(j2 > 0.0, jnp.sqrt(jnp.where(j2 > 0.0, std * std + j2, 1.0)), std)
    meas = true_pos_at_sample + per_flight(std, noise) * noise
    v_fd = (meas - state.pos) / gap
    pos = jnp.where(new, meas, state.pos)
    raw = None if state.raw is None else jnp.where(new, v_fd, state.raw)
    if state.past is None:
        beta = 1.0 - jnp.exp(-2.0 * jnp.pi * sensing.vel_cutoff_hz * gap)
        vel = jnp.where(new, state.vel + per_flight(beta, v_fd) * (v_fd - state.vel), state.vel)
        return SensorState(pos, vel, raw)
    vel = (pos - state.past[0]) / span
    past = jnp.concatenate([state.past[1:], pos[None]])
    return SensorState(pos, vel, raw, past)
