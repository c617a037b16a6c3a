"""The general single-input interval type-2 rule base that eqs. (8)-(9) come from.

Rules ``R_i: IF sigma is A_i THEN phi is B_i`` (paper eq. 4) with ``N`` triangular IT2
antecedent sets on [-1, 1]: the upper MF of set ``i`` is the triangle with apex ``c_i`` and feet
at the neighbouring apexes (fully overlapping sets), the lower MF is the same triangle scaled
to height ``m_i``; the consequents ``B_i`` are crisp. The firing interval of a rule is
``[lower MF, upper MF]`` (with several inputs, the product or minimum t-norm over the inputs,
:func:`fire`), and the centre-of-sets type reduction (paper eqs. 6-7) gives ``[y_l, y_r]`` and
the output ``(y_l + y_r) / 2``.

Type reduction is exact: ``y_l`` (``y_r``) is the minimum (maximum) over all ``N + 1`` switch
points of the switch-form weighted means, which is the value the Karnik-Mendel iteration
converges to (the extremum over the firing box is attained at a switch-form vector). All
switch points are evaluated at once with cumulative sums, so the reduction is one vectorised
expression: no Python loop over inputs, no data-dependent iteration, differentiable by
``jax.grad`` (the gradient is that of the active switch point).

With three sets, heights ``(1 - alpha, alpha, 1 - alpha)`` and consequents ``(-1, 0, 1)`` this
equals the closed form :func:`fpid_jax.fuzzy.phi`; with all heights 1 it is the type-1
system, whose mapping is the identity.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .mapping import check_alpha, clip_unit, float_dtype

__all__ = [
    "IT2RuleBase",
    "fire",
    "memberships",
    "paper_rule_base",
    "rule_base_output",
    "type1_rule_base",
    "type_reduce",
]


class IT2RuleBase(NamedTuple):
    """Parameters of a single-input IT2 rule base; leaves may carry leading batch axes.

    Attributes:
      centres: (..., N) apexes of the triangular sets, strictly increasing, spanning [-1, 1].
      heights: (..., N) heights of the lower MFs, in (0, 1]; 1 everywhere gives type 1.
      consequents: (..., N) crisp consequents ``B_i``, non-decreasing.
    """

    centres: jnp.ndarray
    heights: jnp.ndarray
    consequents: jnp.ndarray


def paper_rule_base(alpha, dtype=None) -> IT2RuleBase:
    """The paper's three-set rule base, eq. (5): heights ``(1 - alpha, alpha, 1 - alpha)``.

    Args:
      alpha: FOU parameter in (0, 1), any shape ``S``; leaves get shape ``S + (3,)``.
      dtype: float dtype of the leaves (default: that of ``alpha``).
    """
    check_alpha(alpha)
    a = jnp.asarray(alpha)
    dtype = dtype or float_dtype(a)
    a = a.astype(dtype)
    grid = jnp.broadcast_to(jnp.array([-1.0, 0.0, 1.0], dtype), a.shape + (3,))
    heights = jnp.stack([1.0 - a, a, 1.0 - a], axis=-1)
    return IT2RuleBase(grid, heights, grid)


def type1_rule_base(n_sets: int = 3, dtype=jnp.float32) -> IT2RuleBase:
    """``n_sets`` evenly spaced type-1 triangles (lower = upper) with consequents at the apexes."""
    grid = jnp.linspace(-1.0, 1.0, n_sets, dtype=dtype)
    return IT2RuleBase(grid, jnp.ones_like(grid), grid)


def _unstack(x):
    """Split the (static, small) last axis into a list, so that every per-set quantity is an
    elementwise array over the batch and XLA fuses the whole reduction into one loop."""
    return [x[..., i] for i in range(x.shape[-1])]


def memberships(rb: IT2RuleBase, sigma):
    """Lower and upper memberships of ``sigma`` (clipped to [-1, 1]) in every set.

    Args:
      rb: rule base with leaves of shape (..., N), broadcastable against ``sigma``.
      sigma: input, shape ``S``.

    Returns:
      ``(lower, upper)``, each of shape ``broadcast(S, ...) + (N,)``.
    """
    lower, upper = _memberships_lists(rb, sigma)
    return jnp.stack(lower, axis=-1), jnp.stack(upper, axis=-1)


def _memberships_lists(rb: IT2RuleBase, sigma):
    s = clip_unit(jnp.asarray(sigma, rb.centres.dtype))
    shape = jnp.broadcast_shapes(s.shape, rb.centres.shape[:-1])  # inputs x rule bases
    c = [jnp.broadcast_to(x, shape) for x in _unstack(rb.centres)]
    h = [jnp.broadcast_to(x, shape) for x in _unstack(rb.heights)]
    s = jnp.broadcast_to(s, shape)
    n = len(c)
    lower, upper = [], []
    for i in range(n):
        # Feet at the neighbouring apexes; the outer sets get mirrored virtual neighbours.
        left = c[i - 1] if i > 0 else 2.0 * c[0] - c[1]
        right = c[i + 1] if i < n - 1 else 2.0 * c[-1] - c[-2]
        rising = (s - left) / (c[i] - left)
        falling = (right - s) / (right - c[i])
        up = jnp.clip(jnp.minimum(rising, falling), 0.0, 1.0)
        upper.append(up)
        lower.append(h[i] * up)
    return lower, upper


def fire(lower, upper, tnorm: str = "product"):
    """Firing intervals of rules from per-input membership intervals.

    Args:
      lower: (..., n_inputs, R) lower memberships of each rule's antecedent for each input.
      upper: (..., n_inputs, R) upper memberships.
      tnorm: ``'product'`` or ``'min'`` (static).

    Returns:
      ``(f_lower, f_upper)``, each (..., R).
    """
    if tnorm == "product":
        return jnp.prod(lower, axis=-2), jnp.prod(upper, axis=-2)
    if tnorm == "min":
        return jnp.min(lower, axis=-2), jnp.min(upper, axis=-2)
    raise ValueError(f"tnorm={tnorm!r} is not one of 'product', 'min'")


def type_reduce(f_lower, f_upper, y):
    """Exact centre-of-sets type reduction (paper eq. 7): ``(y_l, y_r)``.

    Args:
      f_lower: (..., R) lower firing strengths, >= 0.
      f_upper: (..., R) upper firing strengths, >= f_lower.
      y: (..., R) crisp consequents sorted non-decreasing (broadcastable).

    Returns:
      ``(y_l, y_r)`` of shape (...). If no rule fires at all the result is ``(+inf, -inf)``.
    """
    return _type_reduce_lists(_unstack(f_lower), _unstack(f_upper), _unstack(jnp.asarray(y)))


def _type_reduce_lists(f_lo, f_hi, y):
    r = len(y)

    def prefix(w):  # sums over the first L rules, L = 0..R
        out = [jnp.zeros_like(w[0])]
        for wi in w:
            out.append(out[-1] + wi)
        return out

    up_w, up_wy = prefix(f_hi), prefix([f * yi for f, yi in zip(f_hi, y, strict=True)])
    lo_w, lo_wy = prefix(f_lo), prefix([f * yi for f, yi in zip(f_lo, y, strict=True)])
    y_l = y_r = None
    for k in range(r + 1):
        # y_l: upper firing on the rules up to the switch point, lower firing after it;
        # y_r: lower firing up to the switch point, upper firing after it.
        num_l, den_l = up_wy[k] + lo_wy[r] - lo_wy[k], up_w[k] + lo_w[r] - lo_w[k]
        num_r, den_r = lo_wy[k] + up_wy[r] - up_wy[k], lo_w[k] + up_w[r] - up_w[k]
        cand_l = jnp.where(den_l > 0, num_l / jnp.where(den_l > 0, den_l, 1.0), jnp.inf)
        cand_r = jnp.where(den_r > 0, num_r / jnp.where(den_r > 0, den_r, 1.0), -jnp.inf)
        y_l = cand_l if y_l is None else jnp.minimum(y_l, cand_l)
        y_r = cand_r if y_r is None else jnp.maximum(y_r, cand_r)
    return y_l, y_r


def rule_base_output(rb: IT2RuleBase, sigma):
    """Crisp output ``(y_l + y_r) / 2`` of the rule base for input ``sigma`` (paper eq. 6).

    Args:
      rb: rule base, leaves (..., N).
      sigma: input(s), shape ``S`` broadcastable with the rule base's batch shape.

    Returns:
      Array of shape ``broadcast(S, ...)``.
    """
    lower, upper = _memberships_lists(rb, sigma)
    y_l, y_r = _type_reduce_lists(lower, upper, _unstack(rb.consequents))
    return 0.5 * (y_l + y_r)
