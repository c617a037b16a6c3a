"""How a wind model's numbers are fitted on one fold's training cells (``python -m lab
calibrate-wind``, ``lab.calibrate_wind``): the flights, and the two strategies.

- :class:`Joint`: every parameter at once. A global random design is flown once over all
  11 cells (a candidate's flights do not depend on the fold); each fold picks its best
  candidate on its training cells and refines it by two local rounds flown for that fold
  alone (``LOCAL_HALF_WIDTHS``).
- :class:`Staged`: two stages, for a model whose last parameter does one job (the
  ``fan-jet-buffet``'s buffeting, which shakes what the motion capture sees and so the
  command's TV, not where the drone is). Stage 1 fits the other parameters (the jet) as
  :class:`Joint` does, with the last one held at its default (no buffeting), on the wind
  objective; stage 2, with the jet fixed at the fold's stage-1 best, fits the last parameter
  alone: a grid of ``STAGE2_GRID`` values over its box, then ``STAGE2_REFINE`` values within
  one grid step of the grid's best, on its own objective (a stage-2 variant: the wind
  objective, or one weighting the TV rises more). Still at most four numbers fitted.

A fit sees a fold through ``objective(cells) -> loss``, ``loss(rm, tv, ok) -> (P,)`` of P
candidates' cell means; every candidate flown is kept in ``seen`` (what the model can reach).
Stage 1 and the stage-2 grid do not depend on the stage-2 variant: the variants of one model
share them (:class:`StageOne`), so they differ only by their stage-2 choice.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import jax
import numpy as np

import fpid_jax as fj
from fpid_jax.control import PAPER_CELLS, paper_cells
from fpid_jax.params import WIND
from fpid_jax.wind_models import PEAK_MPS, WIND_MODELS, build_wind
from lab.calibrate import local_box, sample_box

__all__ = [
    "LOCAL_HALF_WIDTHS",
    "STAGE2_GRID",
    "STAGE2_REFINE",
    "Flyer",
    "Joint",
    "Pool",
    "StageOne",
    "Staged",
]

LOCAL_HALF_WIDTHS = (0.125, 0.05)  # the local rounds, as in the no-wind fit
STAGE2_GRID = 24  # the staged fit's grid over the last parameter's box, endpoints included
STAGE2_REFINE = 8  # then as many values within one grid step of the grid's best

Loss = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


class Pool:
    """Candidates flown (``points``: name -> (P,)) and their cell means (P, 11)."""

    def __init__(self, names):
        self.points = {k: np.empty(0) for k in names}
        self.rm = np.empty((0, len(PAPER_CELLS)))
        self.tv = np.empty((0, len(PAPER_CELLS)))
        self.ok = np.empty(0, bool)

    def add(self, pts, rm, tv, ok):
        self.points = {k: np.concatenate([self.points[k], pts[k]]) for k in self.points}
        self.rm, self.tv = np.concatenate([self.rm, rm]), np.concatenate([self.tv, tv])
        self.ok = np.concatenate([self.ok, ok])

    def copy(self) -> Pool:
        new = Pool(self.points)
        new.add(self.points, self.rm, self.tv, self.ok)
        return new

    def point(self, i) -> dict:
        return {k: float(v[i]) for k, v in self.points.items()}

    def best(self, loss: Loss) -> tuple[int, float]:
        """The index of the candidate of lowest ``loss`` and that loss (taken on its row
        alone, as a record reports it)."""
        i = int(np.argmin(loss(self.rm, self.tv, self.ok)))
        return i, float(loss(self.rm[i : i + 1], self.tv[i : i + 1], self.ok[i : i + 1])[0])


class Flyer:
    """Flies a model's candidates (the names of ``fixed`` held at their values) over the 11
    cells with common ``seeds``; every candidate flown joins ``seen`` (all the model's names)."""

    def __init__(
        self,
        base: fj.Scenario,
        model: str,
        seeds,
        seen: Pool,
        fixed: Mapping[str, float] | None = None,
    ):
        self.base, self.model, self.seeds, self.seen = base, model, seeds, seen
        self.fixed = dict(fixed or {})

    def full(self, pts: Mapping) -> dict:
        n = len(next(iter(pts.values())))
        return {**{k: np.full(n, v) for k, v in self.fixed.items()}, **pts}

    def __call__(self, pts: Mapping):
        """Cell means (P, 11) of RMSE and TV of candidates ``pts`` and whether all their
        flights were ok (P,)."""
        full = self.full(pts)
        wind = build_wind(
            {"model": self.model, **{k: np.asarray(v) for k, v in full.items()}},
            self.base.reference.p.dtype,
        )
        wind = jax.tree.map(lambda a: a[:, None], wind)  # the candidates over the cells
        m = fj.simulate(fj.scenario.with_wind(self.base, wind), paper_cells(), self.seeds)
        m = jax.tree.map(np.asarray, m)
        out = m.rmse.mean(-1), m.tv.mean(-1), np.all(m.status == 0, axis=(-1, -2))
        self.seen.add(full, *out)
        return out

    def feasible(self, rng, n: int, box: dict) -> dict:
        """``n`` random candidates of ``box`` whose wind peaks at most ``PEAK_MPS``."""
        peak = WIND_MODELS[self.model].peak
        out = {k: np.empty(0) for k in box}
        while len(next(iter(out.values()))) < n:
            pts = sample_box(rng, n, box, WIND)
            keep = np.asarray(peak(self.full(pts))) <= PEAK_MPS
            out = {k: np.concatenate([out[k], pts[k][keep]]) for k in box}
        return {k: v[:n] for k, v in out.items()}


class Joint:
    """Every parameter of ``box`` at once: the global design, then each fold's local rounds
    (its own pool, so no fold picks among candidates another fold placed)."""

    def __init__(
        self,
        flyer: Flyer,
        box: dict,
        n_global: int,
        n_local: int,
        rng,
        objective: Callable[[list], Loss],
    ):
        self.flyer, self.box, self.n_local, self.rng = flyer, box, n_local, rng
        self.objective, self.seen = objective, flyer.seen
        self.pool = Pool(box)
        pts = flyer.feasible(rng, n_global, box)
        self.pool.add(pts, *flyer(pts))

    def fold(self, train) -> tuple[dict, float, np.ndarray, np.ndarray]:
        """The fold's best candidate on ``train``: its values, loss and cell means rm, tv."""
        loss = self.objective(train)
        pool = self.pool.copy()
        best, value = pool.best(loss)
        for half in LOCAL_HALF_WIDTHS:
            if not (self.n_local and math.isfinite(value)):
                break
            pts = self.flyer.feasible(
                self.rng, self.n_local, local_box(pool.point(best), self.box, half, WIND)
            )
            pool.add(pts, *self.flyer(pts))
            best, value = pool.best(loss)
        return pool.point(best), value, pool.rm[best], pool.tv[best]


class StageOne:
    """What a staged fit's variants share: stage 1 (the jet, ``last`` held at its default)
    and the stage-2 grid flown at each fold's jet, both kept by training cells."""

    def __init__(
        self,
        base,
        model: str,
        last: str,
        seeds,
        n_global: int,
        n_local: int,
        rng,
        objective: Callable[[list], Loss],
    ):
        names = WIND_MODELS[model].params
        self.last, self.seen = last, Pool(names)
        self.jet_names = [k for k in names if k != last]
        still = Flyer(base, model, seeds, self.seen, {last: WIND[last].default})
        self.flyer = Flyer(base, model, seeds, self.seen)
        self.joint = Joint(
            still, {k: WIND[k].box for k in self.jet_names}, n_global, n_local, rng, objective
        )
        self._jets, self._grids = {}, {}

    def jet(self, train) -> dict:
        """The fold's stage-1 jet (the values of every name but ``last``)."""
        key = tuple(train)
        if key not in self._jets:
            self._jets[key] = self.joint.fold(train)[0]
        return self._jets[key]

    def grid(self, train) -> Pool:
        """The stage-2 grid over ``last``'s box, flown at the fold's jet."""
        key = tuple(train)
        if key not in self._grids:
            lo, hi = WIND[self.last].box
            pool = Pool(self.seen.points)
            pts = self.at_jet(train, np.linspace(lo, hi, STAGE2_GRID))
            pool.add(pts, *self.flyer(pts))
            self._grids[key] = pool
        return self._grids[key]

    def at_jet(self, train, values) -> dict:
        jet = self.jet(train)
        return {**{k: np.full(len(values), jet[k]) for k in self.jet_names}, self.last: values}


class Staged:
    """One stage-2 variant of a staged fit: ``objective`` chooses ``last`` at the fold's jet.
    Its ``seen`` is what it flew: the shared stage 1 and grids, and its own refinements."""

    def __init__(self, shared: StageOne, objective: Callable[[list], Loss]):
        self.shared, self.objective = shared, objective
        f = shared.flyer
        self.flyer = Flyer(f.base, f.model, f.seeds, Pool(shared.seen.points))

    @property
    def seen(self) -> Pool:
        pool, own = self.shared.seen.copy(), self.flyer.seen
        pool.add(own.points, own.rm, own.tv, own.ok)
        return pool

    def fold(self, train) -> tuple[dict, float, np.ndarray, np.ndarray]:
        """The fold's best candidate on ``train``: its values, loss and cell means rm, tv."""
        s, loss = self.shared, self.objective(train)
        pool = s.grid(train).copy()
        best, value = pool.best(loss)
        if STAGE2_REFINE and math.isfinite(value):
            lo, hi = WIND[s.last].box
            step = (hi - lo) / (STAGE2_GRID - 1)
            centre = pool.points[s.last][best]
            fine = np.linspace(centre - step, centre + step, STAGE2_REFINE + 2)[1:-1]
            fine = np.unique(np.clip(fine, lo, hi))
            fine = fine[~np.isin(fine, pool.points[s.last])]
            if fine.size:
                pts = s.at_jet(train, fine)
                pool.add(pts, *self.flyer(pts))
                best, value = pool.best(loss)
        return pool.point(best), value, pool.rm[best], pool.tv[best]
