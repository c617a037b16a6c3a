"""The wind fit's strategies (``lab.wind_fit``) on a synthetic lab: flights replaced by known
functions of the wind's numbers, so the staged fit's bookkeeping is checked in a second."""

import numpy as np
import pytest

from lab import calibrate_wind as cw
from lab import wind_experiments, wind_fit

JET_BEST = {"fan_peak_mps": 3.0, "fan_distance_m": 3.0, "fan_azimuth_deg": 90.0}
BUFFET_BEST = 0.2  # where the synthetic TV meets the lab's


def _synthetic(lab):
    """A fake ``Flyer.__call__``: the RMSE is the lab's, off by how far the jet is from
    ``JET_BEST`` (so stage 1 must find the jet); the TV the lab's calm TV times a rise that
    reaches the lab's at ``BUFFET_BEST`` (so stage 2 must find the buffeting)."""
    scale = {"fan_peak_mps": 1.0, "fan_distance_m": 1.0, "fan_azimuth_deg": 60.0}

    def fly(self, pts):
        full = self.full(pts)
        miss = sum(((full[k] - v) / scale[k]) ** 2 for k, v in JET_BEST.items())
        b = full["fan_buffet_mm_per_mps"][:, None]
        rm = lab.rm[None] * (1 + miss[:, None])
        rise = 1 + (lab.tv / lab.tv0 - 1)[None] * b / BUFFET_BEST
        tv = lab.tv0[None] * rise
        out = rm, tv, np.ones(len(miss), bool)
        self.seen.add(full, *out)
        return out

    return fly


@pytest.fixture
def lab(monkeypatch):
    lab0 = cw.Lab(np.ones(11), np.ones(11))
    lab = cw.Lab(lab0.rm0, lab0.tv0)  # calm flights as the lab's calm tables: rises compare
    monkeypatch.setattr(wind_fit.Flyer, "__call__", _synthetic(lab))
    return lab


def _staged(lab):
    """Both staged variants fitted on the synthetic lab: their shared stage 1 and records."""
    shared = {}
    fits = {
        name: cw._fitter(cw.FITS[name], None, None, lab, 64, 16, 0, shared)
        for name in ("fan-jet-staged", "fan-jet-staged-tv")
    }
    assert len(shared) == 1  # the variants share stage 1
    names = cw.WIND_MODELS["fan-jet-buffet"].params
    score = cw.Scorer(wind_fit.Flyer(None, "fan-jet-buffet", None, wind_fit.Pool(names)), lab)
    return next(iter(shared.values())), {
        n: cw._record(cw.FITS[n], f, lab, 0, score) for n, f in fits.items()
    }


def test_staged_fit_fits_the_jet_without_buffeting_then_the_buffeting_alone(lab):
    stage_one, records = _staged(lab)
    # Stage 1 flew no buffeting; stage 2 flew each fold's jet and nothing else.
    seen = stage_one.seen.points
    jet_rows = seen["fan_buffet_mm_per_mps"] == 0.0
    assert jet_rows.sum() >= 64 + 17 * 2 * 16
    n_grid = len(stage_one._grids)
    assert n_grid == 17 and len(stage_one._jets) == 17  # 11 + 5 splits + all cells
    for train, grid in stage_one._grids.items():
        jet = stage_one._jets[train]
        assert all(np.all(grid.points[k] == v) for k, v in jet.items())
        assert grid.ok.size == wind_fit.STAGE2_GRID
    for name, rec in records.items():
        assert rec["model"] == "fan-jet-buffet" and rec["strategy"] == "staged"
        assert rec["stage2"]["tv_rise_weight"] == cw.FITS[name].tv_rise_weight
        values = rec["all_cells"]["values"]
        assert set(values) == set(cw.WIND_MODELS["fan-jet-buffet"].params)  # four numbers
        for (k, v), tol in zip(JET_BEST.items(), (0.3, 0.3, 20.0), strict=True):
            assert values[k] == pytest.approx(v, abs=tol)  # stage 1 found the jet
        # Stage 2's grid step is 0.3 / 23; the refinement lands within a fine step of 0.2.
        assert values["fan_buffet_mm_per_mps"] == pytest.approx(BUFFET_BEST, abs=0.005)
        assert rec["out_of_fold"]["tv_rise"] > 1.2  # the buffeting gave the TV its rise
        assert rec["candidates_flown"] <= stage_one.seen.ok.size + 17 * wind_fit.STAGE2_REFINE
        # Scored on fresh seeds; the synthetic flights have no noise, so the same figures.
        fresh, own = rec["out_of_fold"], rec["out_of_fold_fit_seeds"]
        np.testing.assert_allclose(fresh["rmse"], own["rmse"])
        assert fresh["objective"] == pytest.approx(own["objective"])
        for key in ("out_of_fold", "splits_test", "leave_one_out", "all_cells", "reach"):
            assert key in rec
    # The two variants' folds used the same jets.
    a, b = (records[n]["leave_one_out"] for n in records)
    for fa, fb in zip(a, b, strict=True):
        assert {k: fa["values"][k] for k in JET_BEST} == {k: fb["values"][k] for k in JET_BEST}


def test_stage_two_levels_fly_the_folds_jets_at_each_level(lab, monkeypatch):
    _, records = _staged(lab)
    monkeypatch.setattr(wind_experiments, "calm_lab", lambda *a: lab)
    record = {"seconds": 1.0, "n_seeds": 1, "models": records}
    out = wind_experiments.stage_two_levels(record, "fan-jet-staged", [0.0, BUFFET_BEST])
    none, best = out["levels"]
    assert none["value"] == 0.0 and none["tv_rise"] == pytest.approx(1.0)
    assert best["tv_rise"] == pytest.approx(np.mean(lab.tv / lab.tv0))
    assert none["rmse_rho"] == best["rmse_rho"]  # the synthetic buffeting leaves the RMSE


def test_the_tv_rise_weight_weighs_only_the_tv_rises(lab):
    rm = lab.rm[None] * np.array([[1.0], [1.1]])
    tv = lab.tv0[None] * np.array([[1.0], [1.2]])  # no TV rise
    ok = np.ones(2, bool)
    cells = list(range(11))
    base = cw.wind_objective(rm, tv, ok, lab, cells)
    heavy = cw.wind_objective(rm, tv, ok, lab, cells, tv_rise_weight=1.0)
    miss = np.mean(np.log((tv / lab.calm_tv) / (lab.tv / lab.tv0)) ** 2, axis=-1)
    np.testing.assert_allclose(heavy - base, (1.0 - cw.TV_MAGNITUDE_WEIGHT) * miss)


@pytest.mark.slow  # real flights of 1 s, a few programs (~40 s of compiles)
def test_staged_fit_flies_the_buffet_model(monkeypatch):
    """The staged fit on real flights: a record of four numbers of fan-jet-buffet, chosen by
    its out-of-fold objective, and no calibration written."""
    import fpid_jax as fj

    for module in (wind_fit, cw):
        monkeypatch.setattr(module, "STAGE2_GRID", 3)
        monkeypatch.setattr(module, "STAGE2_REFINE", 2)
    rec = cw.calibrate_wind(
        fj.calibration.shipped_calibration(),
        n_global=2,
        n_local=0,
        n_seeds=1,
        seconds=1.0,
        models=("fan-jet-staged",),
    )
    fit = rec["models"]["fan-jet-staged"]
    assert rec["chosen"] == "fan-jet-staged" and rec["wind"]["model"] == "fan-jet-buffet"
    assert fit["stage2"]["grid"] == 3  # refinements clipped at the box's ends fly fewer
    assert 2 + 17 * 3 < fit["candidates_flown"] <= 2 + 17 * 3 + 17 * 2
    assert np.isfinite(fit["out_of_fold"]["objective"])
    fj.wind_models.check_wind(rec["wind"])


def test_the_command_adds_the_wind_to_the_calibration_given(tmp_path, monkeypatch):
    """``python -m lab calibrate-wind OUT --calibration FILE`` writes FILE's record with the
    chosen wind in ``best`` and the fit, stating the command that makes it, in ``wind_fit``
    (the fit itself replaced by the shipped record's, so nothing flies)."""
    import json

    from fpid_jax.calibration import SHIPPED
    from sims.inputs import read_calibration

    shipped = json.loads(SHIPPED.read_text())
    base = {k: v for k, v in shipped.items() if k != "wind_fit"}
    base["best"] = {k: v for k, v in shipped["best"].items() if k != "wind"}
    (tmp_path / "base.json").write_text(json.dumps(base))
    monkeypatch.setattr(cw, "calibrate_wind", lambda *a, **k: dict(shipped["wind_fit"]))
    out, given = tmp_path / "out", tmp_path / "base.json"
    assert cw.main([str(out), "--calibration", str(given), "--wind-global-points", "8"]) == 0
    record = json.loads((out / "calibration.json").read_text())
    assert record["best"] == shipped["best"] and record["command"] == base["command"]
    assert record["wind_fit"]["command"] == (
        f"python -m lab calibrate-wind {out} --calibration {given} --wind-global-points 8 "
        "--wind-local-points 96 --calibration-seeds 6"
    )
    assert read_calibration(out / "calibration.json")["wind"] == shipped["best"]["wind"]
