"""XLA on the CPU: one host device per core, and the code generation flags the simulator is
measured with. Nothing here runs at import; call :func:`use_all_cpu_cores` first thing in a
script (the ``fpid`` command does), before JAX's first computation::

    import fpid_jax
    fpid_jax.parallel.use_all_cpu_cores()

XLA runs one program per device; on a CPU-only machine JAX shows a single device by default
and a batched simulation keeps about one core busy. With
``--xla_force_host_platform_device_count=N`` JAX shows N CPU devices and
:func:`fpid_jax.simulate` shards its flights over all of them.

``CODEGEN_FLAGS`` change how XLA compiles the simulator's loops, not what they compute (bit
for bit the results of XLA's defaults; ``tests/test_simulate.py`` checks it), and make it
faster on this project's CPU (``python -m lab flags``, docs/performance.md):

- ``--xla_cpu_copy_insertion_use_region_analysis=true``: a more precise live-range analysis
  when XLA decides which loop-carried buffers to copy (with the default, each RK4 stage
  copies its state before overwriting it);
- ``--xla_cpu_prefer_vector_width=512``: AVX-512 registers where the CPU has them (a hint;
  without AVX-512 LLVM keeps 256 bits).

They are process-wide ``XLA_FLAGS`` because ``jax.jit``'s ``compiler_options`` cannot be given
to a function that is called inside another jit, as ``simulate`` is. Flags read after JAX's
backend has started have no effect: XLA reads ``XLA_FLAGS`` once.
"""

from __future__ import annotations

import os

__all__ = [
    "CODEGEN_FLAGS",
    "DEVICE_COUNT_FLAG",
    "cpu_flags",
    "use_all_cpu_cores",
    "use_codegen_flags",
    "with_device_count",
]

DEVICE_COUNT_FLAG = "--xla_force_host_platform_device_count"
CODEGEN_FLAGS = (
    "--xla_cpu_copy_insertion_use_region_analysis=true",
    "--xla_cpu_prefer_vector_width=512",
)


def cpu_flags(flags: str, n: int | None = None, codegen: bool = True) -> str:
    """``flags`` (an ``XLA_FLAGS`` string) with each of ``CODEGEN_FLAGS`` it does not set
    (with ``codegen``) and, unless it sets one already, a count of ``n`` CPU devices (default:
    one per core this process may use)."""
    if codegen:
        flags = _with_codegen(flags)
    if _device_count(flags) is None:
        flags = with_device_count(flags, int(n or _usable_cores()))
    return flags


def use_codegen_flags() -> str:
    """Add each of ``CODEGEN_FLAGS`` the user has not set to ``XLA_FLAGS``; returns it."""
    os.environ["XLA_FLAGS"] = _with_codegen(os.environ.get("XLA_FLAGS", ""))
    return os.environ["XLA_FLAGS"]


def use_all_cpu_cores(n: int | None = None, codegen: bool = True) -> int:
    """Ask XLA for ``n`` CPU devices (default: one per core this process may use) and, with
    ``codegen``, for ``CODEGEN_FLAGS`` (:func:`cpu_flags` of ``XLA_FLAGS``); returns the
    device count. A device count already in ``XLA_FLAGS`` is kept (and returned). Call it
    before JAX's first computation; afterwards it changes nothing in this process."""
    os.environ["XLA_FLAGS"] = cpu_flags(os.environ.get("XLA_FLAGS", ""), n, codegen)
    return _device_count(os.environ["XLA_FLAGS"])


def _with_codegen(flags: str) -> str:
    missing = [f for f in CODEGEN_FLAGS if f.split("=")[0] not in flags]
    return " ".join([flags, *missing]).strip()


def _device_count(flags: str) -> int | None:
    for f in flags.split():
        if f.startswith(DEVICE_COUNT_FLAG + "="):
            return int(f.split("=", 1)[1])
    return None


def with_device_count(flags: str, n: int) -> str:
    """``flags`` (an ``XLA_FLAGS`` string) asking for ``n`` CPU devices, any earlier device
    count dropped."""
    kept = [f for f in flags.split() if not f.startswith(DEVICE_COUNT_FLAG)]
    return " ".join(kept + [f"{DEVICE_COUNT_FLAG}={int(n)}"])


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
