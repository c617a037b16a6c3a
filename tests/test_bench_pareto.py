"""``python -m lab pareto`` reduced (2 s flights, population 8), its comparison rule on
hand-made records, pymoo's NSGA-II as a driver, and its option checks."""

import json

import numpy as np
import pytest

from lab.bench import pareto as bp


def _rec(method, hv, wall, budget=100, seed=0, dominates=True):
    return {
        "method": method,
        "budget": budget,
        "seed": seed,
        "hv_heldout": hv,
        "opt_wall_s": wall,
        "strictly_dominates_all": dominates,
    }


def test_versus_rule_on_hand_made_records():
    """Better on HV by more than two standard errors and not slower than 1.05x: met; a tie
    on HV with 0.9x the wall time: met; better on HV but 1.5x the wall time: not met."""
    ours = [_rec("a", hv, 10.0) for hv in (10.0, 10.2, 9.8)]
    base = [_rec("b", hv, 10.4) for hv in (9.0, 9.2, 8.8)]
    v = bp._versus(ours, base)
    assert v["hv_mean_difference"] == pytest.approx(1.0)
    assert v["hv_difference_se"] == pytest.approx(np.sqrt(2 * 0.04 / 3))
    assert v["hv_better"] and v["wall_not_worse"] and v["met"]
    tie = [_rec("a", hv, 9.0) for hv in (9.0, 9.2, 8.8)]
    v = bp._versus(tie, base)
    assert not v["hv_better"] and v["hv_not_worse"] and v["wall_better"] and v["met"]
    slow = [_rec("a", hv, 15.6) for hv in (10.0, 10.2, 9.8)]
    v = bp._versus(slow, base)
    assert v["hv_better"] and not v["wall_not_worse"] and not v["met"]
    assert v["wall_median_ratio"] == pytest.approx(1.5)


def test_wall_ratio_pairs_runs_made_side_by_side():
    """A baseline run of another day (another load) is left out of the wall-time ratio; with
    no side-by-side pair at all the ratio is that of the medians."""

    def dated(rec, date):
        return dict(rec, date_utc=date)

    ours = [
        dated(_rec("a", 10.0, 12.0, seed=0), "2026-12-15T10:00:00Z"),
        dated(_rec("a", 10.0, 12.0, seed=1), "2026-12-15T10:02:00Z"),
    ]
    base = [
        dated(_rec("b", 9.0, 8.0, seed=0), "2026-12-12T10:00:00Z"),
        dated(_rec("b", 9.0, 12.5, seed=1), "2026-12-15T10:03:00Z"),
    ]
    v = bp._versus(ours, base)
    assert v["wall_pairs"] == 1 and v["wall_median_ratio"] == pytest.approx(12.0 / 12.5)
    v = bp._versus(ours, base[:1])
    assert v["wall_pairs"] == 0 and v["wall_median_ratio"] == pytest.approx(12.0 / 8.0)


def test_halves_compare_each_half_of_the_common_seeds():
    ours = [_rec("a", 10.0 + 0.1 * (s % 2), 10.0, seed=s) for s in range(8)]
    base = [_rec("b", 9.0 + (s >= 4), 10.0, seed=s) for s in range(9)]  # seed 8: ours lacks it
    low, high = bp._halves(ours, base)
    assert low["seeds"] == [0, 3] and high["seeds"] == [4, 7]
    assert low["hv_mean_difference"] == pytest.approx(1.05)
    assert high["hv_mean_difference"] == pytest.approx(0.05)
    assert bp._halves(ours[:7], base) == []  # fewer than 8 common seeds


def test_targets_use_the_best_run_of_any_budget():
    runs = [
        _rec("a", 9.0, 1.0),
        _rec("a", 9.5, 1.0, seed=1),
        _rec("b", 8.0, 1.0),
        _rec("b", 9.6, 10.0, budget=1000, dominates=False),
    ]
    t = bp._targets(runs, 100, "a")
    assert t["best_hv_heldout"]["hv_heldout"] == 9.6
    assert t["hv_fraction_of_best"]["mean"] == pytest.approx(9.25 / 9.6)
    assert t["hv_fraction_of_best"]["worst_run"] == pytest.approx(9.0 / 9.6)
    assert not t["hv_fraction_of_best"]["met"]  # 96.4 % < 99 %
    assert t["dominates_paper"] == {"runs": 2, "runs_met": 2, "met": True}
    assert "versus_pymoo" not in t  # no pymoo run in these records


@pytest.mark.slow  # a comparison of seven methods (~35 s); its job is tested in test_pareto_job
def test_tiny_comparison_writes_record_table_and_figure(tmp_path):
    out_json, out_md = tmp_path / "bench" / "pareto.json", tmp_path / "pareto" / "compare.md"
    kwargs = dict(
        budget=32,
        runs=2,
        methods=("nsga2", "pymoo-nsga2"),
        long_factor=2,
        long_methods=("nsga2",),
        opt_seeds=2,
        eval_seeds=2,
        seconds=2.0,
        population=8,
        calibration="none",
        default_method="nsga2",
        progress=False,
    )
    record = bp.run(out_json, out_md, **kwargs)
    saved = json.loads(out_json.read_text())
    assert saved == json.loads(json.dumps(record)) and saved["complete"]
    assert [(r["method"], r["budget"], r["seed"]) for r in saved["runs"]] == [
        ("nsga2", 32, 0),
        ("pymoo-nsga2", 32, 0),
        ("nsga2", 32, 1),
        ("pymoo-nsga2", 32, 1),
        ("nsga2", 64, 0),
    ]
    for r in saved["runs"]:
        # equal budgets: every method flew the same number of flights
        assert r["flights_used"] == r["budget"]
        assert r["flights_history"][-1] == r["budget"]
        assert len(r["hv_history"]) == len(r["flights_history"])
        assert np.all(np.diff(r["hv_history"]) >= 0) and r["hv_heldout"] >= 0
        assert r["opt_wall_s"] > 0 and len(r["front_heldout"]) == r["n_front_heldout"]
        # pymoo's NSGA-II ran as many generations as ours, each flight archived once
        assert r["driver"]["generations"] == r["budget"] // 16 - 1
    assert set(saved["summary"]) == {"nsga2", "pymoo-nsga2"}
    assert list(saved["summary_long"]) == ["64"] and set(saved["summary_long"]["64"]) == {"nsga2"}
    t = saved["targets"]
    assert t["best_hv_heldout"]["hv_heldout"] == max(r["hv_heldout"] for r in saved["runs"])
    assert set(t["versus_pymoo"]) >= {"hv_mean_difference", "wall_median_ratio", "met"}
    md = out_md.read_text()
    for text in (
        "| nsga2 | 2 |",
        "| pymoo-nsga2 | 2 |",
        "2x budget (64 flights)",
        "Against pymoo's NSGA-II",
        "compare.png",
    ):
        assert text in md, text
    assert (out_md.with_name("compare.png")).stat().st_size > 10_000
    assert not list(tmp_path.rglob("*.tmp"))

    # The same command again reuses every run (nothing flies); one more seed adds one run.
    again = bp.run(
        out_json, out_md, **{**kwargs, "long_factor": 1, "runs": 3, "methods": ("nsga2",)}
    )
    assert again["runs"][:5] == saved["runs"] and len(again["runs"]) == 6
    assert again["runs"][5]["method"] == "nsga2" and again["runs"][5]["seed"] == 2
    assert again["reused_runs"] == 2 and len(again["commands"]) == 2
    assert list(again["summary_long"]) == ["64"]  # the long run of the first command is kept
    # another configuration in the same record is refused, and the record is kept
    with pytest.raises(ValueError, match="another configuration"):
        bp.run(out_json, out_md, **{**kwargs, "opt_seeds": 3})
    assert json.loads(out_json.read_text()) == json.loads(json.dumps(again))


@pytest.mark.parametrize(
    "kwargs, text",
    [
        (dict(methods=("nsga2", "simplex")), "'simplex'"),
        (dict(runs=0), "runs=0"),
        (dict(long_factor=0), "long_factor=0"),
        (dict(budget=3), "budget=3"),
    ],
)
def test_bad_options_raise_before_flying(tmp_path, kwargs, text):
    args = dict(seconds=2.0, population=8, opt_seeds=2, calibration="none", progress=False)
    with pytest.raises(ValueError, match=text.replace("(", r"\(")):
        bp.run(tmp_path / "p.json", tmp_path / "c.md", **{**args, **kwargs})
    assert not (tmp_path / "p.json").exists()
