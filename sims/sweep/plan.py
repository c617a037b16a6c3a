"""The chunk layout of a sweep: how many configurations go into one chunk, and which.

A chunk's flights are a multiple of ``LANES`` per device (each device's share is then whole
SIMD vectors, so results do not depend on the chunk size), and its estimated peak memory
``BASE_GIB + flights * BYTES_PER_FLIGHT / 2**30`` stays within the memory budget. The
constants carry a margin over the measured peaks; ``python -m lab chunk`` measures
them (docs/performance.md).
"""

from __future__ import annotations

import math
from pathlib import Path

__all__ = [
    "BASE_GIB",
    "BYTES_PER_FLIGHT",
    "DEFAULT_MEMORY_GIB",
    "LANES",
    "MAX_CHUNK_FLIGHTS",
    "chunk_name",
    "chunk_plan",
    "chunk_table",
    "estimate_note",
    "measured_rate",
]

LANES = 16  # flights per device per chunk come in multiples of this (16 float32 = AVX-512)
BYTES_PER_FLIGHT = 16 * 1024  # peak memory per flight of a chunk: carry plus a noise block
BASE_GIB = 0.7  # the runtime, compiled program, Python and pyarrow, whatever the chunk size
MAX_CHUNK_FLIGHTS = 2048  # per process on CPU: larger chunks fly no faster per flight-tick
DEFAULT_MEMORY_GIB = 2.0


def chunk_plan(
    n_configs: int,
    n_seeds: int,
    n_devices: int,
    memory_gib: float | None = None,
    chunk_flights: int | None = None,
    max_flights: int | None = MAX_CHUNK_FLIGHTS,
) -> int:
    """Configurations per chunk.

    Flights per chunk (``configs * n_seeds``) are a multiple of ``LANES * n_devices``, at most
    what ``memory_gib`` allows and at most ``max_flights`` (``MAX_CHUNK_FLIGHTS`` on CPU,
    None: no cap) or ``chunk_flights`` (rounded down to that multiple) if given, and no more
    than the design needs.

    Raises:
      ValueError: the budget does not hold one alignment unit of flights, or
        ``chunk_flights`` is not a positive integer or needs more than the budget.
    """
    memory_gib = DEFAULT_MEMORY_GIB if memory_gib is None else float(memory_gib)
    if not (math.isfinite(memory_gib) and memory_gib > 0):
        raise ValueError(f"memory_gib={memory_gib!r} must be a finite number of GiB > 0")
    align = LANES * n_devices
    step = align // math.gcd(align, n_seeds)  # configurations per alignment unit
    unit = step * n_seeds  # flights
    budget = int((memory_gib - BASE_GIB) * 2**30 // BYTES_PER_FLIGHT)
    if budget < unit:
        need = BASE_GIB + unit * BYTES_PER_FLIGHT / 2**30
        raise ValueError(
            f"memory_gib={memory_gib:g} is below the minimum {need:.3g} GiB for "
            f"chunks of {unit} flights ({n_seeds} seeds, {n_devices} devices)"
        )
    if chunk_flights is not None:
        if (
            isinstance(chunk_flights, bool)
            or not isinstance(chunk_flights, int)
            or chunk_flights < 1
        ):
            raise ValueError(f"chunk_flights={chunk_flights!r} must be an integer >= 1")
        if chunk_flights > budget:
            raise ValueError(
                f"chunk_flights={chunk_flights} needs about "
                f"{BASE_GIB + chunk_flights * BYTES_PER_FLIGHT / 2**30:.3g} GiB, "
                f"above memory_gib={memory_gib:g}; raise the memory budget or "
                "lower chunk_flights"
            )
        target = chunk_flights
    else:
        target = budget if max_flights is None else min(budget, max(max_flights, unit))
    configs = max(step, (target // n_seeds) // step * step)
    return min(configs, -(-n_configs // step) * step)


# Past this many chunks the manifest, rewritten after every chunk, grows to megabytes.
MAX_CHUNKS = 20_000
MERGE_ROW_BYTES = 256  # one flight of flights.parquet in memory at the merge, with copies


def check_size(n_flights: int, n_chunks: int) -> None:
    """Refuse a sweep whose merge cannot fit in memory or whose manifest would outgrow
    ``MAX_CHUNKS`` entries (both known before anything is flown)."""
    from ..inputs import check_fits

    check_fits(
        "flights",
        n_flights,
        n_flights * MERGE_ROW_BYTES,
        "merging the results into flights.parquet",
    )
    if n_chunks > MAX_CHUNKS:
        raise ValueError(
            f"{n_chunks} chunks are above the allowed {MAX_CHUNKS} (the manifest "
            "is rewritten after each): raise --chunk-flights or --memory-gib, or "
            "split the sweep"
        )


SIM_RECORD = Path(__file__).resolve().parents[2] / "results" / "bench" / "sim.json"  # shipped
LONG_S = 120.0  # a sweep expected to fly longer than this says so before it starts


def sim_records() -> tuple[Path, Path]:
    """The records of ``fpid bench sim`` a sweep's estimate may read, first found first: the
    user's own (``$XDG_DATA_HOME/fpid-jax/bench/sim.json``), then the one shipped in a
    checkout (``results/bench/sim.json``)."""
    from ..bench.records import user_bench_dir

    return user_bench_dir() / "sim.json", SIM_RECORD


def measured_rate(record: Path | None = None) -> tuple[float, Path] | None:
    """Flight-seconds simulated per second at 4,096 flights, as ``fpid bench sim`` measured
    and recorded it, and the record read: ``record``, else the first readable of
    :func:`sim_records` (None without one, e.g. an installed package never measured)."""
    from ..documents import read_document
    from ..schemas import SimBenchRecord, validate

    for path in (record,) if record is not None else sim_records():
        try:
            doc = read_document(path, "benchmark record", 64 << 20, kinds=("json",))
            rate = validate(SimBenchRecord, doc, str(path)).targets.jax_sim_s_per_s_at_4096.value
            return rate, path
        except (ValueError, FileNotFoundError):
            continue
    return None


def estimate_note(
    n_flights: int, flight_s: float, measured: tuple[float, Path] | None
) -> str | None:
    """The line a long sweep prints before it flies: how long, from the rate and the record
    :func:`measured_rate` gives (None: no estimate)."""
    if measured is None:
        return None
    rate, record = measured
    if n_flights * flight_s / rate < LONG_S:
        return None
    minutes = n_flights * flight_s / rate / 60
    whose = (
        "the shipped record, measured on the project's machine; 'fpid bench sim' measures yours"
        if Path(record).resolve() == SIM_RECORD
        else "your own record"
    )
    return (
        f"note: {n_flights:,} flights of {flight_s:g} s to fly: about {minutes:,.0f} min at "
        f"the {rate:.3g} flight-seconds per second fpid bench sim measured "
        f"({record}: {whose}); the sweep resumes where it stops"
    )


def chunk_name(i: int) -> str:
    """The file of chunk ``i``, relative to the output folder."""
    return f"chunks/chunk_{i:06d}.parquet"


def chunk_table(n_configs: int, n_seeds: int, per: int) -> list[dict]:
    """The manifest's chunk list: chunk ``i`` holds configurations ``[i per, (i + 1) per)``
    (the last one fewer) and their flights' rows, all pending."""
    n_chunks = -(-n_configs // per)
    return [
        {
            "index": i,
            "configs": [i * per, min((i + 1) * per, n_configs)],
            "rows": [i * per * n_seeds, min((i + 1) * per, n_configs) * n_seeds],
            "file": chunk_name(i),
            "status": "pending",
        }
        for i in range(n_chunks)
    ]
