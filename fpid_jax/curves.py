"""Any fuzzy PID as three control curves on a grid, and a controller that flies such tables.

Every controller of the SI-IT2-FPID structure (``FPIDGains``, ``AxisFPIDGains``,
``FOUGains``, ``T1Gains``) is, per axis, five numbers (``k_p, k_i, k_d, k_e, k_de``) and three
odd, increasing maps of [-1, 1] onto itself (the proportional, integral and derivative
curves). :func:`control_curves` samples the curves on a fixed grid; ``CurveGains`` flies
them back by linear interpolation, so a controller can be carried to any autopilot that can
read a table (``fpid_jax.controller_io`` writes and reads them).

Accuracy. Linear interpolation is off a C^2 curve by at most ``h^2 / 8 max |phi''|`` on a
cell of width ``h``, and by at most ``h / 4`` times the slope's jump on a cell holding a kink
(the inner apexes of an N-set term); ``tests/test_curves.py`` checks this bound and that a
table flies the flights of its controller. The default grid (:func:`curve_grid`) has
``DEFAULT_POINTS = 401`` points, finest at 0, where the paper's aggressive curves bend most
and where a coarse cell would lower the loop's gain at small errors (an even 401-point grid
changed a calm flight's RMSE by 6 %).

``fpid_jax.controllers.CurveGains`` keeps the tables as static data (part of the compiled
program, one program per table set) and the gains as per-axis leaves, which may be batched like any
controller's gains.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .controllers import (
    CURVE_GAINS,
    CURVE_TERMS,
    AxisFPIDGains,
    CurveGains,
    FOUGains,
    FPIDGains,
    T1Gains,
    check_axis_gains,
)
from .fuzzy.fou import term_output
from .fuzzy.mapping import phi

__all__ = ["AXES", "DEFAULT_POINTS", "SCHEMA", "control_curves", "curve_grid",
           "curves_controller", "curves_document"]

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
      controller: one (unbatched) ``FPIDGains``, ``AxisFPIDGains``, ``FOUGains`` or
        ``T1Gains``.
      points: grid size (odd, >= 3).

    Returns:
      ``{"sigma": (points,), "x"/"y"/"z": {"k_p", "k_i", "k_d", "k_e", "k_de": float,
      "phi_p", "phi_i", "phi_d": (points,)}}``.
    """
    sigma = curve_grid(points)
    s = jnp.asarray(sigma, jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
    if isinstance(controller, AxisFPIDGains):
        g = check_axis_gains(controller)
        curves = {t: np.stack([np.asarray(phi(s, getattr(g, f"alpha_{t}")[a]), np.float64)
                               for a in range(3)]) for t in TERMS}
    elif isinstance(controller, FPIDGains):
        g = controller
        curves = {t: np.broadcast_to(np.asarray(phi(s, getattr(g, f"alpha_{t}")), np.float64),
                                     (3, points)) for t in TERMS}
    elif isinstance(controller, FOUGains):
        g = controller
        curves = {t: np.broadcast_to(np.asarray(term_output(s, getattr(g, f"term_{t}")),
                                                np.float64), (3, points)) for t in TERMS}
    elif isinstance(controller, T1Gains):
        g = controller
        curves = {t: np.broadcast_to(sigma, (3, points)) for t in TERMS}
    else:
        raise TypeError(f"controller={type(controller).__name__} has no control curves; "
                        "allowed: FPIDGains, AxisFPIDGains, FOUGains, T1Gains")
    gains = {k: _per_axis(getattr(g, k)) for k in GAINS}
    if any(np.shape(v) != (points,) for c in curves.values() for v in c):
        raise ValueError("control_curves takes one controller; index a batch first")
    out = {"sigma": sigma}
    for a, axis in enumerate(AXES):
        out[axis] = {k: float(gains[k][a]) for k in GAINS}
        out[axis] |= {f"phi_{t}": np.array(curves[t][a]) for t in TERMS}
    return out


def curves_controller(curves: dict) -> CurveGains:
    """The :class:`CurveGains` of a :func:`control_curves` result (or of a curves file read
    by ``fpid_jax.controller_io.load_curves``)."""
    sigma = tuple(float(v) for v in np.asarray(curves["sigma"], np.float64))
    tables = tuple(tuple(tuple(float(v) for v in np.asarray(curves[axis][f"phi_{t}"]))
                         for t in TERMS) for axis in AXES)
    gains = {k: jnp.asarray([curves[axis][k] for axis in AXES]) for k in GAINS}
    return CurveGains(**gains, sigma=sigma, tables=tables)


SCHEMA = "fpid-jax-curves/1"


def curves_document(entries: dict, points: int = DEFAULT_POINTS, note: str = "",
                    parameters: dict | None = None, family: str | None = None) -> dict:
    """The curves file's content (plain JSON/YAML types) for named controllers.

    Schema ``fpid-jax-curves/1``::

        schema: fpid-jax-curves/1
        note: what made it
        sigma: [-1.0, ..., 1.0]          # the grid, shared by every table (odd count, 0 on it)
        controllers:
          NAME:
            family: paper | per-axis | fou<N> | t1   (optional)
            parameters: {name: value}   # the family's parameters (optional)
            ros: {x: {k_p, k_i, k_d, alpha_p, alpha_i, alpha_d}, y: ..., z: ...}
                                        # the authors' ROS keys, for an SI-IT2-FPID
            axes:
              x: {k_p, k_i, k_d, k_e, k_de, phi_p: [...], phi_i: [...], phi_d: [...]}
              y: ...
              z: ...

    Each ``phi_*`` table holds the curve at every ``sigma``; between grid points a reader
    interpolates linearly (what :func:`curves_controller` flies).

    Args:
      entries: ``{name: controller}``, each one unbatched controller (see
        :func:`control_curves`).
      points: grid size.
      note: a line saying what made the file.
      parameters: optional ``{name: {parameter: value}}`` written with each entry.
      family: the controllers' family name, written with each entry.
    """
    doc = {"schema": SCHEMA, "note": note, "sigma": [float(v) for v in curve_grid(points)],
           "controllers": {}}
    for name, controller in entries.items():
        c = control_curves(controller, points)
        entry: dict = {}
        if family is not None:
            entry["family"] = family
        if parameters is not None and name in parameters:
            entry["parameters"] = {k: float(v) for k, v in parameters[name].items()}
        if isinstance(controller, FPIDGains | AxisFPIDGains):
            g = check_axis_gains(controller) if isinstance(controller, AxisFPIDGains) else \
                controller
            entry["ros"] = {axis: {k: float(_per_axis(getattr(g, k))[a])
                                   for k in ("k_p", "k_i", "k_d", "alpha_p", "alpha_i",
                                             "alpha_d")}
                            for a, axis in enumerate(AXES)}
        entry["axes"] = {axis: {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                for k, v in c[axis].items()} for axis in AXES}
        doc["controllers"][name] = entry
    return doc
