"""A fan's air: the mean-speed field of a round turbulent free jet, and the lab's fan as a wind.

The paper's wind is "induced", at most 4.5 m/s (Section IV.D): a fan in a room. A fan's air
is a jet, strong on its axis and weak beside it, so the drone flies in and out of it along
the trajectory. The jet here is the textbook round free jet (S. B. Pope, *Turbulent Flows*,
ch. 5, after Hussein, Capp and George, J. Fluid Mech. 258, 1994), with ``x`` the distance
along the axis from the fan's exit plane and ``r`` the distance from the axis:

- beyond a potential core of ``B D`` (``B = 5.8``, about six exit diameters ``D``) the
  centreline speed decays as ``U_c = U_0 B D / x`` and the half-width grows as
  ``r_1/2 = S x`` (``S = 0.094``); inside the core ``U_c = U_0`` and the half-width is that
  of the core's end, ``S B D`` (0.55 D: both formulas are continuous there). Written with
  ``xi = max(x, B D)``: ``U_c = U_0 B D / xi``, ``r_1/2 = S xi`` (virtual origin at the exit);
- the radial profile is Gaussian, ``U / U_c = exp(-ln 2 (r / r_1/2)^2)``;
- behind the exit plane (``x <= 0``) there is no jet.

The jet's turbulence rides on its mean: the wind of a flight is the jet's exit velocity plus
Dryden turbulence of intensity ``I`` relative to it (``fpid_jax.wind``), scaled at every tick
by the profile at the vehicle, ``U(p) / U_0``, so the fluctuations are in proportion to the
local mean speed (axial ``I``, lateral and vertical ``LATERAL_INTENSITY_RATIO x I``; the
centreline figures of the self-similar jet are about 0.25 and 0.2 of ``U_c``). The
turbulence's time scale is that of the jet's largest eddies where the path meets the jet's
peak, the local half-width over the local centreline speed.

Buffeting: the drag force is a low-pass of the air's velocity, so the jet's fast eddies barely
move the vehicle's centre of mass; their loads on the rotors and the airframe still shake it
at high frequency. What the controller sees of that shaking is modelled as a jitter of the
position the motion capture measures, white at its samples, of std ``buffet`` times the
local turbulence std (``FanJet.jitter`` times the profile), added in quadrature to the motion
capture's own noise. It leaves the true position (the RMSE) alone and reaches the command
through the differenced velocity. A model of the effect, fitted, not a measured spectrum.

Axial fans swirl and their near field is less tidy than a nozzle's; the jet is a model of
one, fitted (``python -m lab calibrate-wind``), not a measurement.

Everything is written for one flight (a position ``(3,)``); the profile is elementwise over
trailing flight axes, as the simulator calls it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .trajectory import PAPER_WAYPOINTS
from .wind import WindParams, no_wind

__all__ = [
    "CORE_B",
    "FAN_DIAMETER_M",
    "FAN_HEIGHT_M",
    "LATERAL_INTENSITY_RATIO",
    "SPREAD_S",
    "FanJet",
    "fan_wind",
    "jet_factor",
    "lab_path",
]

CORE_B = 5.8  # centreline decay constant of a round jet [Pope ch. 5, Hussein et al. 1994]
SPREAD_S = 0.094  # spreading rate of the half-width, same source
LATERAL_INTENSITY_RATIO = 0.8  # v' / u' on a round jet's axis (about 0.2 / 0.25), same source
FAN_DIAMETER_M = 0.45  # m, an 18-inch floor fan: the paper gives no size (an assumption)
FAN_HEIGHT_M = 1.0  # m, the fan's axis at the middle of the paper's flight heights (0.8-1.2)
_LN2 = math.log(2.0)
_PATH_SAMPLES = 64  # points per leg of the lab's path where the peak is looked for


class FanJet(NamedTuple):
    """Where a fan's jet is (dynamic leaves; batch or differentiate any).

    Attributes:
      exit: (3,) m, centre of the fan's exit plane, world frame.
      axis: (3,) unit vector, the direction the fan blows.
      diameter: () m, the fan's exit diameter ``D`` (sets the potential core, ``B D``).
      jitter: () m, the std of the airframe's buffeting as the motion capture sees it where
        the jet's mean speed is its exit speed (it scales with the profile); 0: none.
    """

    exit: jax.Array  # (3,) m
    axis: jax.Array  # (3,) unit vector
    diameter: jax.Array  # () m
    jitter: jax.Array  # () m, buffeting std at the exit speed


def jet_factor(jet: FanJet, pos) -> jax.Array:
    """The jet's mean speed at ``pos`` relative to its exit speed, ``U(p) / U_0`` in [0, 1].

    Args:
      jet: the fan; leaves (3, *batch) and (*batch) (or unbatched).
      pos: (3, *batch) m, positions (components on the leading axis).

    Returns:
      (*batch) dimensionless; 0 behind the exit plane.
    """
    d = [pos[i] - jet.exit[i] for i in range(3)]
    x = d[0] * jet.axis[0] + d[1] * jet.axis[1] + d[2] * jet.axis[2]
    r2 = jnp.maximum(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - x * x, 0.0)
    core = CORE_B * jet.diameter
    xi = jnp.maximum(x, core)
    half = SPREAD_S * xi
    return jnp.where(x > 0.0, core / xi * jnp.exp(-_LN2 * r2 / (half * half)), 0.0)


def lab_path(dtype=jnp.float32) -> jax.Array:
    """(3, n) m, points along the paper's legs between its waypoints, where the drone flies."""
    w = np.asarray(PAPER_WAYPOINTS)
    s = np.linspace(0.0, 1.0, _PATH_SAMPLES, endpoint=False)
    legs = [a + s[:, None] * (b - a) for a, b in zip(w[:-1], w[1:], strict=True)]
    return jnp.asarray(np.concatenate(legs + [w[-1:]]).T, dtype)


def fan_wind(
    peak_mps,
    distance_m,
    azimuth_deg,
    intensity,
    buffet_mm_per_mps=0.0,
    diameter_m=FAN_DIAMETER_M,
    height_m=FAN_HEIGHT_M,
    dtype=jnp.float32,
) -> WindParams:
    """The lab's fan as the wind of a flight, placed and sized by four numbers.

    The fan stands ``distance_m`` from the centre of the paper's square of waypoints, in the
    horizontal direction ``azimuth_deg`` (0 along +x, 90 along +y), its axis horizontal at
    ``height_m`` and pointing at the centre; its exit speed is the one that makes the jet's
    highest mean speed along the paper's legs (:func:`lab_path`) ``peak_mps``. Arguments may
    be arrays of one batch shape (candidates of a fit); the fan is fixed in the lab, so any
    trajectory flown in this wind meets the same jet.

    Args:
      peak_mps: the jet's highest mean speed where the paper's drone flies, m/s.
      distance_m: horizontal distance from the square's centre to the fan's exit, m.
      azimuth_deg: direction from the centre to the fan, degrees.
      intensity: axial turbulence intensity, fluctuation std over the local mean speed.
      buffet_mm_per_mps: the airframe's buffeting jitter, mm of std per m/s of local axial
        turbulence std (see the module docstring).
      diameter_m: the fan's exit diameter, m.
      height_m: the height of the fan's axis, m.
      dtype: float dtype of the leaves.

    Returns:
      :class:`fpid_jax.wind.WindParams` with ``jet`` set: the exit velocity as ``mean``, the
      exit-referred turbulence, no gusts.
    """
    f = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    peak, dist, intensity, diam = f(peak_mps), f(distance_m), f(intensity), f(diameter_m)
    az = jnp.radians(f(azimuth_deg))
    c, s = jnp.cos(az), jnp.sin(az)
    zero = jnp.zeros_like(c)
    axis = jnp.stack([-c, -s, zero], axis=-1)
    exit_ = jnp.stack([dist * c, dist * s, jnp.broadcast_to(f(height_m), c.shape)], axis=-1)
    zero_jitter = jnp.zeros(c.shape, dtype)
    jet = FanJet(*jnp.broadcast_arrays(exit_, axis), jnp.broadcast_to(diam, c.shape), zero_jitter)
    path = lab_path(dtype)  # (3, n)
    per_point = jax.vmap(jet_factor, in_axes=(None, -1), out_axes=-1)
    batch = c.shape
    flat = jax.tree.map(lambda a: a.reshape((-1,) + a.shape[len(batch) :]), jet)
    factors = jax.vmap(lambda j: per_point(j, path))(flat)  # (P, n)
    best = jnp.argmax(factors, axis=-1)
    g_peak = jnp.take_along_axis(factors, best[:, None], -1)[:, 0].reshape(batch)
    u0 = peak / g_peak
    jitter = 1e-3 * f(buffet_mm_per_mps) * intensity * u0
    # The turbulence's time scale: half-width over centreline speed where the peak is.
    p_peak = path[:, best].reshape((3,) + batch)
    x_peak = sum((p_peak[i] - exit_[..., i]) * axis[..., i] for i in range(3))
    xi = jnp.maximum(x_peak, CORE_B * diam)
    u0_safe = jnp.where(u0 > 0.0, u0, 1.0)  # a calm fan keeps finite leaves
    t_eddy = SPREAD_S * xi / (u0_safe * CORE_B * diam / xi)
    # The Dryden filter is advected at |mean| = U_0: this length gives it the eddies' time.
    length = jnp.broadcast_to((t_eddy * u0_safe)[..., None], batch + (3,))
    ratios = jnp.asarray([1.0, LATERAL_INTENSITY_RATIO, LATERAL_INTENSITY_RATIO], dtype)
    sigma = (intensity * u0)[..., None] * jnp.broadcast_to(ratios, batch + (3,))
    calm = no_wind(dtype)
    return WindParams(
        u0[..., None] * axis,
        sigma,
        length,
        jnp.broadcast_to(calm.gust_peak, batch),
        jnp.broadcast_to(calm.gust_rate, batch),
        jnp.broadcast_to(calm.gust_duration, batch),
        axis,
        jet._replace(jitter=jnp.broadcast_to(jitter, batch)),
    )
