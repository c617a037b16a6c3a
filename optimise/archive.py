"""Every evaluation of an optimisation run: the :class:`Archive`, and its hypervolume
history. NumPy float64 on the host, outside the jitted loop."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import numpy as np

from .indicators import hypervolume_2d, non_dominated

__all__ = ["Archive", "EvolutionResult", "append_generation", "hv_history"]


def _rows(tree, batch_shape, name):
    """Flatten the leading ``batch_shape`` of every leaf into one row axis (NumPy copies)."""
    n = math.prod(batch_shape)

    def f(x):
        x = np.array(x)
        if x.shape[: len(batch_shape)] != batch_shape:
            raise ValueError(
                f"{name} leaf of shape {x.shape} does not start with the batch "
                f"shape {batch_shape} of the objectives"
            )
        return x.reshape((n,) + x.shape[len(batch_shape) :])

    return jax.tree.map(f, tree)


def _concat(a, b):
    return jax.tree.map(lambda x, y: np.concatenate([x, y], axis=0), a, b)


@dataclasses.dataclass(frozen=True, eq=False)
class Archive:
    """Every evaluation of a run, in order, as an immutable value (``append`` returns a new one).

    Attributes:
      params: pytree of NumPy arrays with leading axis ``(n,)`` (e.g. ``z`` ``(n, n_free)`` or
        ``FPIDGains`` with ``(n,)`` leaves); ``None`` while empty.
      objectives: ``(n, M)`` float64 objective values (minimised; inf for failures).
      batch: ``(n,)`` int, the index of the ``append`` call each row came from.
      info: ``{name: (n, ...) array}``, extra per-row data (e.g. ``n_failed``).
      n_batches: number of ``append`` calls (an empty batch counts).
    """

    params: Any = None
    objectives: np.ndarray | None = None
    batch: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))
    info: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)
    n_batches: int = 0

    @property
    def size(self) -> int:
        """Number of evaluations kept."""
        return 0 if self.objectives is None else int(self.objectives.shape[0])

    def __len__(self) -> int:
        return self.size

    def append(self, params, objectives, info: Mapping[str, Any] | None = None) -> Archive:
        """A new archive with one more batch of evaluations.

        Args:
          params: pytree whose leaves have the batch shape of ``objectives`` as leading axes.
          objectives: ``(..., M)`` objective values of the batch.
          info: optional ``{name: array-like}`` (each value one array) with the same leading
            batch shape; the same names at every append.

        Returns:
          The archive with the batch's ``prod(...)`` rows added after the existing ones.
        """
        obj = np.array(objectives, dtype=np.float64)
        if obj.ndim < 1:
            raise ValueError(f"objectives has shape {obj.shape}; it must be (..., M)")
        batch_shape = obj.shape[:-1]
        obj = obj.reshape(-1, obj.shape[-1])
        params = _rows(params, batch_shape, "params")
        info = {
            k: _rows(np.asarray(v), batch_shape, f"info[{k!r}]")
            for k, v in dict(info or {}).items()
        }
        b = np.full(obj.shape[0], self.n_batches, np.int64)
        if self.objectives is None:
            return Archive(params, obj, b, info, self.n_batches + 1)
        if obj.shape[1] != self.objectives.shape[1]:
            raise ValueError(
                f"objectives have {obj.shape[1]} columns; the archive has "
                f"{self.objectives.shape[1]}"
            )
        if jax.tree.structure(params) != jax.tree.structure(self.params):
            raise ValueError("params have a different pytree structure from the archive's")
        if set(info) != set(self.info):
            raise ValueError(
                f"info names {sorted(info)} differ from the archive's {sorted(self.info)}"
            )
        return Archive(
            _concat(self.params, params),
            np.concatenate([self.objectives, obj]),
            np.concatenate([self.batch, b]),
            {k: np.concatenate([self.info[k], info[k]]) for k in info},
            self.n_batches + 1,
        )

    def select(self, rows) -> Archive:
        """The archive restricted to ``rows`` (a bool mask or integer indices), in that order."""
        if self.objectives is None:
            return self
        rows = np.asarray(rows)
        take = lambda x: x[rows]  # noqa: E731
        return Archive(
            jax.tree.map(take, self.params),
            self.objectives[rows],
            self.batch[rows],
            {k: v[rows] for k, v in self.info.items()},
            self.n_batches,
        )

    def front_mask(self) -> np.ndarray:
        """``(n,)`` bool, the non-dominated rows (failures excluded)."""
        if self.objectives is None:
            return np.zeros(0, bool)
        return non_dominated(self.objectives)

    def front(self) -> Archive:
        """The non-dominated rows (params, objectives, batch, info), in archive order."""
        return self.select(self.front_mask())


def hv_history(archive: Archive, ref) -> np.ndarray:
    """Hypervolume of everything evaluated up to and including each batch.

    Args:
      archive: the archive (2 objectives).
      ref: ``(2,)`` reference point.

    Returns:
      ``(n_batches,)`` float64, non-decreasing.
    """
    out = np.zeros(archive.n_batches)
    if archive.objectives is None:
        return out
    front = np.zeros((0, archive.objectives.shape[1]))
    for k in range(archive.n_batches):
        front = np.concatenate([front, archive.objectives[archive.batch == k]])
        front = front[non_dominated(front)]
        out[k] = hypervolume_2d(front, ref)
    return out


class EvolutionResult(NamedTuple):
    """What the evolutionary drivers return.

    Attributes:
      archive: every evaluation in order, one batch per generation (params: the searched
        vectors ``(n, n_dims)``; info: ``n_failed`` and ``generation``).
      hv: ``(n_batches,)`` hypervolume of the archive front after each generation
        (NSGA-II: ``generations + 1`` entries, entry 0 the initial population; CMA-ES:
        ``generations`` entries); non-decreasing.
    """

    archive: Archive
    hv: np.ndarray


def append_generation(archive: Archive, x, objs, n_failed, gen: int) -> Archive:
    """``archive`` with one generation of evaluations ``x (..., n)``, ``objs (..., M)``."""
    x, objs = np.asarray(x), np.asarray(objs)
    batch = objs.shape[:-1]
    return archive.append(
        x,
        objs,
        {
            "n_failed": np.broadcast_to(np.asarray(n_failed), batch),
            "generation": np.full(batch, gen),
        },
    )
