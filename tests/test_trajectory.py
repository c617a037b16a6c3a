"""Tests for fpid_jax.trajectory and sims.waypoints_files."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fpid_jax import trajectory as tr
from sims.waypoints_files import load_waypoints_csv

DT = 0.01


def _central_diff(p: np.ndarray, dt: float) -> np.ndarray:
    """(p[k+1] - p[k-1]) / (2 dt) for the interior ticks k = 1..n-2."""
    return (p[2:] - p[:-2]) / (2.0 * dt)


# --------------------------------------------------------------------------- #
# paper reference
# --------------------------------------------------------------------------- #


def test_paper_reference_shape_and_setpoints():
    ref = tr.paper()
    assert isinstance(ref, tr.Reference)
    assert ref.p.shape == (8000, 3) and ref.v.shape == (8000, 3)
    assert ref.p.dtype == jnp.float32 and ref.v.dtype == jnp.float32
    p = np.asarray(ref.p)
    np.testing.assert_array_equal(p[0], np.float32([1, 1, 0.8]))
    np.testing.assert_array_equal(p[round(9.99 / DT)], np.float32([1, 1, 0.8]))
    np.testing.assert_array_equal(p[round(10.00 / DT)], np.float32([1, 0, 0.8]))
    np.testing.assert_array_equal(p[round(79.99 / DT)], np.float32([0, 1, 1]))
    np.testing.assert_array_equal(np.asarray(ref.v), 0.0)
    # each waypoint held for exactly 10 s = 1000 ticks, in order
    for i, wp in enumerate(tr.PAPER_WAYPOINTS):
        np.testing.assert_array_equal(
            p[1000 * i : 1000 * (i + 1)], np.broadcast_to(wp.astype(np.float32), (1000, 3))
        )


def test_paper_constants():
    assert tr.PAPER_WAYPOINTS.shape == (8, 3)
    assert tr.PAPER_HOLD_S == 10.0
    with pytest.raises(ValueError):
        tr.PAPER_WAYPOINTS[0, 0] = 5.0  # read-only


def test_start_state_and_scan_as_xs():
    ref = tr.circle([0.0, 0.0, 1.0], 0.5, 4.0)
    p0, v0 = tr.start_state(ref)
    np.testing.assert_allclose(p0, [0.5, 0.0, 1.0], atol=1e-7)
    np.testing.assert_allclose(v0, [0.0, 0.5 * 2 * math.pi / 4.0, 0.0], atol=1e-6)

    def step(acc, row):
        assert row.p.shape == (3,) and row.v.shape == (3,)
        return acc + row.p, row.v[0]

    total, vx = jax.jit(lambda r: jax.lax.scan(step, jnp.zeros(3), r))(ref)
    np.testing.assert_allclose(total, np.asarray(ref.p).sum(0), rtol=1e-5, atol=1e-4)
    assert vx.shape == (ref.p.shape[0],)
    # start_state also works on a traced reference
    p0j, _ = jax.jit(tr.start_state)(ref)
    np.testing.assert_array_equal(p0j, p0)


# --------------------------------------------------------------------------- #
# hover, straight line
# --------------------------------------------------------------------------- #


def test_hover():
    ref = tr.hover([0.3, -0.2, 1.5], 2.5)
    assert ref.p.shape == (250, 3)
    np.testing.assert_array_equal(np.asarray(ref.p), np.float32([[0.3, -0.2, 1.5]] * 250))
    np.testing.assert_array_equal(np.asarray(ref.v), 0.0)


def test_straight_line_reaches_end_at_constant_speed():
    start, end, speed, hold = np.array([0.0, 0.0, 1.0]), np.array([1.0, 2.0, 1.5]), 0.5, 2.0
    ref = tr.straight_line(start, end, speed, hold_s=hold, dtype=jnp.float32)
    p, v = np.asarray(ref.p, np.float64), np.asarray(ref.v, np.float64)
    length = np.linalg.norm(end - start)
    n_hold, n_move = 200, math.ceil(length / speed / DT)
    assert p.shape == (2 * n_hold + n_move, 3)
    np.testing.assert_array_equal(
        p[: n_hold + 1], np.broadcast_to(start.astype(np.float32), (n_hold + 1, 3))
    )
    np.testing.assert_array_equal(p[-n_hold:], np.broadcast_to(end.astype(np.float32), (n_hold, 3)))
    np.testing.assert_array_equal(ref.p[-1], end.astype(np.float32))
    direction = (end - start) / length
    np.testing.assert_allclose(
        v[n_hold : n_hold + n_move], np.broadcast_to(speed * direction, (n_move, 3)), rtol=1e-6
    )
    np.testing.assert_array_equal(v[:n_hold], 0.0)
    np.testing.assert_array_equal(v[n_hold + n_move :], 0.0)
    # forward difference of p equals v on every full move tick
    fd = (p[1:] - p[:-1]) / DT
    k = slice(n_hold, n_hold + n_move - 1)
    np.testing.assert_allclose(fd[k], v[k], atol=1e-4)
    # on the path: the component of p - start orthogonal to the direction is zero
    rel = p - start
    off = rel - np.outer(rel @ direction, direction)
    assert np.abs(off).max() < 1e-6


def test_straight_line_exact_multiple_of_dt():
    ref = tr.straight_line([0, 0, 1], [1, 0, 1], 1.0, hold_s=0.5)
    assert ref.p.shape == (50 + 100 + 50, 3)
    np.testing.assert_array_equal(ref.p[150], jnp.float32([1, 0, 1]))
    np.testing.assert_array_equal(ref.v[150], 0.0)
    np.testing.assert_allclose(ref.v[149], [1, 0, 0])


# --------------------------------------------------------------------------- #
# circle, figure eight: analytic v vs finite differences of p
# --------------------------------------------------------------------------- #


def test_circle_geometry_and_velocity():
    c, r, period = np.array([0.5, -0.5, 1.2]), 0.8, 5.0
    w = 2 * math.pi / period
    with jax.enable_x64(True):
        ref = tr.circle(c, r, period, laps=1.5, dtype=jnp.float64)
        assert ref.p.dtype == jnp.float64 and ref.v.dtype == jnp.float64
        p, v = np.asarray(ref.p), np.asarray(ref.v)
    assert p.shape == (round(1.5 * period / DT), 3)
    np.testing.assert_allclose(p[0], c + [r, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p[:, :2] - c[:2], axis=1), r, atol=1e-12)
    np.testing.assert_array_equal(p[:, 2], c[2])
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), r * w, atol=1e-12)
    # central-difference truncation error <= |p'''| dt^2 / 6 = r w^3 dt^2 / 6
    tol = r * w**3 * DT**2 / 6
    err = np.abs(_central_diff(p, DT) - v[1:-1]).max()
    assert err <= tol * 1.001 + 1e-12
    assert err > 0.5 * tol  # the tolerance is tight: the error really is O(dt^2)


def test_circle_float32_close_to_float64():
    ref32 = tr.circle([0, 0, 1], 1.0, 4.0)
    assert ref32.p.dtype == jnp.float32
    with jax.enable_x64(True):
        ref64 = tr.circle([0, 0, 1], 1.0, 4.0, dtype=jnp.float64)
        np.testing.assert_allclose(np.asarray(ref32.p), np.asarray(ref64.p), atol=1e-6)
        np.testing.assert_allclose(np.asarray(ref32.v), np.asarray(ref64.v), atol=1e-6)
    w = 2 * math.pi / 4.0
    err = np.abs(_central_diff(np.asarray(ref32.p, np.float64), DT) - np.asarray(ref32.v)[1:-1])
    assert err.max() <= w**3 * DT**2 / 6 + 1e-4  # + float32 rounding of p / (2 dt)


@pytest.mark.parametrize("dt", [0.01, 0.005])
def test_figure_eight_velocity_is_derivative(dt):
    c, a, period = np.array([0.0, 0.0, 1.0]), 1.0, 8.0
    w = 2 * math.pi / period
    with jax.enable_x64(True):
        ref = tr.figure_eight(c, a, period, dt=dt, dtype=jnp.float64)
        p, v = np.asarray(ref.p), np.asarray(ref.v)
    assert p.dtype == np.float64
    assert p.shape == (round(period / dt), 3)
    np.testing.assert_allclose(p[0], c, atol=1e-12)
    np.testing.assert_allclose(p[:, 0] - c[0], a * np.sin(w * dt * np.arange(len(p))), atol=1e-12)
    # Gerono: y = x cos(w t), spans x in [-a, a], y in [-a/2, a/2]
    assert np.abs(p[:, 0]).max() <= a + 1e-12 and np.abs(p[:, 1]).max() <= a / 2 + 1e-12
    np.testing.assert_array_equal(p[:, 2], c[2])
    # |p'''| <= a w^3 sqrt(1 + 4^2) (x''' = -a w^3 cos, y''' = -4 a w^3 cos 2wt)
    tol = a * w**3 * math.sqrt(17) * dt**2 / 6
    err = np.abs(_central_diff(p, dt) - v[1:-1]).max()
    assert err <= tol + 1e-12


def test_figure_eight_float32():
    ref = tr.figure_eight([1, 1, 1], 0.5, 6.0, laps=2)
    assert ref.p.dtype == jnp.float32 and ref.p.shape == (1200, 3)
    np.testing.assert_allclose(ref.p[600], [1, 1, 1], atol=1e-6)  # back at centre


# --------------------------------------------------------------------------- #
# float64 builds
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize(
    "build",
    [
        lambda d: tr.paper(dtype=d),
        lambda d: tr.waypoints([[0, 0, 1], [1, 0, 1]], [1.0, 2.0], dtype=d),
        lambda d: tr.hover([0, 0, 1], 1.0, dtype=d),
        lambda d: tr.straight_line([0, 0, 1], [1, 1, 1], 0.5, dtype=d),
        lambda d: tr.circle([0, 0, 1], 1.0, 3.0, dtype=d),
        lambda d: tr.figure_eight([0, 0, 1], 1.0, 3.0, dtype=d),
    ],
    ids=["paper", "waypoints", "hover", "straight_line", "circle", "figure_eight"],
)
def test_dtypes(build):
    ref32 = build(jnp.float32)
    assert ref32.p.dtype == jnp.float32 and ref32.v.dtype == jnp.float32
    with jax.enable_x64(True):
        ref64 = build(jnp.float64)
        assert ref64.p.dtype == jnp.float64 and ref64.v.dtype == jnp.float64
        p0, v0 = tr.start_state(ref64)
        assert p0.dtype == jnp.float64 and p0.shape == (3,) and v0.shape == (3,)
        # still float32 when asked for float32 under x64
        ref32b = build(jnp.float32)
        assert ref32b.p.dtype == jnp.float32 and ref32b.v.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(ref32.p), np.asarray(ref64.p), atol=1e-6)


def test_float64_paper_values_exact():
    with jax.enable_x64(True):
        ref = tr.paper(dtype=jnp.float64)
        np.testing.assert_array_equal(np.asarray(ref.p[1000]), [1.0, 0.0, 0.8])


# --------------------------------------------------------------------------- #
# bad inputs: ValueError whose one-line message names the argument
# --------------------------------------------------------------------------- #

P = [0.0, 0.0, 1.0]
NAN, INF = float("nan"), float("inf")

BAD = [
    ("dt", lambda: tr.paper(dt=0.0)),
    ("dt", lambda: tr.paper(dt=-0.01)),
    ("dt", lambda: tr.hover(P, 1.0, dt=NAN)),
    ("dt", lambda: tr.circle(P, 1.0, 2.0, dt=INF)),
    ("duration_s", lambda: tr.hover(P, 0.0)),
    ("duration_s", lambda: tr.hover(P, -1.0)),
    ("duration_s", lambda: tr.hover(P, INF)),
    ("duration_s", lambda: tr.hover(P, 0.001)),  # shorter than one tick
    ("duration_s", lambda: tr.hover(P, "long")),
    ("point", lambda: tr.hover([0.0, 1.0], 1.0)),
    ("point", lambda: tr.hover([0.0, NAN, 1.0], 1.0)),
    ("points", lambda: tr.waypoints(np.zeros((0, 3)), 1.0)),
    ("points", lambda: tr.waypoints(np.zeros((2, 2)), 1.0)),
    ("points", lambda: tr.waypoints([0.0, 0.0, 1.0], 1.0)),
    ("points[1]", lambda: tr.waypoints([P, [0.0, INF, 1.0]], 1.0)),
    ("points[0]", lambda: tr.waypoints([[NAN, 0.0, 1.0]], 1.0)),
    ("hold_s", lambda: tr.waypoints([P, P], [1.0, 1.0, 1.0])),
    ("hold_s[1]", lambda: tr.waypoints([P, P], [1.0, 0.0])),
    ("hold_s[0]", lambda: tr.waypoints([P, P], [-1.0, 1.0])),
    ("hold_s[1]", lambda: tr.waypoints([P, P], [1.0, NAN])),
    ("hold_s[0]", lambda: tr.waypoints([P], 0.004)),
    ("start", lambda: tr.straight_line([0.0, 0.0], P, 1.0)),
    ("end", lambda: tr.straight_line(P, [0.0, INF, 1.0], 1.0)),
    ("end", lambda: tr.straight_line(P, P, 1.0)),  # zero-length segment
    ("speed_mps", lambda: tr.straight_line(P, [1, 0, 1], 0.0)),
    ("speed_mps", lambda: tr.straight_line(P, [1, 0, 1], -2.0)),
    ("hold_s", lambda: tr.straight_line(P, [1, 0, 1], 1.0, hold_s=0.0)),
    ("radius_m", lambda: tr.circle(P, 0.0, 2.0)),
    ("radius_m", lambda: tr.circle(P, -1.0, 2.0)),
    ("period_s", lambda: tr.circle(P, 1.0, 0.0)),
    ("period_s", lambda: tr.figure_eight(P, 1.0, -3.0)),
    ("laps", lambda: tr.circle(P, 1.0, 2.0, laps=0.0)),
    ("size_m", lambda: tr.figure_eight(P, 0.0, 2.0)),
    ("size_m", lambda: tr.figure_eight(P, NAN, 2.0)),
    ("centre", lambda: tr.circle([0.0, 0.0, NAN], 1.0, 2.0)),
    ("centre", lambda: tr.figure_eight(np.zeros((2, 3)), 1.0, 2.0)),
    ("dtype", lambda: tr.hover(P, 1.0, dtype=jnp.int32)),
]


@pytest.mark.parametrize(("arg", "call"), BAD, ids=[f"{a}-{i}" for i, (a, _) in enumerate(BAD)])
def test_bad_inputs_raise_value_error_naming_argument(arg, call):
    with pytest.raises(ValueError) as info:
        call()
    msg = str(info.value)
    assert arg in msg
    assert "\n" not in msg


def test_bad_value_and_range_in_message():
    with pytest.raises(ValueError, match=r"radius_m=-1\.0 m .*> 0 m"):
        tr.circle(P, -1.0, 2.0)
    with pytest.raises(ValueError, match=r"dt=0\.0 s .*> 0 s"):
        tr.paper(dt=0.0)
    with pytest.raises(ValueError, match=r"hold_s\[1\]=0\.0 s .*> 0 s"):
        tr.waypoints([P, P], [1.0, 0.0])


# --------------------------------------------------------------------------- #
# property: random valid waypoint lists
# --------------------------------------------------------------------------- #

_coord = st.integers(-300, 300).map(lambda i: i / 100.0)  # m, on a 1 cm grid
_point = st.tuples(_coord, _coord, _coord)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pts=st.lists(_point, min_size=1, max_size=6),
    holds=st.lists(st.floats(0.01, 2.0, allow_nan=False), min_size=6, max_size=6),
    dt=st.sampled_from([0.01, 0.005, 0.02]),
)
def test_waypoints_property(pts, holds, dt):
    m = len(pts)
    hold = np.array(holds[:m])
    assume(np.all(hold >= dt))
    total = float(np.sum(hold)) / dt
    assume(abs(total - math.floor(total) - 0.5) > 1e-6)  # stay off rounding ties
    assume(all(pts[i] != pts[i + 1] for i in range(m - 1)))  # consecutive set-points differ

    ref = tr.waypoints(pts, hold, dt=dt, dtype=jnp.float32)
    p = np.asarray(ref.p)
    n = round(total)
    assert p.shape == (n, 3)
    np.testing.assert_array_equal(np.asarray(ref.v), 0.0)
    assert np.all(np.isfinite(p))

    # run-length encode p: the runs are exactly the waypoints, in order
    change = np.flatnonzero(np.any(p[1:] != p[:-1], axis=1)) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [n]]))
    np.testing.assert_array_equal(p[starts], np.asarray(pts, dtype=np.float32))
    # each run lasts its hold time to within one tick; run i starts at round(sum(hold[:i])/dt)
    assert np.all(np.abs(lengths - hold / dt) <= 1.0 + 1e-9)
    np.testing.assert_array_equal(starts[1:], np.floor(np.cumsum(hold)[:-1] / dt + 0.5))
    np.testing.assert_array_equal(tr.start_state(ref)[0], np.float32(pts[0]))


def test_waypoints_scalar_hold_broadcasts():
    ref = tr.waypoints([[0, 0, 1], [1, 0, 1], [1, 1, 1]], 0.5)
    assert ref.p.shape == (150, 3)
    np.testing.assert_array_equal(ref.p[49], [0, 0, 1])
    np.testing.assert_array_equal(ref.p[50], [1, 0, 1])
    np.testing.assert_array_equal(ref.p[149], [1, 1, 1])


# --------------------------------------------------------------------------- #
# CSV loading
# --------------------------------------------------------------------------- #


def test_csv_round_trip(tmp_path):
    pts = np.array([[1.0, 1.0, 0.8], [1.0, -0.25, 0.8], [-1.5, 2.0, 1.25]])
    hold = np.array([10.0, 2.5, 0.75])
    path = tmp_path / "route.csv"
    lines = ["# a route", "x,y,z,hold", ""]
    lines += [",".join(repr(float(x)) for x in (*p, h)) for p, h in zip(pts, hold, strict=True)]
    lines[-1] += "   # trailing comment"
    lines += ["", "   # done"]
    path.write_text("\n".join(lines) + "\n")
    got_pts, got_hold = load_waypoints_csv(path)
    assert got_pts.shape == (3, 3) and got_hold.shape == (3,)
    assert got_pts.dtype == np.float64 and got_hold.dtype == np.float64
    np.testing.assert_array_equal(got_pts, pts)
    np.testing.assert_array_equal(got_hold, hold)
    # and straight into the builder
    ref = tr.waypoints(got_pts, got_hold)
    assert ref.p.shape == (round(hold.sum() / DT), 3)
    # str path and no header also fine
    (tmp_path / "nohdr.csv").write_text("0, 0, 1, 1\n1,0,1,2\n")
    p2, h2 = load_waypoints_csv(str(tmp_path / "nohdr.csv"))
    np.testing.assert_array_equal(p2, [[0, 0, 1], [1, 0, 1]])
    np.testing.assert_array_equal(h2, [1, 2])


def test_csv_paper_waypoints_round_trip(tmp_path):
    path = tmp_path / "paper.csv"
    rows = [f"{x!r},{y!r},{z!r},{tr.PAPER_HOLD_S!r}" for x, y, z in tr.PAPER_WAYPOINTS.tolist()]
    path.write_text("X,Y,Z,Hold\r\n" + "\r\n".join(rows))
    pts, hold = load_waypoints_csv(path)
    np.testing.assert_array_equal(pts, tr.PAPER_WAYPOINTS)
    np.testing.assert_array_equal(np.asarray(tr.waypoints(pts, hold).p), np.asarray(tr.paper().p))


MALFORMED = [
    ("too_few_columns", "x,y,z,hold\n1,2,3,4\n1,2,3\n", 3, "column"),
    ("too_many_columns", "1,2,3,4,5\n", 1, "column"),
    ("non_numeric", "# c\n1,2,3,4\n1,abc,3,4\n", 3, "not a number"),
    ("empty_field", "1,,3,4\n", 1, "not a number"),
    ("late_header", "1,2,3,4\nx,y,z,hold\n", 2, "not a number"),
    ("nan", "1,2,3,4\n\n1,nan,3,4\n", 3, "finite"),
    ("inf", "1,2,inf,4\n", 1, "finite"),
    ("hold_zero", "1,2,3,4\n1,2,3,0\n", 2, "hold"),
    ("hold_negative", "x,y,z,hold\n1,2,3,-1\n", 2, "hold"),
    ("hold_nan", "1,2,3,nan\n", 1, "finite"),
]


@pytest.mark.parametrize(
    ("name", "text", "lineno", "what"), MALFORMED, ids=[m[0] for m in MALFORMED]
)
def test_csv_malformed(tmp_path, name, text, lineno, what):
    path = tmp_path / f"{name}.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        load_waypoints_csv(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg
    assert f"{path}:{lineno}:" in msg
    assert what in msg


@pytest.mark.parametrize("text", ["", "\n\n", "# only comments\n\n", "x,y,z,hold\n# none\n"])
def test_csv_no_waypoints(tmp_path, text):
    path = tmp_path / "empty.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match="no waypoints") as info:
        load_waypoints_csv(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_csv_missing_file(tmp_path):
    path = tmp_path / "nope.csv"
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        load_waypoints_csv(path)
    with pytest.raises(ValueError, match="is a folder, not a file"):
        load_waypoints_csv(tmp_path)


def test_first_seconds():
    ref = tr.paper()
    head = tr.first_seconds(ref, 12.0)
    assert head.p.shape == (1200, 3)
    np.testing.assert_array_equal(head.p, ref.p[:1200])
    for bad in (0.0, 81.0, float("nan"), -1.0):
        with pytest.raises(ValueError, match="seconds"):
            tr.first_seconds(ref, bad)
