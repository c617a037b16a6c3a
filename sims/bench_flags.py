"""Side-by-side benchmark of XLA's CPU code-generation flags for the simulator.

Why: in the optimised LLVM IR of the flight loop (``--xla_dump_to``), XLA's newer CPU fusion
emitters outline a shared subexpression of the tick's largest fusions into a function call,
and LLVM leaves those loops scalar (no ``<N x float>``); with
``--xla_cpu_use_fusion_emitters=false`` they are vectorised. ``CANDIDATE_FLAGS`` (that, and
AVX-512 vectors) are measured against XLA's defaults (in jaxlib 0.10:
``--xla_cpu_use_fusion_emitters=true --xla_cpu_prefer_vector_width=256``), and each flag
alone. None is set by ``fpid``: on one device they gained 20-30%, on both cores the gain was
within the machine's noise (results/bench/flags.json). Every variant is measured in a fresh process
(``python -m sims.bench_sim --one BATCH --seconds S``: ahead-of-time compile, median of >= 3
calls) on both cores, the variants interleaved round by round so that a drift of the
machine's load is shared; the record holds every round, the median throughput of each
variant, and the ratio of medians to the defaults. The first-call results of the two
code generations agree to float32 rounding (the record holds the mean RMSE of each).

``python -m sims.bench_flags [--batch 4096] [--seconds 10] [--rounds 5]`` writes
``results/bench/flags.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .bench_sim import measure_in_subprocess
from .records import machine_info, write_json_atomic

__all__ = ["CANDIDATE_FLAGS", "VARIANTS", "run"]

CANDIDATE_FLAGS = ("--xla_cpu_use_fusion_emitters=false", "--xla_cpu_prefer_vector_width=512")
DEFAULTS = ("--xla_cpu_use_fusion_emitters=true", "--xla_cpu_prefer_vector_width=256")
VARIANTS = {
    "xla_defaults": DEFAULTS,
    "classic_emitters": (CANDIDATE_FLAGS[0], DEFAULTS[1]),
    "vector_512": (DEFAULTS[0], CANDIDATE_FLAGS[1]),
    "both (CANDIDATE_FLAGS)": CANDIDATE_FLAGS,
}


def _one(flags, batch: int, seconds: float, devices: int) -> dict:
    xla = " ".join((f"--xla_force_host_platform_device_count={devices}",) + tuple(flags))
    row = measure_in_subprocess(batch, seconds, xla_flags=xla)
    if "error" in row:
        raise RuntimeError(f"XLA_FLAGS={xla!r}: {row['error']}")
    return row


def run(out: Path, batch: int = 4096, seconds: float = 10.0, rounds: int = 5,
        devices: int = 2) -> dict:
    rows = {name: [] for name in VARIANTS}
    for r in range(rounds):
        for name, flags in VARIANTS.items():
            row = _one(flags, batch, seconds, devices)
            rows[name].append({"round": r, "sim_s_per_s": row["sim_s_per_s"],
                               "run_s": row["run_s"], "compile_s": row["compile_s"],
                               "rmse_mean_ok_m": row["rmse_mean_ok_m"]})
            print(f"round {r} {name:24s} {row['sim_s_per_s']:9.0f} sim-s/s", flush=True)
    med = {name: float(np.median([x["sim_s_per_s"] for x in v])) for name, v in rows.items()}
    base = med["xla_defaults"]
    record = {
        "benchmark": "flags", "command": "python -m sims.bench_flags",
        "arguments": {"batch": batch, "seconds": seconds, "rounds": rounds,
                      "devices": devices},
        "machine": machine_info(), "variants": {k: list(v) for k, v in VARIANTS.items()},
        "median_sim_s_per_s": med,
        "ratio_to_xla_defaults": {k: v / base for k, v in med.items()},
        "rounds": rows,
    }
    write_json_atomic(out, record)
    for k, v in med.items():
        print(f"{k:24s} median {v:9.0f} sim-s/s  ratio {v / base:.2f}")
    return record


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m sims.bench_flags", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("results/bench/flags.json"))
    args = p.parse_args(argv)
    for name in ("batch", "rounds", "devices"):
        if getattr(args, name) < 1:
            p.error(f"--{name}={getattr(args, name)} must be >= 1")
    if not (args.seconds > 0 and np.isfinite(args.seconds)):
        p.error(f"--seconds={args.seconds} must be a finite number > 0")
    run(args.out, args.batch, args.seconds, args.rounds, args.devices)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
