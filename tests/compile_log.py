"""A pytest plugin that logs every XLA compilation of the test run, and its summary: the suite
is compile-bound, and this counts the programs it compiles and their seconds per file.

Run from an empty compilation cache (a program the persistent cache holds is a hit, logged
with ``hit`` true and the seconds of the compile it saved)::

    rm -rf .pytest_cache/jax /tmp/compiles
    FPID_COMPILE_LOG=/tmp/compiles PYTHONPATH=tests python -m pytest -p compile_log
    python tests/compile_log.py /tmp/compiles

Each test process writes ``<worker>.jsonl``: one line per compilation with the test, the
jitted function, the seconds, the persistent cache's key (the same key is the same program,
whichever file compiled it) and whether it was a hit. Subprocesses are not logged.
"""

from __future__ import annotations

import collections
import glob
import json
import os
import sys
from pathlib import Path

import pytest

_now = {"test": "<collection>", "key": None, "hit": None, "out": None}
FLIGHTS = ("jit(simulate)", "jit(fly)")


def pytest_configure(config):
    folder = os.environ.get("FPID_COMPILE_LOG")
    if not folder:
        return
    # JAX's private hooks: its log of a persistent-cache hit or miss names the program's key.
    from jax._src import compiler, dispatch, monitoring

    os.makedirs(folder, exist_ok=True)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    _now["out"] = open(os.path.join(folder, f"{worker}.jsonl"), "a")  # pytest_unconfigure
    logged = compiler.log_persistent_cache_hit, compiler.log_persistent_cache_miss

    def noting(log, hit):
        def note(module_name, cache_key):
            _now["key"], _now["hit"] = cache_key, hit
            return log(module_name, cache_key)

        return note

    compiler.log_persistent_cache_hit = noting(logged[0], True)
    compiler.log_persistent_cache_miss = noting(logged[1], False)

    def on_duration(event, secs, **kw):
        if event == dispatch.BACKEND_COMPILE_EVENT:
            row = dict(test=_now["test"], fun=kw.get("fun_name"), secs=secs)
            row.update(key=_now["key"], hit=_now["hit"])
            _now["key"] = _now["hit"] = None
            _now["out"].write(json.dumps(row) + "\n")
            _now["out"].flush()

    monitoring.register_event_duration_secs_listener(on_duration)


def pytest_unconfigure(config):
    if _now["out"] is not None:
        _now["out"].close()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _now["test"] = item.nodeid
    yield


def summary(folder: str) -> None:
    """Print, per test file, its compilations, its misses and their seconds, and its flight
    programs (``simulate``/``fly``); then the distinct programs of the run."""
    rows = [
        json.loads(line)
        for f in glob.glob(f"{folder}/*.jsonl")
        for line in Path(f).read_text().splitlines()
    ]
    by_file = collections.defaultdict(list)
    for r in rows:
        by_file[r["test"].split("::")[0]].append(r)
    print(f"{'file':40s} {'compiles':>8s} {'misses':>6s} {'miss s':>7s} {'flights':>7s} {'s':>6s}")
    for name, rs in sorted(by_file.items()):
        miss = [r for r in rs if not r["hit"]]
        fl = [r for r in miss if r["fun"] in FLIGHTS]
        print(
            f"{name:40s} {len(rs):8d} {len(miss):6d} {sum(r['secs'] for r in miss):7.1f} "
            f"{len(fl):7d} {sum(r['secs'] for r in fl):6.1f}"
        )
    miss = [r for r in rows if not r["hit"]]
    flights = [r for r in rows if r["fun"] in FLIGHTS]
    files = collections.defaultdict(set)
    for r in flights:
        files[r["key"]].add(r["test"].split("::")[0])
    print(
        f"compilations {len(rows)}, misses {len(miss)} ({sum(r['secs'] for r in miss):.1f} s); "
        f"distinct flight programs {len(files)} "
        f"({sum(r['secs'] for r in flights if not r['hit']):.1f} s of misses), "
        f"{sum(len(v) > 1 for v in files.values())} of them flown by more than one file"
    )


if __name__ == "__main__":
    summary(sys.argv[1])
