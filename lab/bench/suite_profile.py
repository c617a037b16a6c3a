"""A pytest plugin for ``python -m lab suite``: each test's wall time and the seconds JAX spent
tracing, lowering and compiling inside it (``jax.monitoring``'s duration events; each
compile of at least ``PROGRAM_MIN_S`` by its function's name), one JSON
line per test into ``$FPID_SUITE_PROFILE/<worker>.jsonl``. Loaded with ``-p
lab.bench.suite_profile``; without the variable it records nothing."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import jax.monitoring
import pytest

_EVENTS = {
    "/jax/core/compile/backend_compile_duration": "compile_s",
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
    "/jax/compilation_cache/compile_time_saved_sec": "cache_saved_s",
}
_now: dict = {}


PROGRAM_MIN_S = 0.5  # a compile at least this long is listed by name (the suite's big programs)


def _listen(event: str, duration: float, **kw) -> None:
    key = _EVENTS.get(event)
    if key is not None and _now:
        _now[key] = _now.get(key, 0.0) + duration
        if key == "compile_s":
            _now["compiles"] = _now.get("compiles", 0) + 1
            if duration >= PROGRAM_MIN_S:
                _now.setdefault("programs", []).append([kw.get("fun_name", "?"), duration])


if os.environ.get("FPID_SUITE_PROFILE"):
    jax.monitoring.register_event_duration_secs_listener(_listen)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    folder = os.environ.get("FPID_SUITE_PROFILE")
    if not folder:
        yield
        return
    _now.clear()
    _now["id"] = item.nodeid
    t0 = time.perf_counter()
    yield
    row = {**_now, "wall_s": time.perf_counter() - t0}
    _now.clear()
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with (Path(folder) / f"{worker}.jsonl").open("a") as f:
        f.write(json.dumps(row) + "\n")
