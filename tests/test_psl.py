"""Pareto set learning (optimise.psl) and the equal-wall-time comparison's bookkeeping
(lab.bench.spaces): the Bezier model's algebra, the start's fit, a tiny run through the
simulator that improves its scalarisations, the simulator clock, and the targets' rules on
made-up runs."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

import fpid_jax as fj
import optimise as op
from fpid_jax.trajectory import first_seconds, paper
from lab.bench.spaces import _targets
from optimise import psl


def test_bernstein_is_a_partition_of_unity_and_the_knob_interpolates_its_ends():
    t = np.linspace(0, 1, 11)
    b = psl.bernstein(t)
    np.testing.assert_allclose(b.sum(-1), 1.0, atol=1e-15)
    assert np.all(b >= 0)
    theta = np.arange(12.0).reshape(4, 3)
    np.testing.assert_allclose(psl.knob_points(theta, 0.0), theta[0])
    np.testing.assert_allclose(psl.knob_points(theta, 1.0), theta[-1])


def test_trade_off_weights_match_the_simplex_weights():
    n = 9
    np.testing.assert_allclose(
        psl.trade_off_weights(np.arange(n) / (n - 1)), op.weights_on_simplex(n), atol=1e-12
    )


def test_the_start_fits_points_on_a_curve():
    """Front points on a known cubic curve, each placed at its ray's trade-off: the fit
    returns that curve."""
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(4, 5))
    a = rng.uniform(0.02, math.pi / 2 - 0.02, 40)
    objs = np.stack([np.cos(a), np.sin(a)], -1)  # normalised front: t = a / (pi / 2)
    objs = np.concatenate([objs, [[0.0, 1.0], [1.0, 0.0]]])  # the ideal and nadir corners
    t = np.arctan2(objs[:, 1], objs[:, 0]) / (math.pi / 2)
    z = psl.knob_points(theta, t)
    np.testing.assert_allclose(psl.fit_curve(z, objs), theta, atol=1e-2)


@pytest.mark.slow  # compiles forward-mode derivatives of a flight (~15 s cold)
def test_a_tiny_run_learns_and_times_its_simulator_calls():
    sc = fj.make_scenario(first_seconds(paper(dtype=jnp.float32), 2.0, 0.01), True)
    space = op.SearchSpace(frozen={"alpha_i": 0.5, "k_i": 0.1})
    problem = op.Problem(sc, space, jnp.arange(2), np.array([1.0, 50.0]))
    phases, info = psl.drive(problem, budget=8 * 2 * 4, population=8, seed=0)
    ((name, archive),) = phases
    assert name == "psl" and info["steps"] == 3
    assert np.asarray(info["knob"]).shape == (psl.CONTROL_POINTS, space.n_free)
    assert archive.size == 8 * 4 and np.all(np.isfinite(archive.objectives))
    assert problem.clock["calls"] == 4 and problem.clock["sim_s"] > 0


def test_smoothed_steps_are_charged_what_they_fly_and_stop_at_the_budget():
    """With smoothed differences each psl step flies (2n + 1) W S flights: the driver takes
    as many steps as its budget pays for in those, and its archive and progress say so."""
    sc = fj.make_scenario(first_seconds(paper(dtype=jnp.float32), 1.0, 0.01), True)
    space = op.SearchSpace(frozen={"alpha_i": 0.5, "k_i": 0.1, "alpha_d": 0.5})
    reported = []
    problem = op.Problem(
        sc,
        space,
        jnp.arange(2),
        np.array([1.0, 50.0]),
        lambda phase, it, total, flights: reported.append(flights),
        mode="smoothed",
    )
    w, s, n = 4, 2, space.n_free
    per_step = (2 * n + 1) * w * s
    budget = w * s + 2 * per_step + per_step // 2
    phases, info = psl.drive(problem, budget, population=w, seed=0)
    archive, _ = op.combine(phases, s)
    assert info["steps"] == 2 and info["derivative"] == {"mode": "smoothed", "surrogate": None}
    assert reported == [w * s, per_step, per_step]
    assert op.flights_flown(archive) == w * s + 2 * per_step <= budget


def _run(space, method, seed, hv, share=0.9):
    return {"space": space, "method": method, "seed": seed, "hv_heldout": hv, "sim_share": share}


def test_targets_follow_their_rules():
    runs = []
    for s in range(8):
        runs += [
            _run("paper", "sms-emoa", s, 10 + 0.1 * s),
            _run("paper", "psl", s, 9.0),
            _run("fou5", "sms-emoa", s, 11 + 0.1 * s, 0.7),
            _run("fou5", "psl", s, 13 + 0.1 * s),
        ]
    t = _targets(runs, ("paper", "fou5"), ("sms-emoa", "psl"))
    g = t["gradient_beats_evolution"]["fou5"]
    assert g["best_gradient_method"] == "psl" and g["met"]
    assert g["versus"]["sms-emoa"]["difference"] == pytest.approx(2.0)
    r = t["richer_than_paper"]["fou5"]
    assert r["best_method"] == "psl" and r["paper_best_method"] == "sms-emoa" and r["met"]
    assert r["ratio"] == pytest.approx(13.35 / 10.35)
    assert t["sim_share"]["sms-emoa"]["median"] == pytest.approx(0.8)  # of 0.9s and 0.7s
    assert t["sim_share"]["psl"]["met"]
    assert "paper" not in t["gradient_beats_evolution"]  # the target is for richer spaces
    close = [
        dict(r, hv_heldout=r["hv_heldout"] - 1.9)
        if r["method"] == "psl" and r["space"] == "fou5"
        else r
        for r in runs
    ]
    assert not _targets(close, ("paper", "fou5"), ("sms-emoa", "psl"))["gradient_beats_evolution"][
        "fou5"
    ]["met"]


@pytest.mark.slow  # ~15 s; smoothed steps are named, not the default: the central difference
# itself is test_sensitivity's test_smoothed_mode_is_the_central_difference
def test_smoothed_scalarisations_are_central_differences_of_each_points_own_weights():
    """The mode long flights use: every point's 2n + 1 copies take that point's weights, so
    its derivative is the central difference of its own scalarisation."""
    from optimise.gradient import scalarised_value_and_grad
    from optimise.objectives import evaluate, scalarise

    sc = fj.make_scenario(first_seconds(paper(dtype=jnp.float32), 1.0, 0.01), True)
    space = op.SearchSpace(frozen={"alpha_i": 0.5, "k_i": 0.1, "alpha_d": 0.5})
    seeds = jnp.arange(2)
    z = op.sample(space, __import__("jax").random.key(3), 3)
    weights = jnp.asarray(op.weights_on_simplex(3), jnp.float32)
    ideal, nadir = jnp.zeros(2), jnp.asarray([1.0, 50.0])
    values, grads, objs, _ = scalarised_value_and_grad(
        z, weights, ideal, nadir, sc, seeds, space, "chebyshev", None, "smoothed"
    )
    assert grads.shape == z.shape
    h = fj.sensitivity.DEFAULT_SMOOTHING_STEP
    for i in range(3):
        for k in range(space.n_free):
            shift = jnp.zeros(space.n_free).at[k].set(h)
            up, _ = evaluate(sc, space, (z[i] + shift)[None], seeds)
            dn, _ = evaluate(sc, space, (z[i] - shift)[None], seeds)
            fd = (
                scalarise(up, weights[i], ideal, nadir) - scalarise(dn, weights[i], ideal, nadir)
            ) / (2 * h)
            assert float(grads[i, k]) == pytest.approx(float(fd[0]), rel=1e-3, abs=1e-5)
    want = scalarise(objs, weights, ideal, nadir)
    np.testing.assert_allclose(values, want, rtol=1e-6)
