"""The plain PID of the authors' code: ``u = k_p e + k_i int(e) dt + k_d (v_ref - v)``, no
normalisation or clipping, no control curves."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp

from .base import GAIN_NAMES, PAPER_K_DE, PAPER_K_E, finite
from .family import Family

__all__ = ["PIDFamily", "PIDGains"]


class PIDGains(NamedTuple):
    """Plain PID parameters (no normalisation, no clipping)."""

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray

    axis_rank = 0
    curve = None  # not a fuzzy PID

    def step(self, integral, err_p, err_v, dt):
        integral = integral + err_p * dt
        return integral, self.k_p * err_p + self.k_i * integral + self.k_d * err_v

    oracle_step = step  # the same arithmetic on NumPy arrays

    def valid(self):
        return finite(self.k_p, self.k_i, self.k_d)


@dataclasses.dataclass(frozen=True)
class PIDFamily(Family):
    """``pid``: the three gains of the paper's PID cell -> :class:`PIDGains` (no input
    scalings: ``k_e``, ``k_de`` are not used)."""

    name: str = "pid"
    kind = PIDGains
    label = "PID"

    @property
    def names(self) -> tuple[str, ...]:
        return GAIN_NAMES

    def build(self, values, k_e=PAPER_K_E, k_de=PAPER_K_DE):
        del k_e, k_de  # the plain PID has no input scalings
        return PIDGains(*(values[n] for n in GAIN_NAMES))

    def values(self, controller) -> dict:
        self.check_kind(controller)
        return {n: getattr(controller, n) for n in GAIN_NAMES}
