"""Checks of the jobs' inputs, shared by every command: each refuses a bad value in one
line naming the option, the value and what is allowed, before any work starts."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import fpid_jax as fj

__all__ = ["NO_CALIBRATION", "check_int", "fail", "resolve_calibration"]

NO_CALIBRATION = "none"  # the calibration option's value for the literature values


def fail(option: str, value, allowed: str):
    """Raise the one-line ``ValueError`` of a value outside its allowed range."""
    raise ValueError(f"{option}={value!r} is outside the allowed range {allowed}")


def check_int(option: str, value, low: int, high: int | None = None) -> int:
    """``value`` as an int in ``[low, high]`` (no upper bound if None), else one line."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if not ok or value < low or (high is not None and value > high):
        fail(option, value, f"[{low}, {'inf' if high is None else high}] (an integer)")
    return int(value)


def resolve_calibration(calibration, default: Path) -> tuple[dict | None, Path | None]:
    """The calibration a job flies with, and its file: ``calibration`` None means ``default``
    if that file exists (else the literature values), ``'none'`` the literature values, and
    a path that file, which must exist and be a valid calibration record."""
    if calibration is None:
        default = Path(default)
        return (fj.load_calibration(default), default) if default.exists() else (None, None)
    if str(calibration) == NO_CALIBRATION:
        return None, None
    path = Path(calibration)
    return fj.load_calibration(path), path
