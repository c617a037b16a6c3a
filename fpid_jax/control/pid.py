"""The plain PID of the authors' code: ``u = k_p e + k_i int(e) dt + k_d (v_ref - v)``, no
normalisation or clipping, no control curves."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .base import finite

__all__ = ["PIDGains"]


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
