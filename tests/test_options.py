"""One way from options to a flight (sims.options, sims.flight): checked once, one limit per
option, the same scenario every job flies, and the command line's flight options shared."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import fpid_jax as fj
from sims.cli import build_parser
from sims.flight import FlightOptions
from sims.options import MIN_SECONDS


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
    calm = FlightOptions(trajectory="hover", wind="none", calibration="none").check()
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
        assert o.wind == "lab"  # one air, one default, for every command
        assert parser.parse_args([command, "--wind", "none"]).wind == "none"


def test_the_sweep_and_the_jobs_hold_one_lower_bound():
    from sims.sweep import load_config

    cfg = {
        "parameters": {"alpha_p": {"low": 0.2, "high": 0.8, "count": 2}},
        "scenario": {"seconds": MIN_SECONDS / 2},
    }
    with pytest.raises(ValueError, match=f"{MIN_SECONDS:g} s"):
        load_config(cfg)


# --- one declaration per option ----------------------------------------------------------------


def _subparsers(parser):
    """``{command: parser}`` of the ``fpid`` parser's subcommands."""
    import argparse

    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices


def test_every_parser_option_is_its_declaration():
    """Walk every command's parser: each option is a declared one, with the declared default,
    choices and help (its range in the help), so no range or default is written twice."""
    from sims.options import COMMANDS, declared

    for command, p in _subparsers(build_parser()).items():
        if command not in COMMANDS or command == "sweep":
            continue  # sweep and bench parse their own lines (the sweep's: below)
        options = declared(command)
        flags = {}
        for action in p._actions:
            if action.dest == "help":
                continue
            o = options[action.dest]
            flags[action.dest] = action
            assert action.option_strings == [o.flag]
            assert action.help == o.text() and o.help, (command, o.name)
            if o.kind == "flag":
                assert action.default is False
            elif o.kind != "pairs" and not (isinstance(o.default, str) and action.type):
                assert action.default == o.default, (command, o.name)
            if o.choices is not None:
                assert tuple(action.choices) == o.choices
            if o.kind in ("int", "float") and o.low is not None:
                assert o.range_text in action.help
        assert set(flags) == set(options), command


def test_the_sweep_flies_the_declared_flight_options():
    """The sweep's command line and its config's schema hold the flight options as declared."""
    from sims.options import AIRS, declared
    from sims.schemas import SWEEP_WINDS, SweepScenario
    from sims.sweep import build_parser as sweep_parser

    flight = declared("sweep")
    assert set(SweepScenario.model_fields) == set(flight)
    assert SWEEP_WINDS == AIRS and SweepScenario.model_fields["wind"].default == "lab"
    assert flight["wind"].default == "lab"
    actions = {a.dest: a for a in sweep_parser()._actions}
    for name, o in flight.items():
        assert actions[name].help == o.text() and actions[name].default is None


def test_the_jobs_keywords_have_the_declared_defaults():
    """The Python API's keywords (``sims.pareto.run``, ``sims.tune.run``,
    ``sims.paper.run``: what the command line calls) default to the declared values."""
    import inspect

    from sims.flight import DEFAULT_FLIGHT
    from sims.options import declared
    from sims.paper import run as paper_run
    from sims.pareto import run as pareto_run
    from sims.tune import run as tune_run

    renamed = {"n_seeds": "seeds"}
    for command, run in (("pareto", pareto_run), ("tune", tune_run), ("paper", paper_run)):
        options = declared(command)
        for name, param in inspect.signature(run).parameters.items():
            name = renamed.get(name, name)
            if name in options and options[name].kind not in ("pairs", "out"):
                assert param.default == options[name].default, (command, name)
    for name, o in declared("sweep").items():
        assert getattr(DEFAULT_FLIGHT, name) == o.default


def test_out_of_range_values_are_refused_by_their_declaration():
    from sims.options import declared

    o = declared("pareto")["opt_seeds"]
    assert o.check(4) == 4
    for bad in (0, 1001, 2.5, True):
        with pytest.raises(ValueError, match=r"opt_seeds=.*\[1, 1000\]"):
            o.check(bad)
    with pytest.raises(ValueError, match=r"wind='calm'.*lab, none"):
        declared("fly")["wind"].check("calm")
