"""Reference trajectories for the position controller.

Every trajectory is a :class:`Reference` table sampled at the controller ticks
``t_k = k * dt`` for ``k = 0 .. n-1`` (the position loop runs at 100 Hz, so the
default ``dt`` is 0.01 s). The table is shared by all flights of a batch and is
meant to be fed to ``jax.lax.scan`` as ``xs``: scanning a ``Reference`` yields one
``Reference`` row per tick with ``p`` and ``v`` of shape ``(3,)``.

The number of steps ``n`` is static: it is fixed by the Python float durations
given to the builders, which run once, outside ``jit``, on concrete values. The
builders compute in float64 NumPy and cast once, at the end, to the requested
``dtype`` (float32 by default; float64 needs ``jax.enable_x64``), so no float32
array is ever promoted by a float64 constant.

Durations are turned into step counts by rounding half up,
``n = floor(duration / dt + 0.5)``; a duration must therefore span at least one
tick (``>= dt``).

Frames and units: world frame, z up; positions in m, velocities in m/s, times
in s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array

__all__ = [
    "MAX_DURATION_S",
    "NAMED",
    "PAPER_HOLD_S",
    "PAPER_SECONDS",
    "PAPER_WAYPOINTS",
    "Reference",
    "circle",
    "figure_eight",
    "first_seconds",
    "hover",
    "named",
    "paper",
    "start_state",
    "straight_line",
    "waypoints",
]


class Reference(NamedTuple):
    """Reference table sampled at the controller ticks ``t_k = k * dt``.

    A pytree; scan over it (``lax.scan(f, carry, ref)``) to get one row per tick.

    Attributes:
        p: ``(n, 3)`` m. Desired position at ``t_k = k * dt``, world frame, z up.
        v: ``(n, 3)`` m/s. Desired velocity at ``t_k`` (feed-forward); zero for
            step (hover / waypoint) references.
    """

    p: Array
    v: Array


#: ``(8, 3)`` m. The paper's waypoints (Section IV.A), flown in this order.
PAPER_WAYPOINTS: np.ndarray = np.array(
    [
        [1.0, 1.0, 0.8],
        [1.0, 0.0, 0.8],
        [1.0, -1.0, 0.8],
        [0.0, -1.0, 1.0],
        [-1.0, -1.0, 1.2],
        [-1.0, 0.0, 1.2],
        [-1.0, 1.0, 1.2],
        [0.0, 1.0, 1.0],
    ],
    dtype=np.float64,
)
PAPER_WAYPOINTS.setflags(write=False)

#: s. Hover time at each of the paper's waypoints.
PAPER_HOLD_S: float = 10.0
PAPER_SECONDS: float = PAPER_HOLD_S * len(PAPER_WAYPOINTS)  # s, the whole experiment

#: s. The longest reference a builder makes: an hour (a Bebop 2 battery lasts about 25 min);
#: a longer table would only cost memory.
MAX_DURATION_S: float = 3600.0


# --- validation helpers (concrete values only; one-line ValueError messages) ----------------


def _fmt(value) -> str:
    """One-line text of a value for an error message."""
    if isinstance(value, np.ndarray):
        text = np.array2string(value, separator=", ", max_line_width=10**9, threshold=12)
    else:
        text = repr(value)
    return " ".join(text.split())


def _to_numpy(name: str, value) -> np.ndarray:
    """Concrete float64 array of ``value``; ValueError naming ``name`` otherwise."""
    try:
        return np.asarray(value, dtype=np.float64)
    except jax.errors.TracerArrayConversionError as err:
        raise ValueError(
            f"{name} is a traced JAX value; trajectory builders need concrete values "
            "(call them outside jit)"
        ) from err
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{name}={_fmt(value)} is invalid: must be a real number or array of real numbers"
        ) from err


def _scalar(name: str, value, *, unit: str, minimum: float = 0.0, inclusive: bool = False):
    """Validate a finite real scalar ``> minimum`` (or ``>= minimum``); returns a float."""
    arr = _to_numpy(name, value)
    if arr.ndim != 0:
        raise ValueError(
            f"{name}={_fmt(value)} is invalid: must be a scalar (got shape {arr.shape})"
        )
    x = float(arr)
    op = ">=" if inclusive else ">"
    ok = math.isfinite(x) and (x >= minimum if inclusive else x > minimum)
    if not ok:
        raise ValueError(
            f"{name}={x!r} {unit} is invalid: allowed range is finite and {op} {minimum:g} {unit}"
        )
    return x


def _point(name: str, value) -> np.ndarray:
    """Validate a finite ``(3,)`` position in m; returns a float64 array."""
    arr = _to_numpy(name, value)
    if arr.shape != (3,):
        raise ValueError(
            f"{name}={_fmt(arr)} is invalid: must have shape (3,) [x, y, z] m "
            f"(got shape {arr.shape})"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={_fmt(arr)} m is invalid: all entries must be finite")
    return arr


def _dtype(dtype) -> np.dtype:
    """Validate a floating dtype."""
    try:
        dt = np.dtype(dtype)
    except TypeError as err:
        raise ValueError(f"dtype={dtype!r} is invalid: must be a floating dtype") from err
    if not np.issubdtype(dt, np.floating):
        raise ValueError(f"dtype={dtype!r} is invalid: must be a floating dtype (float32/float64)")
    return dt


def _steps(duration_s: float, dt: float) -> int:
    """Number of ticks in ``duration_s``: round half up of ``duration_s / dt``."""
    return int(math.floor(duration_s / dt + 0.5))


def _duration(name: str, value, dt: float) -> float:
    """Validate a duration in s: finite, > 0 and at least one tick (>= dt)."""
    x = _scalar(name, value, unit="s")
    if _steps(x, dt) < 1:
        raise ValueError(
            f"{name}={x!r} s is invalid: shorter than one controller tick; "
            f"allowed range is >= dt = {dt:g} s"
        )
    return x


def _length(name: str, seconds: float, n: int) -> int:
    """``n`` ticks, or a ValueError naming ``name`` if the trajectory lasts longer than
    ``MAX_DURATION_S`` (checked before any table is made)."""
    if seconds > MAX_DURATION_S * (1 + 1e-12):
        raise ValueError(
            f"{name} gives a trajectory of {seconds:.6g} s; allowed range is at "
            f"most {MAX_DURATION_S:g} s"
        )
    return n


def _out(p: np.ndarray, v: np.ndarray, dtype) -> Reference:
    """Cast float64 NumPy tables to a :class:`Reference` of ``dtype``."""
    return Reference(p=jnp.asarray(p, dtype=dtype), v=jnp.asarray(v, dtype=dtype))


# --- builders ---------------------------------------------------------------------------------


def waypoints(points, hold_s, dt: float = 0.01, *, dtype=jnp.float32) -> Reference:
    """Step reference through a list of waypoints (the paper's scheme).

    The set-point is ``points[0]`` for ``hold_s[0]`` seconds, then jumps to
    ``points[1]`` for ``hold_s[1]`` seconds, and so on; the flight starts hovering
    at the first waypoint. Segment boundaries are placed on the tick grid from
    the cumulative hold times, ``b_i = floor(sum(hold_s[:i+1]) / dt + 0.5)``, so
    the total number of steps is ``n = round(sum(hold_s) / dt)`` (ties rounded
    up) and rounding errors do not accumulate.

    Args:
        points: ``(m, 3)`` m, ``m >= 1``. Waypoints in flight order, world frame,
            z up. Must be finite.
        hold_s: ``(m,)`` s, or a scalar used for every waypoint. Time spent at
            each waypoint; each must be finite and at least one tick (``>= dt``).
        dt: s. Controller period, ``> 0``.
        dtype: Floating dtype of the returned arrays.

    Returns:
        Reference with ``p`` ``(n, 3)`` m (piecewise constant) and ``v``
        ``(n, 3)`` m/s (all zero).

    Raises:
        ValueError: On a bad argument; the one-line message names it, its value
            and the allowed range.
    """
    dt = _scalar("dt", dt, unit="s")
    dtype = _dtype(dtype)
    pts = _to_numpy("points", points)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1:
        raise ValueError(
            f"points is invalid: must have shape (m, 3) with m >= 1 (got shape {pts.shape})"
        )
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"points[{i}]={_fmt(pts[i])} m is invalid: all entries must be finite")
    m = pts.shape[0]

    hold = _to_numpy("hold_s", hold_s)
    if hold.ndim == 0:
        hold = np.full(m, float(hold))
    if hold.shape != (m,):
        raise ValueError(
            f"hold_s is invalid: must be a scalar or have shape ({m},) to match points "
            f"(got shape {hold.shape})"
        )
    for i, h in enumerate(hold):
        h = float(h)
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"hold_s[{i}]={h!r} s is invalid: allowed range is finite and > 0 s")
        if h < dt:
            raise ValueError(
                f"hold_s[{i}]={h!r} s is invalid: shorter than one controller tick; "
                f"allowed range is >= dt = {dt:g} s"
            )

    bounds = np.floor(np.cumsum(hold) / dt + 0.5)
    _length("hold_s", float(bounds[-1]) * dt, 0)
    bounds = bounds.astype(np.int64)
    counts = np.diff(bounds, prepend=0)
    if np.any(counts < 1):  # only reachable through floating-point ties at hold_s == dt
        i = int(np.flatnonzero(counts < 1)[0])
        raise ValueError(
            f"hold_s[{i}]={float(hold[i])!r} s is invalid: rounds to no controller tick "
            f"on the dt = {dt:g} s grid; allowed range is >= dt (use a slightly longer hold)"
        )
    p = np.repeat(pts, counts, axis=0)
    return _out(p, np.zeros_like(p), dtype)


def paper(dt: float = 0.01, *, dtype=jnp.float32) -> Reference:
    """The paper's reference (Section IV.A): 8 waypoints, 10 s hover at each.

    Args:
        dt: s. Controller period, ``> 0``; the default 0.01 s gives 8000 steps.
        dtype: Floating dtype of the returned arrays.

    Returns:
        Reference with ``p`` ``(n, 3)`` m, ``n = round(80 / dt)``, and ``v``
        ``(n, 3)`` m/s (all zero).

    Raises:
        ValueError: If ``dt`` is not a finite positive number.
    """
    return waypoints(PAPER_WAYPOINTS, PAPER_HOLD_S, dt, dtype=dtype)


def hover(point, duration_s, dt: float = 0.01, *, dtype=jnp.float32) -> Reference:
    """Constant set-point: hover at ``point`` for ``duration_s``.

    Args:
        point: ``(3,)`` m. Hover position, world frame, z up.
        duration_s: s. Duration, finite and ``>= dt``.
        dt: s. Controller period, ``> 0``.
        dtype: Floating dtype of the returned arrays.

    Returns:
        Reference with ``p`` ``(n, 3)`` m, ``n = round(duration_s / dt)``, and
        ``v`` ``(n, 3)`` m/s (all zero).

    Raises:
        ValueError: On a bad argument; the message names it, its value and the
            allowed range.
    """
    dt = _scalar("dt", dt, unit="s")
    dtype = _dtype(dtype)
    pt = _point("point", point)
    duration = _duration("duration_s", duration_s, dt)
    n = _length("duration_s", duration, _steps(duration, dt))
    p = np.broadcast_to(pt, (n, 3))
    return _out(p, np.zeros((n, 3)), dtype)


def straight_line(
    start,
    end,
    speed_mps,
    hold_s: float = 2.0,
    dt: float = 0.01,
    *,
    dtype=jnp.float32,
) -> Reference:
    """Hold at ``start``, fly the segment at constant speed, hold at ``end``.

    Timeline (ticks): ``n_hold = round(hold_s / dt)`` ticks at ``start``; the
    move starts at ``t0 = n_hold * dt`` and lasts ``T = |end - start| / speed_mps``
    (``p`` interpolates linearly, ``v = speed_mps * direction``); then ``p = end``,
    ``v = 0`` for the remaining ticks. The move gets ``ceil(T / dt)`` ticks and
    the end hold ``n_hold`` more, so ``n = 2 * n_hold + ceil(T / dt)`` and the last
    sample is exactly ``end``. (A move shorter than one tick still takes one
    tick: there ``v = speed_mps * direction`` while ``p`` jumps to ``end``.)

    Args:
        start: ``(3,)`` m. Start position, world frame, z up.
        end: ``(3,)`` m. End position; must differ from ``start``.
        speed_mps: m/s. Speed along the segment, ``> 0``.
        hold_s: s. Hold time at each end, finite and ``>= dt``.
        dt: s. Controller period, ``> 0``.
        dtype: Floating dtype of the returned arrays.

    Returns:
        Reference with ``p`` ``(n, 3)`` m and ``v`` ``(n, 3)`` m/s.

    Raises:
        ValueError: On a bad argument; the message names it, its value and the
            allowed range.
    """
    dt = _scalar("dt", dt, unit="s")
    dtype = _dtype(dtype)
    a = _point("start", start)
    b = _point("end", end)
    speed = _scalar("speed_mps", speed_mps, unit="m/s")
    n_hold = _steps(_duration("hold_s", hold_s, dt), dt)
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        raise ValueError(
            f"end={_fmt(b)} m is invalid: equals start; the segment length must be > 0 m"
        )
    travel = length / speed
    _length("hold_s and the segment", 2 * n_hold * dt + travel, 0)
    n_move = max(1, math.ceil(travel / dt))
    n = 2 * n_hold + n_move

    k = np.arange(n, dtype=np.int64) - n_hold  # ticks since the move started
    moving = (k >= 0) & (k < n_move)
    frac = np.where(k >= n_move, 1.0, np.clip(k * dt / travel, 0.0, 1.0))[:, None]
    p = (1.0 - frac) * a + frac * b  # exactly start before the move, exactly end after
    v = np.where(moving[:, None], (speed / length) * (b - a), 0.0)
    return _out(p, v, dtype)


def _periodic(centre, size_name: str, size, period_s, laps, dt, dtype):
    """Validated (centre, size, angular rate, tick times, dtype) of a periodic path."""
    dt = _scalar("dt", dt, unit="s")
    dtype = _dtype(dtype)
    c = _point("centre", centre)
    a = _scalar(size_name, size, unit="m")
    period = _scalar("period_s", period_s, unit="s")
    laps = _scalar("laps", laps, unit="laps")
    duration = _duration("laps * period_s", laps * period, dt)
    n = _length("laps * period_s", duration, _steps(duration, dt))
    return c, a, 2.0 * math.pi / period, np.arange(n, dtype=np.float64) * dt, dtype


def circle(
    centre,
    radius_m,
    period_s,
    laps: float = 1.0,
    dt: float = 0.01,
    *,
    dtype=jnp.float32,
) -> Reference:
    """Horizontal circle, counter-clockwise seen from above, at constant speed.

    ``p(t) = centre + r [cos(w t), sin(w t), 0]``,
    ``v(t) = r w [-sin(w t), cos(w t), 0]`` with ``w = 2 pi / period_s``; it starts
    at ``centre + [r, 0, 0]`` moving in +y (see :func:`start_state`).

    Args:
        centre: ``(3,)`` m. Circle centre; its z is the flight altitude.
        radius_m: m. Radius, ``> 0``.
        period_s: s. Time for one lap, ``> 0``.
        laps: Number of laps (may be fractional), ``> 0``; the duration
            ``laps * period_s`` must be ``>= dt``.
        dt: s. Controller period, ``> 0``.
        dtype: Floating dtype of the returned arrays.

    Returns:
        Reference with ``p`` ``(n, 3)`` m and ``v`` ``(n, 3)`` m/s, where
        ``n = round(laps * period_s / dt)``.

    Raises:
        ValueError: On a bad argument; the message names it, its value and the
            allowed range.
    """
    c, r, w, t, dtype = _periodic(centre, "radius_m", radius_m, period_s, laps, dt, dtype)
    n = len(t)
    cos, sin, zero = np.cos(w * t), np.sin(w * t), np.zeros(n)
    p = c + r * np.stack([cos, sin, zero], axis=1)
    v = (r * w) * np.stack([-sin, cos, zero], axis=1)
    return _out(p, v, dtype)


def figure_eight(
    centre,
    size_m,
    period_s,
    laps: float = 1.0,
    dt: float = 0.01,
    *,
    dtype=jnp.float32,
) -> Reference:
    """Horizontal figure eight (lemniscate of Gerono) at the altitude of ``centre``.

    ``p(t) = centre + [a sin(w t), a sin(w t) cos(w t), 0]`` and
    ``v(t) = [a w cos(w t), a w cos(2 w t), 0]`` with ``a = size_m`` and
    ``w = 2 pi / period_s``. It spans ``x`` in ``[-a, a]`` and ``y`` in
    ``[-a/2, a/2]`` around the centre, starts at ``centre`` heading
    ``[1, 1, 0]`` (speed ``sqrt(2) a w``) and crosses the centre every half period.

    Args:
        centre: ``(3,)`` m. Crossing point of the eight; its z is the altitude.
        size_m: m. Half-width ``a`` along x, ``> 0``.
        period_s: s. Time for one full eight, ``> 0``.
        laps: Number of eights (may be fractional), ``> 0``; the duration
            ``laps * period_s`` must be ``>= dt``.
        dt: s. Controller period, ``> 0``.
        dtype: Floating dtype of the returned arrays.

    Returns:
        Reference with ``p`` ``(n, 3)`` m and ``v`` ``(n, 3)`` m/s, where
        ``n = round(laps * period_s / dt)``.

    Raises:
        ValueError: On a bad argument; the message names it, its value and the
            allowed range.
    """
    c, a, w, t, dtype = _periodic(centre, "size_m", size_m, period_s, laps, dt, dtype)
    n = len(t)
    s, co, zero = np.sin(w * t), np.cos(w * t), np.zeros(n)
    p = c + a * np.stack([s, s * co, zero], axis=1)
    v = (a * w) * np.stack([co, np.cos(2.0 * w * t), zero], axis=1)
    return _out(p, v, dtype)


def first_seconds(ref: Reference, seconds: float, dt: float = 0.01) -> Reference:
    """The first ``seconds`` of a reference (``round(seconds / dt)`` ticks, at least one).

    Raises:
        ValueError: if ``seconds`` is not finite, gives no tick, or is longer than ``ref``; the
            message names it and the allowed range.
    """
    total = int(ref.p.shape[0])
    n = int(round(float(seconds) / dt)) if math.isfinite(float(seconds)) else -1
    if not 1 <= n <= total:
        raise ValueError(
            f"seconds={seconds!r} is outside the allowed range "
            f"[{dt:g}, {total * dt:g}] s of this trajectory"
        )
    return Reference(ref.p[:n], ref.v[:n])


def start_state(ref: Reference) -> tuple[Array, Array]:
    """Where a flight on ``ref`` should start: the first row of the table.

    Works on concrete and traced references alike.

    Args:
        ref: Reference with ``p``, ``v`` of shape ``(n, 3)``.

    Returns:
        ``(p0, v0)``: ``(3,)`` m position and ``(3,)`` m/s velocity at ``t = 0``,
        in ``ref``'s dtype.
    """
    return ref.p[0], ref.v[0]


#: The named trajectories of the command line and the sweep config (see :func:`named`).
NAMED = ("paper", "hover", "line", "circle", "figure8")


def named(name: str, dt: float = 0.01, *, dtype=jnp.float32) -> Reference:
    """One of ``NAMED``: the paper's eight waypoints (80 s); a 20 s hover at 1 m; a line from
    (-1, -1, 1) to (1, 1, 1.2) m at 0.5 m/s with 2 s holds; two laps of a 1 m circle in 10 s
    each; two 12 s figure eights of half-width 1 m, at 1 m altitude.

    Raises:
        ValueError: if ``name`` is not one of ``NAMED``.
    """
    if name == "paper":
        return paper(dt, dtype=dtype)
    if name == "hover":
        return hover([0.0, 0.0, 1.0], 20.0, dt, dtype=dtype)
    if name == "line":
        return straight_line([-1.0, -1.0, 1.0], [1.0, 1.0, 1.2], 0.5, dt=dt, dtype=dtype)
    if name == "circle":
        return circle([0.0, 0.0, 1.0], 1.0, 10.0, laps=2.0, dt=dt, dtype=dtype)
    if name == "figure8":
        return figure_eight([0.0, 0.0, 1.0], 1.0, 12.0, laps=2.0, dt=dt, dtype=dtype)
    raise ValueError(f"trajectory={name!r} is not one of {', '.join(NAMED)}")
