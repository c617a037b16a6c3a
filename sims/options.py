"""How a job flies, in one checked object: the trajectory (a named one or a waypoint file),
how much of it, the air (calm or the lab's wind) and the lab's model (a calibration).

Every job and benchmark builds its flights through :class:`FlightOptions`: from the command
line (:func:`add_flight_arguments`, :meth:`FlightOptions.from_args`), a sweep config or
keyword arguments, checked once by :meth:`FlightOptions.check` before any folder is made or
any flight flown, which gives a :class:`Flight`: the reference, the calibration read once,
the scenario and the label outputs print. Each limit is stated here, once.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import jax.numpy as jnp

import fpid_jax as fj
from fpid_jax import trajectory as traj
from fpid_jax.scenario import CONTROL_DT

from .inputs import (
    NO_CALIBRATION,
    calibration_label,
    check_float,
    check_reachable,
    float_arg,
)
from .inputs import resolve_calibration as _resolve
from .waypoints_files import load_reference

__all__ = [
    "DEFAULT_FLIGHT",
    "MIN_SECONDS",
    "Flight",
    "FlightOptions",
    "add_flight_arguments",
    "checked_flight",
]

# The shortest flight: eight ticks, about the motion capture's 10-sample velocity window at
# 120 Hz (a shorter one never sees a full velocity estimate).
MIN_SECONDS = 8 * CONTROL_DT
TRAJECTORIES = traj.NAMED


@dataclasses.dataclass(frozen=True)
class Flight:
    """A checked :class:`FlightOptions`: what the job flies.

    Attributes:
      options: the options it was checked from.
      reference: the reference trajectory, cut to ``options.seconds``.
      calibration: the calibration's values (None: the literature values).
      calibration_path: its file (None: the literature values).
    """

    options: FlightOptions
    reference: traj.Reference
    calibration: dict | None
    calibration_path: Path | None

    @property
    def wind(self) -> bool:
        return self.options.wind

    @property
    def duration(self) -> float:
        """s, the flight's length."""
        return int(self.reference.p.shape[0]) * CONTROL_DT

    def first(self, seconds: float) -> Flight:
        """The same flight cut to its first ``seconds`` (checked as the option is)."""
        check_float("seconds", seconds, MIN_SECONDS, self.duration)
        return dataclasses.replace(
            self,
            options=dataclasses.replace(self.options, seconds=seconds),
            reference=traj.first_seconds(self.reference, seconds, CONTROL_DT),
        )

    def scenario(self, wind: bool | None = None, dtype=jnp.float32, **static) -> fj.Scenario:
        """The scenario (``wind`` None: the options' air)."""
        ref = self.reference
        if jnp.dtype(dtype) != ref.p.dtype:
            ref = traj.Reference(jnp.asarray(ref.p, dtype), jnp.asarray(ref.v, dtype))
        return fj.lab_scenario(
            ref, self.wind if wind is None else wind, self.calibration, dtype, **static
        )

    @property
    def trajectory_label(self) -> str:
        o = self.options
        return str(o.waypoints) if o.waypoints is not None else o.trajectory

    @property
    def calibration_label(self) -> str:
        return calibration_label(self.calibration_path)

    @property
    def label(self) -> str:
        """One line for outputs: the trajectory, its length, the air and the model."""
        where = (
            Path(self.options.waypoints).name
            if self.options.waypoints is not None
            else f"{self.options.trajectory} trajectory"
        )
        air = "the lab's wind" if self.wind else "calm air"
        return f"{where}, {self.duration:g} s, {air}; calibration {self.calibration_label}"

    def record(self) -> dict:
        """The flight's part of a job's summary."""
        return {
            "trajectory": self.trajectory_label,
            "wind": self.wind,
            "seconds": float(self.duration),
            "calibration": self.calibration,
            "calibration_file": self.calibration_label,
        }


@dataclasses.dataclass(frozen=True)
class FlightOptions:
    """How a job flies, unchecked.

    Attributes:
      trajectory: a name of ``fpid_jax.trajectory.NAMED`` (default the paper's).
      waypoints: a waypoint CSV file (x, y, z, hold seconds); overrides ``trajectory``.
      seconds: fly only the first ``seconds`` (None: all of it); at least
        :data:`MIN_SECONDS`, at most the trajectory's length.
      wind: the lab's wind of the calibration (True) or calm air.
      calibration: a calibration JSON, ``'none'`` for the literature values, or None for the
        one shipped in the package.
    """

    trajectory: str = "paper"
    waypoints: Path | None = None
    seconds: float | None = None
    wind: bool = True
    calibration: str | Path | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> FlightOptions:
        """The options of a command line made with :func:`add_flight_arguments`."""
        wind = (not args.calm) if hasattr(args, "calm") else bool(getattr(args, "wind", False))
        return cls(args.trajectory, args.waypoints, args.seconds, wind, args.calibration)

    def check(self) -> Flight:
        """Every option checked (one-line ``ValueError`` / ``FileNotFoundError`` naming it),
        the trajectory built and the calibration read, once."""
        if not isinstance(self.wind, bool):
            raise ValueError(f"wind={self.wind!r} must be True or False")
        if self.waypoints is not None:
            ref, where = load_reference(Path(self.waypoints)), str(self.waypoints)
        elif self.trajectory in TRAJECTORIES:
            ref, where = traj.named(self.trajectory), f"trajectory {self.trajectory}"
        else:
            raise ValueError(
                f"trajectory={self.trajectory!r} is not one of {', '.join(TRAJECTORIES)}"
            )
        check_reachable(ref, where)  # the whole file: a cut flight would hide a bad waypoint
        calib, path = _resolve(self.calibration)
        flight = Flight(dataclasses.replace(self, seconds=None), ref, calib, path)
        return flight if self.seconds is None else flight.first(self.seconds)


def add_flight_arguments(p: argparse.ArgumentParser, wind: str = "calm") -> None:
    """The flight options of a command: ``--trajectory``, ``--waypoints``, ``--seconds``,
    ``--calibration``, and ``--calm`` (wind by default) or ``--wind`` (calm by default)."""
    p.add_argument(
        "--trajectory",
        choices=TRAJECTORIES,
        default="paper",
        help="reference trajectory (default: paper, 8 waypoints x 10 s)",
    )
    p.add_argument(
        "--waypoints",
        type=Path,
        default=None,
        help="CSV of waypoints (x, y, z, hold seconds); overrides --trajectory",
    )
    p.add_argument(
        "--seconds",
        type=float_arg,
        default=None,
        help=f"fly only the first SECONDS of the trajectory (at least "
        f"{MIN_SECONDS:g} s; quick runs)",
    )
    p.add_argument(
        "--calibration",
        type=Path,
        default=None,
        help="calibration JSON (default: the one shipped in the package; "
        f"'{NO_CALIBRATION}': the literature values on the paper's Fig. 2 chain)",
    )
    if wind == "calm":
        p.add_argument(
            "--calm",
            action="store_true",
            help="no wind (default: the lab's wind of the calibration, at most 4.5 m/s)",
        )
    else:
        p.add_argument(
            "--wind",
            action="store_true",
            help="the lab's wind of the calibration (at most 4.5 m/s)",
        )


# The jobs' default: the paper's trajectory, whole, in the lab's wind, the shipped calibration.
DEFAULT_FLIGHT = FlightOptions()


def checked_flight(flight: FlightOptions) -> Flight:
    """``flight`` checked (:meth:`FlightOptions.check`); a job's ``flight`` argument that is
    not a :class:`FlightOptions` is refused in one line."""
    if not isinstance(flight, FlightOptions):
        raise ValueError(f"flight={flight!r} must be a sims.options.FlightOptions")
    return flight.check()
