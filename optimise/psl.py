"""Pareto set learning: one model of the whole front, trained by gradients through the
simulator, and the trade-off knob it gives.

The model maps a trade-off ``t`` in [0, 1] to a point of the search space,

    z(t) = sum_k theta_k B_k(t),     B_k the Bernstein polynomials of degree K - 1,

a Bezier curve with ``K`` control points ``theta (K, n_free)`` in the unconstrained coordinates
(so every ``z(t)`` is a controller inside the box). ``t`` is the angle of the Chebyshev weight
``w(t) = (sin a, cos a) / (sin a + cos a)``, ``a = t pi / 2`` (the parametrisation of
:func:`optimise.weights_on_simplex`): ``t = 0`` is the lowest TV, ``t = 1`` the lowest RMSE.
The curve is the Pareto-set model of Lin et al. 2022 ("Pareto set learning for expensive
multi-objective optimization") with a Bezier curve as the model, trained on the expected
augmented Chebyshev scalarisation ``E_t g(f(z(t)); w(t))``, normalised by the ideal and nadir of
everything evaluated so far.

One step draws ``W`` trade-offs (stratified: one uniform draw in each of ``W`` equal bins),
flies the ``W`` points, and takes each point's gradient from :func:`optimise.gradient.
scalarised_value_and_grad`, with the problem's derivative (``Problem.gradient``: by default
forward or reverse mode, with the chosen surrogate on long flights): the model's gradient is
``sum_w B(t_w) g_w / W`` over the points that flew, then clipped Adam on ``theta``. Points
whose flights fail contribute nothing.

Start: ``population`` random points are flown; the curve is fitted (ridge least squares in
``z``) to their non-dominated points, each placed at the trade-off whose Chebyshev ray passes
through it, ``t = atan2(f'_2, f'_1) / (pi / 2)``.

Every evaluated point goes to the archive, as with the other drivers; the final ``theta`` is
the driver's info (``knob``), from which :func:`knob_points` gives the controller at any ``t``
(``fpid pareto --export-knob``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .archive import Archive
from .gradient import ideal_nadir, scalarised_value_and_grad
from .space import sample

__all__ = [
    "CONTROL_POINTS",
    "LEARNING_RATE",
    "bernstein",
    "drive",
    "fit_curve",
    "knob_points",
    "trade_off_weights",
]

CONTROL_POINTS = 4  # a cubic Bezier curve
LEARNING_RATE = 0.05  # Adam step on the control points, in z units
CLIP_NORM = 1.0
RIDGE = 1e-3  # of the start's least squares, towards the mean front point


def bernstein(t, k: int = CONTROL_POINTS):
    """``(..., k)`` Bernstein basis of degree ``k - 1`` at ``t`` in [0, 1]."""
    t = np.asarray(t, np.float64)[..., None]
    j = np.arange(k)
    coef = np.array([math.comb(k - 1, i) for i in j], np.float64)
    return coef * t**j * (1.0 - t) ** (k - 1 - j)


def trade_off_weights(t):
    """``(..., 2)`` Chebyshev weights of trade-offs ``t``: (RMSE, TV) weight on the ray at
    the angle ``t pi / 2`` from the TV axis."""
    a = np.asarray(t, np.float64) * (math.pi / 2)
    s, c = np.sin(a), np.cos(a)
    return np.stack([s, c], -1) / (s + c)[..., None]


def fit_curve(z, objs, k: int = CONTROL_POINTS) -> np.ndarray:
    """Control points ``(k, n)`` of the curve through front points ``z (n_pts, n)`` with
    objectives ``objs (n_pts, 2)``, each at the trade-off of its Chebyshev ray."""
    z, objs = np.asarray(z, np.float64), np.asarray(objs, np.float64)
    ideal, nadir = objs.min(0), objs.max(0)
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    f = (objs - ideal) / span
    t = np.arctan2(f[:, 1], f[:, 0]) / (math.pi / 2)
    b = bernstein(t, k)
    mean = z.mean(0)
    lhs = b.T @ b + RIDGE * np.eye(k)
    rhs = b.T @ (z - mean)
    return np.linalg.solve(lhs, rhs) + mean


def knob_points(theta, t) -> np.ndarray:
    """``z`` of the curve ``theta (K, n)`` at trade-offs ``t``: ``(..., n)``."""
    theta = np.asarray(theta, np.float64)
    return bernstein(t, theta.shape[0]) @ theta


def _optimizer():
    return optax.chain(optax.clip_by_global_norm(CLIP_NORM), optax.adam(LEARNING_RATE))


@jax.jit
def _adam_step(theta, state, g_theta):
    # optax's bias correction raises a Python float to the int32 step count: JAX's standard
    # promotion, whatever the caller asks of our code (the tests' strict promotion).
    with jax.numpy_dtype_promotion("standard"):
        updates, state = _optimizer().update(g_theta, state, theta)
    return optax.apply_updates(theta, updates), state


def drive(problem, budget: int, population: int, seed: int):
    """The ``'psl'`` driver: the start (``population`` random points), then steps of
    ``W = population`` trade-offs each, as many as ``budget`` pays for in flights flown
    (``W S`` a step, ``(2 n + 1) W S`` with smoothed differences)."""
    s, space = problem.n_seeds, problem.space
    w = population
    rng = np.random.default_rng(seed)
    per_row = s * problem.flights_per_point  # flights of a point of a step
    steps = max(0, (budget - population * s) // (w * per_row))
    z0 = np.asarray(sample(space, jax.random.key(seed), population))
    objs0, failed0 = problem.objective("psl start", 1)(jnp.asarray(z0, jnp.float32))
    objs0, failed0 = np.asarray(objs0, np.float64), np.asarray(failed0)
    archive = Archive().append(
        z0,
        objs0,
        {
            "n_failed": failed0,
            "generation": np.full(population, -1),
            "flights": np.full(population, s),
        },
    )
    mask = archive.front_mask()
    theta = (
        fit_curve(z0[mask], objs0[mask])
        if mask.sum() >= 2
        else z0[rng.choice(population, CONTROL_POINTS, replace=False)]
    )
    theta = jnp.asarray(theta, jnp.float32)
    state = _optimizer().init(theta)
    for k in range(steps):
        t = (np.arange(w) + rng.uniform(size=w)) / w
        basis = bernstein(t)
        z = np.asarray(basis @ np.asarray(theta, np.float64), np.float32)
        ideal, nadir = ideal_nadir(archive.objectives)
        values, grads, objs, n_failed = problem.timed(
            scalarised_value_and_grad,
            jnp.asarray(z),
            jnp.asarray(trade_off_weights(t), jnp.float32),
            jnp.asarray(ideal, jnp.float32),
            jnp.asarray(nadir, jnp.float32),
            problem.scenario,
            problem.seeds,
            space,
            "chebyshev",
            None,
            problem.mode,
            problem.derivative,
        )  # as gradient.step passes them: one compiled program
        values, grads = np.asarray(values), np.asarray(grads, np.float64)
        ok = np.isfinite(values)
        g_theta = basis[ok].T @ grads[ok] / max(1, int(ok.sum()))
        theta, state = _adam_step(theta, state, jnp.asarray(g_theta, jnp.float32))
        archive = archive.append(
            z,
            np.asarray(objs, np.float64),
            {
                "n_failed": np.asarray(n_failed),
                "generation": np.full(w, k),
                "flights": np.full(w, per_row),
            },
        )
        problem.report("psl step", k + 1, steps, w * per_row)
    info = {
        "steps": steps,
        "n_weights": w,
        "control_points": CONTROL_POINTS,
        "derivative": problem.gradient.record(),
        "knob": np.asarray(theta, np.float64).tolist(),
    }
    return [("psl", archive)], info
