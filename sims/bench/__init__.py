"""The benchmarks, each ``fpid bench NAME`` (with ``--help``): each records its figures in
``results/`` with the command that made them (``docs/performance.md`` tells what they show).
:data:`BENCHMARKS` names them and their modules; each module's ``main(argv, prog)`` parses
its own options, so ``fpid --help`` imports none of them. ``records`` holds the head and the
interleaved timing loop the records share.
"""

__all__ = ["BENCHMARKS"]

# name: (module in sims.bench, what it measures)
BENCHMARKS = {
    "sim": (
        "sim",
        "simulated flight-seconds per second against batch size, compile time, "
        "memory, the NumPy model and the plain oracle side by side",
    ),
    "fuzzy": ("fuzzy", "evaluations per second of phi and of the IT2 rule base"),
    "gradient": (
        "gradient",
        "value and gradient against a forward flight, forward and "
        "reverse mode, by flights, parameters and block size",
    ),
    "gradient-quality": (
        "gradient_quality",
        "exact, truncated and soft-bound gradients against smoothed differences",
    ),
    "gradient-scaling": (
        "gradient_scaling",
        "value and gradient against the parameter count (6, 15, 45): forward, reverse, smoothed",
    ),
    "pareto": ("pareto", "every optimiser at equal budgets over optimiser seeds"),
    "spaces": ("spaces", "every optimiser in each controller family at equal wall time"),
    "chain": ("chain", "the control chains and wind models side by side"),
    "chunk": ("chunk", "time per flight-tick against the flights per call"),
    "flags": ("flags", "XLA's code generation flags, side by side"),
    "hlo": ("hlo", "the compiled program counted: operations and kernels per flight-tick"),
    "rng": ("rng", "the batch-last normals against a vmapped jax.random.normal"),
    "threads": ("threads", "kernels kept on their device's thread against XLA's shared pool"),
    "sweep": ("sweep", "the million-flight sweep: sharded, workers, one process"),
    "convergence": ("convergence", "RK4 steps per tick against a 16-step solution"),
    "ab": ("ab", "simulate of this tree against another commit's, side by side"),
    "tune": (
        "tune",
        "fpid tune from PS-5 at its own RMSE and TV against the committed front, "
        "by the way the budget is kept",
    ),
    "tune-race": (
        "tune_race",
        "fpid tune against CMA-ES on the same budgeted goal: wall time "
        "to issue 27's target over seed sets",
    ),
    "suite": (
        "suite",
        "the default test suite from a cold compilation cache: its time, by file "
        "and test, and how much of it compiles (needs the test extra)",
    ),
    "schemas": ("schemas", "the typed-validation libraries for the files read, side by side"),
}
