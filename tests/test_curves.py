"""Control curves as tables (fpid_jax.curves, sims.controller_files.load_curves): the
interpolation error stays inside its bound, a table flies its controller's flights, files
round-trip in JSON and YAML, and a malformed file is refused in one line."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

import fpid_jax as fj
from fpid_jax.curves import control_curves, curve_grid, curves_controller
from fpid_jax.fuzzy import FOUTerm, phi, term_output
from fpid_jax.trajectory import first_seconds, paper
from sims.controller_files import curves_document, load_curves

SEEDS = jnp.arange(2)


def _five(dtype=jnp.float64):
    v = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return fj.FOUGains(
        v(1.8),
        v(0.2),
        v(0.7),
        FOUTerm((v(0.3), v(0.8), v(0.6)), (v(0.35),)),
        FOUTerm((v(0.5), v(0.5), v(0.5)), (v(0.5),)),
        FOUTerm((v(0.9), v(0.2), v(0.7)), (v(0.6),)),
    )


def _bound(f, grid, kinks=()):
    """Linear interpolation's error bound, the largest over the cells: h^2/8 max|f''| on the
    cell (f'' on 39 points inside it, away from a kink), plus h/4 |jump of f'| on a cell
    holding a kink."""
    d = 1e-6
    lo, hi = grid[:-1, None], grid[1:, None]
    x = lo + (hi - lo) * np.linspace(0, 1, 41)[None, 1:-1]
    near = np.zeros_like(x, bool)
    bound = np.zeros(lo.shape[0])
    for k in [k for c in kinks for k in (c, -c)]:
        near |= np.abs(x - k) <= 3 * d
        jump = abs(
            (f(np.array([k + 3 * d])) - f(np.array([k + 2 * d])))[0] / d
            - (f(np.array([k - 2 * d])) - f(np.array([k - 3 * d])))[0] / d
        )
        holds = ((lo <= k) & (k <= hi))[:, 0]
        bound += np.where(holds, (hi - lo)[:, 0] / 4 * jump, 0.0)
    second = np.abs((f(x + d) - 2 * f(x) + f(x - d)) / d**2)
    second = np.where(near, 0.0, second).max(axis=1)
    return float(np.max(bound + (hi - lo)[:, 0] ** 2 / 8 * second))


@pytest.mark.parametrize("points", [101, 401])
def test_interpolation_error_is_inside_its_bound(x64, points):
    grid = curve_grid(points)
    test = np.linspace(-1, 1, 100003)
    cases = [(lambda s, a=a: np.asarray(phi(jnp.asarray(s), a)), ()) for a in (0.1, 0.5, 0.8)]
    t = _five().term_p
    cases.append((lambda s: np.asarray(term_output(jnp.asarray(s), t)), (0.35,)))
    for f, kinks in cases:
        err = np.abs(np.interp(test, grid, f(grid)) - f(test)).max()
        bound = _bound(f, grid, kinks)
        assert err <= bound * 1.05 + 1e-14
        assert err > bound / 100  # the bound is not vacuous


@pytest.mark.parametrize(
    "chain", [pytest.param("direct", marks=pytest.mark.slow), "safebebop-2017-feedback"]
)  # the default chain by default
def test_tables_fly_their_controllers_flights(x64, chain):
    """401-point tables fly their controller's flights to 3e-4 (on the calibrated chain the
    whole-percent truncation turns the tables' small command differences into steps now and
    then); on the direct chain the difference falls with the cell squared (second order)."""
    sc = fj.make_scenario(
        first_seconds(paper(dtype=jnp.float64), 10.0, 0.01), True, jnp.float64, chain=chain
    )
    paper_fpid = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), fj.paper_fpid(0.25, 0.75))
    # The five-set term (kinks, heights) by default; the paper's curves with the direct chain.
    for g in (paper_fpid, _five()) if chain == "direct" else (_five(),):
        a = fj.simulate(sc, g, SEEDS)
        b = fj.simulate(sc, curves_controller(control_curves(g)), SEEDS)
        np.testing.assert_allclose(b.rmse, a.rmse, rtol=3e-4)
        np.testing.assert_allclose(b.tv, a.tv, rtol=3e-4)
        if chain == "direct":
            coarse = fj.simulate(sc, curves_controller(control_curves(g, 201)), SEEDS)
            ratio = np.abs(coarse.tv - a.tv).max() / np.abs(b.tv - a.tv).max()
            assert ratio > 2.5  # about 4 for a second-order error


def test_per_axis_curves_differ_by_axis():
    g = fj.horizontal_vertical(fj.paper_fpid(0.2, 0.3), fj.paper_fpid(0.7, 0.8)._replace(k_p=1.0))
    c = control_curves(g)
    np.testing.assert_array_equal(c["x"]["phi_p"], c["y"]["phi_p"])
    assert c["z"]["k_p"] == 1.0 and c["x"]["k_p"] == 2.0
    np.testing.assert_allclose(
        c["z"]["phi_d"], np.asarray(phi(jnp.asarray(c["sigma"]), 0.8)), atol=1e-6
    )


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_file_round_trip_flies_the_same(tmp_path, suffix):
    g = fj.paper_fpid(0.25, 0.75)
    doc = curves_document(
        {"knee": g, "five": jax.tree.map(lambda x: x, _five(jnp.float32))}, note="test", family=None
    )
    path = tmp_path / f"curves{suffix}"
    path.write_text(json.dumps(doc) if suffix == ".json" else yaml.safe_dump(doc))
    back = load_curves(path)
    assert sorted(back) == ["five", "knee"]
    assert doc["controllers"]["knee"]["ros"]["z"]["alpha_d"] == 0.75
    assert "ros" not in doc["controllers"]["five"]
    sc = fj.make_scenario(first_seconds(paper(dtype=jnp.float32), 3.0, 0.01), True, jnp.float32)
    want = fj.simulate(sc, curves_controller(control_curves(g)), SEEDS)
    got = fj.simulate(sc, curves_controller(back["knee"]), SEEDS)
    np.testing.assert_array_equal(got.rmse, want.rmse)  # the file holds the tables exactly


def _write(tmp_path, doc):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda d: d.update(schema="x"), r"schema: 'x' is not one of 'fpid-jax-curves/1'"),
        (lambda d: d["sigma"].reverse(), r"sigma must rise strictly from -1 to 1"),
        (
            lambda d: d["controllers"]["a"]["axes"]["x"].update(k_p=11.0),
            r"a\.axes\.x\.k_p: 11\.0 is outside",
        ),
        (
            lambda d: d["controllers"]["a"]["axes"]["y"]["phi_d"].pop(),
            r"a\.axes\.y\.phi_d has 100 values",
        ),
        (
            lambda d: d["controllers"]["a"]["axes"]["z"]["phi_p"].__setitem__(60, -0.5),
            r"a\.axes\.z\.phi_p: the curve must stay in \[-1, 1\] and never decrease",
        ),
        (
            lambda d: d["controllers"]["a"]["axes"]["z"]["phi_i"].__setitem__(3, float("nan")),
            r"a\.axes\.z\.phi_i\[3\]: not a finite number",
        ),
        (lambda d: d["controllers"]["a"]["axes"].pop("y"), r"a\.axes\.y: missing"),
    ],
)
def test_bad_curves_files_are_refused(tmp_path, mutate, match):
    doc = curves_document({"a": fj.paper_fpid()}, points=101)
    mutate(doc)
    with pytest.raises(ValueError, match=match):
        load_curves(_write(tmp_path, doc))
    with pytest.raises(FileNotFoundError, match="not found"):
        load_curves(tmp_path / "missing.json")


def test_every_curves_file_the_tool_writes_reads_back_through_its_schema(tmp_path):
    """The strict schema takes what the pareto job writes: every fuzzy kind, the family, the
    parameters, the ROS keys and a knob file's model, as YAML (no aliases) and as JSON."""
    from sims.controller_files import curves_document, load_curves
    from sims.pareto.outputs import curves_text

    ctrls = {
        "sit2": fj.paper_fpid(),
        "t1": fj.paper_t1(),
        "fou": fj.fou_gains(fj.paper_fpid(0.3)),
        "axis": fj.horizontal_vertical(fj.paper_fpid(0.25), fj.paper_fpid(0.75)),
    }
    doc = curves_document(
        ctrls, points=11, note="n", family="paper", parameters={k: {"k_p": 1.0} for k in ctrls}
    )
    doc["knob"] = {"model": "m", "control_points_z": [[0.0, 1.0], [1.0, 2.0]]}
    for suffix in (".yaml", ".json"):
        path = tmp_path / f"c{suffix}"
        path.write_text(curves_text(doc, suffix))
        assert "*id" not in path.read_text()
        back = load_curves(path)
        assert sorted(back) == sorted(ctrls)
        np.testing.assert_array_equal(
            back["axis"]["z"]["phi_p"], np.asarray(doc["controllers"]["axis"]["axes"]["z"]["phi_p"])
        )
