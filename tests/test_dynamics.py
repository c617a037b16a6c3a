"""Physics tests of the plant: the rigid body of paper eq. (2) with linear drag, the mixer,
the integrators and the emulated Bebop 2 autopilot loops.

Reference solutions are written here independently of ``fpid_jax``: a term-by-term NumPy
transcription of eq. (2), a first-principles form of the same body (rotation matrix, Euler
kinematics, Euler's rigid-body equations), closed-form free fall / terminal speed, and exact
(matrix-exponential) responses of the linear closed loops the autopilot is documented to be.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import expm

from fpid_jax import integrators
from fpid_jax.autopilot import (
    ATT_OMEGA,
    ATT_ZETA,
    VZ_TAU_S,
    bebop2_autopilot,
    commanded_rotor_thrusts,
    mix,
    setpoints,
    unmix,
)
from fpid_jax.dynamics import RigidBodyState, hover_state, rigid_body_derivative
from fpid_jax.plant import FlightState, plant_derivative
from fpid_jax.vehicle import GRAVITY, bebop2

F64 = jnp.float64


# --- independent reference implementations ---------------------------------------------------


def eq2_numpy(pos, vel, euler, rate, thrust, torque, wind, m, inertia, drag, g):
    """Paper eq. (2), transcribed term by term, plus the documented drag ``-c (v - w)``."""
    del pos
    phi, th, psi = euler
    p, q, r = rate
    ix, iy, iz = inertia
    c, s, t = np.cos, np.sin, np.tan
    acc = np.array(
        [
            (c(phi) * c(psi) * s(th) + s(phi) * s(psi)) * thrust / m,
            (c(phi) * s(psi) * s(th) - c(psi) * s(phi)) * thrust / m,
            c(phi) * c(th) * thrust / m - g,
        ]
    ) - np.asarray(drag) * (np.asarray(vel) - np.asarray(wind))
    euler_dot = np.array(
        [
            p + s(phi) * t(th) * q + c(phi) * t(th) * r,
            c(phi) * q - s(phi) * r,
            s(phi) / c(th) * q + c(phi) / c(th) * r,
        ]
    )
    rate_dot = np.array(
        [
            (iy - iz) / ix * q * r + torque[0] / ix,
            (iz - ix) / iy * p * r + torque[1] / iy,
            (ix - iy) / iz * p * q + torque[2] / iz,
        ]
    )
    return np.asarray(vel, float), acc, euler_dot, rate_dot


def first_principles_numpy(vel, euler, rate, thrust, torque, wind, m, inertia, drag, g):
    """The same body from first principles: ``R = Rz(psi) Ry(theta) Rx(phi)``,
    ``m a = R (0, 0, T) - m g e_z - m c (v - w)``, body rates ``omega_B = W(phi, theta) o_dot``
    and Euler's equations ``I omega' = tau - omega x I omega``."""
    phi, th, psi = euler
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    ry = np.array([[c(th), 0, s(th)], [0, 1, 0], [-s(th), 0, c(th)]])
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    rot = rz @ ry @ rx
    acc = (
        rot @ np.array([0.0, 0.0, thrust]) / m
        - np.array([0.0, 0.0, g])
        - np.asarray(drag) * (np.asarray(vel) - np.asarray(wind))
    )
    w_mat = np.array([[1, 0, -s(th)], [0, c(phi), s(phi) * c(th)], [0, -s(phi), c(phi) * c(th)]])
    euler_dot = np.linalg.solve(w_mat, rate)
    i_mat = np.diag(inertia)
    rate_dot = np.linalg.solve(i_mat, np.asarray(torque) - np.cross(rate, i_mat @ rate))
    return acc, euler_dot, rate_dot


def second_order_step(t, omega, zeta):
    """Unit step response of ``omega^2 / (s^2 + 2 zeta omega s + omega^2)``, 0 < zeta < 1."""
    wd = omega * math.sqrt(1.0 - zeta**2)
    return 1.0 - np.exp(-zeta * omega * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * t)
    )


def linear_step(a_mat, b_vec, c_vec, t):
    """Step response ``y(t) = c . x(t)`` of ``x' = A x + b``, ``x(0) = 0`` (exact, by expm of
    the augmented system)."""
    n = a_mat.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = a_mat, b_vec
    return np.array([(expm(aug * ti)[:n, n]) @ c_vec for ti in t])


def crossing_time(t, y, level):
    """First time ``y`` reaches ``level`` (linear interpolation between samples)."""
    i = int(np.argmax(y >= level))
    assert y[i] >= level and i > 0
    return t[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1])


# --- helpers ------------------------------------------------------------------------------------


def _vehicle64(**changes):
    return bebop2(F64)._replace(**{k: jnp.asarray(v, F64) for k, v in changes.items()})


def _hover_plant(vehicle, pos=(0.0, 0.0, 1.0)):
    rotor = jnp.full((4,), vehicle.mass * vehicle.gravity / 4.0)
    return FlightState(
        hover_state(jnp.asarray(pos, vehicle.mass.dtype)), rotor, jnp.zeros((), vehicle.mass.dtype)
    )


@partial(jax.jit, static_argnames=("method", "n", "record"))
def _body_rollout(y0, thrust, torque, wind, vehicle, h, *, method="rk4", n, record=False):
    """Integrate the rigid body alone under constant inputs for ``n`` steps of ``h``."""
    step = getattr(integrators, method)

    def f(y):
        return rigid_body_derivative(y, thrust, torque, wind, vehicle)

    def body(y, _):
        y = step(f, y, h)
        return y, (y if record else None)

    return jax.lax.scan(body, y0, None, length=n)


@partial(jax.jit, static_argnames=("method", "n", "record"))
def _plant_rollout(x0, command, wind, vehicle, autopilot, h, *, method="rk4", n, record=False):
    """Integrate the full plant (body + autopilot + rotors) under a held command."""
    step = getattr(integrators, method)

    def f(y):
        return plant_derivative(y, command, wind, vehicle, autopilot)

    def body(y, _):
        y = step(f, y, h)
        return y, (y if record else None)

    return jax.lax.scan(body, x0, None, length=n)


# --- 1. eq. (2) term by term ----------------------------------------------------------------


def test_rigid_body_matches_numpy_eq2(x64):
    rng = np.random.default_rng(20240601)
    n = 200
    pos = rng.uniform(-5, 5, (n, 3))
    vel = rng.uniform(-3, 3, (n, 3))
    euler = np.column_stack(
        [rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n), rng.uniform(-math.pi, math.pi, n)]
    )
    rate = rng.uniform(-4, 4, (n, 3))
    thrust = rng.uniform(0, 16, n)
    torque = rng.uniform(-0.5, 0.5, (n, 3))
    wind = rng.uniform(-4, 4, (n, 3))
    mass = rng.uniform(0.2, 2.0, n)
    inertia = rng.uniform(1e-3, 6e-3, (n, 3))
    drag = rng.uniform(0.0, 0.6, (n, 3))
    g = np.full(n, GRAVITY)

    base = bebop2(F64)
    veh = base._replace(
        mass=jnp.asarray(mass),
        inertia=jnp.asarray(inertia),
        drag=jnp.asarray(drag),
        gravity=jnp.asarray(g),
    )
    veh_axes = jax.tree.map(lambda _: None, base)._replace(mass=0, inertia=0, drag=0, gravity=0)
    state = RigidBodyState(*(jnp.asarray(a) for a in (pos, vel, euler, rate)))
    deriv = jax.jit(jax.vmap(rigid_body_derivative, in_axes=(0, 0, 0, 0, veh_axes)))
    got = deriv(state, jnp.asarray(thrust), jnp.asarray(torque), jnp.asarray(wind), veh)
    assert all(leaf.dtype == F64 for leaf in got)

    for i in range(n):
        want = eq2_numpy(
            pos[i],
            vel[i],
            euler[i],
            rate[i],
            thrust[i],
            torque[i],
            wind[i],
            mass[i],
            inertia[i],
            drag[i],
            g[i],
        )
        for name, w, gt in zip(RigidBodyState._fields, want, got, strict=True):
            scale = np.max(np.abs(w)) + 1.0
            np.testing.assert_allclose(
                np.asarray(gt[i]), w, rtol=1e-12, atol=1e-14 * scale, err_msg=f"{name}, sample {i}"
            )
        # The same body from first principles (independent of the paper's transcription).
        acc, euler_dot, rate_dot = first_principles_numpy(
            vel[i],
            euler[i],
            rate[i],
            thrust[i],
            torque[i],
            wind[i],
            mass[i],
            inertia[i],
            drag[i],
            g[i],
        )
        for name, w, gt in (
            ("vel", acc, got.vel),
            ("euler", euler_dot, got.euler),
            ("rate", rate_dot, got.rate),
        ):
            scale = np.max(np.abs(w)) + 1.0
            np.testing.assert_allclose(
                np.asarray(gt[i]),
                w,
                rtol=1e-11,
                atol=1e-13 * scale,
                err_msg=f"first principles {name}, sample {i}",
            )


# --- 2. hover equilibrium -------------------------------------------------------------------


def test_hover_is_an_equilibrium(x64):
    veh = bebop2(F64)
    rng = np.random.default_rng(1)
    for pos in ([0.0, 0.0, 1.0], rng.uniform(-10, 10, 3)):
        state = hover_state(jnp.asarray(pos))
        d = rigid_body_derivative(state, veh.mass * veh.gravity, jnp.zeros(3), jnp.zeros(3), veh)
        for leaf in d:
            np.testing.assert_allclose(np.asarray(leaf), 0.0, atol=1e-12)

        x = _hover_plant(veh, pos)
        dx = plant_derivative(x, jnp.zeros(3), jnp.zeros(3), veh, bebop2_autopilot(F64))
        for leaf in jax.tree.leaves(dx):
            np.testing.assert_allclose(np.asarray(leaf), 0.0, atol=1e-12)

    # Drifting with a steady wind at the wind's speed is an equilibrium too (drag acts on the
    # air-relative velocity only).
    w = jnp.asarray([1.5, -0.7, 0.2])
    state = RigidBodyState(jnp.zeros(3), w, jnp.zeros(3), jnp.zeros(3))
    d = rigid_body_derivative(state, veh.mass * veh.gravity, jnp.zeros(3), w, veh)
    np.testing.assert_allclose(np.asarray(d.pos), np.asarray(w), rtol=0, atol=0)
    for leaf in d[1:]:
        np.testing.assert_allclose(np.asarray(leaf), 0.0, atol=1e-12)


# --- 3. free fall ---------------------------------------------------------------------------


def test_free_fall_without_drag(x64):
    veh = _vehicle64(drag=[0.0, 0.0, 0.0])
    z0, vx0, h, n = 10.0, 0.3, 1e-3, 1000
    y0 = RigidBodyState(
        jnp.asarray([0.0, 0.0, z0]), jnp.asarray([vx0, 0.0, 0.0]), jnp.zeros(3), jnp.zeros(3)
    )
    y, _ = _body_rollout(y0, 0.0, jnp.zeros(3), jnp.zeros(3), veh, h, n=n)
    t = n * h
    np.testing.assert_allclose(float(y.pos[2]), z0 - GRAVITY * t**2 / 2, atol=1e-9)
    np.testing.assert_allclose(float(y.vel[2]), -GRAVITY * t, atol=1e-9)
    np.testing.assert_allclose(float(y.pos[0]), vx0 * t, atol=1e-9)  # ballistic, no drag
    np.testing.assert_allclose(np.asarray(y.euler), 0.0, atol=0)


def test_free_fall_with_drag(x64):
    veh = bebop2(F64)
    cx, _, cz = (float(c) for c in veh.drag)
    z0, vx0, wx, h, n = 10.0, 1.0, -0.5, 1e-3, 1000
    y0 = RigidBodyState(
        jnp.asarray([0.0, 0.0, z0]), jnp.asarray([vx0, 0.0, 0.0]), jnp.zeros(3), jnp.zeros(3)
    )
    wind = jnp.asarray([wx, 0.0, 0.0])
    y, ys = _body_rollout(y0, 0.0, jnp.zeros(3), wind, veh, h, n=n, record=True)
    t = h * np.arange(1, n + 1)
    g = GRAVITY
    vz = -(g / cz) * (1.0 - np.exp(-cz * t))
    z = z0 - (g / cz) * (t - (1.0 - np.exp(-cz * t)) / cz)
    vx = wx + (vx0 - wx) * np.exp(-cx * t)  # relaxes to the wind
    np.testing.assert_allclose(np.asarray(ys.vel[:, 2]), vz, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(ys.pos[:, 2]), z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(ys.vel[:, 0]), vx, rtol=0, atol=1e-9)


# --- 4. terminal speed at a fixed tilt --------------------------------------------------------

TH = math.radians(12.0)


@pytest.mark.parametrize(
    ("euler", "wind", "expect"),
    [
        ((0.0, TH, 0.0), (0.0, 0.0, 0.0), lambda c: (GRAVITY * math.tan(TH) / c[0], 0.0)),
        ((TH, 0.0, 0.0), (0.0, 0.0, 0.0), lambda c: (0.0, -GRAVITY * math.tan(TH) / c[1])),
        ((0.0, TH, math.pi / 2), (0.0, 0.0, 0.0), lambda c: (0.0, GRAVITY * math.tan(TH) / c[1])),
        ((0.0, TH, 0.0), (-2.0, 0.5, 0.0), lambda c: (-2.0 + GRAVITY * math.tan(TH) / c[0], 0.5)),
    ],
    ids=["pitch", "roll", "pitch-yaw90", "pitch-headwind"],
)
def test_terminal_speed_at_fixed_tilt(x64, euler, wind, expect):
    """Zero torque and zero rate keep the attitude; T = m g / (cos phi cos theta) cancels
    gravity, and the horizontal thrust balances drag at v = w + g tan(tilt) / c."""
    veh = bebop2(F64)
    c = [float(x) for x in veh.drag]
    euler = jnp.asarray(euler)
    thrust = veh.mass * veh.gravity / (jnp.cos(euler[0]) * jnp.cos(euler[1]))
    y0 = RigidBodyState(jnp.zeros(3), jnp.zeros(3), euler, jnp.zeros(3))
    y, _ = _body_rollout(y0, thrust, jnp.zeros(3), jnp.asarray(wind), veh, 0.01, n=6000)
    vx, vy = expect(c)
    # after 60 s the slowest transient is exp(-0.25 * 60) ~ 3e-7 of the speed change
    np.testing.assert_allclose(float(y.vel[0]), vx, rtol=1e-4, atol=1e-4 * abs(vx) + 1e-9)
    np.testing.assert_allclose(float(y.vel[1]), vy, rtol=1e-4, atol=1e-4 * abs(vy) + 1e-9)
    np.testing.assert_allclose(float(y.vel[2]), 0.0, atol=1e-10)
    np.testing.assert_array_equal(np.asarray(y.euler), np.asarray(euler))
    np.testing.assert_array_equal(np.asarray(y.rate), 0.0)


# --- 5. mixer -------------------------------------------------------------------------------


def test_mixer_roundtrip_and_geometry(x64):
    veh = bebop2(F64)
    rng = np.random.default_rng(5)
    for _ in range(50):
        thrust = rng.uniform(0, 16)
        torque = rng.uniform(-0.2, 0.2, 3)
        t2, tau2 = unmix(mix(thrust, jnp.asarray(torque), veh), veh)
        np.testing.assert_allclose(float(t2), thrust, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(np.asarray(tau2), torque, rtol=1e-12, atol=1e-15)
        f = rng.uniform(0, 4, 4)
        np.testing.assert_allclose(
            np.asarray(mix(*unmix(jnp.asarray(f), veh), veh)), f, rtol=1e-12, atol=1e-14
        )
        # Torques of the rotor forces f_i z_B at r_i = (+-a_x, +-a_y, 0): sum r_i x f_i z_B.
        ax, ay = float(veh.arm_x), float(veh.arm_y)
        arms = np.array([[ax, ay, 0], [ax, -ay, 0], [-ax, -ay, 0], [-ax, ay, 0]])
        tau_geo = sum(np.cross(arms[i], [0.0, 0.0, f[i]]) for i in range(4))
        _, tau = unmix(jnp.asarray(f), veh)
        np.testing.assert_allclose(np.asarray(tau)[:2], tau_geo[:2], rtol=1e-12, atol=1e-15)
        # Yaw: rotors 1, 3 react one way, 2, 4 the other.
        np.testing.assert_allclose(
            float(tau[2]),
            float(veh.yaw_moment) * (f[0] - f[1] + f[2] - f[3]),
            rtol=1e-12,
            atol=1e-16,
        )


def test_rotor_commands_symmetric_at_hover(x64):
    veh, ap = bebop2(F64), bebop2_autopilot(F64)
    x = _hover_plant(veh)
    rotor, d_int = commanded_rotor_thrusts(jnp.zeros(3), x.body, x.vz_int, ap, veh)
    np.testing.assert_allclose(np.asarray(rotor), float(veh.mass * veh.gravity) / 4, rtol=1e-15)
    assert float(d_int) == 0.0
    # A pitch command (nose towards +x needs theta > 0, tau_theta > 0) loads the rear rotors
    # (3, 4 at -a_x); a roll command u_y > 0 asks phi < 0: rotors 2, 3 (at -a_y) work harder.
    rotor, _ = commanded_rotor_thrusts(jnp.asarray([0.5, 0.0, 0.0]), x.body, x.vz_int, ap, veh)
    r = np.asarray(rotor)
    assert r[2] == r[3] > r[0] == r[1]
    rotor, _ = commanded_rotor_thrusts(jnp.asarray([0.0, 0.5, 0.0]), x.body, x.vz_int, ap, veh)
    r = np.asarray(rotor)
    assert r[1] == r[2] > r[0] == r[3]


@pytest.mark.parametrize(
    ("command", "axis"), [((0.5, 0, 0), 0), ((0, 0.5, 0), 1), ((0, 0, 0.5), 2)], ids=["x", "y", "z"]
)
def test_command_moves_vehicle_along_its_axis(x64, command, axis):
    """Driver convention: u_x > 0 moves +x, u_y > 0 moves +y, u_z > 0 climbs."""
    veh, ap = bebop2(F64), bebop2_autopilot(F64)
    x, _ = _plant_rollout(
        _hover_plant(veh), jnp.asarray(command, F64), jnp.zeros(3), veh, ap, 1e-3, n=1000
    )
    v = np.asarray(x.body.vel)
    assert v[axis] > 0.1
    others = np.delete(v, axis)
    assert np.all(np.abs(others) < 0.05 * v[axis]), v


# --- 6. integrator convergence order ------------------------------------------------------------

CONV_COMMAND = (0.3, -0.2, 0.4)


def _flatten_state(x):
    return np.concatenate([np.ravel(np.asarray(leaf)) for leaf in jax.tree.leaves(x)])


@pytest.mark.parametrize(
    ("method", "order", "h0"), [("rk4", 4, 0.004), ("midpoint", 2, 0.002), ("euler", 1, 0.001)]
)
def test_integrator_convergence_order(x64, method, order, h0):
    veh, ap = bebop2(F64), bebop2_autopilot(F64)
    x0 = _hover_plant(veh)
    cmd = jnp.asarray(CONV_COMMAND, F64)
    t_end = 1.0
    n_ref = 20000
    ref, _ = _plant_rollout(x0, cmd, jnp.zeros(3), veh, ap, t_end / n_ref, n=n_ref)
    ref = _flatten_state(ref)
    errs = []
    for k in range(3):
        h = h0 / 2**k
        n = round(t_end / h)
        x, _ = _plant_rollout(x0, cmd, jnp.zeros(3), veh, ap, t_end / n, method=method, n=n)
        errs.append(np.max(np.abs(_flatten_state(x) - ref)))
    orders = np.log2(np.asarray(errs[:-1]) / np.asarray(errs[1:]))
    print(f"{method}: h0={h0} errors {errs} observed orders {orders}")
    assert np.all(np.abs(orders - order) < 0.4), (errs, orders)


@pytest.mark.parametrize("method", ["rk4", "midpoint", "euler"])
def test_integrator_scratch_is_carried_and_changes_nothing(x64, method):
    # The flight loop passes a scratch buffer through the stages (fpid_jax.plant stores the
    # sines and cosines there): the step is the same, and the scratch comes back as the
    # derivative left it, after one call per stage.
    step = getattr(integrators, method)
    veh, ap = bebop2(F64), bebop2_autopilot(F64)
    x0 = _hover_plant(veh)
    cmd = jnp.asarray(CONV_COMMAND, F64)

    def f(y):
        return plant_derivative(y, cmd, jnp.zeros(3), veh, ap)

    def f_scratch(y, scratch):
        return f(y), scratch + 1.0

    plain = step(f, x0, 0.01)
    carried, scratch = step(f_scratch, x0, 0.01, jnp.zeros(2, F64))
    np.testing.assert_array_equal(_flatten_state(carried), _flatten_state(plain))
    np.testing.assert_array_equal(scratch, {"rk4": 4, "midpoint": 2, "euler": 1}[method])


# --- 7. attitude loop -----------------------------------------------------------------------


def _pitch_step(u_x=0.2, t_end=2.0, h=1e-3):
    veh, ap = bebop2(F64), bebop2_autopilot(F64)
    n = round(t_end / h)
    _, xs = _plant_rollout(
        _hover_plant(veh),
        jnp.asarray([u_x, 0.0, 0.0], F64),
        jnp.zeros(3),
        veh,
        ap,
        h,
        n=n,
        record=True,
    )
    t = h * np.arange(1, n + 1)
    theta_ref = float(setpoints(jnp.asarray([u_x, 0.0, 0.0]), ap)[1])
    return t, np.asarray(xs.body.euler[:, 1]), theta_ref, np.asarray(xs.body.euler), veh


def test_attitude_step_matches_documented_second_order(x64):
    t, theta, theta_ref, euler, _ = _pitch_step()
    np.testing.assert_allclose(theta_ref, 0.2 * math.radians(15.0), rtol=1e-15)
    target = second_order_step(t, ATT_OMEGA, ATT_ZETA)
    y = theta / theta_ref
    dev = np.max(np.abs(y - target))
    rise_sim = crossing_time(t, y, 0.9) - crossing_time(t, y, 0.1)
    rise_2nd = crossing_time(t, target, 0.9) - crossing_time(t, target, 0.1)
    print(
        f"attitude step: max |theta/theta* - 2nd order| = {dev:.4f}, rise 10-90% "
        f"sim {rise_sim:.4f} s vs 2nd order {rise_2nd:.4f} s "
        f"({rise_sim / rise_2nd - 1:+.2%}), final {y[-1]:.5f}"
    )
    assert dev < 0.05
    assert abs(rise_sim / rise_2nd - 1.0) < 0.10
    assert abs(y[-1] - 1.0) < 1e-3
    # No cross-coupling into roll or yaw.
    np.testing.assert_allclose(euler[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(euler[:, 2], 0.0, atol=1e-12)


def test_attitude_step_matches_loop_with_motor_lag(x64):
    """The pitch loop is exactly linear (theta' = q at phi = r = 0, PD torque, linear rotor
    lag, no clipping at this amplitude): with the motor lag tau_m on the torque,
    theta/theta* = w^2 / (tau_m s^3 + s^2 + 2 z w s + w^2). The simulation matches the
    matrix-exponential solution to the integration error (~1e-9)."""
    t, theta, theta_ref, _, veh = _pitch_step()
    w, z, tm = ATT_OMEGA, ATT_ZETA, float(veh.motor_tau)
    # states: theta, q, alpha = tau_actual / I_y ; alpha' = (w^2 (1 - theta) - 2 z w q - alpha)/tm
    a_mat = np.array([[0, 1, 0], [0, 0, 1], [-(w**2) / tm, -2 * z * w / tm, -1 / tm]])
    b_vec = np.array([0, 0, w**2 / tm])
    sel = slice(None, None, 20)
    exact = linear_step(a_mat, b_vec, np.array([1.0, 0, 0]), t[sel])
    dev = np.max(np.abs(theta[sel] / theta_ref - exact))
    print(f"attitude step vs 3rd-order loop with motor lag: max dev {dev:.2e}")
    assert dev < 1e-8


# --- 8. vertical-speed loop -------------------------------------------------------------------


def test_vertical_speed_step(x64):
    veh, ap = bebop2(F64), bebop2_autopilot(F64)
    u_z, h, t_end = 0.5, 1e-3, 3.0
    n = round(t_end / h)
    _, xs = _plant_rollout(
        _hover_plant(veh),
        jnp.asarray([0.0, 0.0, u_z], F64),
        jnp.zeros(3),
        veh,
        ap,
        h,
        n=n,
        record=True,
    )
    t = h * np.arange(1, n + 1)
    vz_ref = float(setpoints(jnp.asarray([0.0, 0.0, u_z]), ap)[2])
    y = np.asarray(xs.body.vel[:, 2]) / vz_ref
    t63 = crossing_time(t, y, 1.0 - math.exp(-1.0))
    print(
        f"vz step: 63% at {t63:.4f} s (documented tau_vz {VZ_TAU_S} s, "
        f"{t63 / VZ_TAU_S - 1:+.2%}); y(1 s) {y[999]:.4f}, y(3 s) {y[-1]:.4f}"
    )
    assert abs(t63 / VZ_TAU_S - 1.0) < 0.15
    # Exactly linear at level attitude: v' = a - c_z v, a lags the commanded
    # (v* - v)/tau + i with the motor time constant, i' = k_i (v* - v).
    tau, cz, ki, tm = VZ_TAU_S, float(veh.drag[2]), float(ap.vz_ki), float(veh.motor_tau)
    # states: v, a (= T/m - g), i ; step input v* = 1
    a_mat = np.array([[-cz, 1, 0], [-1 / (tau * tm), -1 / tm, 1 / tm], [-ki, 0, 0]])
    b_vec = np.array([0.0, 1 / (tau * tm), ki])
    sel = slice(None, None, 50)
    exact = linear_step(a_mat, b_vec, np.array([1.0, 0, 0]), t[sel])
    dev = np.max(np.abs(y[sel] - exact))
    print(f"vz step vs exact linear loop: max dev {dev:.2e}")
    assert dev < 1e-8
    np.testing.assert_allclose(np.asarray(xs.body.euler), 0.0, atol=0)
