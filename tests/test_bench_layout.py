"""The layout experiment computes the same flights both ways."""

import pytest

from sims import bench_layout


def test_both_layouts_agree():
    row = bench_layout.measure(8, repeats=1)
    assert row["max_abs_pos_difference_m"] < 1e-4
    assert set(row["median_s"]) == {"vmap", "batch_last"} and row["vmap_over_batch_last"] > 0


@pytest.mark.slow  # 20 s of compiles; each fpid bench sim record holds the same checks
def test_vmapped_layout_flies_the_same_flights():
    """bench sim's side-by-side baseline (flights vmapped one by one, the layout before
    batch-last) gives simulate's metrics: the ratio compares the same work."""
    from sims import bench_sim

    row = bench_sim.measure_layouts(16, seconds=2.0, reps=1)
    assert row["same_status"]
    assert row["max_rel_rmse_difference"] < 1e-5
    assert row["vmapped_over_batch_last"] > 0
