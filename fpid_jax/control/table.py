"""A fuzzy PID given by tables (``fpid_jax.curves`` makes them from any fuzzy PID): per-axis
gains and, per axis and term, a table of the curve on a grid of ``sigma``, interpolated
linearly."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .base import CURVE_GAINS, CURVE_TERMS, all_axes, fuzzy_law, oracle_fuzzy_law, scaling_valid

__all__ = ["CurveGains"]


@dataclasses.dataclass(frozen=True)
class CurveGains:
    """Per-axis gains (leaves ``(..., 3)``) and, per axis and term, a table of the curve on
    ``sigma`` (static, a tuple of floats: part of the compiled program, one program per
    table set).

    The law is that of :class:`fpid_jax.FPIDGains` with ``phi(.; alpha_t)`` replaced by the
    linear interpolation of ``tables[axis][t]`` (the grid's end values outside it).
    """

    k_p: jax.Array
    k_i: jax.Array
    k_d: jax.Array
    k_e: jax.Array
    k_de: jax.Array
    sigma: tuple = ()
    tables: tuple = ()  # ((phi_p, phi_i, phi_d) per axis x, y, z), each a tuple of floats

    axis_rank = 1

    def curve(self, term: str, s):
        """The interpolated curve ``term`` ('p', 'i', 'd') of every axis at ``s (3, ...)``."""
        j = CURVE_TERMS.index(term)
        grid = jnp.asarray(self.sigma, s.dtype)
        return jnp.stack(
            [jnp.interp(s[a], grid, jnp.asarray(self.tables[a][j], s.dtype)) for a in range(3)]
        )

    def oracle_curve(self, term: str, s):
        j = CURVE_TERMS.index(term)
        return np.stack(
            [
                np.interp(s[a], np.asarray(self.sigma), np.asarray(self.tables[a][j]))
                for a in range(3)
            ]
        )

    def step(self, integral, err_p, err_v, dt):
        return fuzzy_law(self, integral, err_p, err_v, dt)

    def oracle_step(self, integral, err_p, err_v, dt):
        return oracle_fuzzy_law(self, integral, err_p, err_v, dt)

    def valid(self):
        return all_axes(scaling_valid(self))

    def checked_axes(self):
        """Scalar gains broadcast to the three axes; one line for a leaf whose last axis is
        not the 3 axes."""
        out = {}
        for name in CURVE_GAINS:
            x = getattr(self, name)
            shape = jnp.shape(x)
            if not shape:
                x = jnp.broadcast_to(jnp.asarray(x), (3,))
            elif shape[-1] != 3:
                raise ValueError(
                    f"CurveGains.{name} has shape {shape}; its last axis must be "
                    "the 3 axes x, y, z (a scalar is taken for all three)"
                )
            out[name] = x
        return dataclasses.replace(self, **out)


jax.tree_util.register_dataclass(
    CurveGains, data_fields=list(CURVE_GAINS), meta_fields=["sigma", "tables"]
)
