"""Merging a sweep: the chunks into ``flights.parquet``, their per-configuration aggregate
into ``configs.parquet``, and reading the results back."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..files import write_parquet_atomic
from .config import SweepConfig
from .store import (
    chunk_ok,
    peak_rss_mib,
    read_manifest,
    remove_temporaries,
    update_manifest,
    utc,
)

__all__ = ["aggregate", "load_results", "merge", "results_ok"]


def aggregate(flights, n_seeds: int, swept) -> object:
    """Per-configuration table from the flights table (rows ordered by config, then seed)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    n = flights.num_rows // n_seeds
    config = flights.column("config").to_numpy().reshape(n, n_seeds)[:, 0]
    ok = pc.equal(flights.column("status"), "ok").to_numpy(zero_copy_only=False)
    ok = ok.reshape(n, n_seeds)
    all_ok = ok.all(axis=1)
    cols = {"config": config}
    for name in swept:
        cols[name] = flights.column(name).to_numpy().reshape(n, n_seeds)[:, 0]
    cols["n_ok"] = ok.sum(axis=1).astype(np.int64)
    inf = np.inf
    for k in ("rmse", "tv"):
        v = flights.column(k).to_numpy().reshape(n, n_seeds)
        with np.errstate(invalid="ignore"):
            mean = v.mean(axis=1)
            std = v.std(axis=1, ddof=1) if n_seeds > 1 else np.zeros(n)
        cols[f"{k}_mean"] = np.where(all_ok, mean, inf)
        cols[f"{k}_std"] = np.where(all_ok, std, inf)
        cols[f"{k}_worst"] = np.where(all_ok, v.max(axis=1), inf)
    me = flights.column("max_error").to_numpy().reshape(n, n_seeds)
    cols["max_error_worst"] = np.where(all_ok, me.max(axis=1), inf)
    cols["saturated_fraction_mean"] = (
        flights.column("saturated_fraction").to_numpy().reshape(n, n_seeds).mean(axis=1)
    )
    return pa.table(cols)


def merge(out_dir: Path, m: dict, cfg: SweepConfig) -> None:
    """Check every chunk's file, concatenate them into ``flights.parquet``, aggregate
    ``configs.parquet`` and mark the manifest complete.

    Raises:
      RuntimeError: a chunk's file is missing or unreadable (it is set pending again and the
        manifest records the error, for the processes waiting on this merge), or the chunks
        do not cover every flight exactly once.
    """
    bad = [c["index"] for c in m["chunks"] if not chunk_ok(out_dir, c, cfg.hash)]
    if bad:
        message = (
            f"chunks {bad[:5]} are missing or unreadable; run the same command again to fly them"
        )

        def reset(man):
            for c in man["chunks"]:
                if c["index"] in bad:
                    c["status"] = "pending"
            man["merge_error"] = {"time": time.time(), "message": message}

        update_manifest(out_dir, reset)
        raise RuntimeError(f"{out_dir}: {message}")
    _write_results(out_dir, m, cfg)


def _write_results(out_dir: Path, m: dict, cfg: SweepConfig) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    t0 = time.perf_counter()
    tables = []
    for c in m["chunks"]:
        t = pq.read_table(out_dir / c["file"])
        tables.append(t.replace_schema_metadata(None))
    flights = pa.concat_tables(tables)
    s = cfg.seeds
    expect_cfg = np.repeat(np.arange(cfg.n_configs, dtype=np.int64), s)
    expect_seed = np.tile(np.arange(s, dtype=np.int64) + cfg.base_seed, cfg.n_configs)
    if (
        flights.num_rows != cfg.n_flights
        or not np.array_equal(flights.column("config").to_numpy(), expect_cfg)
        or not np.array_equal(flights.column("seed").to_numpy(), expect_seed)
    ):
        raise RuntimeError(
            f"{out_dir}: the chunks do not cover every flight exactly once; "
            "delete the folder and run again"
        )
    meta = {"fpid_sweep_config_hash": cfg.hash, "fpid_sweep_manifest": "manifest.json"}
    for name in ("flights.parquet", "configs.parquet"):  # of a merge killed mid-file
        remove_temporaries(out_dir, name)
    write_parquet_atomic(out_dir / "flights.parquet", flights.replace_schema_metadata(meta))
    configs = aggregate(flights, s, cfg.swept)
    write_parquet_atomic(out_dir / "configs.parquet", configs.replace_schema_metadata(meta))
    remove_temporaries(out_dir / "chunks")  # of chunk writers killed mid-file

    record = {"wall_s": round(time.perf_counter() - t0, 3), "peak_rss_mib": peak_rss_mib()}

    def done(man):
        man["status"] = "complete"
        man["completed_utc"] = utc()
        man["merge"] = record
        man.pop("merge_error", None)

    update_manifest(out_dir, done)


def results_ok(out_dir: Path, cfg: SweepConfig) -> bool:
    """Whether both result files read back with the sweep's row counts."""
    import pyarrow.parquet as pq

    try:
        f = pq.read_metadata(out_dir / "flights.parquet")
        c = pq.read_metadata(out_dir / "configs.parquet")
    except Exception:  # noqa: BLE001 - missing or unreadable
        return False
    return f.num_rows == cfg.n_flights and c.num_rows == cfg.n_configs


def load_results(out_dir):
    """``(flights, configs)`` pyarrow tables of a complete sweep folder.

    Raises:
      FileNotFoundError: ``out_dir`` holds no sweep manifest.
      ValueError: the sweep is not complete.
    """
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"{out_dir}: a file, not a sweep folder")
    m = read_manifest(out_dir)
    if m is None:
        raise FileNotFoundError(f"{out_dir}: no sweep here (manifest.json not found)")
    if m["status"] != "complete":
        done = sum(c["status"] == "done" for c in m["chunks"])
        raise ValueError(
            f"{out_dir}: the sweep is not complete ({done}/{m['n_chunks']} chunks "
            "done); run the same sweep command again to finish it"
        )
    return (pq.read_table(out_dir / "flights.parquet"), pq.read_table(out_dir / "configs.parquet"))
