"""Step-response shape metrics (sims/response.py) on responses whose shape is known in closed
form: a second-order step (overshoot exp(-pi zeta / sqrt(1 - zeta^2)), rise and settling
times), a first-order one (no overshoot, rise ln 9 tau), and a response that never settles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sims.response import SETTLE_BAND, step_responses, steps_of

DT = 0.001


def _reference(step=1.0, hold=10.0):
    n = int(round(hold / DT))
    ref = np.zeros((2 * n, 3))
    ref[n:, 0] = step
    return ref, n


def _second_order(t, zeta, wn):
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


@pytest.mark.parametrize("zeta", [0.2, 0.5])
def test_second_order_step(zeta):
    ref, n = _reference(step=-1.0)
    t = np.arange(n) * DT
    pos = ref.copy()
    pos[n:, 0] = -_second_order(t, zeta, 4.0)
    s = step_responses(pos, ref, DT)
    assert list(s.axis) == [0] and list(s.step) == [0]
    expect = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert float(s.overshoot_pct[0]) == pytest.approx(expect, rel=1e-3)
    # Swings beyond the band: every extremum of |e| > band counts one crossing.
    peaks = [math.exp(-math.pi * zeta * k / math.sqrt(1 - zeta**2)) for k in range(1, 30)]
    assert int(s.crossings[0]) == sum(p > SETTLE_BAND for p in peaks)
    assert np.isfinite(s.settling_s[0]) and s.settling_s[0] < 10.0


def test_first_order_step():
    ref, n = _reference(step=1.0)
    t = np.arange(n) * DT
    pos = ref.copy()
    pos[n:, 0] = 1 - np.exp(-t / 0.5)
    s = step_responses(pos, ref, DT)
    assert float(s.overshoot_pct[0]) == 0.0 and int(s.crossings[0]) == 0
    assert float(s.rise_s[0]) == pytest.approx(0.5 * math.log(9), abs=2 * DT)
    assert float(s.settling_s[0]) == pytest.approx(0.5 * math.log(1 / SETTLE_BAND), abs=2 * DT)


def test_unsettled_and_batched():
    ref, n = _reference()
    pos = np.broadcast_to(ref, (2, 4) + ref.shape).copy()
    pos[0, :, n:, 0] = 0.5  # stuck half way: never rises to 90 %, never settles
    s = step_responses(pos, ref, DT)
    assert s.rise_s.shape == (2, 4, 1)
    assert np.all(np.isinf(s.rise_s[0])) and np.all(np.isinf(s.settling_s[0]))
    assert np.all(s.settling_s[1] == 0.0)  # a perfect step settles at once


def test_steps_of_the_paper():
    from fpid_jax.trajectory import paper

    steps = steps_of(np.asarray(paper().p))
    assert len(steps) == 7 and all(abs(d) == 1.0 and a < 2 for _, _, a, d in steps)
    with pytest.raises(ValueError, match="no set-point step"):
        step_responses(np.zeros((10, 3)), np.zeros((10, 3)), DT)
