"""The fan's jet (fpid_jax.fan) and the wind models (fpid_jax.wind_models): the profile
against the round jet's closed form, the placement and the peak on the lab's path, the
turbulence riding on the local mean, calm air exactly calm, float32 against float64, the
NumPy oracle, batching layouts, derivatives against differences, and the checks."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fpid_jax as fj
from fpid_jax.fan import CORE_B, FAN_DIAMETER_M, SPREAD_S, FanJet, fan_wind, jet_factor, lab_path
from fpid_jax.scenario import with_wind
from fpid_jax.sensing import default_sensing, sensor_init, sensor_update
from fpid_jax.trajectory import hover, waypoints
from fpid_jax.wind import calm
from fpid_jax.wind_models import PAPER_PRESET, WIND_MODELS, build_wind, check_wind

D = 0.4


def _jet(dtype=jnp.float32):
    f = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    return FanJet(f([0.0, 0.0, 1.0]), f([1.0, 0.0, 0.0]), f(D), f(0.0))


def _pos(x, r, dtype=jnp.float32):
    return jnp.asarray([x, r, 1.0], dtype)


@pytest.mark.parametrize("x", [0.5 * CORE_B * D, CORE_B * D, 3.0, 6.0])
def test_profile_is_the_round_jet(x):
    """Centreline: 1 in the potential core, B D / x beyond it (continuous at x = B D); the
    half-width S max(x, B D); a Gaussian across; nothing behind the exit plane."""
    jet = _jet()
    xi = max(x, CORE_B * D)
    centre = float(jet_factor(jet, _pos(x, 0.0)))
    assert centre == pytest.approx(CORE_B * D / xi, rel=1e-6)
    half = SPREAD_S * xi
    assert float(jet_factor(jet, _pos(x, half))) == pytest.approx(0.5 * centre, rel=1e-5)
    for r in (0.3 * half, 1.7 * half):  # the Gaussian, off the axis in any direction
        expect = centre * math.exp(-math.log(2.0) * (r / half) ** 2)
        off = jnp.asarray([x, r / math.sqrt(2), 1.0 + r / math.sqrt(2)])
        assert float(jet_factor(jet, off)) == pytest.approx(expect, rel=1e-5)
    assert float(jet_factor(jet, _pos(-x, 0.0))) == 0.0


def test_profile_decays_as_one_over_distance():
    """Far field: U_c x is constant and the momentum flux U_c^2 r_1/2^2 too."""
    with jax.enable_x64(True):
        jet = _jet(jnp.float64)
        xs = np.array([3.0, 4.5, 9.0])
        uc = np.array([float(jet_factor(jet, _pos(x, 0.0, jnp.float64))) for x in xs])
        np.testing.assert_allclose(uc * xs, CORE_B * D, rtol=1e-12)
        np.testing.assert_allclose(
            (uc * SPREAD_S * xs) ** 2, (CORE_B * D * SPREAD_S) ** 2, rtol=1e-12
        )


def test_fan_is_placed_and_peaks_where_asked():
    w = fan_wind(4.2, 3.0, 90.0, 0.25)
    np.testing.assert_allclose(np.asarray(w.jet.exit), [0.0, 3.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(w.jet.axis), [0.0, -1.0, 0.0], atol=1e-6)
    speed = float(jnp.linalg.norm(w.mean)) * np.asarray(jet_factor(w.jet, lab_path()))
    assert speed.max() == pytest.approx(4.2, rel=1e-5)
    np.testing.assert_allclose(
        np.asarray(w.turb_sigma), 0.25 * float(w.mean[1]) * np.array([-1.0, -0.8, -0.8]), rtol=1e-5
    )  # intensity relative to the exit speed
    assert float(w.jet.diameter) == pytest.approx(FAN_DIAMETER_M)


def test_batched_fans_equal_one_at_a_time():
    peaks, dists, az = (
        np.array([2.0, 4.5, 3.0]),
        np.array([2.0, 3.5, 6.0]),
        np.array([0.0, 200.0, 45.0]),
    )
    batch = fan_wind(peaks, dists, az, 0.3, 0.1)
    for i in range(3):
        one = fan_wind(peaks[i], dists[i], az[i], 0.3, 0.1)
        for a, b in zip(jax.tree.leaves(batch), jax.tree.leaves(one), strict=True):
            np.testing.assert_allclose(np.asarray(a)[i], np.asarray(b), rtol=2e-6, atol=1e-7)


def test_buffeting_adds_in_quadrature_to_the_noise():
    sensing = default_sensing()
    state = sensor_init(jnp.zeros(3), jnp.zeros(3))
    n = jnp.asarray([1.0, -2.0, 0.5])
    out = sensor_update(
        sensing, state, jnp.zeros(3), n, jnp.asarray(True), 1 / 120, jitter=jnp.asarray(3e-4)
    )
    std = math.hypot(float(sensing.pos_noise_std), 3e-4)
    np.testing.assert_allclose(np.asarray(out.pos), std * np.asarray(n), rtol=1e-5)


# --- flights in the jet ---------------------------------------------------------------------


def _hover_scenario(seconds, dtype=jnp.float32, wind=None):
    sc = fj.paper_scenario(dtype=dtype).replace(
        reference=hover([-1.0, 0.0, 1.0], seconds, dtype=dtype)
    )
    return with_wind(sc, wind if wind is not None else fan_wind(4.0, 3.0, 180.0, 0.3, dtype=dtype))


def test_turbulence_rides_on_the_local_mean():
    """Recorded in a hover in the jet: the air at the vehicle is the jet's profile there times
    the exit air, whose mean is the exit velocity and whose axial std is I U_0."""
    sc = _hover_scenario(40.0)
    _, traj = fj.fly(sc, fj.paper_fpid(0.5, 0.5), jnp.arange(4))
    pos = np.asarray(traj.pos).reshape(-1, 3)
    g = np.asarray(jet_factor(sc.wind.jet, jnp.asarray(pos.T)))
    assert g.min() > 0.8  # in the jet's core, 2 m from the exit
    base = np.asarray(traj.wind).reshape(-1, 3) / g[:, None]
    u0 = float(sc.wind.mean[0])
    assert base[:, 0].mean() == pytest.approx(u0, rel=0.02)
    assert base[:, 0].std() == pytest.approx(0.3 * u0, rel=0.05)
    assert base[:, 1].std() == pytest.approx(0.8 * 0.3 * u0, rel=0.05)


@pytest.fixture(scope="module")
def short_paper():
    return waypoints([[-1.0, 0.0, 1.2], [-1.0, 1.0, 1.2]], 1.5)


# The flights in the jet below share their compiled programs: a batch of four controllers
# and a single one (every leaf a Python float), two seeds.
JET_BATCH = fj.FPIDGains(2.0, 0.1, 0.6, jnp.array([0.25, 0.5, 0.75, 0.6]), 0.5, 0.5)


def test_calm_jet_flies_exactly_the_calm_flight(short_paper):
    base = fj.paper_scenario().replace(reference=short_paper)
    still = fj.simulate(base, JET_BATCH, jnp.arange(2))
    fan = fan_wind(4.5, 2.0, 180.0, 0.3, 0.2)
    quiet = fj.simulate(with_wind(base, calm(fan)), JET_BATCH, jnp.arange(2))
    windy = fj.simulate(with_wind(base, fan), JET_BATCH, jnp.arange(2))
    for name in ("rmse", "tv", "max_error"):
        np.testing.assert_array_equal(
            np.asarray(getattr(quiet, name)), np.asarray(getattr(still, name))
        )
    assert np.all(np.asarray(windy.tv) != np.asarray(still.tv))


def test_jet_batch_layouts_agree(short_paper):
    """One wind for all (drawn per seed, the jet tiled to the flights) and each flight alone
    (drawn per flight) fly the same flights."""
    sc = with_wind(
        fj.paper_scenario().replace(reference=short_paper), fan_wind(4.5, 2.0, 180.0, 0.3, 0.2)
    )
    together = fj.simulate(sc, JET_BATCH, jnp.arange(2))
    for i in range(4):
        alone = fj.simulate(
            sc, JET_BATCH._replace(alpha_p=float(JET_BATCH.alpha_p[i])), jnp.arange(2)
        )
        np.testing.assert_allclose(np.asarray(together.rmse)[i], np.asarray(alone.rmse), rtol=2e-5)
        np.testing.assert_allclose(np.asarray(together.tv)[i], np.asarray(alone.tv), rtol=2e-4)


def test_float32_agrees_with_float64(short_paper):
    ctrl = fj.paper_fpid(0.5, 0.5)
    m32 = fj.simulate(
        with_wind(
            fj.paper_scenario().replace(reference=short_paper), fan_wind(4.5, 2.0, 180.0, 0.3, 0.2)
        ),
        ctrl,
        jnp.arange(2),
    )
    with jax.enable_x64(True):
        ref = waypoints([[-1.0, 0.0, 1.2], [-1.0, 1.0, 1.2]], 1.5, dtype=jnp.float64)
        sc = fj.paper_scenario(dtype=jnp.float64).replace(reference=ref)
        sc = with_wind(sc, fan_wind(4.5, 2.0, 180.0, 0.3, 0.2, dtype=jnp.float64))
        m64 = fj.simulate(sc, ctrl, jnp.arange(2))
        # The driver's whole-percent truncation makes float32 flights differ in the last bits
        # of a command now and then (tests/test_chain.py measures 5e-4 on the RMSE).
        np.testing.assert_allclose(np.asarray(m32.rmse), np.asarray(m64.rmse), rtol=2e-3)
        np.testing.assert_allclose(np.asarray(m32.tv), np.asarray(m64.tv), rtol=2e-2)


def test_numpy_oracle_agrees_in_the_mean_jet(x64):
    """The independent NumPy model (its jet restated from the documentation) flies the same
    deterministic flights: the jet's mean field, no turbulence, no noise."""
    from lab.numpy_model import simulate_numpy

    ref = waypoints([[-1.0, 0.0, 1.2], [-1.0, 0.6, 1.0], [-0.6, 0.2, 1.0]], 1.0, dtype=jnp.float64)
    sc = fj.paper_scenario(dtype=jnp.float64).replace(reference=ref)
    sc = sc.replace(sensing=sc.sensing._replace(pos_noise_std=jnp.zeros((), jnp.float64)))
    sc = with_wind(sc, fan_wind(4.5, 2.0, 170.0, 0.0, dtype=jnp.float64))
    # test_float32_agrees_with_float64's float64 program: as long, one controller, two seeds
    # (deterministic here, so they fly alike); a batch in the jet: test_jet_batch_layouts_agree.
    gains = fj.paper_fpid(0.5, 0.5)
    got = fj.simulate(sc, gains, jnp.arange(2))
    want = simulate_numpy(sc, gains)
    for name in ("rmse", "tv", "max_error"):
        for seed in range(2):
            np.testing.assert_allclose(
                np.asarray(getattr(got, name))[..., seed], want[name], rtol=1e-9, err_msg=name
            )
    calm_ = simulate_numpy(with_wind(sc, calm(sc.wind)), gains)
    assert np.all(np.abs(want["rmse"] - calm_["rmse"]) > 1e-4)  # the jet acts


@pytest.mark.slow  # a float64 forward-mode derivative and its differences
def test_derivatives_with_respect_to_the_fan_match_differences(x64):
    """d(RMSE, TV)/d(peak, distance) by forward mode through the jet against central
    differences, float64, common seeds, the driver's truncation off (its derivative is a
    surrogate)."""
    ref = waypoints([[-1.0, 0.0, 1.2], [-1.0, 1.0, 1.2]], 1.0, dtype=jnp.float64)
    base = fj.paper_scenario(dtype=jnp.float64).replace(reference=ref)
    base = base.replace(bridge=base.bridge._replace(quantum=jnp.zeros((), jnp.float64)))
    seeds = jnp.arange(2)
    ctrl = fj.paper_fpid(0.5, 0.5)

    def metrics(p):
        m = fj.simulate(
            with_wind(base, fan_wind(p[0], p[1], 180.0, 0.3, 0.1, dtype=jnp.float64)), ctrl, seeds
        )
        return jnp.stack([m.rmse.mean(), m.tv.mean()])

    p = jnp.asarray([4.0, 2.5])
    jac = jax.jit(jax.jacfwd(metrics))(p)
    h = 1e-5
    f = jax.jit(jax.vmap(metrics))(
        jnp.stack([p[None] + h * jnp.eye(2), p[None] - h * jnp.eye(2)]).reshape(4, 2)
    )
    fd = (f[:2] - f[2:]).T / (2 * h)
    np.testing.assert_allclose(np.asarray(jac), np.asarray(fd), rtol=1e-4)


# --- the wind models and their checks -------------------------------------------------------


def test_models_build_and_the_preset_is_the_literature_wind():
    for name, model in WIND_MODELS.items():
        entry = {"model": name, **{k: fj.params.WIND[k].default for k in model.params}}
        assert isinstance(build_wind(check_wind(entry)), fj.WindParams)
    preset = build_wind({"model": "dryden-gusts", **PAPER_PRESET})
    for a, b in zip(jax.tree.leaves(preset), jax.tree.leaves(fj.paper_wind()), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6)


def test_the_shaken_jet_peaks_at_the_papers_speed_where_the_drone_flies():
    """fan-jet-shaken does not fit the peak: wherever the fan stands, its jet's highest mean
    speed along the paper's legs is the paper's 4.5 m/s, and it is fan-jet's at that peak."""
    from fpid_jax.wind_models import PEAK_MPS

    place = {
        "fan_distance_m": np.array([2.0, 3.4, 5.5]),
        "fan_azimuth_deg": np.array([10.0, 73.0, 250.0]),
        "fan_intensity": 0.3,
        "fan_buffet_mm_per_mps": 0.1,
    }
    shaken = build_wind({"model": "fan-jet-shaken", **place})
    jet = shaken.jet
    speed = np.linalg.norm(np.asarray(shaken.mean), axis=-1)  # the exit speed U_0
    path = lab_path()
    for i in range(3):
        one = jax.tree.map(lambda a, i=i: a[i], jet)
        peak = speed[i] * np.max(np.asarray(jax.vmap(jet_factor, in_axes=(None, -1))(one, path)))
        assert peak == pytest.approx(PEAK_MPS, rel=1e-5)
    same = fan_wind(PEAK_MPS, place["fan_distance_m"], place["fan_azimuth_deg"], 0.3, 0.1)
    for a, b in zip(jax.tree.leaves(shaken), jax.tree.leaves(same), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert WIND_MODELS["fan-jet-shaken"].peak(place).tolist() == [PEAK_MPS] * 3


@pytest.mark.parametrize(
    "entry, words",
    [
        ([1, 2], "must be a table"),
        ({"model": "typhoon"}, "is not one of"),
        ({"model": ["fan-jet"]}, "is not one of"),
        ({"model": "fan-jet", "fan_peak_mps": 3.0}, "needs fan_distance_m"),
        (
            {
                "model": "fan-jet",
                "fan_peak_mps": 5.0,
                "fan_distance_m": 3.0,
                "fan_azimuth_deg": 0.0,
                "fan_intensity": 0.2,
            },
            "fan_peak_mps=5.0 is outside",
        ),
        (
            {
                "model": "fan-jet",
                "fan_peak_mps": 3.0,
                "fan_distance_m": 1.0,
                "fan_azimuth_deg": 0.0,
                "fan_intensity": 0.2,
            },
            "fan_distance_m=1.0 is outside",
        ),
        (
            {
                "model": "fan-jet",
                "fan_peak_mps": 3.0,
                "fan_distance_m": 3.0,
                "fan_azimuth_deg": 0.0,
                "fan_intensity": float("nan"),
            },
            "fan_intensity=nan",
        ),
        (
            {
                "model": "fan-jet",
                "fan_peak_mps": 3.0,
                "fan_distance_m": 3.0,
                "fan_azimuth_deg": 0.0,
                "fan_intensity": 0.2,
                "colour": 1,
            },
            "unknown parameter 'colour'",
        ),
        (
            {
                "model": "dryden-gusts",
                "wind_mean_mps": 3.0,
                "wind_turb_mps": 1.0,
                "wind_gust_mps": 1.0,
                "wind_gust_rate_hz": 0.1,
            },
            "peaks at 5 m/s",
        ),
    ],
)
def test_wind_entries_are_checked(entry, words):
    with pytest.raises(ValueError, match=words) as err:
        check_wind(entry, "calibration.best.wind")
    assert "\n" not in str(err.value)
    if isinstance(entry, dict) and "model" in entry and entry["model"] == "fan-jet":
        assert "calibration.best.wind" in str(err.value)


def test_shipped_calibration_flies_the_fitted_wind_and_older_ones_load():
    """Version 4 ships the wind fit: paper_scenario(wind=True) flies its model (a jet, stepped
    every tick); v3 still loads and flies its own jet, v1 and v2 the literature preset; calm
    stays calm."""
    import json

    from fpid_jax.calibration import SHIPPED, calibrated_wind, shipped_calibration

    record = json.loads(SHIPPED.read_text())
    assert record["version"] == 4 and record["best"]["wind"] == shipped_calibration()["wind"]
    assert record["wind_fit"]["chosen"] == record["best"]["wind"]["model"]
    windy, still = fj.paper_scenario(wind=True), fj.paper_scenario()
    expect = build_wind(record["best"]["wind"])
    for a, b in zip(jax.tree.leaves(windy.wind), jax.tree.leaves(expect), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert (windy.wind.jet is not None) == (windy.turbulence_every == 1)
    assert still.wind.jet is None and float(jnp.abs(still.wind.mean).max()) == 0.0
    v3 = shipped_calibration(3)
    assert v3["wind"]["model"] == "fan-jet" and v3["wind"] != shipped_calibration()["wind"]
    assert calibrated_wind(v3).jet is not None
    for old in (1, 2):
        values = shipped_calibration(old)
        assert calibrated_wind(values) is None
        sc = fj.lab_scenario(fj.trajectory.paper(), True, values)
        for a, b in zip(jax.tree.leaves(sc.wind), jax.tree.leaves(fj.paper_wind()), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_calibration_with_a_bad_wind_is_refused_in_one_line(tmp_path):
    import json

    from fpid_jax.calibration import SHIPPED
    from sims.inputs import read_calibration

    record = json.loads(SHIPPED.read_text())
    record["best"]["wind"] = {**record["best"]["wind"], "fan_intensity": 9.0}
    path = tmp_path / "c.json"
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"best\.wind\.fan_intensity: 9\.0 is outside") as err:
        read_calibration(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)
