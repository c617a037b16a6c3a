"""How a job flies, in one checked object: the trajectory (a named one or a waypoint file), how
much of it, the air (calm or the lab's wind) and the lab's model (a calibration).

Every job builds its flights through :class:`FlightOptions` (its fields are the flight options
declared in :mod:`sims.options`): from the command line (:meth:`FlightOptions.from_args`), a
sweep config or keyword arguments, checked once by :meth:`FlightOptions.check` before any
folder is made or any flight flown, which gives a :class:`Flight`: the reference, the
calibration read once, the scenario and the label outputs print.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import jax.numpy as jnp

import fpid_jax as fj
from fpid_jax import trajectory as traj
from fpid_jax.scenario import CONTROL_DT

from .inputs import calibration_label, check_float, check_reachable
from .inputs import resolve_calibration as _resolve
from .options import MAX_SECONDS, MIN_SECONDS, declared
from .waypoints_files import load_reference

__all__ = ["DEFAULT_FLIGHT", "Flight", "FlightOptions", "checked_flight"]


@dataclasses.dataclass(frozen=True)
class Flight:
    """A checked :class:`FlightOptions`: what the job flies.

    Attributes:
      options: the options it was checked from.
      reference: the reference trajectory, cut to ``options.seconds``.
      calibration: the calibration's values (None: the literature values).
      calibration_path: its file (None: the literature values).
      calibration_text: how outputs name it (``sims.inputs.calibration_label``).
    """

    options: FlightOptions
    reference: traj.Reference
    calibration: dict | None
    calibration_path: Path | None
    calibration_text: str

    @property
    def wind(self) -> bool:
        """Whether the flight is in the lab's wind (else calm air)."""
        return self.options.wind == "lab"

    @property
    def duration(self) -> float:
        """s, the flight's length."""
        return int(self.reference.p.shape[0]) * CONTROL_DT

    def first(self, seconds: float) -> Flight:
        """The same flight cut to its first ``seconds`` (checked as the option is)."""
        check_float("seconds", seconds, MIN_SECONDS, min(self.duration, MAX_SECONDS))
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
        return self.calibration_text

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
    """How a job flies, unchecked: the fields are the declared flight options (their ranges
    and defaults are those of :func:`declared`'s ``flight`` section).

    Attributes:
      trajectory: a name of ``fpid_jax.trajectory.NAMED`` (default the paper's).
      waypoints: a waypoint CSV file (x, y, z, hold seconds); instead of ``trajectory``.
      seconds: fly only the first ``seconds`` (None: all of it); at least
        :data:`MIN_SECONDS`, at most the trajectory's length.
      wind: ``'lab'``, the lab's wind of the calibration, or ``'none'``, calm air.
      calibration: a calibration JSON, ``'none'`` for the literature values, or None for the
        one shipped in the package.
    """

    trajectory: str = "paper"
    waypoints: Path | None = None
    seconds: float | None = None
    wind: str = "lab"
    calibration: str | Path | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> FlightOptions:
        """The options of a command line made with :func:`add_options`."""
        return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)})

    def check(self) -> Flight:
        """Every option checked (one-line ``ValueError`` / ``FileNotFoundError`` naming it),
        the trajectory built and the calibration read, once."""
        options = declared("sweep")
        options["wind"].check(self.wind)
        if self.waypoints is not None:
            if self.trajectory != options["trajectory"].default:
                raise ValueError(
                    f"waypoints={str(self.waypoints)[:80]!r} and trajectory="
                    f"{self.trajectory!r} both say what is flown; give one"
                )
            ref, where = load_reference(Path(self.waypoints)), str(self.waypoints)
        else:
            options["trajectory"].check(self.trajectory)
            ref, where = traj.named(self.trajectory), f"trajectory {self.trajectory}"
        check_reachable(ref, where)  # the whole file: a cut flight would hide a bad waypoint
        calib, path = _resolve(self.calibration)
        flight = Flight(
            dataclasses.replace(self, seconds=None),
            ref,
            calib,
            path,
            calibration_label(path, calib),
        )
        return flight if self.seconds is None else flight.first(self.seconds)


# The jobs' default: the paper's trajectory, whole, in the lab's wind, the shipped calibration.
DEFAULT_FLIGHT = FlightOptions()


def checked_flight(flight: FlightOptions) -> Flight:
    """``flight`` checked (:meth:`FlightOptions.check`); a job's ``flight`` argument that is
    not a :class:`FlightOptions` is refused in one line."""
    if not isinstance(flight, FlightOptions):
        raise ValueError(f"flight={flight!r} must be a sims.flight.FlightOptions")
    return flight.check()
