"""Tests of the Pareto utilities: non-domination against a brute-force oracle, exact 2-D
hypervolume against hand-computed fronts and pymoo, the knee, and the archive."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import fpid_jax as fj
from optimise import Archive, hv_history, hypervolume_2d, knee_point, non_dominated


def _brute_force(p):
    """O(n^2) oracle: finite rows that no finite row dominates."""
    p = np.asarray(p, np.float64)
    finite = np.all(np.isfinite(p), axis=1)
    out = np.zeros(len(p), bool)
    for i in range(len(p)):
        if not finite[i]:
            continue
        out[i] = not any(
            finite[j] and np.all(p[j] <= p[i]) and np.any(p[j] < p[i]) for j in range(len(p))
        )
    return out


# small integer grids make ties and duplicates common
_values = st.one_of(st.integers(0, 4).map(float), st.just(np.inf))


@given(
    st.integers(1, 3).flatmap(
        lambda m: hnp.arrays(
            np.float64, st.tuples(st.integers(0, 25), st.just(m)), elements=_values
        )
    )
)
def test_non_dominated_matches_brute_force_ties(points):
    np.testing.assert_array_equal(non_dominated(points), _brute_force(points))


@given(
    hnp.arrays(
        np.float64,
        st.tuples(st.integers(0, 40), st.sampled_from([2, 3])),
        elements=st.floats(-1e3, 1e3, allow_subnormal=False),
    )
)
def test_non_dominated_matches_brute_force_reals(points):
    np.testing.assert_array_equal(non_dominated(points), _brute_force(points))


def test_non_dominated_cases():
    p = np.array([[1, 3], [2, 2], [3, 1], [2, 2], [3, 3], [np.inf, 0], [0, np.nan], [1, 3]], float)
    np.testing.assert_array_equal(
        non_dominated(p), [True, True, True, True, False, False, False, True]
    )
    assert non_dominated(np.zeros((0, 2))).shape == (0,)
    np.testing.assert_array_equal(non_dominated([[5.0, 5.0]]), [True])
    np.testing.assert_array_equal(non_dominated([[np.inf, np.inf]]), [False])
    # equal f1, different f2: the larger f2 is dominated; equal f2 with larger f1 too
    np.testing.assert_array_equal(non_dominated([[1, 2], [1, 1], [2, 1]]), [False, True, False])
    # the pairwise path (block boundary) against the oracle
    rng = np.random.default_rng(0)
    q = rng.integers(0, 6, (700, 3)).astype(float)
    np.testing.assert_array_equal(non_dominated(q), _brute_force(q))
    with pytest.raises(ValueError, match=r"must be \(n, M\)"):
        non_dominated(np.zeros((2, 2, 2)))


def test_hypervolume_hand_computed():
    assert hypervolume_2d([[1, 3], [2, 2], [3, 1]], [4, 4]) == 6.0
    # order and duplicates do not matter
    assert hypervolume_2d([[3, 1], [2, 2], [1, 3], [2, 2], [3, 1]], [4, 4]) == 6.0
    # a dominated point adds nothing
    assert hypervolume_2d([[1, 3], [2, 2], [3, 1], [3, 3]], [4, 4]) == 6.0
    # single point
    assert hypervolume_2d([[1, 2]], [4, 4]) == 6.0
    # outside the reference box, on its boundary, and failures: nothing
    assert hypervolume_2d([[1, 3], [5, 0], [0, 4], [4, 0], [np.inf, 0], [np.nan, 1]], [4, 4]) == 3.0
    assert hypervolume_2d([[5, 5]], [4, 4]) == 0.0
    # empty
    assert hypervolume_2d(np.zeros((0, 2)), [1, 1]) == 0.0
    assert hypervolume_2d([], [1, 1]) == 0.0
    # ties in one coordinate
    assert hypervolume_2d([[1, 2], [1, 1], [2, 1]], [3, 3]) == 4.0
    assert isinstance(hypervolume_2d([[1, 3]], [4, 4]), float)
    with pytest.raises(ValueError, match="shapes"):
        hypervolume_2d([[1, 2, 3]], [4, 4])
    with pytest.raises(ValueError, match="must be finite"):
        hypervolume_2d([[1, 2]], [np.inf, 4])


@pytest.mark.parametrize("seed", range(5))
def test_hypervolume_matches_pymoo(seed):
    from pymoo.indicators.hv import HV

    rng = np.random.default_rng(seed)
    n = rng.integers(1, 60)
    if seed % 2:  # a true front: points on a convex curve
        t = np.sort(rng.uniform(0, 1, n))
        pts = np.stack([t, (1 - np.sqrt(t)) ** 2], -1) * rng.uniform(0.5, 3, 2)
    else:  # random clouds, some outside the reference box
        pts = rng.normal(0, 1, (n, 2))
    ref = np.array([1.5, 1.2])
    inside = pts[np.all(pts < ref, axis=1)]
    expect = HV(ref_point=ref)(inside) if len(inside) else 0.0
    np.testing.assert_allclose(hypervolume_2d(pts, ref), expect, rtol=1e-12, atol=0.0)


def test_knee_point():
    # symmetric convex front: the middle point is the knee
    t = np.linspace(0, 1, 11)
    # a quarter circle bulging to the ideal (0, 0), symmetric about f1 = f2
    front = 1.0 - np.stack([np.cos(t * np.pi / 2), np.sin(t * np.pi / 2)], -1)
    assert knee_point(front) == 5
    rng = np.random.default_rng(1)
    perm = rng.permutation(11)
    assert knee_point(front[perm]) == int(np.flatnonzero(perm == 5)[0])
    # scaling an objective does not move the knee (normalisation)
    assert knee_point(front * [100.0, 0.01]) == 5
    # dominated and failed rows are never chosen
    extra = np.array([[0.5, 0.5], [-np.inf, -np.inf], [np.inf, 0.0]])
    assert knee_point(np.concatenate([front, extra])) == 5
    assert knee_point([[1.0, 2.0]]) == 0
    assert knee_point([[1.0, 2.0], [2.0, 1.0]]) == 0  # tie: lowest index
    with pytest.raises(ValueError, match="no finite point"):
        knee_point([[np.inf, 1.0]])


def test_archive_keeps_everything_and_front():
    ar = Archive()
    assert len(ar) == 0 and ar.n_batches == 0 and len(ar.front()) == 0
    np.testing.assert_array_equal(hv_history(ar, [4, 4]), np.zeros(0))
    z1 = np.arange(6.0).reshape(3, 2)
    ar1 = ar.append(z1, [[3, 3], [1, 3], [np.inf, np.inf]], {"n_failed": [0, 0, 2]})
    ar2 = ar1.append(z1 + 10, [[2, 2], [3, 1], [3.5, 3.5]], {"n_failed": [0, 0, 0]})
    assert len(ar) == 0 and len(ar1) == 3  # append returns a new archive
    assert len(ar2) == 6 and ar2.n_batches == 2
    np.testing.assert_array_equal(ar2.batch, [0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(ar2.info["n_failed"], [0, 0, 2, 0, 0, 0])
    front = ar2.front()
    np.testing.assert_array_equal(front.objectives, [[1, 3], [2, 2], [3, 1]])
    np.testing.assert_array_equal(front.params, [[2, 3], [10, 11], [12, 13]])
    np.testing.assert_array_equal(front.batch, [0, 1, 1])
    np.testing.assert_array_equal(front.info["n_failed"], [0, 0, 0])
    np.testing.assert_array_equal(hv_history(ar2, [4, 4]), [3.0, 6.0])
    # an empty batch still counts as a batch
    ar3 = ar2.append(np.zeros((0, 2)), np.zeros((0, 2)), {"n_failed": np.zeros(0)})
    assert ar3.n_batches == 3 and len(ar3) == 6
    np.testing.assert_array_equal(hv_history(ar3, [4, 4]), [3.0, 6.0, 6.0])


def test_archive_pytree_params_and_batch_shapes():
    g = fj.FPIDGains(*(jnp.full((2, 3), float(i)) for i in range(8)))
    objs = np.random.default_rng(2).uniform(size=(2, 3, 2))
    ar = Archive().append(g, objs, {"n_failed": np.zeros((2, 3), int)})
    assert isinstance(ar.params, fj.FPIDGains) and ar.params.k_p.shape == (6,)
    np.testing.assert_array_equal(ar.objectives, objs.reshape(6, 2))
    ar = ar.append(g, objs, {"n_failed": np.zeros((2, 3), int)})
    assert ar.params.alpha_d.shape == (12,) and isinstance(ar.params.k_p, np.ndarray)
    sel = ar.select(np.array([0, 7]))
    np.testing.assert_array_equal(sel.batch, [0, 1])
    with pytest.raises(ValueError, match="pytree structure"):
        ar.append(np.zeros((6, 6)), objs.reshape(6, 2), {"n_failed": np.zeros(6)})
    with pytest.raises(ValueError, match="info names"):
        ar.append(g, objs)
    with pytest.raises(ValueError, match="columns"):
        ar.append(g, objs[..., :1], {"n_failed": np.zeros((2, 3), int)})
    with pytest.raises(ValueError, match="batch shape"):
        ar.append(g, objs[:1], {"n_failed": np.zeros((1, 3), int)})


def test_hv_history_non_decreasing_and_final():
    rng = np.random.default_rng(3)
    ar = Archive()
    for _ in range(6):
        pts = rng.uniform(0, 1, (8, 2))
        pts[0] = np.inf  # a failure in every batch
        ar = ar.append(np.zeros((8, 1)), pts)
    h = hv_history(ar, [1.0, 1.0])
    assert h.shape == (6,) and np.all(np.diff(h) >= 0)
    assert h[-1] == hypervolume_2d(ar.objectives, [1.0, 1.0])
    assert h[-1] == hypervolume_2d(ar.front().objectives, [1.0, 1.0])
