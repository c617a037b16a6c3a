"""The layout experiment computes the same flights both ways."""

from sims import bench_layout


def test_both_layouts_agree():
    row = bench_layout.measure(8, repeats=1)
    assert row["max_abs_pos_difference_m"] < 1e-4
    assert set(row["median_s"]) == {"vmap", "batch_last"} and row["vmap_over_batch_last"] > 0
