"""The SI-IT2-FPID with a generalised IT2 term per input (``fpid_jax.fuzzy.fou``): the
paper's law with ``phi(.; alpha_x)`` replaced by ``term_output(., term_x)``."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..fuzzy.fou import FOUTerm, paper_term, term_output, term_valid
from .base import (
    GAIN_NAMES,
    PAPER_K_DE,
    PAPER_K_E,
    fuzzy_law,
    oracle_fuzzy_law,
    scaling_valid,
)
from .family import Family
from .fpid import FPIDGains
from .t1 import T1Gains

__all__ = ["FOUFamily", "FOUGains", "fou_gains", "oracle_term"]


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


TERMS = ("p", "i", "d")


@dataclasses.dataclass(frozen=True)
class FOUFamily(Family):
    """``fou<N>`` (odd N >= 3, e.g. ``fou5``): the gains and, per input (p, i, d), the
    generalised N-set term of :mod:`fpid_jax.fuzzy.fou`: ``M + 1`` lower-MF heights
    ``h0_p .. hM_p`` (centre set first) and ``M - 1`` apex fractions ``a1_p .. a(M-1)_p``
    -> :class:`FOUGains`.

    Apex fractions keep the apexes ordered for any values in (0, 1): each apex takes its
    fraction of the way from the previous apex to 1, ``c_j = c_{j-1} + a_j (1 - c_{j-1})``
    (``c_0 = 0``), so ``a_j = 1 / (M - j + 1)`` gives the evenly spaced ``c_j = j / M``; for
    ``fou5`` ``a1`` is the inner apex itself.

    Attributes:
      n_sets: N, the sets per input.
    """

    name: str = "fou5"
    n_sets: int = 5
    kind = FOUGains

    @property
    def m(self) -> int:
        return (self.n_sets - 1) // 2

    @property
    def label(self) -> str:
        return f"SI-IT2-FPID ({self.n_sets} sets)"

    @property
    def names(self) -> tuple[str, ...]:
        heights = tuple(f"h{j}_{t}" for t in TERMS for j in range(self.m + 1))
        apexes = tuple(f"a{j}_{t}" for t in TERMS for j in range(1, self.m))
        return GAIN_NAMES + heights + apexes

    def build(self, values, k_e=PAPER_K_E, k_de=PAPER_K_DE):
        terms = []
        for t in TERMS:
            heights = tuple(values[f"h{j}_{t}"] for j in range(self.m + 1))
            apexes, prev = [], 0.0
            for j in range(1, self.m):
                prev = prev + values[f"a{j}_{t}"] * (1.0 - prev)
                apexes.append(prev)
            terms.append(FOUTerm(heights, tuple(apexes)))
        return FOUGains(values["k_p"], values["k_i"], values["k_d"], *terms, k_e=k_e, k_de=k_de)

    def values(self, controller) -> dict:
        self.check_kind(controller)
        out = {n: getattr(controller, n) for n in GAIN_NAMES}
        for t in TERMS:
            term = getattr(controller, f"term_{t}")
            if len(term.heights) != self.m + 1:
                raise ValueError(
                    f"term_{t} has {2 * len(term.heights) - 1} sets; the "
                    f"{self.name} family has {self.n_sets}"
                )
            for j, h in enumerate(term.heights):
                out[f"h{j}_{t}"] = h
            prev = 0.0
            for j, c in enumerate(term.apexes, start=1):
                out[f"a{j}_{t}"] = (c - prev) / (1.0 - prev)
                prev = c
        return {n: out[n] for n in self.names}

    def defaults(self) -> dict:
        """The paper's gains with every height 1/2 and even apexes."""
        out = {n: float(self.param(n).default) for n in GAIN_NAMES}
        for t in TERMS:
            out |= {f"h{j}_{t}": 0.5 for j in range(self.m + 1)}
            out |= {f"a{j}_{t}": 1.0 / (self.m - j + 1) for j in range(1, self.m)}
        return {n: out[n] for n in self.names}

    def express(self, controller) -> dict:
        """Also the paper's SI-IT2-FPID in ``fou3`` (eq. 9 is the three-set term's special
        case) and the T1-FPID in any ``fou<N>`` (type-1 sets, heights 1, evenly spaced: the
        identity)."""
        if type(controller) is FPIDGains and self.n_sets == 3:
            return self.values(fou_gains(controller))
        if type(controller) is T1Gains:
            out = {n: getattr(controller, n) for n in GAIN_NAMES}
            for t in TERMS:
                out |= {f"h{j}_{t}": 1.0 for j in range(self.m + 1)}
                out |= {f"a{j}_{t}": 1.0 / (self.m - j + 1) for j in range(1, self.m)}
            return {n: out[n] for n in self.names}
        return super().express(controller)
