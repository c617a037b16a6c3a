"""The control chain between controller and drone (fpid_jax.bridge, the velocity estimate of
fpid_jax.sensing) and the shipped calibration that makes it the default.

Formulas first (the bridge's bound, scaling, PI, truncation and its straight-through
derivative; the moving average over the window), then closed loops whose result the formulas
predict (a doubled velocity is a doubled derivative gain and input scaling), then the
calibrated default from another working directory.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fpid_jax as fj
from fpid_jax import bridge as br
from fpid_jax import sensing as se
from fpid_jax.calibration import SHIPPED, shipped_calibration
from fpid_jax.trajectory import first_seconds, paper


def test_bridge_step_follows_the_published_formulas(x64):
    b = br.safebebop(vel_feedback=1.0, dtype=jnp.float64)
    u = jnp.array([0.1, -2.0, 0.25], jnp.float64)  # y beyond MAX_V
    v = jnp.array([0.2, 0.0, -0.1], jnp.float64)
    integral, cmd, saturated = br.bridge_step(b, jnp.zeros(3, jnp.float64), u, v, 0.01)
    tilt = math.radians(br.TILT_REF_DEG)
    desired = np.array([0.1 / tilt, -br.MAX_V / tilt, 0.25])
    err = desired - np.array([0.2, 0.0, -0.1])
    expect_i = np.clip(err * 0.01, -br.MAX_I, br.MAX_I)
    out = np.array(br.BRIDGE_KP) * err + np.array(br.BRIDGE_KI) * expect_i
    expect = np.trunc(np.clip(out, -1, 1) / br.QUANTUM) * br.QUANTUM
    np.testing.assert_allclose(integral, expect_i, rtol=1e-12)
    np.testing.assert_allclose(cmd, expect, rtol=1e-12, atol=1e-15)
    assert bool(saturated)
    # 2017 (no feedback): the command does not depend on the measured velocity.
    b17 = br.safebebop(vel_feedback=0.0, dtype=jnp.float64)
    c1 = br.bridge_step(b17, jnp.zeros(3, jnp.float64), u, v, 0.01)[1]
    c2 = br.bridge_step(b17, jnp.zeros(3, jnp.float64), u, 5 * v, 0.01)[1]
    np.testing.assert_array_equal(c1, c2)


def test_truncation_is_toward_zero_with_identity_derivative(x64):
    b = br.safebebop(dtype=jnp.float64)

    def f(x):
        b1 = b._replace(kp=jnp.ones(3, jnp.float64), ki=jnp.zeros(3))
        return br.bridge_step(b1, jnp.zeros(3), jnp.array([0.0, 0.0, x]), jnp.zeros(3), 0.01)[1][2]

    assert float(f(0.0567)) == pytest.approx(0.05)
    assert float(f(-0.0567)) == pytest.approx(-0.05)
    assert float(jax.grad(f)(0.0567)) == pytest.approx(1.0)  # straight through
    off = b._replace(quantum=jnp.zeros((), jnp.float64), kp=jnp.ones(3, jnp.float64))
    g = br.bridge_step(off, jnp.zeros(3), jnp.array([0.0, 0.0, 0.0567]), jnp.zeros(3), 0.01)[1]
    assert float(g[2]) == pytest.approx(0.0567)


def test_moving_average_is_exact_on_constant_velocity(x64):
    """A mean of successive differences telescopes: on a noise-free motion at constant
    velocity the estimate is that velocity once the window is full."""
    dt, rate = 0.01, 120.0
    n = 40
    w = se.ma_window_ticks(dt, rate)
    assert w == 8
    span = se.window_spans(n, dt, rate, 0.0)
    sched = se.sample_schedule(n, dt, rate, 0.0)
    vel = np.array([0.3, -0.2, 0.1])
    sens = fj.default_sensing(jnp.float64)._replace(pos_noise_std=jnp.zeros((), jnp.float64))
    state = se.sensor_init(jnp.zeros(3, jnp.float64), jnp.zeros(3, jnp.float64), w, True)
    j = np.maximum(np.floor(np.arange(n) * dt * rate + 1e-9), 0)
    for k in range(n):
        t_sample = j[k] / rate
        state = se.sensor_update(
            sens,
            state,
            jnp.asarray(vel * t_sample),
            jnp.zeros(3),
            bool(sched.new[k]),
            float(sched.gap[k]),
            float(span[k]),
        )
        if k >= w + 1:
            np.testing.assert_allclose(state.vel, vel, rtol=1e-9)
            np.testing.assert_allclose(state.raw, vel, rtol=1e-9)
    # The window spans 9 or 10 samples of 120 Hz.
    assert set(np.round(span[w:] * rate).astype(int)) <= {9, 10}


def _short(chain: str, **static):
    ref = first_seconds(paper(dtype=jnp.float64), 6.0, 0.01)
    return fj.make_scenario(ref, True, jnp.float64, chain=chain, **static)


@pytest.mark.parametrize(
    "chain", [pytest.param("direct", marks=pytest.mark.slow), "safebebop-2017"]
)
def test_doubled_velocity_is_doubled_derivative_gain_and_scaling(x64, chain):
    """With v_ref = 0 (the paper's trajectory), the derivative input k_de (0 - 2 v) and
    output k_d phi(.) / k_de equal those of k_de' = 2 k_de, k_d' = 2 k_d on the true
    velocity estimate: the two flights are the same flight."""
    sc = _short(chain)
    doubled = sc.replace(sensing=sc.sensing._replace(vel_gain=jnp.asarray(2.0, jnp.float64)))
    single = sc.replace(sensing=sc.sensing._replace(vel_gain=jnp.asarray(1.0, jnp.float64)))
    g = fj.paper_fpid(0.25, 0.75)
    g2 = g._replace(k_d=2 * g.k_d, k_de=2 * g.k_de)
    seeds = jnp.arange(2)
    a = fj.simulate(doubled, g, seeds)
    b = fj.simulate(single, g2, seeds)
    c = fj.simulate(single, g, seeds)
    np.testing.assert_allclose(a.rmse, b.rmse, rtol=1e-6)
    np.testing.assert_allclose(a.tv, b.tv, rtol=1e-5)
    assert np.all(np.abs(np.asarray(a.rmse) - np.asarray(c.rmse)) > 1e-4)  # it acts


@pytest.mark.slow  # two recorded 20 s flights, each its own program
def test_bridge_feedback_damps_the_step():
    """The 2019 bridge feeds the velocity back after the bound: the same controller
    overshoots less than on the 2017 bridge without it (formula: the error the bridge's PI
    sees is u_b / tilt - v, a damping term the bound cannot saturate)."""
    from sims.response import step_responses

    ref = first_seconds(paper(), 20.0, 0.01)
    over = {}
    for chain in ("safebebop-2017", "safebebop-2019"):
        sc = fj.make_scenario(ref, False, chain=chain)
        sc = sc.replace(sensing=sc.sensing._replace(vel_gain=jnp.asarray(1.0)))
        sc = fj.params.SCENARIO["tilt_max_deg"].apply(sc, 30.0)
        sc = fj.params.SCENARIO["bridge_max_v"].apply(sc, 1.5)
        _, tr = fj.fly(sc, fj.paper_fpid(0.25, 0.75), jnp.arange(1))
        shape = step_responses(np.asarray(tr.pos)[0], np.asarray(ref.p), sc.dt)
        over[chain] = float(np.median(shape.overshoot_pct))
    assert over["safebebop-2019"] < over["safebebop-2017"]


def test_chain_names_and_options_are_checked():
    with pytest.raises(ValueError, match="chain 'bogus' is not one of"):
        fj.make_scenario(paper(), chain="bogus")
    with pytest.raises(ValueError, match="tv_signal"):
        fj.make_scenario(paper(), tv_signal="both")
    with pytest.raises(ValueError, match="bridge_max_v needs a scenario whose chain has"):
        fj.params.SCENARIO["bridge_max_v"].apply(fj.make_scenario(paper()), 0.5)


def test_paper_scenario_is_the_shipped_calibration():
    values = shipped_calibration()
    sc = fj.paper_scenario()
    raw = fj.paper_scenario(calibrated=False)
    assert sc.chain == values["chain"] and raw.chain == "direct" and raw.bridge is None
    same = fj.apply_calibration(fj.make_scenario(paper()), values)
    for a, b in zip(jax.tree.leaves(sc), jax.tree.leaves(same), strict=True):
        np.testing.assert_array_equal(a, b)
    assert sc.tilt_limit == same.tilt_limit and sc.velocity_estimate == same.velocity_estimate
    # The shipped file is the record results/paper holds (made by python -m lab calibrate).
    from pathlib import Path

    made = Path(__file__).parents[1] / "results" / "paper" / "calibration.json"
    assert json.loads(made.read_text())["best"] == json.loads(SHIPPED.read_text())["best"]


def test_default_is_the_same_from_any_folder(tmp_path):
    code = (
        "import fpid_jax as fj, numpy as np, json;"
        "sc = fj.paper_scenario();"
        "print(json.dumps([sc.chain, float(sc.autopilot.tilt_max), "
        "float(sc.vehicle.drag[0]), float(np.asarray(sc.bridge.max_v))]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout
    sc = fj.paper_scenario()
    assert json.loads(out.strip().splitlines()[-1]) == [
        sc.chain,
        float(sc.autopilot.tilt_max),
        float(sc.vehicle.drag[0]),
        float(np.asarray(sc.bridge.max_v)),
    ]


@pytest.mark.slow  # a float64 forward-mode Jacobian and its differences: two programs
def test_forward_derivatives_through_the_bridge_match_differences(x64):
    """Forward-mode derivatives of RMSE and TV through the calibrated chain (bound, PI,
    moving average, doubled velocity; the truncation off, whose derivative is a surrogate)
    against central differences in float64, on a 2 s flight with wind."""
    import optimise as op
    from fpid_jax import sensitivity as sens
    from fpid_jax.batch import flights
    from optimise.objectives import objectives_from_metrics

    space = op.SearchSpace()
    seeds = jnp.arange(2)

    def objectives(z, sc):
        return objectives_from_metrics(flights(sc, op.to_params(space, z), seeds, False))[0]

    ref = first_seconds(paper(dtype=jnp.float64), 2.0, 0.01)
    sc = fj.apply_calibration(fj.make_scenario(ref, True, jnp.float64), shipped_calibration())
    sc = sens.for_gradients(
        sc.replace(bridge=sc.bridge._replace(quantum=jnp.zeros((), jnp.float64)))
    )
    z = op.from_params(space, fj.paper_fpid(0.5, 0.5), jnp.float64)[None]
    values, jac = jax.jit(lambda z, sc: sens.value_and_jacobian(objectives, z, sc))(z, sc)
    h = 1e-6
    n = space.n_free
    shifted = jnp.concatenate([z + h * jnp.eye(n), z - h * jnp.eye(n)])
    f = np.asarray(jax.jit(objectives)(shifted, sc))
    fd = ((f[:n] - f[n:]) / (2 * h)).T  # (2 objectives, n)
    for j in range(2):
        np.testing.assert_allclose(
            np.asarray(jac)[0, j],
            fd[j],
            rtol=1e-4,
            atol=1e-6 * np.abs(fd[j]).max(),
            err_msg=f"objective {j}",
        )
