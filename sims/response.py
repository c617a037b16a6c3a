"""The shape of step responses: overshoot, rise time, settling time and oscillations per step
of a piecewise-constant reference (the paper's eight waypoints), from recorded flights.

Per step (a change of the set-point, held until the next one) and per axis whose set-point
moves by at least ``MIN_STEP_M``, with ``d`` the step and ``e(t) = p(t) - target`` the error
while the step is held:

- overshoot: the largest excursion past the target in the step's direction, in % of ``|d|``
  (0 if the response never passes it);
- rise time: from the first 10 % to the first 90 % of the step, s (inf if 90 % is never
  reached within the hold);
- settling time: from the step to the last instant the error is outside ``SETTLE_BAND`` of
  ``|d|``, s (inf if it is still outside at the end of the hold);
- oscillations (``crossings``): how many times the response goes from one side of the band
  ``+-SETTLE_BAND |d|`` around the target to the other (time inside the band is skipped, so
  noise and wind within it do not count): 0 for a response that never overshoots by more
  than the band, 1 for one overshoot that settles from above, 2 for an overshoot and an
  undershoot, and so on.

Pure NumPy on arrays; batched over any leading axes of the positions.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["MIN_STEP_M", "SETTLE_BAND", "StepShape", "step_responses", "steps_of"]

MIN_STEP_M = 0.5  # m: the paper's horizontal steps are 1 m, its vertical ones 0.2 m
SETTLE_BAND = 0.05  # of the step: 5 cm on the paper's 1 m steps


class StepShape(NamedTuple):
    """Shape metrics of every (step, axis) pair: arrays of shape ``lead + (n_pairs,)``.

    Attributes:
      overshoot_pct, rise_s, settling_s, crossings: see the module docstring.
      step: (n_pairs,) index of the step in the reference.
      axis: (n_pairs,) axis 0, 1, 2 (x, y, z).
    """

    overshoot_pct: np.ndarray
    rise_s: np.ndarray
    settling_s: np.ndarray
    crossings: np.ndarray
    step: np.ndarray
    axis: np.ndarray


def steps_of(ref: np.ndarray, min_step: float = MIN_STEP_M) -> list[tuple[int, int, int, float]]:
    """``(start tick, end tick, axis, step size)`` of every set-point change of the (n, 3)
    reference whose size on an axis is at least ``min_step``."""
    ref = np.asarray(ref, float)
    change = np.flatnonzero(np.any(np.abs(np.diff(ref, axis=0)) > 1e-9, axis=1)) + 1
    bounds = list(change) + [ref.shape[0]]
    out = []
    for i, start in enumerate(bounds[:-1]):
        end = bounds[i + 1]
        d = ref[start] - ref[start - 1]
        out += [(int(start), int(end), a, float(d[a])) for a in range(3) if abs(d[a]) >= min_step]
    return out


def step_responses(
    pos: np.ndarray, ref: np.ndarray, dt: float, min_step: float = MIN_STEP_M
) -> StepShape:
    """Shape metrics of the recorded positions ``pos`` (..., n, 3) against the reference
    ``ref`` (n, 3) sampled every ``dt`` seconds."""
    pos = np.asarray(pos, float)
    steps = steps_of(ref, min_step)
    if not steps:
        raise ValueError(f"the reference has no set-point step of at least {min_step:g} m")
    cols = {k: [] for k in ("overshoot_pct", "rise_s", "settling_s", "crossings")}
    for start, end, a, d in steps:
        target = ref[start, a]
        x = (pos[..., start:end, a] - target) * np.sign(d) / abs(d)  # -1 at the start, 0 done
        t = np.arange(end - start) * dt
        cols["overshoot_pct"].append(100.0 * np.maximum(x.max(-1), 0.0))
        cols["rise_s"].append(_first(x >= -0.1, t) - _first(x >= -0.9, t))
        outside = np.abs(x) > SETTLE_BAND
        last_out = np.where(
            outside.any(-1), (end - start - 1) - np.argmax(outside[..., ::-1], -1), -1
        )
        settle = np.where(outside[..., -1], np.inf, (last_out + 1) * dt)
        cols["settling_s"].append(settle)
        cols["crossings"].append(_band_crossings(x, SETTLE_BAND))
    pairs = np.array([(i, a) for i, (_, _, a, _) in enumerate(steps)])
    return StepShape(*(np.stack(cols[k], -1) for k in cols), step=pairs[:, 0], axis=pairs[:, 1])


def _first(cond: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The first time ``cond`` holds along the last axis (inf if never)."""
    hit = cond.any(-1)
    return np.where(hit, t[np.argmax(cond, -1)], np.inf)


def _band_crossings(x: np.ndarray, band: float) -> np.ndarray:
    """Transitions between ``x > band`` and ``x < -band`` along the last axis, ignoring the
    time spent inside the band."""
    side = np.where(x > band, 1, np.where(x < -band, -1, 0))
    out = np.zeros(x.shape[:-1], int)
    for idx in np.ndindex(*x.shape[:-1]):
        s = side[idx]
        s = s[s != 0]
        out[idx] = int(np.count_nonzero(s[1:] != s[:-1]))
    return out
