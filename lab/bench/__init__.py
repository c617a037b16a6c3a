"""The lab's benchmarks, each ``python -m lab NAME`` from a checkout: experiments on the
project itself (its layouts, flags, optimisers, test suite), each recording its figures in
``results/`` with the command that made them (``docs/performance.md`` tells what they show).
Their records' heads are those of ``sims.bench.records``, with this program's name."""

from sims.bench import records

__all__ = ["PROGRAM", "bench_record", "write_bench_record"]

PROGRAM = "python -m lab"  # the lab runs from a checkout; it is not installed


def bench_record(name: str, method: str, **fields) -> dict:
    """:func:`sims.bench.records.bench_record` of ``python -m lab <name>``."""
    return records.bench_record(name, method, PROGRAM, **fields)


def write_bench_record(out, name: str, module_doc: str, **fields):
    """:func:`sims.bench.records.write_bench_record` of ``python -m lab <name>``."""
    return records.write_bench_record(out, name, module_doc, PROGRAM, **fields)
