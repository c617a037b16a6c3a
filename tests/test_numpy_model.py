"""The independent NumPy model (lab/numpy_model.py) as an oracle for fpid_jax.simulate.

Random numbers cannot be shared between the two (jax.random vs numpy.random), so the flights
compared here are deterministic: sensing noise std 0 and either no wind or a mean wind only
(turbulence sigma 0, gust peak 0). Everything else -- sensing schedule and Hermite
interpolation, velocity estimate, controllers, autopilot, mixer, rotor clipping, motor lag,
RK4 substeps, metrics and status rules -- is exercised; both run in float64.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fpid_jax
from fpid_jax.control import FPIDGains, PIDGains, T1Gains
from fpid_jax.metrics import STATUS_CRASHED, STATUS_OK
from fpid_jax.trajectory import waypoints
from lab.numpy_model import N_NOISE, simulate_numpy

RTOL = 1e-9
POINTS = [[0.0, 0.0, 1.0], [1.0, 0.5, 1.2], [-0.5, -0.5, 0.8]]


def _scenario(wind: bool, **static):
    ref = waypoints(POINTS, 2.0, dtype=jnp.float64)
    sc = fpid_jax.paper_scenario(wind=wind, dtype=jnp.float64, **static)
    sc = sc.replace(
        reference=ref, sensing=sc.sensing._replace(pos_noise_std=jnp.zeros((), jnp.float64))
    )
    if wind:  # mean wind only: no turbulence, gusts or buffeting (the noise is not shared)
        w = sc.wind._replace(
            turb_sigma=jnp.zeros(3, jnp.float64), gust_peak=jnp.zeros((), jnp.float64)
        )
        if w.jet is not None:
            w = w._replace(jet=w.jet._replace(jitter=jnp.zeros_like(w.jet.jitter)))
        sc = sc.replace(wind=w)
    return sc


def _fpid_batch():
    return FPIDGains(
        k_p=jnp.array([2.0, 1.5, 2.5]),
        k_i=jnp.array([0.1, 0.2, 0.05]),
        k_d=jnp.array([0.6, 0.8, 0.4]),
        alpha_p=jnp.array([0.3, 0.5, 0.7]),
        alpha_i=jnp.array([0.5, 0.4, 0.6]),
        alpha_d=jnp.array([0.25, 0.5, 0.75]),
    )


def _compare(sc, gains, expect_status=None):
    """Both models on the same flights; returns the NumPy model's metrics."""
    got = fpid_jax.simulate(sc, gains, jnp.array([0]))  # leaves: batch + (1,) [+ (3,)]
    ref = simulate_numpy(sc, gains)
    np.testing.assert_array_equal(np.asarray(got.status)[..., 0], ref["status"])
    if expect_status is not None:
        np.testing.assert_array_equal(ref["status"], expect_status)
    for name in ("rmse", "tv", "max_error", "saturated_fraction"):
        np.testing.assert_allclose(
            np.asarray(getattr(got, name))[..., 0], ref[name], rtol=RTOL, atol=0, err_msg=name
        )
    np.testing.assert_allclose(
        np.asarray(got.rmse_axis)[..., 0, :],
        ref["rmse_axis"],
        rtol=RTOL,
        atol=0,
        err_msg="rmse_axis",
    )
    return ref


@pytest.mark.slow  # ~11 s; the FPID against the oracle: test_axis_controller, test_fou (default)
def test_fpid_batch_agrees_without_wind(x64):
    ref = _compare(_scenario(wind=False), _fpid_batch(), expect_status=[STATUS_OK] * 3)
    assert ref["rmse"].shape == (3,) and np.all(ref["saturated_fraction"] > 0)


@pytest.mark.slow  # ~10 s; the FPID and T1 cases cover the shared loop
def test_pid_agrees_without_wind(x64):
    _compare(_scenario(wind=False), PIDGains(2.0, 0.1, 0.6), expect_status=STATUS_OK)


@pytest.mark.slow  # ~15 s; the NumPy oracle flies the FPID in test_axis_controller, test_fou
# and test_control's default tests
def test_fpid_and_t1_agree_with_mean_wind(x64):
    sc = _scenario(wind=True)
    ref = _compare(sc, _fpid_batch(), expect_status=[STATUS_OK] * 3)
    calm = simulate_numpy(_scenario(wind=False), _fpid_batch())
    assert np.all(ref["rmse"] != calm["rmse"])  # the wind acts
    _compare(sc, T1Gains(jnp.array([2.0, 1.0]), 0.1, 0.6), expect_status=[STATUS_OK] * 2)


def test_status_rule_agrees(x64):
    """A tilt limit below the 15 deg command ceiling: saturating flights crash (inf metrics),
    the gentle one stays ok."""
    gains = fpid_jax.paper_fpid(alpha_p=0.5)._replace(k_p=jnp.array([0.2, 2.0, 4.0]))
    ref = _compare(
        _scenario(wind=False, tilt_limit=0.1),
        gains,
        expect_status=[STATUS_OK, STATUS_CRASHED, STATUS_CRASHED],
    )
    assert np.isfinite(ref["rmse"][0]) and np.all(np.isinf(ref["rmse"][1:]))


def test_explicit_zero_noise_equals_noise_free_sensing():
    """Zero normals given explicitly reproduce the flight with noise std 0 (wind off)."""
    ref = waypoints(POINTS, 0.5)
    sc = fpid_jax.make_scenario(ref)
    gains = fpid_jax.paper_fpid(alpha_p=np.array([0.3, 0.7]))
    zero = simulate_numpy(sc, gains, noise=np.zeros((sc.n_steps, 2, N_NOISE)))
    quiet = simulate_numpy(
        sc.replace(sensing=sc.sensing._replace(pos_noise_std=0.0)), gains, seed=3
    )
    noisy = simulate_numpy(sc, gains, seed=3)
    for name in ("rmse", "tv", "max_error"):
        np.testing.assert_array_equal(zero[name], quiet[name])
    assert np.all(noisy["tv"] != quiet["tv"])


def test_bad_noise_shape_is_rejected():
    sc = fpid_jax.make_scenario(waypoints(POINTS, 0.1))
    with pytest.raises(ValueError, match="noise has shape"):
        simulate_numpy(sc, fpid_jax.paper_pid(), noise=np.zeros((3, 1, N_NOISE)))


def test_wind_step_agrees_with_turbulence_and_gusts(x64):
    """The stochastic parts cannot share random numbers, so the wind recursion is compared
    step by step on the same state, gust schedule and normals (Dryden turbulence rotated to
    the mean-wind direction, exact discretisation, 1-cosine gusts)."""
    from fpid_jax import wind as W
    from lab.numpy_model import WindInit, _params, _Wind

    rng = np.random.default_rng(1)
    means = np.array([[2.0, 0.0, 0.0], [0.3, -1.2, 0.1], [0.0, 0.0, 0.0], [1e-8, 0.0, 0.5]])
    base = fpid_jax.paper_wind(jnp.float64)
    params = base._replace(
        mean=jnp.asarray(means),
        turb_length=jnp.asarray(
            [[23.0, 23.0, 3.05], [0.2, 0.5, 1.0], [40.0, 0.001, 2.0], [5.0, 5.0, 5.0]]
        ),
    )
    B, G, n, dt = 4, 8, 60, 0.01
    turb0 = rng.standard_normal((5, B))
    start = np.sort(rng.uniform(0.0, 0.5, (G, B)), axis=0)
    amp = rng.uniform(0.5, 2.0, (G, B))
    noise = rng.standard_normal((n, 5, B))

    sc = fpid_jax.make_scenario(waypoints(POINTS, 0.1, dtype=jnp.float64), wind=params)
    P = _params(sc, fpid_jax.paper_pid())
    wind = _Wind(P, dt)
    state = W.WindState(
        jnp.asarray(turb0.T), W.GustSchedule(jnp.asarray(start.T), jnp.asarray(amp.T))
    )
    axes = W.WindParams(0, None, 0, None, None, None, None)
    step = jax.jit(jax.vmap(W.wind_step, in_axes=(axes, 0, 0, None, None)))
    turb = WindInit(turb0, start, amp).turb
    for k in range(n):
        state, w_jax = step(params, state, jnp.asarray(noise[k].T), k * dt, dt)
        w_np, turb = wind.step(turb, start, amp, noise[k], k * dt)
        np.testing.assert_allclose(w_np.T, np.asarray(w_jax), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(turb.T, np.asarray(state.turb), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("latency_s", [pytest.param(0.0, marks=pytest.mark.slow), 0.03])
def test_sensor_latency_agrees_with_numpy(latency_s):
    """With motion-capture latency the sample instants reach back several ticks (a dynamic
    read of the simulator's shift register); both implementations agree."""
    with jax.enable_x64(True):
        ref = waypoints(
            [[0, 0, 1], [1, -0.5, 1.2], [0.2, 0.3, 0.9]], [2.0, 2.0, 2.0], dtype=jnp.float64
        )
        sc = fpid_jax.make_scenario(ref, False, jnp.float64, latency_s=latency_s)
        sc = sc.replace(sensing=sc.sensing._replace(pos_noise_std=jnp.asarray(0.0)))
        g = FPIDGains(2.0, 0.1, 0.6, jnp.array([0.25, 0.5]), 0.5, 0.5)
        m = fpid_jax.simulate(sc, g, jnp.arange(1))
        r = simulate_numpy(sc, g, batch=(2,))
        np.testing.assert_allclose(
            np.asarray(m.rmse).ravel(), np.asarray(r["rmse"]).ravel(), rtol=1e-9
        )
        np.testing.assert_allclose(np.asarray(m.tv).ravel(), np.asarray(r["tv"]).ravel(), rtol=1e-9)


# The direct chain's flights against the NumPy model are also test_axis_controller's,
# test_fou's and test_control's (each its own kind on it): slow here.
@pytest.mark.parametrize(
    "chain", [pytest.param("direct", marks=pytest.mark.slow), "safebebop-2017", "safebebop-2019"]
)
def test_control_chains_agree(x64, chain):
    """The chains between controller and drone, written twice: the velocity estimate (low
    pass or moving average, doubled or not), the bridge's bound, PI, feedback and the
    driver's truncation, the total variation of the command or the controller's output."""
    from fpid_jax.bridge import with_chain

    sc = with_chain(_scenario(wind=True), chain)
    sc = fpid_jax.params.SCENARIO["tilt_max_deg"].apply(sc, 25.0)
    if sc.bridge is not None:
        sc = fpid_jax.params.SCENARIO["bridge_max_v"].apply(sc, 0.6)
    ref = _compare(sc, _fpid_batch(), expect_status=[STATUS_OK] * 3)
    assert np.all(ref["tv"] > 0)
