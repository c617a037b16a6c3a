"""The paper experiment, reduced: few seeds, a short trajectory; the table writers; the
mixed-controller batch that flies all eleven controllers in one call."""

import csv
import json

import jax.numpy as jnp
import numpy as np
import pytest

import fpid_jax as fj
from fpid_jax import trajectory as traj
from sims import paper
from sims.inputs import read_calibration


def test_paper_tables_loaded():
    t = paper.load_paper_tables()
    assert len(t) == 22
    assert t[("none", "PS-5")] == (0.348, 97.62)
    assert t[("wind", "T1-FPID")] == (0.386, 94.07)


@pytest.mark.slow  # ~20 s of compiles; mixed batches: tests/test_control.py
def test_mixed_controllers_equal_their_single_kinds():
    ref = traj.waypoints([[0, 0, 1], [0.5, -0.3, 1.2]], [1.0, 2.0])
    sc = fj.make_scenario(ref, True)
    singles = [fj.paper_fpid(0.25, 0.75), fj.paper_pid(), fj.paper_t1()]
    mixed = fj.mix_controllers(singles)
    seeds = jnp.arange(2)
    m_mixed = fj.simulate(sc, mixed, seeds)
    for i, c in enumerate(singles):
        m = fj.simulate(sc, c, seeds)
        # float32 rounding can depend on a flight's place in the vectorised batch (~3e-6).
        np.testing.assert_allclose(m_mixed.rmse[i], m.rmse, rtol=1e-5)
        np.testing.assert_allclose(m_mixed.tv[i], m.tv, rtol=1e-5)
    with pytest.raises(TypeError, match="controller"):
        fj.mix_controllers([object()])


def test_spearman():
    assert paper.spearman([1, 2, 3], [10, 20, 30]) == pytest.approx(1.0)
    assert paper.spearman([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    assert paper.spearman([1, 2, 2, 4], [1, 3, 2, 4]) == pytest.approx(0.9486832980505138)


@pytest.mark.slow  # the whole job end to end (four flight programs, ~40 s cold)
def test_reduced_paper_run(tmp_path):
    out = paper.run(tmp_path, calibration="none", n_seeds=2, seconds=12.0)
    assert out["n_flights"] == 2 * 11 * 2
    rows = list(csv.DictReader((tmp_path / "tables.csv").read_text().splitlines()))
    assert len(rows) == 22
    assert rows[0].keys() >= {
        "wind",
        "controller",
        "alpha_p",
        "alpha_d",
        "rmse_m",
        "tv",
        "rmse_std",
        "tv_std",
        "n_ok",
    }
    assert {r["controller"] for r in rows} == {"sit2", "pid", "t1"}
    for r in rows:
        assert float(r["rmse_m"]) > 0 and np.isfinite(float(r["tv"]))
        assert int(r["n_ok"]) == 2
    md = (tmp_path / "tables.md").read_text()
    for title in ("Table I", "Table II", "Table III", "Table IV", "Spearman"):
        assert title in md
    for name in (
        "fig8_xyz_none.png",
        "fig9_3d_none.png",
        "fig10_xyz_wind.png",
        "fig11_3d_wind.png",
        "cells_spread.png",
    ):
        assert (tmp_path / name).stat().st_size > 10_000


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="seeds"):
        paper.run(tmp_path, n_seeds=1)
    with pytest.raises(ValueError, match="seconds"):
        paper.paired_scenario(None, seconds=500.0)
    bad = tmp_path / "calibration.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="calibration"):
        read_calibration(bad)
    with pytest.raises(ValueError, match="unknown parameter"):
        fj.apply_calibration(fj.paper_scenario(), {"gravity": 3.0})


def test_calibration_objective_prefers_the_paper():
    from lab import calibrate as calibration
    from sims.paper_report import spearman_rows

    # The objective is zero for a perfect match and grows with the log-ratio.
    class M:
        pass

    m = M()
    t = paper.load_paper_tables()
    rm = np.array([t[("none", c)][0] for c in fj.control.PAPER_CELLS])
    tv = np.array([t[("none", c)][1] for c in fj.control.PAPER_CELLS])
    m.rmse = np.stack([rm, 2 * rm])[:, :, None]
    m.tv = np.stack([tv, tv])[:, :, None]
    m.status = np.zeros_like(m.rmse, dtype=np.int32)
    loss = calibration.objective(m, rm, tv)
    assert loss[0] == 0.0 and loss[1] == pytest.approx(np.log(2.0) ** 2)  # ranks intact
    # Reversed ranks at the lab's magnitudes cost the rank terms: 0.1 x (2 + 2).
    order = np.argsort(rm)
    flipped = rm.copy()
    flipped[order] = rm[order[::-1]]
    m.rmse = np.stack([flipped, rm])[:, :, None]
    lab_rho = spearman_rows(flipped[None], rm)[0]
    assert lab_rho == pytest.approx(paper.spearman(flipped, rm))
    expect = np.mean(np.log(flipped / rm) ** 2) + calibration.RANK_WEIGHT * (1 - lab_rho)
    assert calibration.objective(m, rm, tv)[0] == pytest.approx(expect)
    m.status[1, 3, 0] = 2
    assert calibration.objective(m, rm, tv)[1] == np.inf


@pytest.mark.slow  # four chains and six refits, a few candidates each (~1.5 min of compiles)
def test_calibrate_command_writes_a_record_the_commands_accept(tmp_path, capsys):
    """`python -m lab calibrate` on a tiny design: it fits every chain, refits the best with
    each parameter at its literature value and writes OUT/calibration.json with the command
    that makes it; `fpid paper` and `fpid fly` accept the file (--calibration)."""
    from lab.calibrate import main as calibrate
    from sims.cli import main

    out = tmp_path / "paper"
    sizes = ["--global-points", "4", "--local-points", "2", "--calibration-seeds", "1"]
    assert calibrate([str(out), *sizes]) == 0
    record = json.loads((out / "calibration.json").read_text())
    assert record["command"] == f"python -m lab calibrate {out} " + " ".join(sizes)
    assert set(record["chains"]) == set(fj.bridge.CHAINS)
    assert record["best"]["chain"] in fj.bridge.CHAINS
    assert set(record["fixed_at_literature"]) == set(fj.calibration.FITTED[record["best"]["chain"]])
    text = capsys.readouterr().out
    assert "calibration safebebop-2019:" in text and str(out / "calibration.json") in text
    paper_argv = ["--seeds", "2", "--seconds", "3", "--out", str(out)]
    assert main(["paper", "--calibration", str(out / "calibration.json"), *paper_argv]) == 0
    tables = (out / "tables.md").read_text()
    assert str(out / "calibration.json") in tables and "`python -m lab calibrate`" in tables
    assert (
        main(
            [
                "fly",
                "--seconds",
                "1",
                "--calibration",
                str(out / "calibration.json"),
                "--out",
                str(tmp_path / "fly"),
            ]
        )
        == 0
    )
