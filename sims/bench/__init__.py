"""The two benchmarks a user runs on their own machine, each ``fpid bench NAME`` (with
``--help``): ``sim`` (the simulator's rate, compile time and memory by batch size; a sweep's
time estimate reads its record) and ``gradient`` (value and gradient against a forward
flight). :data:`BENCHMARKS` names them and their modules; each module's ``main(argv, prog)``
parses its own options, so ``fpid --help`` imports neither. ``records`` holds the head and the
interleaved timing loop the records share. The experiments on the project itself are the
lab's (``python -m lab --help`` in a checkout).
"""

__all__ = ["BENCHMARKS"]

# name: (module in sims.bench, what it measures)
BENCHMARKS = {
    "sim": (
        "sim",
        "simulated flight-seconds per second against batch size, compile time and peak "
        "memory on this machine (a sweep's time estimate reads it)",
    ),
    "gradient": (
        "gradient",
        "value and gradient against a forward flight, forward and "
        "reverse mode, by flights, parameters and block size",
    ),
}
