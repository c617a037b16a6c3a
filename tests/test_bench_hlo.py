"""lab.bench.hlo: the census of the compiled simulator, and the structure it guards (the
documented speed property that no fusion of the flight loop is split over XLA's threads)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest

from fpid_jax.fastmath import sincos
from lab.bench.hlo import _SPLIT, census

pytestmark = pytest.mark.perf  # asserts on XLA's compiled program: its own group


@pytest.fixture(scope="module")
def rec():
    return census(batch=64, seconds=2.0)


def test_census_finds_the_tick_and_the_rk4_stages(rec):
    roles = {r["role"]: r for r in rec["loops"]}
    assert roles["tick"]["trip_count"] == 100  # one chunk of ticks
    stages = roles["RK4 stages (x4 per tick)"]
    assert stages["trip_count"] == 4
    # The Euler angles' sines and cosines are computed in one fusion per stage
    # (fpid_jax.flight._store_trig), not copied into every fusion that reads them.
    assert stages["sincos_fusions_per_iteration"] == 1
    assert 100 < stages["ops_per_flight_per_iteration"] < 1000
    assert 1000 < rec["ops_per_flight_tick"] < 10000


def test_no_fusion_of_the_flight_loop_is_split_over_threads():
    # A device's flights (2,048 at most per block) with XLA's pool of one thread per core:
    # XLA splits compute-bound fusions over it (the control below shows it does here), and
    # none of the tick's or the RK4 stages' fusions may be split (fpid_jax.flight's note).
    control = jax.jit(lambda x: sincos(x)[0]).lower(jnp.ones((6, 2048))).compile().as_text()
    if _SPLIT not in control:
        pytest.skip("XLA splits no fusion here (a pool of one thread: one core, or pinned)")
    roles = {r["role"]: r for r in census(batch=2048 * jax.device_count(), seconds=1.0)["loops"]}
    assert roles["tick"]["split_fusions_per_iteration"] == 0
    assert roles["RK4 stages (x4 per tick)"]["split_fusions_per_iteration"] == 0
