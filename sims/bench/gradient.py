"""Gradients through whole 80 s flights: memory and time with and without checkpointing.

Reverse mode through ``fpid_jax.simulate`` differentiates a scan of 8000 ticks. Without
checkpointing, the backward pass keeps every tick's residuals, so memory grows with flights x
ticks. With ``Scenario.checkpoint_chunks`` (the default), each 100-tick wind chunk is
checkpointed: only the carries at chunk boundaries are stored, and one chunk at a time is
recomputed during the backward pass.

Measured: ``optimise.gradient.scalarised_value_and_grad`` (the gradient driver's call) on the
paper's wind scenario, ``W`` random points x 4 seeds, both CPU devices. Each (W, variant)
runs in a fresh process (``python -m sims.bench.gradient --one W CHECKPOINT``) so that its
peak resident memory is its own. Recorded per run: compile plus first call, the best of two
further calls, peak RSS, and the sum of |gradient| (the two variants must agree).

``python -m sims.bench.gradient`` writes ``results/bench/gradient.json``.
"""

from __future__ import annotations

import sys

if __name__ == "__main__":  # two host devices and the codegen flags, before JAX starts
    from fpid_jax.parallel import use_all_cpu_cores

    use_all_cpu_cores(2)

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

__all__ = ["measure", "run"]

SEEDS = 4


def measure(n_weights: int, checkpoint: bool, seconds: float | None = None) -> dict:
    """One gradient evaluation of ``n_weights`` points x 4 seeds, in this process."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import optimise as op
    from optimise import gradient as gr

    from ..pareto import pareto_scenario

    sc = pareto_scenario(None, seconds).replace(checkpoint_chunks=checkpoint)
    space, seeds = op.SearchSpace(), jnp.arange(SEEDS)
    z = op.sample(space, jax.random.key(0), n_weights)
    weights = op.weights_on_simplex(n_weights)
    ideal, nadir = jnp.array([0.2, 5.0]), jnp.array([1.0, 300.0])

    def call():
        return jax.block_until_ready(gr.scalarised_value_and_grad(z, weights, ideal, nadir, sc,
                                                                  seeds, space))

    t0 = time.perf_counter()
    call()
    first = time.perf_counter() - t0
    runs = []
    for _ in range(2):
        t0 = time.perf_counter()
        out = call()
        runs.append(time.perf_counter() - t0)
    grads = np.asarray(out[1], np.float64)
    return {"n_weights": n_weights, "flights": n_weights * SEEDS, "checkpoint_chunks": checkpoint,
            "flight_s": float(sc.duration), "first_call_s": round(first, 2),
            "run_s": round(min(runs), 3), "runs_s": [round(r, 3) for r in runs],
            "peak_rss_gib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 3),
            "sum_abs_grad": float(np.abs(grads).sum()), "devices": len(jax.devices())}


def run(out: Path = Path("results/bench/gradient.json"), n_weights=(16, 64)) -> dict:
    from ..files import write_json_atomic
    from .records import machine_info

    rows = []
    for w in n_weights:
        for checkpoint in (False, True):
            proc = subprocess.run([sys.executable, "-m", "sims.bench.gradient", "--one", str(w),
                                   str(int(checkpoint))], capture_output=True, text=True,
                                  check=True)
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            rows.append(row)
            print(f"W={w} checkpoint={checkpoint}: {row['run_s']} s, "
                  f"{row['peak_rss_gib']} GiB", file=sys.stderr, flush=True)
    compare = []
    for w in n_weights:
        a, b = (next(r for r in rows if r["n_weights"] == w and r["checkpoint_chunks"] == c)
                for c in (False, True))
        compare.append({"n_weights": w, "flights": a["flights"],
                        "memory_ratio_plain_over_checkpointed": a["peak_rss_gib"]
                        / b["peak_rss_gib"],
                        "time_ratio_plain_over_checkpointed": a["run_s"] / b["run_s"],
                        "grad_sum_relative_difference": abs(a["sum_abs_grad"]
                                                            - b["sum_abs_grad"])
                        / max(a["sum_abs_grad"], 1e-30)})
    record = {"command": "python -m sims.bench.gradient", "machine": machine_info(),
              "rows": rows, "compare": compare}
    write_json_atomic(out, record)
    return record


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m sims.bench.gradient", description=__doc__)
    p.add_argument("--one", nargs=2, type=int, metavar=("W", "CHECKPOINT"), default=None,
                   help="measure one configuration in this process and print a JSON line")
    p.add_argument("--out", type=Path, default=Path("results/bench/gradient.json"))
    args = p.parse_args(argv)
    if args.one is not None:
        print(json.dumps(measure(args.one[0], bool(args.one[1]))))
        return 0
    record = run(args.out)
    for c in record["compare"]:
        print(f"W={c['n_weights']} ({c['flights']} flights): checkpointing uses "
              f"{c['memory_ratio_plain_over_checkpointed']:.2f}x less memory, "
              f"{c['time_ratio_plain_over_checkpointed']:.2f}x the speed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
