"""Any fuzzy PID as three control curves on a grid, and a controller that flies such tables.

Every fuzzy PID kind (``fpid_jax.control``: those with ``curve``) is, per axis, five numbers
(``k_p, k_i, k_d, k_e, k_de``) and three odd, increasing maps of [-1, 1] onto itself (the
proportional, integral and derivative curves, the kind's ``curve``). :func:`control_curves`
samples the curves on a fixed grid; ``CurveGains`` flies them back by linear interpolation,
so a controller can be carried to any autopilot that can read a table
(``sims.controller_files`` writes and reads them).

Accuracy. Linear interpolation is off a C^2 curve by at most ``h^2 / 8 max |phi''|`` on a
cell of width ``h``, and by at most ``h / 4`` times the slope's jump on a cell holding a kink
(the inner apexes of an N-set term); ``tests/test_curves.py`` checks this bound and that a
table flies the flights of its controller. The default grid (:func:`curve_grid`) has
``DEFAULT_POINTS = 401`` points, finest at 0, where the paper's aggressive curves bend most
and where a coarse cell would lower the loop's gain at small errors (an even 401-point grid
changed a calm flight's RMSE by 6 %).

``fpid_jax.control.CurveGains`` keeps the tables as static data (part of the compiled
program, one program per table set) and the gains as per-axis leaves, which may be batched like any
controller's gains.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .control import CURVE_GAINS, CURVE_TERMS, CurveGains, check_axis_gains, has_curves

__all__ = [
    "AXES",
    "DEFAULT_POINTS",
    "GAINS",
    "TERMS",
    "control_curves",
    "curve_grid",
    "curves_controller",
]

DEFAULT_POINTS = 401
AXES = ("x", "y", "z")
TERMS, GAINS = CURVE_TERMS, CURVE_GAINS


def curve_grid(points: int = DEFAULT_POINTS) -> np.ndarray:
    """``points`` values on [-1, 1] (float64), ``sigma = u |u|`` for ``u`` evenly spaced:
    cells of ``2 / (points - 1)^2`` at 0 growing to about ``4 / (points - 1)`` at +-1. Fine
    cells at 0 keep the curve's slope there (the loop's gain at small errors, where the
    paper's aggressive curves bend most); odd ``points`` puts 0 on the grid."""
    if not (isinstance(points, int) and points >= 3 and points % 2 == 1):
        raise ValueError(f"points={points!r} must be an odd integer >= 3 (0 on the grid)")
    u = np.linspace(-1.0, 1.0, points)
    return np.round(u * np.abs(u), 12)  # short decimals in the files; still exact at 0, +-1


def _per_axis(x):
    return np.broadcast_to(np.asarray(x, np.float64), (3,))


def control_curves(controller, points: int = DEFAULT_POINTS) -> dict:
    """The controller's gains and curves per axis, as plain float64 NumPy.

    Args:
      controller: one (unbatched) controller of a fuzzy PID kind (``FPIDGains``,
        ``AxisFPIDGains``, ``FOUGains``, ``T1Gains``, ``CurveGains``, ...).
      points: grid size (odd, >= 3).

    Returns:
      ``{"sigma": (points,), "x"/"y"/"z": {"k_p", "k_i", "k_d", "k_e", "k_de": float,
      "phi_p", "phi_i", "phi_d": (points,)}}``.
    """
    if not has_curves(controller):
        raise TypeError(
            f"controller={type(controller).__name__} has no control curves (it is not a fuzzy PID)"
        )
    sigma = curve_grid(points)
    s = jnp.broadcast_to(
        jnp.asarray(sigma, jnp.float64 if jax.config.jax_enable_x64 else jnp.float32), (3, points)
    )
    g = check_axis_gains(controller)
    gains = {k: _per_axis(getattr(g, k)) for k in GAINS}
    if any(np.shape(v) != (3,) for v in gains.values()):
        raise ValueError("control_curves takes one controller; index a batch first")
    # Per-axis leaves (3,) meet the grid's (3, points) with the axis first, as in the loop.
    if g.axis_rank:
        g = jax.tree.map(lambda x: jnp.asarray(x)[:, None], g)
    curves = {t: np.broadcast_to(np.asarray(g.curve(t, s), np.float64), (3, points)) for t in TERMS}
    out = {"sigma": sigma}
    for a, axis in enumerate(AXES):
        out[axis] = {k: float(gains[k][a]) for k in GAINS}
        out[axis] |= {f"phi_{t}": np.array(curves[t][a]) for t in TERMS}
    return out


def curves_controller(curves: dict) -> CurveGains:
    """The :class:`CurveGains` of a :func:`control_curves` result (or of a curves file read
    by ``sims.controller_files.load_curves``)."""
    sigma = tuple(float(v) for v in np.asarray(curves["sigma"], np.float64))
    tables = tuple(
        tuple(tuple(float(v) for v in np.asarray(curves[axis][f"phi_{t}"])) for t in TERMS)
        for axis in AXES
    )
    gains = {k: jnp.asarray([curves[axis][k] for axis in AXES]) for k in GAINS}
    return CurveGains(**gains, sigma=sigma, tables=tables)
