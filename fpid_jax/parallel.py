"""Using every CPU core: one XLA host device per core, so batches can be sharded.

XLA runs one program per device on one thread pool; on a CPU-only machine JAX shows a single
device by default and a batched simulation keeps about one core busy. With
``--xla_force_host_platform_device_count=N`` JAX shows N CPU devices and
:func:`fpid_jax.simulate` shards its flights over all of them. The flag must be set before
JAX starts its backend (before the first computation); :func:`use_all_cpu_cores` does that
and the ``fpid`` command calls it first thing.
"""

from __future__ import annotations

import os
import warnings

__all__ = ["use_all_cpu_cores", "with_device_count"]

_FLAG = "--xla_force_host_platform_device_count"


def use_all_cpu_cores(n: int | None = None) -> int:
    """Ask XLA for ``n`` (default: all) CPU devices; returns the count requested.

    Does nothing if ``XLA_FLAGS`` already sets the device count. Warns if JAX's backend has
    already started (the flag would then have no effect in this process).
    """
    n = int(n or os.cpu_count() or 1)
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG in flags:
        return n
    try:
        from jax._src import xla_bridge

        started = bool(getattr(xla_bridge, "_backends", {}))
    except ImportError:  # pragma: no cover - private module moved
        started = False
    if started:
        warnings.warn("use_all_cpu_cores() was called after JAX started; set XLA_FLAGS="
                      f"{_FLAG}={n} in the environment instead", stacklevel=2)
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}={n}".strip()
    return n


def with_device_count(flags: str, n: int) -> str:
    """``flags`` (an ``XLA_FLAGS`` string) asking for ``n`` CPU devices, any earlier device
    count dropped."""
    kept = [f for f in flags.split() if not f.startswith(_FLAG)]
    return " ".join(kept + [f"{_FLAG}={int(n)}"])
