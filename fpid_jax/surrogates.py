"""Derivatives that point downhill through long flights: the flight's values stay exactly
what they are, only the tangents and cotangents that JAX carries change.

- Truncated windows (``Scenario.tangent_window_s``): every ``W`` seconds the state a flight
  carries (plant, motion-capture history, sensing, controller and bridge integrals) passes on
  its value but not its derivative, so a derivative sums the parameters' effect within
  windows of ``W`` seconds. A closed loop near instability amplifies tangents without bound
  over 80 s (norms of 1e18 were measured from a poor start); the metrics' running sums, the
  previous command and the parameters are not cut, so every tick's local effect still counts.
- A soft bound (``Scenario.soft_bound``): the bridge's bound on the controller's output keeps
  its value and takes the derivative of ``max_v tanh(u / max_v)``, so a saturated axis still
  tells the optimiser which way its command would move.

``None`` and ``False`` (the defaults) give the exact derivative, bit for bit the plain
transformation of the flight.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["cut_tangents", "soft_clip", "window_cuts"]


def window_cuts(chunk_ticks: int, dt: float, window_s: float | None):
    """A function of the chunk index i: whether the carry's tangents are cut before chunk i,
    i.e. a multiple of the window falls in (start of chunk i - 1, start of chunk i], in ticks.
    None without a window. Cuts land on chunk boundaries, so a window is effectively rounded up
    to whole chunks."""
    if window_s is None:
        return None
    if not window_s > 0 or window_s == float("inf"):
        raise ValueError(
            f"tangent_window_s={window_s!r} must be a finite number of seconds > 0 "
            "(None: the exact derivative)"
        )
    w = max(1, round(window_s / dt))  # ticks

    def cut(i):
        start = i * chunk_ticks
        return (i > 0) & (start // w != (start - chunk_ticks) // w)

    return cut


def cut_tangents(tree, cut):
    """``tree`` with its value, and a zero derivative wherever ``cut`` (a traced bool) holds."""
    return jax.tree.map(lambda x: jnp.where(cut, jax.lax.stop_gradient(x), x), tree)


@jax.custom_jvp
def soft_clip(u, bound):
    """``clip(u, -bound, bound)`` whose derivative is that of ``bound * tanh(u / bound)``."""
    return jnp.clip(u, -bound, bound)


@soft_clip.defjvp
def _soft_clip_jvp(primals, tangents):
    u, bound = primals
    du, dbound = tangents
    r = u / bound
    t = jnp.tanh(r)
    slope = 1.0 - t * t
    return soft_clip(u, bound), slope * du + (t - r * slope) * dbound
