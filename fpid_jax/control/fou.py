"""The SI-IT2-FPID with a generalised IT2 term per input (``fpid_jax.fuzzy.fou``): the
paper's law with ``phi(.; alpha_x)`` replaced by ``term_output(., term_x)``."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..fuzzy.fou import FOUTerm, paper_term, term_output, term_valid
from .base import PAPER_K_DE, PAPER_K_E, fuzzy_law, oracle_fuzzy_law, scaling_valid

__all__ = ["FOUGains", "fou_gains", "oracle_term"]


def oracle_term(s, term):
    """The generalised IT2 term by its full rule base in NumPy: every set's triangle and the
    exact centre-of-sets type reduction as the minimum / maximum over all N + 1 switch points
    (no use of the two-rule closed form of ``fpid_jax.fuzzy.fou``)."""
    m = len(term.heights) - 1
    c = [np.zeros_like(term.heights[0])] + list(term.apexes) + [np.ones_like(term.heights[0])]
    centres = [-x for x in c[:0:-1]] + c
    heights = list(term.heights[:0:-1]) + list(term.heights)
    cons = [-(j / m) for j in range(m, 0, -1)] + [j / m for j in range(m + 1)]
    n = len(centres)
    up, lo = [], []
    for i in range(n):
        left = centres[i - 1] if i > 0 else centres[0] - 1.0
        right = centres[i + 1] if i < n - 1 else centres[-1] + 1.0
        mu = np.clip(
            np.minimum((s - left) / (centres[i] - left), (right - s) / (right - centres[i])),
            0.0,
            1.0,
        )
        up.append(mu)
        lo.append(heights[i] * mu)
    y_l, y_r = np.inf, -np.inf
    for k in range(n + 1):
        w_l = up[:k] + lo[k:]
        w_r = lo[:k] + up[k:]
        y_l = np.minimum(y_l, sum(w * b for w, b in zip(w_l, cons, strict=True)) / sum(w_l))
        y_r = np.maximum(y_r, sum(w * b for w, b in zip(w_r, cons, strict=True)) / sum(w_r))
    return 0.5 * (y_l + y_r)


class FOUGains(NamedTuple):
    """The SI-IT2-FPID with a generalised IT2 term per input. Every leaf (gains, each term's
    heights and apexes) may have a leading batch shape; the terms' set counts are the
    pytree's structure (static).

    Attributes:
      k_p, k_i, k_d: gains as in :class:`fpid_jax.FPIDGains`.
      term_p, term_i, term_d: :class:`fpid_jax.fuzzy.FOUTerm` of the proportional, integral
        and derivative mappings.
      k_e, k_de: input scalings as in :class:`fpid_jax.FPIDGains`.
    """

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray
    term_p: FOUTerm
    term_i: FOUTerm
    term_d: FOUTerm
    k_e: jnp.ndarray = PAPER_K_E
    k_de: jnp.ndarray = PAPER_K_DE

    axis_rank = 0

    def curve(self, term, s):
        return term_output(s, getattr(self, f"term_{term}"))

    def oracle_curve(self, term, s):
        return oracle_term(s, getattr(self, f"term_{term}"))

    def step(self, integral, err_p, err_v, dt):
        return fuzzy_law(self, integral, err_p, err_v, dt)

    def oracle_step(self, integral, err_p, err_v, dt):
        return oracle_fuzzy_law(self, integral, err_p, err_v, dt)

    def valid(self):
        return (
            scaling_valid(self)
            & term_valid(self.term_p)
            & term_valid(self.term_i)
            & term_valid(self.term_d)
        )


def fou_gains(gains) -> FOUGains:
    """The paper's controller (``FPIDGains``) written with three-set generalised terms: it
    flies the same flights (eq. 9 is the term's special case)."""
    return FOUGains(
        gains.k_p,
        gains.k_i,
        gains.k_d,
        paper_term(gains.alpha_p),
        paper_term(gains.alpha_i),
        paper_term(gains.alpha_d),
        gains.k_e,
        gains.k_de,
    )
