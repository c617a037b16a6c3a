"""From the user's batch shapes to each device's flights, and back.

``simulate`` takes a scenario and a controller whose leaves carry any leading batch shapes
(broadcast together) and S seeds. Here those parameter sets are flattened, padded to a
multiple of the devices, sharded over them (``jax.shard_map``, no communication: each device
flies its own block) and flown in blocks of at most ``Scenario.block_flights`` per device
(``jax.lax.map``) by ``fpid_jax.rollout``; the metrics come back with the user's batch shape
plus the seed axis.

Two layouts of the flights:

- by seed, when every device gets at least two parameter sets: each device flies its sets
  times all seeds, and the noise (and the wind, if it is not batched) is drawn once per seed
  and shared by the sets (common random numbers, ``fpid_jax.rollout``);
- by flight otherwise: the (parameter set, seed) rows are padded and split over the devices,
  and each flight draws its own.

A flight's result does not depend on its block or device. XLA may still optimise the
program of N > 1 devices a little differently from the one-device program, so float32 results
agree across device counts to about 1e-6 relative, not bit for bit.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh
from jax.sharding import PartitionSpec as P

from .autopilot import bebop2_autopilot
from .bridge import safebebop
from .control import axis_ndims, check_axis_gains
from .fan import FanJet
from .rollout import fly_batch
from .scenario import BLOCK_FLIGHTS
from .sensing import default_sensing
from .vehicle import bebop2
from .wind import no_wind

__all__ = ["MAX_BLOCK_FLIGHTS", "flights"]

#: The default of ``Scenario.block_flights``.
MAX_BLOCK_FLIGHTS = BLOCK_FLIGHTS


def _base_ndims(sc):
    """Leaf ranks of an unbatched scenario's vehicle, autopilot, wind, sensing and bridge."""
    bridge = None if sc.bridge is None else jax.tree.map(jnp.ndim, safebebop())
    return (
        jax.tree.map(jnp.ndim, bebop2()),
        jax.tree.map(jnp.ndim, bebop2_autopilot()),
        jax.tree.map(jnp.ndim, _wind_template(sc.wind)),
        jax.tree.map(jnp.ndim, default_sensing()),
        bridge,
    )


def _wind_template(wind):
    """An unbatched wind of the same structure as ``wind`` (with a jet where it has one)."""
    calm = no_wind()
    if wind.jet is None:
        return calm
    return calm._replace(jet=FanJet(calm.mean, calm.mean, calm.gust_peak, calm.gust_peak))


def _physical(sc):
    return (sc.vehicle, sc.autopilot, sc.wind, sc.sensing, sc.bridge)


def _batch_shape(tree, base_ndims):
    shapes = [
        jnp.shape(x)[: jnp.ndim(x) - nd]
        for x, nd in zip(jax.tree.leaves(tree), jax.tree.leaves(base_ndims), strict=True)
    ]
    return jnp.broadcast_shapes(*shapes) if shapes else ()


def _flatten(tree, base_ndims, batch_shape, dtype):
    size = math.prod(batch_shape)

    def f(x, nd):
        x = jnp.asarray(x)
        if not jnp.issubdtype(x.dtype, jnp.integer):
            x = x.astype(dtype)
        base = x.shape[x.ndim - nd :]
        return jnp.broadcast_to(x, batch_shape + base).reshape((size,) + base)

    return jax.tree.map(f, tree, base_ndims)


def _pad(tree, count):
    """Every leaf with its last row repeated ``count`` more times."""
    if not count:
        return tree
    return jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], count, axis=0)]), tree)


def _checked_seeds(sc, seeds):
    """The seeds as a non-empty (S,) integer array; one line otherwise (and for a reference
    of no ticks)."""
    seeds = jnp.asarray(seeds)
    if seeds.ndim != 1:
        raise ValueError(f"seeds has shape {seeds.shape}; it must be one-dimensional")
    if not jnp.issubdtype(seeds.dtype, jnp.integer):
        raise ValueError(f"seeds has dtype {seeds.dtype}; it must be integers")
    if seeds.shape[0] == 0:
        raise ValueError("seeds is empty; give at least one seed")
    if sc.n_steps < 1:
        raise ValueError(
            f"the scenario's reference has {sc.n_steps} ticks; a flight needs at least one"
        )
    return seeds


def _fly_rows(
    sc,
    per_row,
    col,
    shared,
    reference,
    by_seed: bool,
    n_seeds: int,
    wind_per_seed: bool,
    record: bool,
):
    """One block of a device's rows through the rollout: flights on every leaf's last axis
    for it, and back to batch-first ((rows, ...), (rows, time, ...)) after it."""
    table, seed_wind = shared
    if by_seed:  # this device's parameter sets, to every seed (seed-major flights)
        configs = jax.tree.leaves(per_row)[0].shape[0]
        per_row = jax.tree.map(
            lambda x: jnp.broadcast_to(x, (n_seeds,) + x.shape).reshape((-1,) + x.shape[1:]),
            per_row,
        )
    last = lambda x: jnp.moveaxis(x, 0, -1)  # noqa: E731
    (vehicle, autopilot, wind, sensing, bridge), gains = jax.tree.map(last, per_row)
    if wind_per_seed:
        wind = jax.tree.map(
            lambda x: jnp.broadcast_to(x[..., None], x.shape + (n_seeds,)), seed_wind
        )
    sc_b = sc.replace(
        reference=reference,
        vehicle=vehicle,
        autopilot=autopilot,
        wind=wind,
        sensing=sensing,
        bridge=bridge,
    )
    if by_seed:
        out = fly_batch(sc_b, gains, table, record, configs, wind_per_seed)
        # (..., S * configs) seed-major -> (configs, S, ...)
        return jax.tree.map(
            lambda a: jnp.moveaxis(a.reshape(a.shape[:-1] + (n_seeds, configs)), (-1, -2), (0, 1)),
            out,
        )
    out = fly_batch(sc_b, gains, col, record)
    return jax.tree.map(lambda a: jnp.moveaxis(a, -1, 0), out)


def flights(sc, gains, seeds, record: bool):
    """Metrics (and trajectories with ``record``) of every (parameter set, seed) pair, shaped
    ``batch_shape + (S,) + ...`` (see ``fpid_jax.simulate``)."""
    dtype = sc.reference.p.dtype
    seeds = _checked_seeds(sc, seeds)
    phys_nd = _base_ndims(sc)
    if axis_ndims(gains):
        gains = check_axis_gains(gains)
    gains_nd = jax.tree.map(lambda _: axis_ndims(gains), gains)
    batch = jnp.broadcast_shapes(
        _batch_shape(_physical(sc), phys_nd), _batch_shape(gains, gains_nd)
    )
    size, n_seeds = math.prod(batch), seeds.shape[0]
    total = size * n_seeds
    # This process's devices: under jax.distributed each process flies its own flights.
    devices = jax.local_devices()
    n_dev = len(devices) if total >= len(devices) else 1
    by_seed = size >= 2 * n_dev
    wind_per_seed = by_seed and _batch_shape(sc.wind, phys_nd[2]) == ()
    phys = _flatten(_physical(sc), phys_nd, batch, dtype)
    gains = _flatten(gains, gains_nd, batch, dtype)

    if by_seed:
        per_row, col = _pad((phys, gains), (-size) % n_dev), None
    else:  # parameter set i and seed j in row i * n_seeds + j
        rep = lambda x: jnp.repeat(x, n_seeds, axis=0)  # noqa: E731
        per_row, col = _pad(
            (jax.tree.map(rep, (phys, gains)), jnp.tile(seeds, size)), (-total) % n_dev
        )
    seed_wind = None
    if wind_per_seed:  # one wind per seed: the unbatched leaves, to every device
        (vehicle, autopilot, _, sensing, bridge), gains = per_row
        per_row = ((vehicle, autopilot, None, sensing, bridge), gains)
        seed_wind = jax.tree.map(lambda x: jnp.asarray(x, dtype), sc.wind)
    shared = (seeds if by_seed else None, seed_wind)

    def fly_rows(per_row, col, shared, reference):
        return _fly_rows(
            sc, per_row, col, shared, reference, by_seed, n_seeds, wind_per_seed, record
        )

    def run(per_row, col, shared, reference):
        # This device's rows, in blocks of at most sc.block_flights flights.
        rows = jax.tree.leaves(per_row)[0].shape[0]
        most = sc.block_flights
        per_block = max(1, most // n_seeds) if by_seed else most
        n_blocks = -(-rows // per_block)
        if n_blocks == 1:
            return fly_rows(per_row, col, shared, reference)
        per_block = -(-rows // n_blocks)  # blocks of equal size, the last row repeated
        blocks = jax.tree.map(
            lambda x: x.reshape((n_blocks, per_block) + x.shape[1:]),
            _pad((per_row, col), n_blocks * per_block - rows),
        )
        out = jax.lax.map(lambda b: fly_rows(*b, shared, reference), blocks)
        return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:])[:rows], out)

    mesh = Mesh(np.array(devices[:n_dev]), ("flights",))
    run = jax.shard_map(
        run,
        mesh=mesh,
        in_specs=(P("flights"), P("flights"), P(), P()),
        out_specs=P("flights"),
        check_vma=False,
    )
    out = run(per_row, col, shared, sc.reference)
    if by_seed:  # (parameter sets, seeds, ...)
        return jax.tree.map(lambda a: a[:size].reshape(batch + a.shape[1:]), out)
    return jax.tree.map(lambda a: a[:total].reshape(batch + (n_seeds,) + a.shape[1:]), out)
