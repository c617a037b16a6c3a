"""Pareto indicators (minimisation): non-domination, exact 2-D hypervolume, the knee.

These run on the host in NumPy float64, outside the jitted inner loop: they see each
evaluated batch once (``optimise.nsga2`` has the jitted ranks and contributions of its
selection). Conventions:

- a row with any non-finite objective (a failed evaluation: ``inf``; or ``nan``) is never
  on a front and contributes no hypervolume;
- point ``a`` dominates ``b`` when ``a <= b`` in every objective and ``a < b`` in one; equal
  points do not dominate each other, so every copy of a non-dominated point is kept.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["hypervolume_2d", "knee_point", "non_dominated"]

_BLOCK = 512  # rows per block of the pairwise domination test (memory _BLOCK * n * M)


def _points(points, name: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1 and p.size == 0:
        p = p.reshape(0, 2)
    if p.ndim != 2:
        raise ValueError(f"{name} has shape {p.shape}; it must be (n, M)")
    return p


def non_dominated(points) -> np.ndarray:
    """Mask of the non-dominated rows (minimisation), exact.

    Args:
      points: ``(n, M)`` objective values.

    Returns:
      ``(n,)`` bool: True for every finite row that no other row dominates (duplicates of a
      non-dominated point are all True); False for dominated rows and for rows with a
      non-finite value. 2-D by sort and sweep in O(n log n), M-D pairwise in O(n^2 M).
    """
    p = _points(points)
    n, m = p.shape
    finite = np.all(np.isfinite(p), axis=1)
    out = np.zeros(n, bool)
    idx = np.flatnonzero(finite)
    q = p[idx]
    if q.shape[0] == 0:
        return out
    if m == 1:
        out[idx] = q[:, 0] == q[:, 0].min()
    elif m == 2:
        out[idx] = _non_dominated_2d(q)
    else:
        out[idx] = _non_dominated_pairwise(q)
    return out


def _non_dominated_2d(q: np.ndarray) -> np.ndarray:
    order = np.lexsort((q[:, 1], q[:, 0]))  # by f1, then f2
    f1, f2 = q[order, 0], q[order, 1]
    # Groups of equal f1: only the group's smallest f2 can survive, and only if it is below
    # every f2 of the groups with a smaller f1 (equal f2 there would dominate it).
    start = np.flatnonzero(np.r_[True, f1[1:] != f1[:-1]])
    group_min = np.minimum.reduceat(f2, start)
    before = np.r_[np.inf, np.minimum.accumulate(group_min)[:-1]]
    group = np.cumsum(np.r_[True, f1[1:] != f1[:-1]]) - 1
    keep = (f2 == group_min[group]) & (group_min[group] < before[group])
    mask = np.zeros(q.shape[0], bool)
    mask[order] = keep
    return mask


def _non_dominated_pairwise(q: np.ndarray) -> np.ndarray:
    mask = np.ones(q.shape[0], bool)
    for s in range(0, q.shape[0], _BLOCK):
        b = q[s : s + _BLOCK]  # candidates (B, M) against every row (n, M)
        le = np.all(q[None, :, :] <= b[:, None, :], axis=2)
        lt = np.any(q[None, :, :] < b[:, None, :], axis=2)
        mask[s : s + _BLOCK] = ~np.any(le & lt, axis=1)
    return mask


def hypervolume_2d(points, ref) -> float:
    """Exact hypervolume (area) dominated by ``points`` and bounded by ``ref`` (minimisation).

    Sort by the first objective and sweep: each point adds the rectangle between it, the
    reference's first coordinate and the best second coordinate seen so far. Points that do
    not strictly dominate ``ref`` in both coordinates (and non-finite rows) add nothing.

    Args:
      points: ``(n, 2)`` objective values (n may be 0).
      ref: ``(2,)`` reference point.

    Returns:
      The area as a Python float (0.0 for no contributing point).
    """
    p = _points(points)
    r = np.asarray(ref, dtype=np.float64)
    if p.shape[1] != 2 or r.shape != (2,):
        raise ValueError(f"points {p.shape} and ref {r.shape} must have shapes (n, 2) and (2,)")
    if not np.all(np.isfinite(r)):
        raise ValueError(f"ref={r.tolist()} must be finite")
    p = p[np.all(np.isfinite(p), axis=1) & np.all(p < r, axis=1)]
    if p.shape[0] == 0:
        return 0.0
    order = np.lexsort((p[:, 1], p[:, 0]))
    f1, f2 = p[order, 0], p[order, 1]
    best_before = np.r_[r[1], np.minimum.accumulate(f2)[:-1]]
    heights = np.maximum(best_before - f2, 0.0)
    return math.fsum((r[0] - f1) * heights)


def knee_point(front) -> int:
    """Index of the knee of a 2-D front: the point farthest from the line through its extremes.

    The finite non-dominated rows are normalised to [0, 1] per objective (by their own minimum
    and maximum; a zero span counts as 1). The extremes are the best-f1 and best-f2 points,
    i.e. (0, 1) and (1, 0) after normalisation; the knee is the point with the largest
    distance to the line through them on the side of the ideal point (the largest
    ``1 - f1' - f2'``). Ties go to the lowest index. Dominated and non-finite rows are never
    chosen.

    Args:
      front: ``(n, 2)`` objective values (usually a front; any rows are accepted).

    Returns:
      The index of the knee in ``front``.

    Raises:
      ValueError: if ``front`` has no finite row.
    """
    p = _points(front, "front")
    if p.shape[1] != 2:
        raise ValueError(f"front has shape {p.shape}; it must be (n, 2)")
    idx = np.flatnonzero(non_dominated(p))
    if idx.size == 0:
        raise ValueError("front has no finite point")
    q = p[idx]
    lo, hi = q.min(axis=0), q.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    f = (q - lo) / span
    return int(idx[np.argmax(1.0 - f[:, 0] - f[:, 1])])
