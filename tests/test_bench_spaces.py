"""``python -m lab spaces``, reduced: two spaces, two methods, one seed, 1 s of search on
0.5 s flights; the record, its targets and its files, and a second call that reuses it."""

from __future__ import annotations

import json

import pytest

from lab.bench import spaces


@pytest.mark.slow  # compiles the warm-up of two spaces (~1 min)
def test_tiny_comparison_and_its_reuse(tmp_path):
    out_json, out_dir = tmp_path / "spaces.json", tmp_path / "spaces"
    kw = dict(
        spaces=("paper", "fou5"),
        methods=("sms-emoa", "psl"),
        runs=1,
        wall_s=1.0,
        opt_seeds=2,
        eval_seeds=2,
        seconds=0.5,
        population=8,
        progress=False,
    )
    record = spaces.run(out_json, out_dir, **kw)
    assert record["complete"] and len(record["runs"]) == 4
    for r in record["runs"]:
        assert r["hv_heldout"] >= 0 and 0 < r["sim_share"] <= 1
        assert r["budget"] >= 8 * 2  # at least one generation
    assert set(record["summary"]) == {"paper", "fou5"}
    t = record["targets"]
    assert set(t["gradient_beats_evolution"]) == {"fou5"}
    assert set(t["richer_than_paper"]) == {"fou5"} and set(t["sim_share"]) == {"sms-emoa", "psl"}
    assert set(record["knees"]) == {"paper", "fou5"}
    for name in ("compare.md", "fronts.png", "curves.png"):
        assert (out_dir / name).stat().st_size > 0
    assert json.loads(out_json.read_text())["complete"]
    again = spaces.run(out_json, out_dir, **kw)  # nothing left to fly: the same runs
    assert again["runs"] == record["runs"]
    with pytest.raises(ValueError, match="another configuration"):
        spaces.run(out_json, out_dir, **dict(kw, wall_s=2.0))
