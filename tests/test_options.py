"""One way from options to a flight (sims.options): checked once, one limit per option, the
same scenario every job flies, and the command line's flight options shared."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import fpid_jax as fj
from sims.cli import build_parser
from sims.options import MIN_SECONDS, FlightOptions


def test_the_flight_is_the_lab_scenario_of_its_options(tmp_path):
    flight = FlightOptions(seconds=2.0).check()
    assert flight.duration == pytest.approx(2.0) and flight.wind
    want = fj.lab_scenario(
        fj.trajectory.first_seconds(fj.trajectory.paper(), 2.0),
        True,
        fj.calibration.shipped_calibration(),
    )
    got = flight.scenario()
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert got.turbulence_every == want.turbulence_every
    assert "fan-jet" in flight.label and "2 s" in flight.label
    record = flight.record()
    assert record["trajectory"] == "paper" and record["calibration_file"].startswith("shipped")
    calm = FlightOptions(trajectory="hover", wind=False, calibration="none").check()
    assert calm.calibration is None and calm.scenario().wind.jet is None
    wp = tmp_path / "w.csv"
    wp.write_text("x,y,z,hold\n0,0,1,1\n0.5,0,1,1\n")
    assert FlightOptions(waypoints=wp).check().trajectory_label == str(wp)
    assert FlightOptions(seconds=3.0).check().first(1.0).duration == pytest.approx(1.0)


@pytest.mark.parametrize(
    "options, words",
    [
        (FlightOptions(seconds=MIN_SECONDS / 2), "seconds"),
        (FlightOptions(seconds=float("nan")), "seconds"),
        (FlightOptions(trajectory="loop"), "trajectory"),
        (FlightOptions(wind="yes"), "wind"),
        (FlightOptions(calibration="missing.json"), "missing.json"),
    ],
)
def test_bad_options_are_refused_in_one_line(options, words):
    with pytest.raises((ValueError, FileNotFoundError), match=words) as err:
        options.check()
    assert "\n" not in str(err.value)


def test_every_flying_command_shares_the_flight_options():
    parser = build_parser()
    for command in ("pareto", "tune", "fly"):
        args = parser.parse_args(
            [command, "--seconds", "1.5", "--trajectory", "hover", "--calibration", "none"]
        )
        o = FlightOptions.from_args(args)
        assert (o.seconds, o.trajectory, str(o.calibration)) == (1.5, "hover", "none")
        assert o.wind == (command != "fly")  # fly flies calm air unless told --wind


def test_the_sweep_and_the_jobs_hold_one_lower_bound():
    from sims.sweep import load_config

    cfg = {
        "parameters": {"alpha_p": {"low": 0.2, "high": 0.8, "count": 2}},
        "scenario": {"seconds": MIN_SECONDS / 2},
    }
    with pytest.raises(ValueError, match=f"{MIN_SECONDS:g} s"):
        load_config(cfg)
