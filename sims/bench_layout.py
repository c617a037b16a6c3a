"""Layout experiment for issue 3: eq. (2) with RK4, flights on the leading or trailing axis.

Until 2026-12-15 ``fpid_jax.simulate`` vmapped one flight, so every state leaf was ``(B, 3)``:
the batch the major axis, the three components the minor one. This experiment, the lead for
the batch-last simulator (``fpid bench sim`` now measures the whole flight both ways, its
"layout" entry), measures the same rigid-body RK4
(``fpid_jax.dynamics.rigid_body_derivative``, the Bebop 2, hover thrust, small random
attitudes, 1000 steps of 10 ms in one ``lax.scan``) two ways on one CPU device:

- ``vmap``: a scan of one vehicle, vmapped over the batch (leaves ``(B, 3)``);
- ``batch_last``: one scan of the unbatched function called on ``(3, B)`` leaves (the
  vehicle's drag reshaped to ``(3, 1)``), so the flights lie along the minor axis.

Both compute the same thing (the record holds the largest difference of the final positions).
Timings are medians of interleaved repeats; the ratio says what a batch-last rewrite of the
tick body could gain (an upper bound for the physics part only: sensing, controller and
metrics are not in it).

``python -m sims.bench_layout`` writes ``results/bench/layout.json``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from fpid_jax import dynamics as dy
from fpid_jax.integrators import INTEGRATORS
from fpid_jax.vehicle import bebop2

from .records import machine_info, write_json_atomic

__all__ = ["measure", "run"]

STEPS, DT = 1000, 0.01


def _programs(vehicle):
    rk4 = INTEGRATORS["rk4"]
    batch_last_vehicle = vehicle._replace(drag=jnp.asarray(vehicle.drag)[:, None])

    def scan(veh, y, thrust, torque, wind):
        def body(y, _):
            f = lambda s: dy.rigid_body_derivative(s, thrust, torque, wind, veh)  # noqa: E731
            return rk4(f, y, DT), None

        return jax.lax.scan(body, y, None, length=STEPS)[0]

    vmapped = jax.jit(jax.vmap(lambda y, t, q, w: scan(vehicle, y, t, q, w)))
    batch_last = jax.jit(lambda y, t, q, w: scan(batch_last_vehicle, y, t, q, w))
    return vmapped, batch_last


def measure(batch: int, repeats: int = 5) -> dict:
    """Median seconds of both layouts at ``batch`` flights (see the module docstring)."""
    vehicle = bebop2()
    vmapped, batch_last = _programs(vehicle)
    rng = np.random.default_rng(0)
    euler = jnp.asarray(rng.normal(0.0, 0.05, (batch, 3)), jnp.float32)
    zeros = jnp.zeros((batch, 3), jnp.float32)
    y = dy.RigidBodyState(zeros, zeros, euler, zeros)
    thrust = jnp.full((batch,), float(vehicle.mass * vehicle.gravity), jnp.float32)
    args_vmap = (y, thrust, zeros, zeros)
    args_last = (jax.tree.map(lambda a: a.T, y), thrust, zeros.T, zeros.T)
    out_vmap = jax.block_until_ready(vmapped(*args_vmap))
    out_last = jax.block_until_ready(batch_last(*args_last))
    diff = float(jnp.max(jnp.abs(out_vmap.pos - out_last.pos.T)))
    times = {"vmap": [], "batch_last": []}
    for _ in range(repeats):  # interleaved, so that a drift of the load is shared
        for name, fn, args in (("vmap", vmapped, args_vmap), ("batch_last", batch_last,
                                                              args_last)):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            times[name].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in times.items()}
    return {"batch": batch, "steps": STEPS, "median_s": med, "all_s": times,
            "vmap_over_batch_last": med["vmap"] / med["batch_last"],
            "max_abs_pos_difference_m": diff}


def run(out: Path = Path("results/bench/layout.json"), batches=(256, 2048, 8192)) -> dict:
    rows = [measure(b) for b in batches]
    for r in rows:
        print(f"batch {r['batch']}: vmap {r['median_s']['vmap'] * 1e3:.1f} ms, batch-last "
              f"{r['median_s']['batch_last'] * 1e3:.1f} ms, ratio "
              f"{r['vmap_over_batch_last']:.2f}")
    record = {"command": "python -m sims.bench_layout", "machine": machine_info(),
              "devices": [str(d) for d in jax.devices()], "rows": rows}
    write_json_atomic(out, record)
    return record


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m sims.bench_layout", description=__doc__)
    p.add_argument("--out", type=Path, default=Path("results/bench/layout.json"))
    args = p.parse_args(argv)
    run(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
