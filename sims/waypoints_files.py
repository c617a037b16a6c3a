"""Read waypoint lists from CSV files.

Format: one waypoint per line, four comma-separated columns ``x, y, z, hold``
(x, y, z in m, world frame, z up; ``hold`` in s, the time spent at that waypoint).
An optional header line ``x,y,z,hold`` may come first. Everything after a ``#``
is a comment; blank and comment-only lines are ignored. Example::

    # paper-like square
    x,y,z,hold
    1, 1, 0.8, 10
    1, 0, 0.8, 10   # second waypoint

The result feeds :func:`fpid_jax.trajectory.waypoints` directly::

    points, hold = load_waypoints_csv("route.csv")
    ref = trajectory.waypoints(points, hold, dt=0.01)
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

import numpy as np

from .documents import read_text
from .schemas import Waypoint, validate

__all__ = ["load_reference", "load_waypoints_csv"]

_HEADER = ("x", "y", "z", "hold")


MAX_WAYPOINTS_BYTES = 16 << 20
MAX_WAYPOINTS = 100_000
_NUMBER = re.compile(
    r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)", re.IGNORECASE | re.ASCII
)


def _parse_field(text: str) -> float | None:
    """Float value of a CSV field, or None when it is not a plain ASCII number (float() also
    takes "1_000" and non-ASCII digits; a CSV number should not)."""
    if not _NUMBER.fullmatch(text):
        return None
    try:
        return float(text)
    except ValueError:
        return None


def load_waypoints_csv(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Load waypoints and hold times from a CSV file.

    Args:
        path: CSV file with columns ``x, y, z, hold`` (m, m, m, s); see the
            module docstring for the format.

    Returns:
        ``(points, hold_s)``: ``points`` ``(m, 3)`` float64 in m and ``hold_s``
        ``(m,)`` float64 in s, ``m >= 1``, in file order.

    Raises:
        FileNotFoundError: If ``path`` does not exist (the message names it).
        ValueError: If the file is malformed: a one-line message names the file,
            the line number and the problem (wrong column count, non-numeric
            field, NaN/inf value, a coordinate beyond 1 km or below the floor, ``hold <= 0``,
            undecodable text, or no waypoints at all).
    """
    p, text = read_text(path, "waypoints file", MAX_WAYPOINTS_BYTES)

    lines = text.splitlines()
    rows: list[tuple[float, float, float, float]] = []
    seen_data_line = False
    for lineno, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0]
        if not line.strip():
            continue
        try:
            fields = [f.strip() for f in next(csv.reader([line], skipinitialspace=True))]
        except csv.Error as err:
            raise ValueError(f"{p}:{lineno}: not valid CSV ({err})") from err
        first = not seen_data_line
        seen_data_line = True
        if first and tuple(f.lower() for f in fields) == _HEADER:
            continue
        if len(fields) != 4:
            raise ValueError(f"{p}:{lineno}: expected 4 columns x,y,z,hold, got {len(fields)}")
        values = []
        for name, field in zip(_HEADER, fields, strict=True):
            x = _parse_field(field)
            if x is None:
                hint = (
                    " (a header x,y,z,hold is allowed only as the first line)" if not first else ""
                )
                raise ValueError(f"{p}:{lineno}: column {name}: not a number{hint}")
            values.append(x)
        row = validate(
            Waypoint, dict(zip(_HEADER, values, strict=True)), f"{p}:{lineno}", root="column"
        )
        rows.append((row.x, row.y, row.z, row.hold))
        if len(rows) > MAX_WAYPOINTS:
            raise ValueError(f"{p}:{lineno}: more than {MAX_WAYPOINTS} waypoints")

    if not rows:
        raise ValueError(
            f"{p}:{len(lines)}: no waypoints found up to the end of the file at line "
            f"{len(lines)} (only blank lines, comments or a header)"
        )
    table = np.asarray(rows, dtype=np.float64)
    return table[:, :3].copy(), table[:, 3].copy()


def load_reference(path: str | os.PathLike, dt: float = 0.01):
    """The step reference (:func:`fpid_jax.trajectory.waypoints`) of a waypoint CSV file."""
    from fpid_jax.trajectory import waypoints

    points, hold = load_waypoints_csv(path)
    try:
        return waypoints(points, hold, dt)
    except ValueError as err:
        raise ValueError(f"{Path(path)}: {err}") from None
