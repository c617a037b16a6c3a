"""Fast, accurate sine and cosine for the simulator's inner loop.

:func:`sincos` computes both with one
Cody-Waite range reduction to ``|r| <= pi/2`` and two odd/even Taylor polynomials in ``r^2``
whose length is chosen for the dtype (the first neglected term is below the dtype's
rounding), then a sign flip: one reduction serves both, and the polynomials vectorise to
plain multiply-adds in the flight loop. It is accurate to a few ulps over |x| < 1e4 rad
(tested against NumPy) and has the derivative rule d sin = cos, d cos = -sin (custom JVP).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

__all__ = ["sin_reduced", "sincos"]

# pi split in three parts (Cody-Waite): the high parts have trailing zero bits, so k * part
# is exact for the |k| the simulator meets (|x| up to ~1e4 rad).
_PI_1, _PI_2, _PI_3 = 3.1415926534682512, 1.2154201013012384e-10, 4.0445324975919012e-21
_PI_1F, _PI_2F, _PI_3F = 3.140625, 9.670257568359375e-4, 6.2771141e-07
# Taylor terms for |r| <= pi/2: the first neglected term is below the dtype's rounding.
_N_TERMS = {"float32": (7, 8), "float64": (11, 12)}


def _coeffs(n_terms: int, odd: bool):
    start = 1 if odd else 0
    return [(-1.0) ** i / math.factorial(start + 2 * i) for i in range(n_terms)]


def _poly(z, coeffs):
    acc = jnp.full_like(z, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        acc = acc * z + c
    return acc


@jax.custom_jvp
def sincos(x):
    """``(sin x, cos x)`` elementwise, for float32 or float64 ``x`` (radians).

    ``x = k pi + r`` with ``|r| <= pi/2``; ``sin x = (-1)^k sin r``, ``cos x = (-1)^k cos r``.
    """
    x = jnp.asarray(x)
    if x.dtype == jnp.float64:
        p1, p2, p3 = _PI_1, _PI_2, _PI_3
        n_s, n_c = _N_TERMS["float64"]
    else:
        p1, p2, p3 = _PI_1F, _PI_2F, _PI_3F
        n_s, n_c = _N_TERMS["float32"]
    k = jnp.round(x * (1.0 / math.pi))
    r = ((x - k * p1) - k * p2) - k * p3
    z = r * r
    half = 0.5 * k
    sign = jnp.where(jnp.round(half) == half, 1.0, -1.0).astype(x.dtype)
    return sign * (r * _poly(z, _coeffs(n_s, odd=True))), sign * _poly(z, _coeffs(n_c, odd=False))


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)


def sin_reduced(r):
    """``sin r`` for ``|r| <= pi/2`` only (no range reduction): the odd Taylor polynomial,
    exactly 0 at 0. Outside that interval the result is wrong; callers fold their argument.
    """
    r = jnp.asarray(r)
    n_s = _N_TERMS["float64" if r.dtype == jnp.float64 else "float32"][0]
    return r * _poly(r * r, _coeffs(n_s, odd=True))
