"""The SI-IT2-FPID of the paper: gains and FOU parameters shared by the three axes, its
mappings the closed form of eqs. (8)-(9)."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..fuzzy.mapping import phi
from .base import (
    PAPER_K_DE,
    PAPER_K_E,
    SEARCH_NAMES,
    fuzzy_law,
    oracle_fuzzy_law,
    scaling_valid,
)
from .family import Family

__all__ = ["ROS_KEYS", "FPIDGains", "PaperFamily", "alphas_valid", "oracle_phi"]

# The authors' ROS dynamic_reconfigure keys of an SI-IT2-FPID (andriyukr/controllers).
ROS_KEYS = ("k_p", "k_i", "k_d", "alpha_p", "alpha_i", "alpha_d")


def alphas_valid(gains):
    """Every alpha in the open (0, 1), where eqs. (8)-(9) are defined."""
    ok = True
    for a in (gains.alpha_p, gains.alpha_i, gains.alpha_d):
        ok = ok & (a > 0) & (a < 1)
    return ok


def oracle_phi(s, a):
    """Eq. (9) in NumPy for ``s`` already in [-1, 1], restated from eq. (9):
    ``s k(|s|)``, ``k(x) = (1 / (a + x - a x) + (a - 1) / (a x - 1)) / 2``."""
    x = np.abs(s)
    b = 1.0 - a
    return s * (0.5 * (1.0 / (a + b * x) + b / (b + a * (1.0 - x))))


class FPIDGains(NamedTuple):
    """SI-IT2-FPID parameters; any leaf may have a leading batch shape.

    Attributes:
      k_p: proportional gain (eq. 3).
      k_i: integral gain.
      k_d: derivative gain.
      alpha_p: FOU parameter of the proportional mapping, in (0, 1).
      alpha_i: FOU parameter of the integral mapping, in (0, 1).
      alpha_d: FOU parameter of the derivative mapping, in (0, 1).
      k_e: 1/m, input scaling of the position error (paper: 1/2).
      k_de: s/m, input scaling of the velocity error (deployed code: 1/2).
    """

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray
    alpha_p: jnp.ndarray
    alpha_i: jnp.ndarray
    alpha_d: jnp.ndarray
    k_e: jnp.ndarray = PAPER_K_E
    k_de: jnp.ndarray = PAPER_K_DE

    axis_rank = 0

    def curve(self, term, s):
        return phi(s, getattr(self, f"alpha_{term}"))

    def oracle_curve(self, term, s):
        return oracle_phi(s, getattr(self, f"alpha_{term}"))

    def step(self, integral, err_p, err_v, dt):
        return fuzzy_law(self, integral, err_p, err_v, dt)

    def oracle_step(self, integral, err_p, err_v, dt):
        return oracle_fuzzy_law(self, integral, err_p, err_v, dt)

    def valid(self):
        return scaling_valid(self) & alphas_valid(self)

    def ros(self) -> dict:
        """The authors' ROS keys per axis (x, y, z), as floats."""
        return {
            axis: {
                k: float(np.broadcast_to(np.asarray(getattr(self, k)), (3,))[a]) for k in ROS_KEYS
            }
            for a, axis in enumerate("xyz")
        }


@dataclasses.dataclass(frozen=True)
class PaperFamily(Family):
    """``paper``: the six parameters of the paper (``k_p, k_i, k_d, alpha_p, alpha_i,
    alpha_d``), one set for the three axes -> :class:`FPIDGains`."""

    name: str = "paper"
    kind = FPIDGains
    label = "SI-IT2-FPID"

    @property
    def names(self) -> tuple[str, ...]:
        return SEARCH_NAMES

    def build(self, values, k_e=PAPER_K_E, k_de=PAPER_K_DE):
        return FPIDGains(**{n: values[n] for n in SEARCH_NAMES}, k_e=k_e, k_de=k_de)

    def values(self, controller) -> dict:
        self.check_kind(controller)
        return {n: getattr(controller, n) for n in SEARCH_NAMES}

    def label_of(self, values) -> str:
        """``SI-IT2-FPID (a_p=.., a_i=.., a_d=..)``, the label ``fpid fly`` has printed."""
        a = [float(values[f"alpha_{t}"]) for t in "pid"]
        return f"{self.label} (a_p={a[0]:g}, a_i={a[1]:g}, a_d={a[2]:g})"

    def entry(self, values) -> dict:
        """The authors' ROS keys."""
        return {n: float(values[n]) for n in SEARCH_NAMES}
