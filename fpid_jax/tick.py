"""One controller tick of one flight, the loop of the paper's Fig. 2, top to bottom.

Per 10 ms tick k: the motion capture's latest sample of the true position (interpolated
between tick states, plus seeded noise) updates the position and velocity the controller
knows; the position controller maps the errors to a command (eqs. 3-9); the driver clips it to
[-1, 1], or the authors' bridge (``fpid_jax.bridge``, when the scenario has one) turns it into
the command; the metrics (eqs. 10-11) accumulate on the true position and the sent command; the
plant (autopilot, rotors, eq. 2) is integrated over the tick under the held command. A flight
that has crashed or diverged stops moving and keeps its status.

Everything here is written for one flight. The same code flies many at once when every leaf
carries the flights on its trailing axes (``fpid_jax.rollout``), and one at a time under
``jax.vmap`` (``fpid_jax.oracle``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .bridge import bridge_step
from .control import controller_step
from .fan import jet_factor
from .layout import per_flight
from .metrics import STATUS_CRASHED, STATUS_DIVERGED, STATUS_OK, MetricsAcc, accumulate
from .plant import FlightState, advance
from .sensing import History, SensorState, history_push, sample_position, sensor_update

__all__ = ["LoopState", "TickInput", "Trajectory", "flight_status", "tick"]


class LoopState(NamedTuple):
    """Everything a flight carries from one tick to the next.

    Attributes:
      plant: the true plant state.
      history: the true states of the last ticks (for the motion-capture samples).
      sensor: the position and velocity the controller knows.
      integral: (3,) the controller's integral state.
      acc: the running sums of the metrics.
      bridge: (3,) the bridge's integral state, or None without a bridge.
    """

    plant: FlightState
    history: History
    sensor: SensorState
    integral: jnp.ndarray
    acc: MetricsAcc
    bridge: jnp.ndarray | None = None


class TickInput(NamedTuple):
    """What a tick reads of the world besides noise and wind (the same for every flight).

    Attributes:
      k: () int32, the tick's index.
      ref_p: (3,) m, desired position at the tick.
      ref_v: (3,) m/s, desired velocity at the tick.
      back, frac, new, gap: the motion-capture schedule of the tick
        (``fpid_jax.sensing.SampleSchedule``).
      span: s, the moving average's window at the tick (``fpid_jax.sensing.window_spans``),
        or None with the low-pass velocity estimate.
    """

    k: jnp.ndarray
    ref_p: jnp.ndarray
    ref_v: jnp.ndarray
    back: jnp.ndarray
    frac: jnp.ndarray
    new: jnp.ndarray
    gap: jnp.ndarray
    span: jnp.ndarray | None = None


class Trajectory(NamedTuple):
    """Time series of one flight at the controller ticks (leading axis n).

    Attributes:
      t: (n,) s.
      pos: (n, 3) m, true position.
      ref: (n, 3) m, desired position.
      measured: (n, 3) m, position the controller saw.
      euler: (n, 3) rad, (roll, pitch, yaw).
      command: (n, 3) sent command (pitch, roll, vertical speed fractions) in [-1, 1].
      wind: (n, 3) m/s, wind at the vehicle.
    """

    t: jnp.ndarray
    pos: jnp.ndarray
    ref: jnp.ndarray
    measured: jnp.ndarray
    euler: jnp.ndarray
    command: jnp.ndarray
    wind: jnp.ndarray


def tick(
    sc,
    gains,
    state: LoopState,
    inp: TickInput,
    noise,
    wind,
    static_read: bool,
    scratch=None,
    record: bool = False,
    jet=None,
):
    """One tick of a flight.

    Args:
      sc: the scenario (its vehicle, autopilot and sensing leaves those of this flight).
      gains: the controller's parameters (``fpid_jax.control``).
      state: the flight at the start of the tick.
      inp: the tick's reference and sampling schedule.
      noise: (3,) standard normals of this tick's motion-capture sample.
      wind: (3,) m/s, the wind during the tick (with ``jet``, the fan's exit air).
      static_read: every sample lies in the newest tick interval (no latency).
      scratch: None, or the stages' trig buffer (``fpid_jax.plant.advance``).
      record: also return the tick's row of the :class:`Trajectory`.
      jet: None, or the fan's ``fpid_jax.fan.FanJet`` of this flight: the wind and the
        buffeting are then scaled by the jet's profile where the vehicle is at the start of
        the tick.

    Returns:
      ``(state, scratch, row)``: the flight at the end of the tick, the buffer (None
      without one) and the row (None unless ``record``).
    """
    x = state.plant
    # Sense: the motion capture's latest sample and the velocity estimate.
    history = history_push(state.history, x.body.pos, x.body.vel)
    p_sample = sample_position(history, inp.back, inp.frac, sc.dt, static_read)
    # A fan's jet where the vehicle is: its profile scales the air and the buffeting.
    g = None if jet is None else jet_factor(jet, x.body.pos)
    sensor = sensor_update(
        sc.sensing,
        state.sensor,
        p_sample,
        noise,
        inp.new,
        inp.gap,
        inp.span,
        None if jet is None else jet.jitter * g,
    )
    # Control: the position controller on the errors the controller sees.
    vel = per_flight(sc.sensing.vel_gain, sensor.vel) * sensor.vel
    integral, u_raw = controller_step(
        gains, state.integral, inp.ref_p - sensor.pos, inp.ref_v - vel, sc.dt
    )
    if sc.bridge is None:  # the driver's [-1, 1]
        bridge = None
        cmd = jnp.clip(u_raw, -1.0, 1.0)
        mag = jnp.abs(u_raw)
        saturated = (mag[0] > 1.0) | (mag[1] > 1.0) | (mag[2] > 1.0)
    else:
        bridge, cmd, saturated = bridge_step(
            sc.bridge, state.bridge, u_raw, sensor.raw, sc.dt, sc.soft_bound
        )
    # Metrics on the true position and the sent command (or the controller's output).
    acc = accumulate(
        state.acc,
        inp.ref_p - x.body.pos,
        cmd if sc.tv_signal == "command" else u_raw,
        saturated,
        inp.k == 0,
        flight_status(x, inp.ref_p, sc),
    )
    # The air where the vehicle is, held over the tick like the command.
    if jet is not None:
        wind = wind * per_flight(g, wind)
    # Integrate the plant over the tick; a flight that has ended stays where it ended.
    if scratch is None:
        y = advance(sc, x, cmd, wind)
    else:
        y, scratch = advance(sc, x, cmd, wind, scratch)
    ok = acc.status == STATUS_OK
    y = jax.tree.map(lambda new_, old: jnp.where(per_flight(ok, new_), new_, old), y, x)
    row = None
    if record:
        t = inp.k.astype(x.body.pos.dtype) * sc.dt
        row = Trajectory(
            jnp.broadcast_to(t, x.vz_int.shape),
            x.body.pos,
            jnp.broadcast_to(inp.ref_p, x.body.pos.shape),
            sensor.pos,
            x.body.euler,
            cmd,
            wind,
        )
    return LoopState(y, history, sensor, integral, acc, bridge), scratch, row


def _components(tree, rank: int):
    """Every component of a flight's pytree as an array of the flight axes: leaves of rank
    ``rank`` (scalars per flight) as they are, others row by row."""
    for leaf in jax.tree.leaves(tree):
        if leaf.ndim == rank:
            yield leaf
        else:
            yield from (leaf[i] for i in range(leaf.shape[0]))


def flight_status(x: FlightState, ref_p, sc):
    """``STATUS_DIVERGED`` if a state is not finite or farther than the geofence from the
    reference, ``STATUS_CRASHED`` if below the floor or tilted past the limit, else
    ``STATUS_OK`` (int32)."""
    # One sum of every component (unrolled: small reductions are slow on XLA's CPU): it is
    # not finite exactly when a component is not, or when the state overflows.
    finite = jnp.isfinite(sum(_components(x, x.vz_int.ndim)))
    tilt = jnp.maximum(jnp.abs(x.body.euler[0]), jnp.abs(x.body.euler[1]))
    crashed = (x.body.pos[2] < sc.floor_z) | (tilt > sc.tilt_limit)
    err = ref_p - x.body.pos
    away = err[0] * err[0] + err[1] * err[1] + err[2] * err[2] > sc.geofence_m**2
    diverged = ~finite | away
    return jnp.where(
        diverged, STATUS_DIVERGED, jnp.where(crashed, STATUS_CRASHED, STATUS_OK)
    ).astype(jnp.int32)
