"""The T1-FPID: the SI-IT2-FPID's structure with type-1 sets, whose mappings are the identity
(phi(s) = s: three sets whose lower and upper memberships coincide)."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp

from .base import GAIN_NAMES, PAPER_K_DE, PAPER_K_E, fuzzy_law, oracle_fuzzy_law, scaling_valid
from .family import Family

__all__ = ["T1Family", "T1Gains"]


class T1Gains(NamedTuple):
    """T1-FPID parameters: the SI-IT2-FPID structure with phi(s) = s."""

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray
    k_e: jnp.ndarray = PAPER_K_E
    k_de: jnp.ndarray = PAPER_K_DE

    axis_rank = 0

    def curve(self, term, s):
        del term
        return s

    oracle_curve = curve

    def step(self, integral, err_p, err_v, dt):
        return fuzzy_law(self, integral, err_p, err_v, dt)

    def oracle_step(self, integral, err_p, err_v, dt):
        return oracle_fuzzy_law(self, integral, err_p, err_v, dt)

    def valid(self):
        return scaling_valid(self)


@dataclasses.dataclass(frozen=True)
class T1Family(Family):
    """``t1``: the three gains of the paper's T1-FPID cell -> :class:`T1Gains`."""

    name: str = "t1"
    kind = T1Gains
    label = "T1-FPID"

    @property
    def names(self) -> tuple[str, ...]:
        return GAIN_NAMES

    def build(self, values, k_e=PAPER_K_E, k_de=PAPER_K_DE):
        return T1Gains(*(values[n] for n in GAIN_NAMES), k_e=k_e, k_de=k_de)

    def values(self, controller) -> dict:
        self.check_kind(controller)
        return {n: getattr(controller, n) for n in GAIN_NAMES}
