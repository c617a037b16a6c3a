"""Running a sweep: this process's chunks flown into the folder, then the merge by whichever
process is the one to (see the package docstring on many processes)."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

from ..files import parquet_bytes, write_bytes_atomic
from ..inputs import check_out_files
from ..progress import Progress
from .config import SweepConfig, load_config
from .design import design
from .flights import build_scenario, fly_chunk
from .merge import merge, results_ok
from .plan import LANES, MAX_CHUNK_FLIGHTS, estimate_note, measured_rate
from .store import (
    chunk_ok,
    locked,
    open_folder,
    peak_rss_mib,
    read_manifest,
    try_merge_lock,
    update_manifest,
    utc,
)

__all__ = ["finish", "run_sweep"]


def run_sweep(
    config,
    out_dir,
    memory_gib: float | None = None,
    chunk_flights: int | None = None,
    progress: bool = True,
    *,
    num_processes: int = 1,
    process_id: int = 0,
    coordinated: bool = False,
    pause_s: float = 0.0,
) -> Path:
    """Fly the sweep into ``out_dir`` (resuming what is there); returns ``out_dir``.

    Args:
      config: a :class:`SweepConfig`, a TOML path or a config dict.
      out_dir: output folder (created; see the package docstring for its layout).
      memory_gib: memory budget for a chunk (default ``DEFAULT_MEMORY_GIB``); sets the chunk
        size when the folder is created.
      chunk_flights: flights per chunk instead of the budget's (rounded down to a multiple
        of ``LANES * devices`` flights and of the seeds).
      progress: show a progress bar (on a terminal) and notes (resuming, waiting) on stderr.
      num_processes, process_id: this process flies the chunks ``c % num_processes ==
        process_id`` (``jax.process_count()`` / ``jax.process_index()`` under
        ``jax.distributed``).
      coordinated: the processes run together (``jax.distributed``): process 0 waits for every
        chunk and merges, the others wait for the merge. Otherwise the last process to finish
        merges.
      pause_s: sleep this long after each chunk (to test interruption).

    Raises:
      ValueError: bad config, or ``out_dir`` holds a different sweep.
      RuntimeError: a chunk's file is bad at the merge (run again to fly it).
    """
    import jax

    import fpid_jax

    cfg = config if isinstance(config, SweepConfig) else load_config(config)
    if not (
        isinstance(num_processes, int)
        and num_processes >= 1
        and isinstance(process_id, int)
        and 0 <= process_id < num_processes
    ):
        raise ValueError(
            f"process_id={process_id!r} must be in 0..num_processes-1 "
            f"(num_processes={num_processes!r})"
        )
    out_dir = check_out_files(
        "OUT", out_dir, ("manifest.json", "flights.parquet", "configs.parquet")
    )
    sc = build_scenario(cfg)  # validates the trajectory length before anything is written
    n_dev = len(jax.local_devices())
    cap = MAX_CHUNK_FLIGHTS if jax.default_backend() == "cpu" else None
    m, created = open_folder(
        out_dir, cfg, memory_gib, chunk_flights, n_dev, fpid_jax.__version__, cap
    )
    label = f"sweep [{process_id}/{num_processes}]" if num_processes > 1 else "sweep"
    if m["status"] == "complete" and results_ok(out_dir, cfg):
        with Progress(m["n_flights"], label, "flight", progress, m["n_flights"]) as pr:
            pr.note(f"{label} {out_dir} is complete ({m['n_flights']:,} flights)")
        return out_dir
    layout_kept = not created and (chunk_flights is not None or memory_gib is not None)
    m, done, notes = _resume(out_dir, m, cfg, layout_kept, n_dev)
    mine = [
        c
        for c in m["chunks"]
        if c["index"] not in done and c["index"] % num_processes == process_id
    ]
    initial = sum(c["rows"][1] - c["rows"][0] for c in m["chunks"] if c["index"] in done)
    with Progress(m["n_flights"], label, "flight", progress, initial) as pr:

        def note(text: str) -> None:
            pr.note(f"{label} {text}")

        for text in notes:
            note(text)
        left = sum(c["rows"][1] - c["rows"][0] for c in mine)
        estimate = estimate_note(left, sc.duration, measured_rate())
        if estimate:
            note(estimate)
        run = {
            "process": process_id,
            "num_processes": num_processes,
            "devices": n_dev,
            "platform": jax.default_backend(),
        }
        if _fly_chunks(out_dir, cfg, sc, m["chunk_configs"], mine, run, pr, pause_s):
            update_manifest(out_dir, lambda man: man["runs"].append(run))
        return finish(out_dir, cfg, note, num_processes, process_id, coordinated)


def _resume(
    out_dir: Path, m: dict, cfg: SweepConfig, layout_kept: bool, n_dev: int
) -> tuple[dict, set[int], list[str]]:
    """The manifest with stale chunks reset to pending, the indices of the chunks that are
    done (listed done, and their files check out), and the notes to show."""
    notes = []
    per = m["chunk_configs"]
    if layout_kept:
        notes.append(
            f"note: {out_dir} was created with chunks of {m['chunk_flights']} "
            "flights; the folder's chunk layout is kept"
        )
    if per * cfg.seeds % (LANES * n_dev):
        notes.append(
            f"note: chunks of {per * cfg.seeds} flights do not split into whole "
            f"{LANES}-flight blocks on {n_dev} devices; flights run now may differ "
            "from an uninterrupted run in the last float32 bits"
        )
    done = {
        c["index"] for c in m["chunks"] if c["status"] == "done" and chunk_ok(out_dir, c, cfg.hash)
    }
    stale = [c["index"] for c in m["chunks"] if c["status"] == "done" and c["index"] not in done]
    if stale:
        notes.append(
            f"chunks {stale[:5]}{'...' if len(stale) > 5 else ''} were listed as done "
            "but their files are missing or unreadable: flying them again"
        )

        def reset(man):
            for c in man["chunks"]:
                if c["index"] in stale:
                    c["status"] = "pending"

        m = update_manifest(out_dir, reset)
    if done:
        notes.append(f"resuming {out_dir}: {len(done)}/{m['n_chunks']} chunks done")
    return m, done, notes


def _fly_chunks(
    out_dir: Path,
    cfg: SweepConfig,
    sc,
    per: int,
    mine: list[dict],
    run: dict,
    pr: Progress,
    pause_s: float,
) -> bool:
    """Fly ``mine`` (chunks of ``per`` configurations), writing each chunk's file and marking
    it done in the manifest; adds the timings to ``run``. False if there was nothing to fly."""
    import jax.numpy as jnp

    if not mine:
        return False
    values = design(cfg)
    seeds = jnp.arange(cfg.base_seed, cfg.base_seed + cfg.seeds, dtype=jnp.int32)
    t_start, t_first, flights_run = time.perf_counter(), None, 0
    for c in mine:
        t0 = time.perf_counter()
        data = parquet_bytes(fly_chunk(cfg, sc, values, c, per, seeds))
        write_bytes_atomic(out_dir / c["file"], data)
        wall = time.perf_counter() - t0
        t_first = wall if t_first is None else t_first
        digest = hashlib.sha256(data).hexdigest()

        def mark(man, i=c["index"], wall=wall, digest=digest):
            man["chunks"][i].update(
                status="done",
                process=run["process"],
                wall_s=round(wall, 3),
                finished_utc=utc(),
                sha256=digest,
            )

        update_manifest(out_dir, mark)
        n = c["rows"][1] - c["rows"][0]
        flights_run += n
        pr.update(n)
        if pause_s:
            time.sleep(pause_s)
    wall = time.perf_counter() - t_start
    first = mine[0]["rows"][1] - mine[0]["rows"][0]
    steady = (flights_run - first) / (wall - t_first) if len(mine) > 1 and wall > t_first else None
    run.update(
        started_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - wall)),
        chunks=len(mine),
        flights=flights_run,
        wall_s=round(wall, 3),
        first_chunk_s=round(t_first, 3),
        flights_per_s=round(flights_run / wall, 2),
        steady_flights_per_s=None if steady is None else round(steady, 2),
        peak_rss_mib=peak_rss_mib(),
    )
    return True


def _all_done(m: dict) -> bool:
    return all(c["status"] == "done" for c in m["chunks"])


def finish(
    out_dir: Path, cfg: SweepConfig, note, num_processes: int, process_id: int, coordinated: bool
) -> Path:
    """Merge the results if this process is the one to, after the chunks are flown.

    Coordinated (``jax.distributed``), process 0 waits for every chunk and merges and the
    others wait for the merge; otherwise the process that finds every chunk done merges
    (under a non-blocking lock, so only one does) and the others return.

    Args:
      note: ``note(text)`` shows what this process waits for or leaves to the others.

    Raises:
      RuntimeError: a chunk is bad at the merge (here, or in process 0 for the others).
    """
    if coordinated and num_processes > 1:
        if process_id == 0:
            waited = False
            while not _all_done(m := read_manifest(out_dir)):
                if not waited:
                    note("waiting for the other processes' chunks")
                    waited = True
                time.sleep(0.5)
            merge(out_dir, m, cfg)
        else:
            since = time.time()
            while (m := read_manifest(out_dir))["status"] != "complete":
                failed = m.get("merge_error")
                if failed and failed["time"] >= since:
                    raise RuntimeError(f"{out_dir}: process 0 could not merge: {failed['message']}")
                time.sleep(0.5)
        return out_dir
    with locked(out_dir):
        m = read_manifest(out_dir)
        complete = m["status"] == "complete" and results_ok(out_dir, cfg)
        ready = _all_done(m)
    if complete:
        return out_dir
    if not ready:
        left = sum(c["status"] != "done" for c in m["chunks"])
        note(
            f"{left} chunks remain for the other processes; the last one to finish merges "
            "the results"
        )
        return out_dir
    with try_merge_lock(out_dir) as mine:
        if not mine:
            note("another process is merging the results")
            return out_dir
        m = read_manifest(out_dir)
        if not (m["status"] == "complete" and results_ok(out_dir, cfg)):
            merge(out_dir, m, cfg)
    return out_dir
