"""Closed-form SI-IT2-FLC mapping of the paper, eqs. (8)-(9), and Remark 2's curve classes.

The single-input interval type-2 fuzzy logic controller (three fully overlapping triangular
IT2 sets with lower-MF heights ``1 - alpha, alpha, 1 - alpha``, crisp consequents -1, 0, 1,
centre-of-sets type reduction) reduces to the closed form

    phi(sigma) = sigma * k(|sigma|),
    k(x) = 1/2 * (1 / (alpha + x - alpha x) + (alpha - 1) / (alpha x - 1)).        (9)

Numerics. With ``a = alpha`` and ``b = 1 - a`` the two denominators are written
``a + b x`` and ``b + a (1 - x)``; both are bounded below by ``min(a, b) > 0`` on
``x in [0, 1]``, so there is no removable singularity to guard, and at ``x = 1`` the second
term is ``b / b`` and the first ``1 / (a + b)``, which round to exactly 1. Hence
``phi(+-1) = +-1`` and ``phi(0) = 0`` exactly, in float32 and float64, and the gradients
w.r.t. ``sigma`` and ``alpha`` are finite everywhere on ``[-1, 1] x (0, 1)``.

Bad input. The public functions check concrete (non-traced) ``alpha`` and raise a
``ValueError`` naming the value when it lies outside the open interval (0, 1) or is not
finite. Under ``jit``/``vmap``/``grad`` the value is a tracer and cannot be checked: an
``alpha`` outside (0, 1) then produces a mapping that is no longer monotone or bounded
(at ``alpha = 0`` or ``1`` a denominator vanishes and the result is ``inf``/``nan``); callers
that trace through ``alpha`` (the optimisers) keep it inside (0, 1) by reparametrisation.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "ALPHA_C1",
    "ALPHA_C2",
    "CURVE_CLASSES",
    "check_alpha",
    "clip_unit",
    "crossover",
    "curve_class",
    "dphi_dsigma",
    "float_dtype",
    "k_gain",
    "phi",
]

ALPHA_C1 = (3.0 - math.sqrt(5.0)) / 2.0
"""Remark 2: alpha <= ALPHA_C1 (about 0.382) gives an aggressive control curve."""
ALPHA_C2 = (math.sqrt(5.0) - 1.0) / 2.0
"""Remark 2: alpha >= ALPHA_C2 (about 0.618) gives a smooth control curve."""
CURVE_CLASSES = ("aggressive", "moderate", "smooth")


def check_alpha(alpha, name: str = "alpha") -> None:
    """Raise ``ValueError`` if a concrete ``alpha`` has any value outside (0, 1).

    Tracers (inside ``jit``, ``vmap``, ``grad``) are not checked; see the module docstring.

    Args:
      alpha: array-like, any shape.
      name: the argument name used in the message.
    """
    if isinstance(alpha, jax.core.Tracer):
        return
    a = np.asarray(alpha, dtype=np.float64)
    bad = ~(np.isfinite(a) & (a > 0.0) & (a < 1.0))
    if np.any(bad):
        value = float(a[bad].flat[0])  # a plain float in the message, not np.float64(...)
        raise ValueError(f"{name}={value!r} is outside the allowed open interval (0, 1)")


def clip_unit(x, lo=-1.0):
    """``x`` clipped to [lo, 1] with a gradient of 1 on the closed interval.

    ``jnp.clip`` splits the gradient at a tie (it is 1/2 at ``x = +-1``); a select keeps the
    slope of ``phi`` at ``|sigma| = 1`` equal to its one-sided value.
    """
    return jnp.where(x > 1.0, 1.0, jnp.where(x < lo, lo, x)).astype(x.dtype)


def _k(x, a):
    """Nonlinear gain k(x) of eq. (9) for ``x = |sigma| in [0, 1]`` (no checks)."""
    b = 1.0 - a
    return 0.5 * (1.0 / (a + b * x) + b / (b + a * (1.0 - x)))


def _promote(sigma, alpha):
    sigma, alpha = jnp.broadcast_arrays(jnp.asarray(sigma), jnp.asarray(alpha))
    dtype = float_dtype(sigma, alpha)
    return sigma.astype(dtype), alpha.astype(dtype)


def float_dtype(*xs):
    """The float dtype the arguments promote to (the default float dtype for ints)."""
    dtype = jnp.result_type(*xs)
    return dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.result_type(float)


def k_gain(x, alpha):
    """Nonlinear gain ``k`` of eq. (9).

    Args:
      x: array, any shape; the magnitude ``|sigma|``, clipped to [0, 1].
      alpha: array broadcastable with ``x``; FOU parameter in (0, 1).

    Returns:
      ``k(x)`` with the broadcast shape; ``k(0) = (1/alpha + 1 - alpha) / 2``, ``k(1) = 1``.
    """
    check_alpha(alpha)
    x, alpha = _promote(x, alpha)
    return _k(clip_unit(x, 0.0), alpha)


def phi(sigma, alpha):
    """Closed-form SI-IT2-FLC mapping ``phi(sigma) = sigma k(|sigma|)``, eqs. (8)-(9).

    Args:
      sigma: normalised input, any shape; clipped to [-1, 1].
      alpha: FOU parameter in (0, 1), broadcastable with ``sigma``.

    Returns:
      Array of the broadcast shape and the promoted float dtype, in [-1, 1]; odd, strictly
      increasing and C^1 in ``sigma`` (Theorems 1-3, Corollary 1).
    """
    check_alpha(alpha)
    sigma, alpha = _promote(sigma, alpha)
    s = clip_unit(sigma)
    return s * _k(jnp.abs(s), alpha)


def dphi_dsigma(sigma, alpha):
    """Analytic slope of ``phi`` for ``sigma`` inside [-1, 1] (Theorem 3).

    With ``x = |sigma|``: ``dphi/dsigma = (alpha / (alpha + x - alpha x)^2
    + (1 - alpha) / (alpha x - 1)^2) / 2``, strictly positive for alpha in (0, 1). The proof of
    Theorem 3 prints the two numerators swapped (``1 - alpha`` over the first square,
    ``alpha`` over the second); that form does not reproduce the slope at 0,
    ``k(0) = (1/alpha + 1 - alpha) / 2``, while this one does. Positivity, the theorem's
    conclusion, holds for both.
    """
    check_alpha(alpha)
    sigma, a = _promote(sigma, alpha)
    x = clip_unit(jnp.abs(sigma), 0.0)
    b = 1.0 - a
    return 0.5 * (a / (a + b * x) ** 2 + b / (b + a * (1.0 - x)) ** 2)


def crossover(alpha):
    """The input magnitude where a moderate curve crosses the identity (``phi(x) = x``).

    ``k(x) = 1`` has the roots ``x = 1`` and ``x* = (1 - alpha - alpha^2) / (2 alpha (1 - alpha))``;
    ``x*`` lies in (0, 1) exactly when ``ALPHA_C1 < alpha < ALPHA_C2``, so a moderate curve is
    above the identity on (0, x*) and below it on (x*, 1). Remark 2 states x* = 0.5, which holds
    exactly at alpha = 0.5 only (x* falls from 1 to 0 as alpha goes from ALPHA_C1 to ALPHA_C2).

    Args:
      alpha: FOU parameter(s) in (0, 1), any shape.

    Returns:
      ``x*`` (not clipped: >= 1 for aggressive, <= 0 for smooth alphas).
    """
    check_alpha(alpha)
    a = jnp.asarray(alpha)
    a = a.astype(float_dtype(a))
    return (1.0 - a - a * a) / (2.0 * a * (1.0 - a))


def curve_class(alpha):
    """Remark 2's class of the control curve for ``alpha``.

    Args:
      alpha: a float or an array of floats in (0, 1).

    Returns:
      ``'aggressive'`` if ``alpha <= ALPHA_C1``, ``'smooth'`` if ``alpha >= ALPHA_C2``,
      ``'moderate'`` otherwise; a ``str`` for a scalar, a NumPy array of ``str`` otherwise.
    """
    check_alpha(alpha)
    a = np.asarray(alpha, dtype=np.float64)
    out = np.where(
        a <= ALPHA_C1, CURVE_CLASSES[0], np.where(a >= ALPHA_C2, CURVE_CLASSES[2], CURVE_CLASSES[1])
    )
    return str(out) if out.ndim == 0 else out
