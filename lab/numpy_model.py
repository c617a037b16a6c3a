"""An independent NumPy implementation of the flight model, batch-vectorised (the oracle).

The same model as ``fpid_jax.simulate`` (one tick is ``fpid_jax/tick.py``), written again
from the model's documentation in plain float64 NumPy so that the two can be
compared: the time loop is a Python loop over the 100 Hz controller ticks, and every quantity
is a NumPy array over the batch of flights, one ``(B,)`` row per scalar component
(structure of arrays). Per tick k, as in the JAX simulator:

1. the true position and velocity of the tick are stored in a ring buffer of ``H`` ticks;
2. the motion-capture sample of this tick (``fpid_jax.sensing.sample_schedule``, 120 Hz) is
   the cubic Hermite interpolation of the stored tick states at the sample instant, plus
   ``pos_noise_std`` times a standard normal; when a new sample arrived, the velocity
   estimate is the finite difference of successive samples through a first-order low-pass,
   or (``velocity_estimate = 'moving_average'``) the mean of the last 10 sample differences,
   i.e. the measured position now minus the one read W = round(10 / (rate dt)) ticks ago
   over the time between those two samples;
3. the controller computes the raw command from the measured position and ``vel_gain`` times
   the estimated velocity, by its kind's NumPy statement of its law (``oracle_step`` of
   ``fpid_jax.control``: each kind writes it from the paper's equations apart from its JAX
   law, the generalised term by its full rule base); the command is clipped to [-1, 1]
   and held for the tick, or, with the authors' bridge, bounded to +-max_v, x/y divided by the
   tilt reference, fed to the bridge's PI on (that minus vel_feedback times the last sample
   difference) with its bounded integral, clipped to [-1, 1] and truncated toward zero to the
   driver's quantum;
4. status (diverged: non-finite or outside the geofence / crashed / ok), then the metrics;
5. the wind at time ``t_k`` is evaluated (mean + rotated Dryden turbulence + 1-cosine gusts,
   scaled by a fan's jet profile at the vehicle where the scenario has one)
   and its state advanced by the exact discretisation;
6. the plant (eq. 2 + linear drag, emulated autopilot with X mixer and rotor clipping, first
   order motor lag, vertical-speed integrator with anti-windup) is integrated over the tick
   by ``substeps`` fixed steps of the scenario's integrator (RK4 by default); a flight that
   is no longer ok is frozen.

After the last tick the final state's status is checked too. The metrics follow
``fpid_jax/metrics.py`` (eqs. 10-11, per-axis rmse, max error, saturation, status).

Random numbers. ``jax.random`` cannot be reproduced here; noise comes from
``numpy.random.default_rng(seed)`` (standard normals, ``(B, 8)`` per tick: 3 sensor, then 5
wind ``[n_u, n_v1, n_v2, n_w1, n_w2]``), or is given explicitly through ``noise``
``(n_steps, B, 8)`` (zeros make the flight deterministic). The initial turbulence state and
the gust schedule are drawn from the same generator, or are exactly zero / no gusts when the
wind has no turbulence and no gusts (every ``turb_sigma`` and ``gust_peak`` 0), or are given
through ``wind0``. Entry point: :func:`simulate_numpy`.
"""

from __future__ import annotations

import math

import jax
import numpy as np

from fpid_jax.autopilot import VZ_INT_LIMIT, bebop2_autopilot
from fpid_jax.bridge import safebebop
from fpid_jax.metrics import STATUS_CRASHED, STATUS_DIVERGED, STATUS_OK
from fpid_jax.sensing import default_sensing, history_length, sample_schedule
from fpid_jax.vehicle import bebop2
from fpid_jax.wind import no_wind

from .numpy_wind import WindInit, _Wind, jet_factor_numpy, wind_init_numpy

__all__ = ["N_NOISE", "WindInit", "simulate_numpy", "wind_init_numpy"]

N_SENSOR_NOISE = 3
N_WIND_NOISE = 5
N_NOISE = N_SENSOR_NOISE + N_WIND_NOISE
NOISE_CHUNK = 100  # ticks of normals drawn at once (B x 8 x 100 floats)

# Rows of the state array Y (17, B).
POS, VEL, EUL, RATE, ROTOR, VZI = (
    slice(0, 3),
    slice(3, 6),
    slice(6, 9),
    slice(9, 12),
    slice(12, 16),
    16,
)
N_STATE = 17


class _Params:
    """Every parameter as float64 NumPy, one (B,) array per scalar component."""


def _base_ndims():
    nd = lambda tree: [np.ndim(x) for x in jax.tree.leaves(tree)]  # noqa: E731
    return {
        "vehicle": nd(bebop2()),
        "autopilot": nd(bebop2_autopilot()),
        "wind": nd(no_wind()),
        "sensing": nd(default_sensing()),
        "bridge": nd(safebebop()),
        "jet": [1, 1, 0, 0],
    }


def _to_numpy(tree, base_ndims):
    """Leaves of ``tree`` as float64 arrays and their batch shapes."""
    leaves = [np.asarray(x, np.float64) for x in jax.tree.leaves(tree)]
    if len(leaves) != len(base_ndims):
        raise ValueError(
            f"{type(tree).__name__} has {len(leaves)} leaves, expected {len(base_ndims)}"
        )
    shapes = [x.shape[: x.ndim - nd] for x, nd in zip(leaves, base_ndims, strict=True)]
    return leaves, shapes


def _flat(x, base_ndim, batch_shape):
    """``x`` broadcast to ``batch_shape + base`` and flattened to ``(B,) + base``, then
    with the batch axis moved last (so ``x[i]`` is a (B,) row)."""
    base = x.shape[x.ndim - base_ndim :] if base_ndim else ()
    size = math.prod(batch_shape)
    y = np.broadcast_to(x, tuple(batch_shape) + base).reshape((size,) + base)
    return np.ascontiguousarray(np.moveaxis(y, 0, -1))


def _params(sc, gains, batch=None):
    nd = _base_ndims()
    groups = {
        "vehicle": sc.vehicle,
        "autopilot": sc.autopilot,
        "wind": sc.wind._replace(jet=None),
        "sensing": sc.sensing,
    }
    if sc.bridge is not None:
        groups["bridge"] = sc.bridge
    if sc.wind.jet is not None:
        groups["jet"] = sc.wind.jet
    conv = {k: _to_numpy(v, nd[k]) for k, v in groups.items()}
    if not hasattr(gains, "oracle_step"):
        raise TypeError(
            f"controller={type(gains).__name__} is not a controller kind of "
            "fpid_jax.control (it has no oracle_step)"
        )
    g_leaves, g_def = jax.tree.flatten(gains)
    g_leaves = [np.asarray(x, np.float64) for x in g_leaves]
    g_nd = gains.axis_rank  # per-axis leaves end with (3,)
    shapes = [s for _, ss in conv.values() for s in ss] + [
        x.shape[: x.ndim - g_nd] for x in g_leaves
    ]
    if batch is not None:
        shapes.append(tuple(batch))
    batch_shape = np.broadcast_shapes(*shapes) if shapes else ()
    P = _Params()
    P.batch_shape = tuple(batch_shape)
    P.B = math.prod(batch_shape)
    for key, (leaves, _) in conv.items():
        names = [f for f in type(groups[key])._fields if f != "jet"]
        for name, x, d in zip(names, leaves, nd[key], strict=True):
            setattr(P, f"{key}_{name}", _flat(x, d, batch_shape))
    P.gains = jax.tree.unflatten(g_def, [_flat(x, g_nd, batch_shape) for x in g_leaves])
    # Short names for the plant.
    P.mass, P.g = P.vehicle_mass, P.vehicle_gravity
    P.ix, P.iy, P.iz = P.vehicle_inertia
    # The autopilot's laws use the firmware's own model of the vehicle.
    P.ap_mass = P.autopilot_mass
    P.ap_ix, P.ap_iy, P.ap_iz = P.autopilot_inertia
    P.drag = P.vehicle_drag  # (3, B)
    P.tmax, P.tau = P.vehicle_rotor_thrust_max, P.vehicle_motor_tau
    P.arm_x, P.arm_y, P.yaw_m = P.vehicle_arm_x, P.vehicle_arm_y, P.vehicle_yaw_moment
    P.tilt_max, P.vz_max = P.autopilot_tilt_max, P.autopilot_vz_max
    P.w2 = P.autopilot_att_omega**2
    P.zw2 = 2.0 * P.autopilot_att_zeta * P.autopilot_att_omega
    P.yw2 = P.autopilot_yaw_omega**2
    P.yzw2 = 2.0 * P.autopilot_yaw_zeta * P.autopilot_yaw_omega
    P.vz_tau, P.vz_ki = P.autopilot_vz_tau, P.autopilot_vz_ki
    return P


# --- plant --------------------------------------------------------------------------------


def _derivative(Y, phi_ref, theta_ref, vz_ref, wind, P):
    """dY/dt of the plant (rigid body, autopilot, rotors) under held set-points and wind."""
    vx, vy, vz = Y[3], Y[4], Y[5]
    phi, theta, psi = Y[6], Y[7], Y[8]
    p, q, r = Y[9], Y[10], Y[11]
    f1, f2, f3, f4 = Y[12], Y[13], Y[14], Y[15]
    vz_int = Y[16]
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cpsi, spsi = np.cos(psi), np.sin(psi)
    ix, iy, iz = P.ix, P.iy, P.iz
    D = np.empty_like(Y)

    # Emulated autopilot: attitude PD with gyroscopic cancellation, vertical-speed loop, both
    # with the firmware's nominal mass and inertia.
    ax, ay, az = P.ap_ix, P.ap_iy, P.ap_iz
    tq0 = ax * (P.w2 * (phi_ref - phi) - P.zw2 * p) - (ay - az) * q * r
    tq1 = ay * (P.w2 * (theta_ref - theta) - P.zw2 * q) - (az - ax) * p * r
    tq2 = az * (-P.yw2 * psi - P.yzw2 * r) - (ax - ay) * p * q
    vz_err = vz_ref - vz
    tilt = np.maximum(cphi * cth, 0.5)
    thrust_cmd = P.ap_mass * (P.g + vz_err / P.vz_tau + vz_int) / tilt
    # X mixer, clipped to the actuator range; first-order motor lag.
    a, b, c, d = thrust_cmd, tq0 / P.arm_y, tq1 / P.arm_x, tq2 / P.yaw_m
    for i, rc in enumerate((a + b - c + d, a - b - c - d, a - b + c + d, a + b + c - d)):
        rc = np.clip(0.25 * rc, 0.0, P.tmax)
        D[12 + i] = (rc - Y[12 + i]) / P.tau
    d_int = P.vz_ki * vz_err
    d_int = np.where((vz_int >= VZ_INT_LIMIT) & (d_int > 0), 0.0, d_int)
    D[16] = np.where((vz_int <= -VZ_INT_LIMIT) & (d_int < 0), 0.0, d_int)

    # Actual thrust and torques from the actual rotor thrusts (inverse mixer).
    thrust = f1 + f2 + f3 + f4
    ta0 = P.arm_y * (f1 - f2 - f3 + f4)
    ta1 = -P.arm_x * (f1 + f2 - f3 - f4)
    ta2 = P.yaw_m * (f1 - f2 + f3 - f4)

    # Rigid body, eq. (2), plus linear drag on the air-relative velocity.
    m = P.mass
    D[0], D[1], D[2] = vx, vy, vz
    D[3] = (cphi * cpsi * sth + sphi * spsi) * thrust / m + (-P.drag[0]) * (vx - wind[0])
    D[4] = (cphi * spsi * sth - cpsi * sphi) * thrust / m + (-P.drag[1]) * (vy - wind[1])
    D[5] = cphi * cth * thrust / m - P.g + (-P.drag[2]) * (vz - wind[2])
    tth = sth / cth
    D[6] = p + sphi * tth * q + cphi * tth * r
    D[7] = cphi * q - sphi * r
    D[8] = (sphi * q + cphi * r) / cth
    D[9] = (iy - iz) / ix * q * r + ta0 / ix
    D[10] = (iz - ix) / iy * p * r + ta1 / iy
    D[11] = (ix - iy) / iz * p * q + ta2 / iz
    return D


def _integrate(Y, f, h, method):
    if method == "euler":
        return Y + h * f(Y)
    if method == "midpoint":
        return Y + h * f(Y + (0.5 * h) * f(Y))
    if method == "rk4":
        k1 = f(Y)
        k2 = f(Y + (0.5 * h) * k1)
        k3 = f(Y + (0.5 * h) * k2)
        k4 = f(Y + h * k3)
        return Y + (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (h / 6.0)
    raise ValueError(f"integrator={method!r} is not one of rk4, midpoint, euler")


def _status(Y, ref_p, sc):
    finite = np.all(np.isfinite(Y), axis=0)
    tilt = np.maximum(np.abs(Y[6]), np.abs(Y[7]))
    crashed = (Y[2] < sc.floor_z) | (tilt > sc.tilt_limit)
    away = np.sum((ref_p - Y[0:3]) ** 2, axis=0) > sc.geofence_m**2
    return np.where(
        ~finite | away, STATUS_DIVERGED, np.where(crashed, STATUS_CRASHED, STATUS_OK)
    ).astype(np.int32)


# --- bridge -------------------------------------------------------------------------------


def _bridge(P, integral, u, v_raw, dt):
    """The authors' bridge and the driver's truncation: (integral, command, saturated)."""
    max_v, tilt = P.bridge_max_v, P.bridge_tilt_ref
    u_b = np.minimum(np.maximum(u, -max_v), max_v)
    desired = np.stack([u_b[0] / tilt, u_b[1] / tilt, u_b[2]])
    err = desired - P.bridge_vel_feedback * v_raw
    integral = np.minimum(np.maximum(integral + err * dt, -P.bridge_max_i), P.bridge_max_i)
    out = P.bridge_kp * err + P.bridge_ki * integral
    cmd = np.clip(out, -1.0, 1.0)
    q = P.bridge_quantum
    cmd = np.where(q > 0, np.trunc(cmd / np.where(q > 0, q, 1.0)) * q, cmd)
    saturated = np.any(np.abs(u) > max_v, axis=0) | np.any(np.abs(out) > 1.0, axis=0)
    return integral, cmd, saturated


# --- one batch of flights -----------------------------------------------------------------


def simulate_numpy(
    scenario, controller, seed: int = 0, noise=None, wind0: WindInit | None = None, batch=None
) -> dict:
    """Fly a batch of flights in float64 NumPy; the oracle for ``fpid_jax.simulate``.

    Args:
      scenario: a ``fpid_jax.Scenario`` (its vehicle, autopilot, wind and sensing leaves may
        carry a leading batch shape; converted to float64 NumPy once).
      controller: any kind of ``fpid_jax.control``; leaves may carry a leading batch
        shape, broadcast with the scenario's.
      seed: seed of ``numpy.random.default_rng`` for the noise and the wind initialisation.
      noise: optional ``(n_steps, B, 8)`` standard normals per tick and flight ([3 sensor,
        5 wind]) used instead of drawing them (``B`` = product of the batch shape).
      wind0: optional explicit initial wind state (:class:`WindInit`).
      batch: optional batch shape to broadcast everything to (e.g. ``(n,)`` to fly ``n``
        flights of unbatched parameters, each with its own noise).

    Returns:
      dict of NumPy arrays of the batch shape: ``rmse``, ``tv``, ``max_error``,
      ``saturated_fraction`` (float64), ``status`` (int32), and ``rmse_axis`` (batch + (3,)).
    """
    sc = scenario
    P = _params(sc, controller, batch)
    f = _Flights(sc, P, noise, wind0, seed)
    for k in range(f.n):
        nz = f.normals(k)  # (8, B): 3 sensor, 5 wind
        # A fan's jet where the vehicle is (fpid_jax.fan): it scales the air and buffeting.
        g_jet = None if sc.wind.jet is None else jet_factor_numpy(P, f.Y[POS])
        f.sense(k, nz[0:N_SENSOR_NOISE], g_jet)
        cmd = f.control_and_metrics(k)
        w, f.turb = f.wind.step(f.turb, f.g_start, f.g_amp, nz[N_SENSOR_NOISE:], k * f.dt)
        if g_jet is not None:
            w = w * g_jet
        f.integrate(cmd, w)
    return f.result()


class _Flights:
    """Every flight's state in NumPy, one (B,) row per scalar component, and the steps of a
    tick in the order of ``fpid_jax/tick.py``: sense, control, metrics, integrate."""

    def __init__(self, sc, P, noise, wind0, seed):
        self.sc, self.P, self.B = sc, P, P.B
        B = self.B
        self.ref_p = np.asarray(sc.reference.p, np.float64)
        self.ref_v = np.asarray(sc.reference.v, np.float64)
        self.n, self.dt = int(self.ref_p.shape[0]), float(sc.dt)
        n, dt = self.n, self.dt
        self.h_len = history_length(dt, sc.sensor_rate_hz, sc.latency_s)
        sched = sample_schedule(n, dt, sc.sensor_rate_hz, sc.latency_s)
        self.back = sched.back_ticks.astype(np.int64)
        self.frac = sched.frac.astype(np.float64)
        self.gap = sched.gap.astype(np.float64)
        self.new_sample = sched.new
        self.rng = np.random.default_rng(seed)
        if noise is not None:
            noise = np.asarray(noise, np.float64)
            if noise.shape != (n, B, N_NOISE):
                raise ValueError(f"noise has shape {noise.shape}; expected {(n, B, N_NOISE)}")
        self.noise, self.block = noise, None
        w0 = wind0 if wind0 is not None else wind_init_numpy(P, self.rng, n * dt, sc.max_gusts)
        self.turb = np.array(np.broadcast_to(w0.turb, (5, B)), np.float64)
        self.g_start = np.broadcast_to(np.asarray(w0.start, np.float64), (sc.max_gusts, B))
        self.g_amp = np.broadcast_to(np.asarray(w0.amplitude, np.float64), (sc.max_gusts, B))
        self.wind = _Wind(P, dt)
        # Plant state: hovering at the first reference point, rotors at hover thrust.
        Y = np.zeros((N_STATE, B))
        Y[POS] = self.ref_p[0][:, None]
        Y[VEL] = self.ref_v[0][:, None]
        Y[ROTOR] = (P.mass * P.g / 4.0)[None, :]
        self.Y = Y
        self.hist = np.empty((self.h_len, 6, B))
        self.hist[:] = Y[0:6]
        self.s_pos, self.s_vel = Y[POS].copy(), Y[VEL].copy()
        self.s_raw = self.s_vel.copy()
        self.ctrl = np.zeros((3, B))
        self.bridge_i = np.zeros((3, B))
        self.moving = sc.velocity_estimate == "moving_average"
        if self.moving:
            # The window: W ticks back, the sample index of each tick from its instant.
            self.w_ticks = max(1, round(10 / (sc.sensor_rate_hz * dt)))
            self.j = np.maximum(
                np.floor((np.arange(n) * dt - sc.latency_s) * sc.sensor_rate_hz + 1e-9), 0
            )
            self.past = np.empty((self.w_ticks, 3, B))
            self.past[:] = self.s_pos
        self.sq_err, self.sq_axis = np.zeros(B), np.zeros((3, B))
        self.max_sq, self.tv, self.n_sat = np.zeros(B), np.zeros(B), np.zeros(B)
        self.prev_cmd = np.zeros((3, B))
        self.status = np.full(B, STATUS_OK, np.int32)

    def normals(self, k: int):
        """Tick ``k``'s standard normals (given, or drawn a chunk at a time)."""
        if self.noise is not None:
            return self.noise[k].T
        if k % NOISE_CHUNK == 0:
            self.block = self.rng.standard_normal((min(NOISE_CHUNK, self.n - k), N_NOISE, self.B))
        return self.block[k % NOISE_CHUNK]

    def sense(self, k: int, nz, g_jet) -> None:
        """The motion capture's sample of tick ``k`` (Hermite interpolation of the stored tick
        states, plus noise) and the velocity estimate."""
        sc, P, dt, h_len = self.sc, self.P, self.dt, self.h_len
        self.hist[k % h_len] = self.Y[0:6]
        ia, ib = (k - self.back[k] - 1) % h_len, (k - self.back[k]) % h_len
        s = self.frac[k]
        s2, s3 = s * s, s * s * s
        c0, c1 = 2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * dt
        c2, c3 = -2 * s3 + 3 * s2, (s3 - s2) * dt
        pa, pb = self.hist[ia], self.hist[ib]
        p_sample = c0 * pa[0:3] + c1 * pa[3:6] + c2 * pb[0:3] + c3 * pb[3:6]
        if self.new_sample[k]:
            std = P.sensing_pos_noise_std
            std_k = std if g_jet is None else np.sqrt(std**2 + (P.jet_jitter * g_jet) ** 2)
            meas = p_sample + std_k * nz
            v_fd = (meas - self.s_pos) / self.gap[k]
            self.s_raw = v_fd
            if not self.moving:
                beta = 1.0 - np.exp(-2.0 * math.pi * P.sensing_vel_cutoff_hz * self.gap[k])
                self.s_vel = self.s_vel + beta * (v_fd - self.s_vel)
            self.s_pos = meas
        if self.moving:
            w_ticks = self.w_ticks
            span = (self.j[k] - self.j[k - w_ticks]) / sc.sensor_rate_hz if k >= w_ticks else 0.0
            span = span if span > 0 else 10 / sc.sensor_rate_hz
            self.s_vel = (self.s_pos - self.past[k % w_ticks]) / span
            self.past[k % w_ticks] = self.s_pos

    def control_and_metrics(self, k: int):
        """The controller (its kind's NumPy law, ``fpid_jax.control``), the clip or the
        bridge, and the metrics' sums on the true position; returns the command."""
        sc, P = self.sc, self.P
        rp, rv = self.ref_p[k][:, None], self.ref_v[k][:, None]
        self.ctrl, u_raw = P.gains.oracle_step(
            self.ctrl, rp - self.s_pos, rv - P.sensing_vel_gain * self.s_vel, self.dt
        )
        if sc.bridge is None:
            cmd = np.clip(u_raw, -1.0, 1.0)
            saturated = np.any(np.abs(u_raw) > 1.0, axis=0)
        else:
            self.bridge_i, cmd, saturated = _bridge(P, self.bridge_i, u_raw, self.s_raw, self.dt)
        tv_signal = cmd if sc.tv_signal == "command" else u_raw
        st = _status(self.Y, rp, sc)
        err = rp - self.Y[POS]
        sq = err * err
        sq_sum = sq[0] + sq[1] + sq[2]
        self.sq_err += sq_sum
        self.sq_axis += sq
        self.max_sq = np.maximum(self.max_sq, sq_sum)
        if k > 0:
            incr = np.abs(tv_signal - self.prev_cmd)
            self.tv += incr[0] + incr[1] + incr[2]
        self.n_sat += saturated
        self.prev_cmd = tv_signal
        self.status = np.where(self.status == STATUS_OK, st, self.status)
        return cmd

    def integrate(self, cmd, w) -> None:
        """The plant over the tick under the held command and wind; an ended flight stays."""
        sc, P = self.sc, self.P
        phi_ref, theta_ref, vz_ref = -cmd[1] * P.tilt_max, cmd[0] * P.tilt_max, cmd[2] * P.vz_max

        def f(y):
            return _derivative(y, phi_ref, theta_ref, vz_ref, w, P)

        y = self.Y
        for _ in range(sc.substeps):
            y = _integrate(y, f, self.dt / sc.substeps, sc.integrator)
        self.Y = np.where(self.status == STATUS_OK, y, self.Y)

    def result(self) -> dict:
        """The metrics after the last tick (its end state checked too)."""
        n, P = self.n, self.P
        last = _status(self.Y, self.ref_p[-1][:, None], self.sc)
        status = np.where(self.status == STATUS_OK, last, self.status).astype(np.int32)
        ok = status == STATUS_OK
        bad = lambda x: np.where(ok, x, np.inf)  # noqa: E731
        shape = P.batch_shape
        out = {
            "rmse": bad(np.sqrt(self.sq_err / n)),
            "tv": bad(self.tv),
            "rmse_axis": np.where(ok, np.sqrt(self.sq_axis / n), np.inf).T.reshape(shape + (3,)),
            "max_error": bad(np.sqrt(self.max_sq)),
            "saturated_fraction": self.n_sat / n,
            "status": status,
        }
        return {k: (v if k == "rmse_axis" else v.reshape(shape)) for k, v in out.items()}
