"""Tests of the optimiser drivers: gradient descent on scalarisations (finite differences,
failure masking), CMA-ES and NSGA-II (tiny simulator runs, synthetic problems with known
fronts, non-dominated sorting against the NumPy oracle, no recompilation)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fpid_jax as fj
import optimise as ev
from fpid_jax import trajectory as tr
from optimise import SearchSpace, from_params, hypervolume_2d, non_dominated
from optimise import gradient as gd

SPACE = SearchSpace(frozen={"alpha_i": 0.5})
REF = (1.0, 400.0)  # [RMSE m, TV] reference of the tiny simulator runs


@pytest.fixture(scope="module")
def line_scenario():
    """A 1.5 s straight-line flight in wind (0.5 s holds), float32."""
    return fj.make_scenario(tr.straight_line([0, 0, 1], [0.5, 0, 1], 1.0, hold_s=0.5), True)


# --- gradient driver ------------------------------------------------------------------------


@pytest.mark.slow  # float64 reverse mode, 11 calls (~50 s); simulate's FD test: default suite
def test_gradient_matches_finite_differences_and_driver_runs():
    """Gradient of each weight's Chebyshev value against central differences on a 1 s hover
    (float64, h = 1e-5); then the driver, which reuses the same compiled function, runs."""
    with jax.enable_x64(True):
        sc = fj.make_scenario(tr.hover([0.0, 0.0, 1.0], 1.0, dtype=jnp.float64), True)
        seeds = jnp.arange(2)
        z0 = from_params(SPACE, fj.paper_fpid(0.25, 0.75), jnp.float64)
        z = jnp.stack([z0, z0 + 0.2])
        weights = jnp.asarray([[0.3, 0.7], [0.8, 0.2]])
        ideal, nadir = jnp.asarray([0.0, 0.0]), jnp.asarray([0.2, 50.0])

        def vg(z):
            return gd.scalarised_value_and_grad(z, weights, ideal, nadir, sc, seeds, SPACE)

        values, grads, objs, n_failed = vg(z)
        assert np.all(np.isfinite(values)) and np.all(n_failed == 0)
        h, n = 1e-5, SPACE.n_free
        fd = np.zeros((2, n))
        for i in range(n):
            e = h * jnp.eye(n)[i][None]  # both points shifted
            fd[:, i] = (vg(z + e)[0] - vg(z - e)[0]) / (2 * h)
        np.testing.assert_allclose(grads, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())

        config = gd.GradientConfig(n_weights=2, steps=3, learning_rate=0.1)
        res = gd.run(sc, SPACE, seeds, config, z0=z0, ref=(0.2, 100.0), dtype=jnp.float64)
        assert res.archive.size == 2 * (config.steps + 1)
        assert res.archive.n_batches == config.steps + 1
        assert np.all(np.isfinite(res.hv)) and res.hv[-1] > 0
        assert np.all(np.diff(res.hv) >= 0)
        assert np.all(np.isfinite(res.state.z)) and int(res.state.count) == config.steps
        # normalisation came from the archive, not the placeholders
        assert float(res.state.nadir[1]) != 1.0
        # the steps did not recompile
        before = gd.scalarised_value_and_grad._cache_size(), gd._update._cache_size()
        gd.step(res.state, sc, SPACE, seeds, config)
        after = gd.scalarised_value_and_grad._cache_size(), gd._update._cache_size()
        assert after == before


def test_gradient_step_masks_failures():
    """A failed row (inf value) keeps its optimiser state and backtracks towards z_ok; a
    finite row takes the Adam step; nothing becomes NaN."""
    config = gd.GradientConfig(n_weights=2, learning_rate=0.1, clip_norm=1.0)
    state = gd.init(SPACE, jax.random.key(0), config)
    state = state._replace(z_ok=state.z - 1.0)
    grads = jnp.ones_like(state.z)
    values = jnp.asarray([1.0, jnp.inf])
    new = gd._update(state, grads, values, config)
    assert np.all(np.isfinite(new.z))
    np.testing.assert_allclose(new.z[1], state.z[1] - 0.5, rtol=1e-6)  # half way back
    np.testing.assert_allclose(new.z_ok[1], state.z_ok[1])
    np.testing.assert_allclose(new.z[0], state.z[0] - 0.1, rtol=1e-5)  # Adam's first step
    np.testing.assert_allclose(new.z_ok[0], state.z[0])
    for leaf_new, leaf_old in zip(
        jax.tree.leaves(new.opt_state), jax.tree.leaves(state.opt_state), strict=True
    ):
        np.testing.assert_array_equal(leaf_new[1], leaf_old[1])
        assert np.all(np.isfinite(leaf_new))


# --- flights counted as flown ---------------------------------------------------------------


def test_the_gradient_optimisers_take_the_surrogate_on_long_flights():
    """A problem on an 80-s flight differentiates by forward mode with the chosen surrogate;
    the exact derivative only when named; no flight flown."""
    sc = fj.paper_scenario()
    surrogate = {"mode": "forward", "surrogate": fj.sensitivity.SURROGATE}
    assert ev.Problem(sc, SPACE, jnp.arange(2), np.asarray(REF)).gradient.record() == surrogate
    exact = ev.Problem(sc, SPACE, jnp.arange(2), np.asarray(REF), derivative="exact")
    assert exact.gradient.record() == {"mode": "forward", "surrogate": None}
    with pytest.raises(ValueError, match="mode='sideways'"):
        ev.Problem(sc, SPACE, jnp.arange(2), np.asarray(REF), mode="sideways")


def test_a_smoothed_step_is_counted_as_the_flights_it_flies(line_scenario, monkeypatch):
    """Smoothed differences fly 2n + 1 copies of each of the W points on the S seeds: a step
    of the gradient driver is charged (2n + 1) W S flights in its progress and its archive,
    and a run on a budget stops within it, counted in flights flown."""
    real, flown = gd.evaluate, []

    def evaluate(scenario, space, z, seeds, tail):
        flown.append(z.shape[0] * seeds.shape[0])  # the flights of one call (at trace time)
        return real(scenario, space, z, seeds, tail)

    monkeypatch.setattr(gd, "evaluate", evaluate)
    gd.scalarised_value_and_grad.clear_cache()  # so that the call is traced through the spy
    reported = []
    problem = ev.Problem(
        line_scenario,
        SPACE,
        jnp.arange(2),
        np.asarray(REF),
        lambda phase, it, total, flights: reported.append(flights),
        mode="smoothed",
    )
    w, s, n = 2, 2, SPACE.n_free
    per_step = (2 * n + 1) * w * s
    budget = w * s + 3 * per_step - 1  # pays for the start and two steps, not three
    archive, _, info, _ = ev.optimise(problem, "gradient", budget, w, 0)
    assert info["steps"] == 2 and info["derivative"] == {"mode": "smoothed", "surrogate": None}
    assert flown == [per_step]
    assert reported == [w * s, per_step, per_step]
    assert ev.flights_flown(archive) == sum(reported) <= budget < sum(reported) + per_step
    assert archive.info["flights"].tolist() == [s] * w + [(2 * n + 1) * s] * 2 * w
    assert ev.min_budget("gradient", w, s, 2 * n + 1) == w * s + per_step


def test_the_polish_is_charged_the_flights_its_steps_fly(line_scenario, monkeypatch):
    """The hybrid's polish pays for its steps in flights flown: 8 S a step, (2n + 1) 8 S with
    smoothed differences (NSGA-II and the descent are stand-ins: no flight flown)."""
    from optimise import hybrid

    n, s, pop = SPACE.n_free, 2, 10
    f = np.linspace(0.0, 1.0, pop)
    evo = ev.Archive().append(
        np.zeros((pop, n)),
        np.stack([f, 1.0 - f], -1),
        {"n_failed": np.zeros(pop, int), "generation": np.zeros(pop, int)},
    )
    monkeypatch.setattr(hybrid, "drive_nsga2", lambda *a: ([("nsga2", evo)], {}))
    monkeypatch.setattr(hybrid, "descend", lambda *a, **k: ev.Archive())
    budget = pop * s + 3 * hybrid.POLISH_POINTS * s * (2 * n + 1) + 5
    left = budget - pop * s
    for mode, per_point in ((None, 1), ("smoothed", 2 * n + 1)):
        problem = ev.Problem(line_scenario, SPACE, jnp.arange(s), np.asarray(REF), mode=mode)
        _, info = hybrid.drive(problem, budget, pop, 0)
        assert info["polish_steps"] == left // (hybrid.POLISH_POINTS * s * per_point)
    assert info["polish_steps"] == 3


# --- NSGA-II pieces -------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_first_front_equals_numpy_non_dominated(seed):
    rng = np.random.default_rng(seed)
    f = rng.integers(0, 6, (40, 2)).astype(np.float32)  # many ties and duplicates
    f[rng.random(40) < 0.1] = np.inf
    rank = np.asarray(ev.non_dominated_rank(jnp.asarray(f)))
    np.testing.assert_array_equal(rank == 0, non_dominated(f))
    assert np.all(rank[~np.all(np.isfinite(f), -1)] == f.shape[0])
    # peeling: each front is the non-dominated set of what remains
    left = np.all(np.isfinite(f), -1)
    for r in range(rank[left].max() + 1):
        sub = np.where(left[:, None], f, np.inf)
        np.testing.assert_array_equal(rank == r, non_dominated(sub))
        left &= rank != r


def test_crowding_distance_hand_computed():
    f = jnp.asarray([[0.0, 4.0], [1.0, 2.0], [3.0, 1.0], [4.0, 0.0], [5.0, 5.0]])
    rank = ev.non_dominated_rank(f)
    np.testing.assert_array_equal(rank, [0, 0, 0, 0, 1])
    d = np.asarray(ev.crowding_distance(f, rank))
    assert np.isinf(d[0]) and np.isinf(d[3]) and np.isinf(d[4])
    np.testing.assert_allclose(d[1:3], [3 / 4 + 3 / 4, 3 / 4 + 2 / 4])


def test_hv_contribution_hand_computed_and_against_hypervolume():
    f = jnp.asarray(
        [[0.0, 4.0], [1.0, 2.0], [3.0, 1.0], [4.0, 0.0], [5.0, 5.0], [1.0, 2.0], [np.nan, 1.0]]
    )
    rank = ev.non_dominated_rank(f)
    c = np.asarray(ev.hv_contribution(f, rank))
    assert np.isinf(c[0]) and np.isinf(c[3]) and np.isinf(c[4])  # extremes (a lone point too)
    assert c[1] == 0.0 or c[5] == 0.0  # one of the duplicates contributes nothing
    np.testing.assert_allclose(c[2], (4 - 3) * (2 - 1))
    assert c[6] == 0.0
    # interior contributions are HV(front) - HV(front without the point), any far reference
    rng = np.random.default_rng(0)
    x = np.sort(rng.uniform(0, 1, 9))
    front = np.stack([x, 1 - np.sqrt(x)], -1)
    c = np.asarray(ev.hv_contribution(jnp.asarray(front), jnp.zeros(9, jnp.int32)))
    ref = (10.0, 10.0)
    full = hypervolume_2d(front, ref)
    for i in range(1, 8):
        np.testing.assert_allclose(
            c[i], full - hypervolume_2d(np.delete(front, i, 0), ref), rtol=1e-5
        )
    # against a reference point: exact for every point, extremes included; a point beyond
    # it gets minus its relative excess
    ref = (0.9, 0.95)
    c = np.asarray(ev.hv_contribution(jnp.asarray(front), jnp.zeros(9, jnp.int32), ref))
    full = hypervolume_2d(front, ref)
    for i in range(9):
        inside = front[i, 0] < ref[0] and front[i, 1] < ref[1]
        expect = (
            full - hypervolume_2d(np.delete(front, i, 0), ref)
            if inside
            else -np.sum(np.maximum(front[i] / ref - 1, 0))
        )
        np.testing.assert_allclose(c[i], expect, rtol=1e-5, atol=1e-7)
    assert (front[:, 0] >= ref[0]).any() or (front[:, 1] >= ref[1]).any()


def test_hypervolume_survival_is_greedy_least_contributor_removal():
    rng = np.random.default_rng(1)
    n = 8
    x = rng.uniform(0, 1, (2 * n, 2))
    f = np.stack([x[:, 0], 1 - x[:, 0] ** 0.5 + 0.05 * x[:, 1]], -1).astype(np.float32)
    state = ev.NSGA2State(jnp.asarray(x[:n]), jnp.asarray(f[:n]), None, None, jax.random.key(0))
    out = ev.nsga2_tell(state, jnp.asarray(x[n:]), jnp.asarray(f[n:]), "hypervolume")
    # brute force: whole fronts while they fit, then drop the least contributor one at a time
    rank = np.asarray(ev.non_dominated_rank(jnp.asarray(f)))
    keep = [i for i in range(2 * n) if rank[i] < np.sort(rank)[n - 1]]
    crit = [i for i in range(2 * n) if rank[i] == np.sort(rank)[n - 1]]
    ref = (1e3, 1e3)
    while len(keep) + len(crit) > n:
        loss = [
            hypervolume_2d(f[crit], ref) - hypervolume_2d(np.delete(f[crit], j, 0), ref)
            for j in range(len(crit))
        ]
        crit.pop(int(np.argmin(loss)))
    expect = {tuple(r) for r in f[keep + crit]}
    assert {tuple(r) for r in np.asarray(out.f)} == expect
    assert np.asarray(out.crowding).shape == (n,)
    # with a reference point: the same greedy removal of the least exact contribution, after
    # the points beyond the reference point (farthest first)
    ref = np.array([0.8, 1.0], np.float32)
    out = ev.nsga2_tell(state, jnp.asarray(x[n:]), jnp.asarray(f[n:]), "hypervolume", ref)
    crit = [i for i in range(2 * n) if rank[i] == np.sort(rank)[n - 1]]
    removals = len(keep) + len(crit) - n
    assert removals == 5 and np.sum(~np.all(f[crit] < ref, axis=1)) == 2  # both paths taken
    while len(keep) + len(crit) > n:
        fc = f[crit]
        out_box = ~np.all(fc < ref, axis=1)
        if out_box.any():
            excess = np.where(out_box, np.sum(np.maximum(fc / ref - 1, 0), axis=1), -np.inf)
            crit.pop(int(np.argmax(excess)))
            continue
        loss = [
            hypervolume_2d(fc, ref) - hypervolume_2d(np.delete(fc, j, 0), ref)
            for j in range(len(crit))
        ]
        crit.pop(int(np.argmin(loss)))
    assert {tuple(r) for r in np.asarray(out.f)} == {tuple(r) for r in f[keep + crit]}


def test_nsga2_config_refuses_unknown_survival():
    with pytest.raises(ValueError, match="survival='tournament'"):
        ev.NSGA2Config(survival="tournament")


def _zdt1(x):
    f1 = x[..., 0]
    g = 1.0 + 9.0 * jnp.mean(x[..., 1:], axis=-1)
    f2 = g * (1.0 - jnp.sqrt(f1 / g))
    return jnp.stack([f1, f2], -1), jnp.zeros(x.shape[:-1], jnp.int32)


ZDT1_HV = 0.1 + 2.0 / 3.0 + 0.11  # exact front, reference (1.1, 1.1)


def test_nsga2_zdt1_reaches_front_and_does_not_recompile():
    config = ev.NSGA2Config(population_size=40, generations=60, seed=1)
    res = ev.run_nsga2(_zdt1, 6, config, ref=(1.1, 1.1))
    assert res.hv.shape == (61,) and np.all(np.diff(res.hv) >= 0)
    assert res.hv[-1] > 0.98 * ZDT1_HV, res.hv[-1]
    # the jitted generation step compiled once
    assert ev.nsga2_step._cache_size() >= 1
    # another seed and length reuse it (only the operators are static)
    before = ev.nsga2_step._cache_size(), ev.nsga2_ask._cache_size()
    other = ev.run_nsga2(
        _zdt1, 6, ev.NSGA2Config(population_size=40, generations=5, seed=2), ref=(1.1, 1.1)
    )
    assert (ev.nsga2_step._cache_size(), ev.nsga2_ask._cache_size()) == before
    for r in (res, other):
        assert np.all((r.archive.params >= 0) & (r.archive.params <= 1))


def test_sms_emoa_survival_reaches_zdt1_front():
    config = ev.NSGA2Config(population_size=40, generations=60, seed=1, survival="hypervolume")
    res = ev.run_nsga2(_zdt1, 6, config, ref=(1.1, 1.1))
    assert np.all(np.diff(res.hv) >= 0)
    assert res.hv[-1] > 0.98 * ZDT1_HV, res.hv[-1]


def _quadratic(x):
    a, b = jnp.asarray([1.0, 0.0, 0.0]), jnp.asarray([0.0, 1.0, 0.0])
    a, b = (jnp.broadcast_to(v, x.shape) for v in (a, b))
    f = jnp.stack([jnp.sum((x - a) ** 2, -1), jnp.sum((x - b) ** 2, -1)], -1) / 2.0
    return f, jnp.zeros(x.shape[:-1], jnp.int32)


def test_cmaes_quadratic_reaches_front():
    """Two quadratics whose Pareto set is the segment from a to b; the front is
    f2 = (1 - sqrt(f1))^2 with |a - b|^2 / 2 = 1."""
    config = ev.CMAESConfig(n_weights=8, population_size=8, generations=40, std_init=0.5)
    res = ev.run_cmaes(_quadratic, 3, config, ref=(1.1, 1.1))
    assert np.all(np.diff(res.hv) >= 0) and np.all(np.isfinite(res.hv))
    t = np.linspace(0.0, 1.0, 2001)
    exact = hypervolume_2d(np.stack([t**2, (1 - t) ** 2], -1), (1.1, 1.1))
    assert res.hv[-1] > 0.97 * exact, (res.hv[-1], exact)
    # the front's parameters lie near the segment, spread along it
    x = res.archive.front().params
    off = np.abs(x[:, 2]) + np.abs(x[:, 0] + x[:, 1] - 1.0)
    assert np.median(off) < 0.05
    assert x[:, 0].max() - x[:, 0].min() > 0.7


# --- tiny simulator runs ----------------------------------------------------------------------


@pytest.mark.slow  # the driver is tested on a quadratic, on flights in the sharded test
def test_cmaes_on_simulator(line_scenario):
    obj = ev.simulator_objective(line_scenario, SPACE, jnp.arange(2))
    config = ev.CMAESConfig(n_weights=2, population_size=4, generations=3)
    res = ev.run_cmaes(obj, SPACE.n_free, config, ref=REF)
    assert res.archive.size == 2 * 4 * 3 and res.hv.shape == (3,)
    assert np.all(np.isfinite(res.hv)) and res.hv[-1] > 0
    assert np.all(np.diff(res.hv) >= 0)


@pytest.mark.slow  # ~20 s; the pareto job flies SMS-EMOA on the simulator in the default suite
def test_nsga2_on_simulator(line_scenario):
    obj = ev.simulator_objective(line_scenario, SPACE, jnp.arange(2))
    config = ev.NSGA2Config(population_size=8, generations=3)
    res = ev.run_nsga2(obj, SPACE.n_free, config, ref=REF, decode=ev.unit_to_z)
    assert res.archive.size == 8 * 4 and res.hv.shape == (4,)
    assert np.all(np.isfinite(res.hv)) and res.hv[-1] > 0
    assert np.all(np.diff(res.hv) >= 0)
    assert np.all(np.isfinite(res.archive.params))


_TWO_DEVICE_LOOP = """
import jax, jax.numpy as jnp
import fpid_jax as fj
from fpid_jax import trajectory as tr
import optimise as ev
from optimise import SearchSpace, gradient as gd
from optimise import simulator_objective, unit_to_z
assert jax.device_count() == 2
sc = fj.make_scenario(tr.hover([0.0, 0.0, 1.0], 0.3), True)
space, seeds = SearchSpace(), jnp.arange(2)
cfg = gd.GradientConfig(n_weights=4, steps=3)
state = gd.init(space, jax.random.key(0), cfg)
for _ in range(3):
    state, _ = gd.step(state, sc, space, seeds, cfg)
fn = simulator_objective(sc, space, seeds)
ev.run_nsga2(fn, space.n_free, ev.NSGA2Config(population_size=8, generations=3), (1.0, 400.0),
             decode=unit_to_z)
ev.run_cmaes(lambda z: fn(z), space.n_free, ev.CMAESConfig(n_weights=2, population_size=4,
             generations=3), (1.0, 400.0))
print(gd.scalarised_value_and_grad._cache_size(), gd._update._cache_size(),
      ev.nsga2_step._cache_size(), ev.evaluate._cache_size())
"""


@pytest.mark.slow  # a two-device subprocess compiling three drivers (~50 s)
def test_driver_loops_compile_once_when_sharded():
    """With the flights sharded over two devices, the outputs of one step come back sharded;
    feeding them to the next step must not compile the jitted pieces a second time."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    proc = subprocess.run(
        [sys.executable, "-c", _TWO_DEVICE_LOOP],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    # evaluate: one shape for NSGA-II (8 points), one for CMA-ES (2 x 4 = 8 points, reshaped)
    assert proc.stdout.split() == ["1", "1", "1", "1"]
