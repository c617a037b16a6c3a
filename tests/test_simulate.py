"""Tests of the batched simulator through its public API: shapes, batching, seeds, jit cache,
float32 against float64, gradients, flight status, hover and physics-step convergence.

Flights are short (a few seconds) and batches small; the jit compile (a few seconds per
distinct shape / static configuration) dominates the cost, so tests share shapes where they can.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fpid_jax as fj
from fpid_jax import trajectory as tr
from fpid_jax.metrics import STATUS_CRASHED, STATUS_INVALID, STATUS_OK
from fpid_jax.scenario import PHYSICS_SUBSTEPS

import flights

F32, F64 = jnp.float32, jnp.float64
GAIN_LEAVES = ("k_p", "k_i", "k_d", "alpha_p", "alpha_i", "alpha_d")


def _fpid(dtype=F32, **kw):
    """The paper's FPID with array leaves of ``dtype`` (one jit signature for all values)."""
    return flights.gains(fj.paper_fpid(), dtype, **kw)


_quiet = flights.quiet


def _truncate(sc, seconds):
    n = round(seconds / sc.dt)
    ref = sc.reference
    return sc.replace(reference=type(ref)(ref.p[:n], ref.v[:n]))


def _line(dtype=F32, wind=True, **static):
    """The canonical test flight (tests/flights.py): a hold, a diagonal climb, a hold."""
    return flights.direct(dtype, wind).replace(**static)


def _hover(dtype=F32, wind=False, seconds=2.0, **static):
    return fj.make_scenario(tr.hover([0.5, -0.3, 1.0], seconds, dtype=dtype), wind, dtype, **static)


def _np(m):
    return jax.tree.map(np.asarray, m)


# --- 9. shapes ----------------------------------------------------------------------------------


def test_shapes():
    sc = _hover(seconds=1.0)
    rng = np.random.default_rng(0)
    g = _fpid(
        k_p=jnp.asarray(rng.uniform(1.5, 2.5, (2, 3)), F32),
        alpha_p=jnp.asarray(rng.uniform(0.2, 0.8, (2, 3)), F32),
    )
    # fly: metrics as simulate, trajectories with the time axis after the batch axes.
    m, trj = fj.fly(sc, g, jnp.arange(4))
    for name in ("rmse", "tv", "max_error", "saturated_fraction", "status"):
        assert getattr(m, name).shape == (2, 3, 4), name
    assert m.rmse_axis.shape == (2, 3, 4, 3)
    assert m.status.dtype == jnp.int32
    assert m.rmse.dtype == F32
    assert np.all(np.asarray(m.status) == STATUS_OK)
    n = sc.n_steps
    assert trj.t.shape == (2, 3, 4, n)
    for name in ("pos", "ref", "measured", "euler", "command", "wind"):
        assert getattr(trj, name).shape == (2, 3, 4, n, 3), name

    # Scenario leaves batch too and broadcast with the controller's: gains (2, 1) x mass (3,).
    veh = sc.vehicle._replace(mass=jnp.asarray([0.45, 0.5, 0.55], F32))
    g2 = _fpid(k_p=jnp.asarray([[1.8], [2.2]], F32))
    m2 = fj.simulate(sc.replace(vehicle=veh), g2, jnp.arange(4))
    assert m2.rmse.shape == (2, 3, 4) and m2.rmse_axis.shape == (2, 3, 4, 3)


# --- 10. vmap against a Python loop ----------------------------------------------------------


def test_batch_equals_loop():
    sc = _line(F32, wind=True)
    alphas = [0.3, 0.5, 0.7, 0.4]
    kps = [1.6, 2.0, 2.4, 1.8]
    seeds = flights.SEEDS
    batched = _np(
        fj.simulate(sc, _fpid(alpha_p=jnp.asarray(alphas, F32), k_p=jnp.asarray(kps, F32)), seeds)
    )
    worst = 0.0
    for i, (a, kp) in enumerate(zip(alphas, kps, strict=True)):
        single = _np(fj.simulate(sc, _fpid(alpha_p=a, k_p=kp), seeds))
        for name in ("rmse", "tv", "rmse_axis", "max_error", "saturated_fraction", "status"):
            b, s = getattr(batched, name)[i], getattr(single, name)
            # A float32 flight may round differently in its last bits depending on where it
            # lands in XLA's vectorised loop (vector body or scalar tail, one device or two):
            # up to ~3e-6 relative over a flight; anything larger would be a real difference.
            np.testing.assert_allclose(b, s, rtol=1e-5, atol=0, err_msg=name)
            if name in ("rmse", "tv"):
                worst = max(worst, float(np.max(np.abs(b / s - 1))))
    print(f"batch vs loop: worst relative difference of rmse/tv {worst:.1e}")
    assert np.all(batched.status == STATUS_OK)


# The jet's case is slow (two more programs, ~17 s cold); the jet tiled to the flights is also
# test_fan's test_jet_batch_layouts_agree.
@pytest.mark.parametrize("air", ["gusts", pytest.param("fan", marks=pytest.mark.slow)])
def test_fast_rollout_equals_the_plain_oracle(air):
    """fpid_jax.rollout's tricks (flights last, per-seed draws, look-ahead, per-axis gains,
    the trig scratch, the jet tiled to the flights) fly the flights of fpid_jax.oracle's
    plain loop (one flight at a time, vmapped): metrics and trajectories to float64 rounding,
    in the literature's gusts and in a fan's jet. (Its by-flight layout equals the by-seed
    one: test_batch_equals_loop.)"""
    from fpid_jax import oracle
    from fpid_jax.fan import fan_wind

    with jax.enable_x64(True):
        sc = _line(F64, wind=True)
        if air == "fan":
            sc = fj.scenario.with_wind(sc, fan_wind(4.5, 2.0, 200.0, 0.3, 0.2, dtype=F64))
        alphas = jnp.asarray([0.3, 0.6, 0.45, 0.75], F64)
        seeds = flights.SEEDS
        fast = fj.fly(sc, _fpid(F64, alpha_p=alphas), seeds)
        plain = jax.jit(
            jax.vmap(
                lambda a: jax.vmap(
                    lambda s: oracle.fly_one(sc, _fpid(F64, alpha_p=a), s, record=True)
                )(seeds)
            )
        )(alphas)
        for x, y in zip(jax.tree.leaves(fast), jax.tree.leaves(plain), strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-9, atol=1e-12)


@pytest.mark.slow  # four record=True compiles (~30 s)
def test_blocks_equal_one_block():
    """A device with more than Scenario.block_flights flights flies them in blocks one after
    another (fpid_jax.batch); the blocks (here of 2 flights, the last one padded) give the
    flights of one block, by parameter set (5 sets x 2 seeds) and by flight (1 set x 5 seeds),
    trajectories included."""
    from fpid_jax import batch

    sc = _line(F32, wind=True)
    cases = [
        (_fpid(alpha_p=jnp.linspace(0.2, 0.8, 5, dtype=F32)), jnp.arange(2)),
        (_fpid(), jnp.arange(5)),
    ]

    def fly_all(sc):
        return [
            jax.tree.map(
                np.asarray, jax.jit(lambda sc, g, s: batch.flights(sc, g, s, record=True))(sc, g, s)
            )
            for g, s in cases
        ]

    one = fly_all(sc)
    blocks = fly_all(sc.replace(block_flights=2))
    # float32 rounding differs in the last bits between programs of different batch shapes
    # (see test_batch_equals_loop); trajectories to 1e-4 (m, rad, command fractions).
    for (m1, t1), (mb, tb) in zip(one, blocks, strict=True):
        for x, y in zip(jax.tree.leaves(m1), jax.tree.leaves(mb), strict=True):
            np.testing.assert_allclose(y, x, rtol=1e-5, atol=0)
        for x, y in zip(jax.tree.leaves(t1), jax.tree.leaves(tb), strict=True):
            np.testing.assert_allclose(y, x, rtol=0, atol=1e-4)


@pytest.mark.slow  # three compiles (~30 s); test_batch_equals_loop checks batch = loop
def test_batched_wind_and_trajectories_equal_loop():
    """Parameter sets that share their seeds draw the noise (and an unbatched wind) once per
    seed (fpid_jax.rollout): with the wind batched too (a mean wind per set, so the wind is
    generated per flight from the shared normals), and through ``fly``, the batch equals the
    loop over its sets."""
    sc = _line(F32, wind=True)
    means = jnp.asarray([[2.0, 0.0, 0.0], [0.0, 1.5, 0.0], [1.0, 1.0, 0.0]], F32)
    alphas = jnp.asarray([0.3, 0.5, 0.7], F32)
    seeds = jnp.asarray([5, 9])
    sc_b = sc.replace(wind=sc.wind._replace(mean=means))
    batched = _np(fj.simulate(sc_b, _fpid(alpha_p=alphas), seeds))
    m_fly, trj = jax.tree.map(np.asarray, fj.fly(sc, _fpid(alpha_p=alphas), seeds))
    for i in range(3):
        one = sc.replace(wind=sc.wind._replace(mean=means[i]))
        single = _np(fj.simulate(one, _fpid(alpha_p=alphas[i]), seeds))
        m1, t1 = jax.tree.map(np.asarray, fj.fly(sc, _fpid(alpha_p=alphas[i]), seeds))
        for name in ("rmse", "tv", "rmse_axis", "max_error", "status"):
            np.testing.assert_allclose(
                getattr(batched, name)[i], getattr(single, name), rtol=1e-5, atol=0, err_msg=name
            )
            np.testing.assert_allclose(
                getattr(m_fly, name)[i], getattr(m1, name), rtol=1e-5, atol=0, err_msg=name
            )
        np.testing.assert_array_equal(trj.wind[i], t1.wind)  # the same wind, bit for bit
        np.testing.assert_allclose(trj.pos[i], t1.pos, rtol=0, atol=1e-5)
        np.testing.assert_allclose(trj.measured[i], t1.measured, rtol=0, atol=1e-5)
    # Each set flew in its own wind.
    assert len({round(float(x), 6) for x in batched.rmse[:, 0]}) == 3


def _options(flags):
    """``--name=value`` XLA flags as ``jax.jit`` compiler options."""
    out = {}
    for f in flags:
        name, value = f.lstrip("-").split("=")
        out[name] = {"true": True, "false": False}.get(
            value, int(value) if value.isdigit() else value
        )
    return out


@pytest.mark.perf  # the codegen flags are a speed trick: their results equal the defaults
def test_codegen_flags_change_no_result():
    """fpid_jax.parallel.CODEGEN_FLAGS change how XLA compiles the flight loop,
    not a bit of what it computes: the metrics and the recorded trajectories compiled with
    them equal those compiled with XLA's defaults."""
    from fpid_jax import batch
    from fpid_jax.parallel import CODEGEN_FLAGS

    fpid = _options(CODEGEN_FLAGS)
    defaults = {
        "xla_cpu_copy_insertion_use_region_analysis": False,
        "xla_cpu_prefer_vector_width": 256,
    }
    assert set(fpid) == set(defaults)
    sc = _line(F32, wind=True)
    gains = _fpid(alpha_p=jnp.linspace(0.2, 0.8, 6, dtype=F32))
    seeds = jnp.asarray([3, 4])

    def run(sc, g, s):
        return batch.flights(sc, g, s, record=True)

    a = jax.jit(run, compiler_options=defaults)(sc, gains, seeds)
    b = jax.jit(run, compiler_options=fpid)(sc, gains, seeds)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_import_changes_nothing_and_one_call_sets_up_the_cpu():
    """Importing fpid_jax leaves XLA_FLAGS alone; use_all_cpu_cores() adds one device per
    core and the code generation flags, keeping a flag the user set (one process)."""
    import os
    import subprocess
    import sys

    from fpid_jax.parallel import CODEGEN_FLAGS

    clean = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    code = (
        "import os; before = os.environ.get('XLA_FLAGS', ''); import fpid_jax; "
        "assert os.environ.get('XLA_FLAGS', '') == before, 'import changed XLA_FLAGS'; "
        "n = fpid_jax.parallel.use_all_cpu_cores(3); print(n); "
        "print(os.environ['XLA_FLAGS'])"
    )
    user = "--xla_cpu_prefer_vector_width=256"
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**clean, "XLA_FLAGS": user},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    assert out[0] == "3"
    flags = out[1].split()
    assert user in flags and "--xla_cpu_prefer_vector_width=512" not in flags
    assert CODEGEN_FLAGS[0] in flags
    assert "--xla_force_host_platform_device_count=3" in flags


# --- 11. seeds --------------------------------------------------------------------------------


def test_seeds_reproducible_and_distinct():
    sc = _line(F32, wind=True)
    g = _fpid()
    a = _np(fj.simulate(sc, g, jnp.asarray([0, 1])))
    b = _np(fj.simulate(sc, g, jnp.asarray([0, 1])))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)  # bit for bit
    # A flight depends on its own seed only, not on its position in the seed vector.
    c = _np(fj.simulate(sc, g, jnp.asarray([1, 0])))
    for x, y in zip(a, c, strict=True):
        np.testing.assert_array_equal(x, y[::-1])
    # Different seeds, different wind and noise: different metrics.
    assert a.rmse[0] != a.rmse[1] and a.tv[0] != a.tv[1]
    assert abs(a.rmse[0] / a.rmse[1] - 1) > 1e-3
    # Common random numbers: with wind and noise switched off the seed does not matter.
    q = _np(fj.simulate(_quiet(_line(F32, wind=False)), g, jnp.asarray([0, 1])))
    np.testing.assert_array_equal(q.rmse[0], q.rmse[1])
    np.testing.assert_array_equal(q.tv[0], q.tv[1])


# --- 12. no recompilation ------------------------------------------------------------------------


def test_no_recompilation_on_second_call():
    """Same shapes as test_batch_equals_loop (scalar gains, and k_p, alpha_p batched by 4),
    so when that test ran first no call here compiles at all. (Batching another set of
    leaves is another program, by design.)"""
    sc = _line(F32, wind=True)
    seeds = jnp.asarray([3, 4])
    single = _fpid(alpha_p=0.3)
    batch = _fpid(alpha_p=jnp.asarray([0.3, 0.5, 0.7, 0.4]), k_p=jnp.asarray([1.6, 2.0, 2.4, 1.8]))
    jax.block_until_ready(fj.simulate(sc, single, seeds))
    jax.block_until_ready(fj.simulate(sc, batch, seeds))
    size = fj.simulate._cache_size()
    # Other values of the gains, of the seeds and of the scenario's leaves: same programs.
    sc2 = sc.replace(
        vehicle=sc.vehicle._replace(mass=jnp.asarray(0.6, F32)),
        wind=sc.wind._replace(mean=jnp.asarray([0.0, 1.0, 0.0], F32)),
    )
    single2 = _fpid(alpha_p=0.45, k_d=0.5, k_i=0.2)
    batch2 = _fpid(
        alpha_p=jnp.asarray([0.35, 0.45, 0.55, 0.65]),
        k_p=jnp.asarray([1.5, 1.9, 2.1, 2.3]),
        k_d=0.7,
    )
    t0 = time.perf_counter()
    m1 = jax.block_until_ready(fj.simulate(sc2, single2, jnp.asarray([7, 8])))
    m2 = jax.block_until_ready(fj.simulate(sc, batch2, seeds))
    m3 = jax.block_until_ready(fj.simulate(sc2, batch2, seeds))
    elapsed = time.perf_counter() - t0
    assert fj.simulate._cache_size() == size
    assert not np.array_equal(np.asarray(m2.rmse), np.asarray(m3.rmse))
    assert np.all(np.asarray(m1.status) == STATUS_OK)
    print(f"three cached calls took {elapsed:.3f} s (jit cache size {size})")


# --- 13. float32 against float64 ----------------------------------------------------------------


def _paper_both_dtypes(make):
    m32 = _np(fj.simulate(make(F32), _fpid(F32), jnp.arange(1)))
    with jax.enable_x64(True):
        m64 = _np(fj.simulate(make(F64), _fpid(F64), jnp.arange(1)))
    assert m64.rmse.dtype == np.float64 and m32.rmse.dtype == np.float32
    return m32, m64


def _no_truncation(sc):
    return sc.replace(bridge=sc.bridge._replace(quantum=jnp.zeros((), sc.reference.p.dtype)))


# The driver's percent truncation (fpid_jax.bridge) turns a rounding difference at a command
# that sits on a percent boundary into a whole percent, and the flight then differs a little:
# with it the two dtypes' RMSE differ by 5.4e-4 (calm) and 2.9e-3 (the fan's wind, whose
# commands cross more boundaries) relative, without it (the rest of the chain, the jet
# included) by at most 1e-4, on the Fig. 2 chain by 2e-6 (measured).
CHAINS_F32_F64 = {
    "direct": (lambda sc: sc, 1e-4),
    "bridge-untruncated": (_no_truncation, 1e-4),
    "bridge-calibrated": (lambda sc: sc, 5e-3),
}


@pytest.mark.slow  # two 80 s flights per dtype and case (~60 s in all)
@pytest.mark.parametrize("wind", [False, True], ids=["calm", "wind"])
@pytest.mark.parametrize("case", list(CHAINS_F32_F64))
def test_float32_matches_float64_paper_scenario(wind, case):
    """The 80 s paper flight with paper_fpid(), every part on (sensor noise; with wind:
    the calibrated wind): float32 and float64 agree to 1e-4 relative on the paper's Fig. 2
    chain and on the calibrated chain without the driver's truncation, 5e-3 with it. The
    random draws are made in float32 and cast, so both dtypes fly the same noise and wind."""
    change, tol = CHAINS_F32_F64[case]
    m32, m64 = _paper_both_dtypes(
        lambda dtype: change(fj.paper_scenario(wind, dtype=dtype, calibrated=case != "direct"))
    )
    assert m32.status[0] == m64.status[0] == STATUS_OK
    d_rmse = abs(float(m32.rmse[0]) / float(m64.rmse[0]) - 1)
    d_tv = abs(float(m32.tv[0]) / float(m64.tv[0]) - 1)
    print(
        f"float32 vs float64 ({case}, {'wind' if wind else 'calm'}): rmse {m64.rmse[0]:.6f} m "
        f"rel diff {d_rmse:.1e}; tv {m64.tv[0]:.4f} rel diff {d_tv:.1e}"
    )
    assert d_rmse < tol
    assert d_tv < tol
    np.testing.assert_allclose(m32.rmse_axis[0], m64.rmse_axis[0], rtol=tol)


# --- 14. gradients ----------------------------------------------------------------------------

VEHICLE_LEAVES = ("motor_tau", "drag_x", "mass")


def _perturbed(g0, veh0, rel):
    """A batch of central-difference rows: each gain leaf and vehicle leaf +- its step."""
    rows_g, rows_v, steps = [], [], []
    for name in GAIN_LEAVES:
        x = float(getattr(g0, name))
        e = rel * abs(x)
        for sign in (1.0, -1.0):
            rows_g.append(g0._replace(**{name: jnp.asarray(x + sign * e)}))
            rows_v.append(veh0)
        steps.append(e)
    for name in VEHICLE_LEAVES:
        leaf = "drag" if name == "drag_x" else name
        x = np.asarray(getattr(veh0, leaf))
        e = rel * abs(float(x.flat[0]))
        for sign in (1.0, -1.0):
            xp = x.copy()
            xp.flat[0] += sign * e
            rows_v.append(veh0._replace(**{leaf: jnp.asarray(xp)}))
            rows_g.append(g0)
        steps.append(e)
    stack = lambda rows: jax.tree.map(lambda *xs: jnp.stack(xs), *rows)  # noqa: E731
    return stack(rows_g), stack(rows_v), np.asarray(steps)


@pytest.mark.slow  # two reverse-mode compiles (~30 s); the default path is checked by FD below
def test_chunk_checkpointing_changes_no_value_or_gradient():
    """checkpoint_chunks (the default) trades memory for recomputation in reverse mode only:
    the metrics are bit-identical and the gradients agree to float32 rounding."""
    sc = _line(jnp.float32, wind=True, substeps=1)
    seeds = jnp.arange(2)
    g0 = _fpid(jnp.float32, alpha_p=0.4, alpha_d=0.6)
    out = {}
    for flag in (True, False):
        sc_f = sc.replace(checkpoint_chunks=flag)

        def loss(g, sc_f=sc_f):
            m = fj.simulate(sc_f, g, seeds)
            return jnp.mean(m.tv), m

        (_, m), g = jax.value_and_grad(loss, has_aux=True)(g0)  # one compile per flag
        out[flag] = (
            np.asarray(m.rmse),
            np.asarray(m.tv),
            np.array([float(getattr(g, n)) for n in GAIN_LEAVES]),
        )
    np.testing.assert_array_equal(out[True][0], out[False][0])
    np.testing.assert_array_equal(out[True][1], out[False][1])
    np.testing.assert_allclose(out[True][2], out[False][2], rtol=1e-4)
    assert np.all(out[True][2] != 0)


def test_gradients_match_finite_differences(x64):
    """d mean(rmse) / d leaf by reverse mode against central differences, float64.

    Straight-line flight with the paper wind and sensor noise (fixed by the 2 seeds), no
    command saturation, so the loss is smooth in every leaf. Step
    h = 1e-5 |x|: truncation ~ h^2 f''' and rounding ~ 1e-16 / h are both < 1e-9 relative;
    the differences measured are ~1e-7 or smaller, the tolerance is 1e-5.
    """
    # One physics step per tick (converged to ~1e-8, see test_physics_step_is_converged):
    # the reverse-mode compile grows with the unrolled substeps (~13 s for 1, ~30 s for 2).
    # Its own 4.45 s line: on the canonical flight a gust saturates the command, and its
    # programs (a gradient, a batch of 18) are its own either way.
    ref = tr.straight_line([0.0, 0.0, 1.0], [1.0, 0.5, 1.5], 0.5, hold_s=1.0, dtype=F64)
    sc = fj.make_scenario(ref, True, F64, substeps=1)
    seeds = jnp.arange(2)
    g0 = _fpid(F64, alpha_p=0.4, alpha_d=0.6)
    veh0 = sc.vehicle

    def loss(g, veh):
        return jnp.mean(fj.simulate(sc.replace(vehicle=veh), g, seeds).rmse)

    grad_g, grad_v = jax.grad(loss, argnums=(0, 1))(g0, veh0)

    rel = 1e-5
    gb, vb, steps = _perturbed(g0, veh0, rel)
    mb = _np(fj.simulate(sc.replace(vehicle=vb), gb, seeds))
    assert np.all(mb.saturated_fraction == 0.0) and np.all(mb.status == STATUS_OK)
    rm = mb.rmse.mean(axis=-1)
    fd = (rm[0::2] - rm[1::2]) / (2 * steps)
    ad = np.asarray(
        [float(getattr(grad_g, n)) for n in GAIN_LEAVES]
        + [float(grad_v.motor_tau), float(grad_v.drag[0]), float(grad_v.mass)]
    )
    names = GAIN_LEAVES + VEHICLE_LEAVES
    for name, a, f in zip(names, ad, fd, strict=True):
        print(f"d rmse / d {name:9s}: grad {a:+.8e}  FD {f:+.8e}  rel {f / a - 1:+.1e}")
    # The autopilot uses its own nominal mass, so a heavier vehicle sags and climbs more
    # slowly until the vertical integrator catches up: the mass matters and its gradient too.
    assert abs(ad[-1]) > 1e-3
    np.testing.assert_allclose(ad, fd, rtol=1e-5, atol=1e-10)


# --- 15. status ---------------------------------------------------------------------------------


def _status_batch(ref_start, ref_end, k_p, k_i, mass):
    sc = _quiet(fj.make_scenario(tr.straight_line(ref_start, ref_end, 0.5, hold_s=1.0), False, F32))
    pid = fj.PIDGains(
        k_p=jnp.asarray(k_p, F32),
        k_i=jnp.asarray(k_i, F32),
        k_d=jnp.asarray([0.6, 0.0, 0.6, 0.6], F32),
    )
    veh = sc.vehicle._replace(mass=jnp.asarray(mass, F32))
    return _np(fj.simulate(sc.replace(vehicle=veh), pid, jnp.arange(2)))


def test_status_of_failed_flights():
    """Rows: a normal PID; k_p = -50 (positive feedback: the climbing reference makes it
    descend at full rate into the floor); a 5 kg vehicle (needs 49 N, four rotors give 16 N);
    a NaN gain (a controller out of its domain: invalid, not flown). Quiet air, so every row
    is deterministic."""
    m = _status_batch(
        [0.0, 0.0, 1.0],
        [1.0, 0.5, 1.5],
        [2.0, -50.0, 2.0, 2.0],
        [0.1, 0.0, 0.1, np.nan],
        [0.5, 0.5, 5.0, 0.5],
    )
    print("status (normal, k_p = -50, 5 kg, k_i = nan):", m.status[:, 0].tolist())
    assert np.all(m.status[0] == STATUS_OK)
    assert np.all(np.isfinite(m.rmse[0])) and np.all(np.isfinite(m.tv[0]))
    assert np.all(m.status[1] == STATUS_CRASHED)
    assert np.all(m.status[2] == STATUS_CRASHED)
    assert np.all(m.status[3] == STATUS_INVALID)
    for name in ("rmse", "tv", "rmse_axis", "max_error"):
        x = getattr(m, name)[1:]
        assert np.all(np.isposinf(x)), name
    for x in m:
        assert not np.any(np.isnan(x))


def test_status_of_fly_away():
    """k_p = -50 with a descending reference: the vehicle climbs away at v_z = vz_max for the
    whole flight (positive feedback, saturated command) and ends tens of metres off; it hits
    neither the floor nor the tilt limit (the autopilot never tilts beyond tilt_max = 15 deg),
    so ``status`` reports ok with a finite rmse."""
    m = _status_batch(
        [0.0, 0.0, 1.5],
        [1.0, 0.5, 1.0],
        [-50.0, -50.0, 2.0, 2.0],
        [0.0, 0.0, 0.1, 0.1],
        [0.5, 0.5, 0.5, 0.5],
    )
    print(
        f"fly-away: status {m.status[0].tolist()}, rmse {m.rmse[0].tolist()}, "
        f"max error {m.max_error[0].tolist()}, saturated {m.saturated_fraction[0].tolist()}"
    )
    assert np.all(m.status[0] != STATUS_OK)


# --- 16. hover ------------------------------------------------------------------------------------


def test_quiet_hover_stays_put(dtype):
    # The canonical flight's program (tests/flights.py), calm, with a hover for reference.
    sc = _quiet(flights.direct(dtype, False, tr.hover([0.5, -0.3, 1.0], 2.0, dtype=dtype)))
    m = _np(fj.simulate(sc, _fpid(dtype), jnp.arange(2)))
    print(f"quiet hover {jnp.dtype(dtype).name}: rmse {m.rmse.max():.2e} m, tv {m.tv.max():.2e}")
    assert np.all(m.status == STATUS_OK)
    assert np.all(m.rmse < 1e-6)
    assert np.all(m.tv < 1e-4)


# --- 17. physics step convergence ---------------------------------------------------------------


def _substep_study(substeps, finest, seconds):
    out = {}
    with jax.enable_x64(True):
        for s in (*substeps, finest):
            sc = _truncate(_quiet(fj.paper_scenario(False, dtype=F64, substeps=s)), seconds)
            m = fj.simulate(sc, _fpid(F64), jnp.arange(1))
            assert int(m.status[0]) == STATUS_OK
            out[s] = (float(m.rmse[0]), float(m.tv[0]))
    ref = out[finest]
    rel = {s: (abs(out[s][0] / ref[0] - 1), abs(out[s][1] / ref[1] - 1)) for s in substeps}
    for s in substeps:
        print(
            f"substeps {s:2d}: rmse {out[s][0]:.10f} (rel {rel[s][0]:.1e}), "
            f"tv {out[s][1]:.8f} (rel {rel[s][1]:.1e}) against substeps {finest}"
        )
    return rel


@pytest.mark.slow  # ~20 s; the order is tested in test_dynamics, the study in sims.convergence
def test_physics_step_is_converged():
    """The 80 s paper flight, calm, no sensor noise, float64, rk4: the metrics converge
    with 4th order in the physics step and the default substep count is converged to far
    better than 1e-3 (measured ~1e-9). The finest here is 4 substeps (the substep loop is
    unrolled, so compile time grows with the count: ~6 s for 1, ~30 s for 16); the slow
    test below runs 1, 2, 4, 8 against 16. The default count's program is the one the
    float64 run of test_float32_matches_float64_paper_scenario compiled."""
    rel = _substep_study((1, 2), 4, 80.0)
    assert PHYSICS_SUBSTEPS in rel
    assert max(rel[PHYSICS_SUBSTEPS]) < 1e-3
    # 4th order: halving the step divides the error by ~16 (> 8 allows for the error of
    # the reference itself, 1/16 of that of 2 substeps).
    assert rel[1][0] > 8 * rel[2][0] and rel[1][1] > 8 * rel[2][1]


@pytest.mark.slow
def test_physics_step_is_converged_full_flight():
    rel = _substep_study((1, 2, 4, 8), 16, 80.0)
    assert max(rel[PHYSICS_SUBSTEPS]) < 1e-3
