"""Flying a sweep: its scenario, one chunk's batched inputs, and one chunk's flights as a
table."""

from __future__ import annotations

import numpy as np

from fpid_jax.params import SCENARIO

from .config import SweepConfig, config_error

__all__ = ["METRIC_COLUMNS", "build_scenario", "chunk_inputs", "fly_chunk"]

METRIC_COLUMNS = ("rmse", "tv", "rmse_x", "rmse_y", "rmse_z", "max_error", "saturated_fraction")


def build_scenario(cfg: SweepConfig):
    """The unbatched scenario of ``cfg`` (trajectory, wind preset, calibration)."""
    import jax.numpy as jnp

    import fpid_jax as fj
    from fpid_jax import trajectory as traj

    if cfg.trajectory == "waypoints":
        w = np.asarray(cfg.waypoints, np.float64)
        ref = traj.waypoints(w[:, :3], w[:, 3])
    else:
        ref = traj.named(cfg.trajectory)
    if cfg.seconds is not None:
        try:
            ref = traj.first_seconds(ref, cfg.seconds, fj.scenario.CONTROL_DT)
        except ValueError:  # load_config has checked the lower bound: it is too long
            total = int(ref.p.shape[0]) * fj.scenario.CONTROL_DT
            raise config_error(
                "scenario.seconds", f"{cfg.seconds:g} is longer than the trajectory ({total:g} s)"
            ) from None
    return fj.lab_scenario(ref, cfg.wind == "lab", cfg.calibration_values(), jnp.float32)


def chunk_inputs(cfg: SweepConfig, sc, values: dict[str, np.ndarray], idx: np.ndarray):
    """(scenario, controller) for configurations ``idx``: swept parameters as (len(idx),)
    leaves, fixed ones as scalars."""
    import jax.numpy as jnp

    dtype = sc.reference.p.dtype

    def val(name):
        spec = cfg.spec(name)
        v = values[name][idx] if spec.swept else spec.fixed
        return jnp.asarray(v, dtype)

    ctrl = cfg.build_controller({name: val(name) for name in cfg.family.names})
    for name in ("mass", "drag_scale") + (("wind_scale",) if cfg.wind != "none" else ()):
        sc = SCENARIO[name].apply(sc, val(name))
    return sc, ctrl


def fly_chunk(cfg: SweepConfig, sc, values: dict[str, np.ndarray], chunk: dict, per: int, seeds):
    """Fly one chunk (padded to ``per`` configurations) and return its flights as a pyarrow
    table, one row per flight (config, seed, swept parameters, metrics, status), with the
    config hash, chunk index and rows in its schema metadata.

    Args:
      cfg: the sweep.
      sc: its unbatched scenario (:func:`build_scenario`).
      values: the design (:func:`sims.sweep.design.design`).
      chunk: the manifest's entry of the chunk.
      per: configurations per chunk (the padded batch).
      seeds: the seeds, an int32 array.
    """
    import jax
    import pyarrow as pa

    import fpid_jax as fj

    lo, hi = chunk["configs"]
    idx = np.minimum(np.arange(lo, lo + per), hi - 1)  # pad with the last configuration
    sc_b, ctrl = chunk_inputs(cfg, sc, values, idx)
    m = fj.simulate(sc_b, ctrl, seeds)
    m = jax.device_get(m)
    n, s = hi - lo, cfg.seeds
    flat = lambda a: np.asarray(a)[:n].reshape(n * s, *np.shape(a)[2:])  # noqa: E731
    rows = np.repeat(np.arange(lo, hi, dtype=np.int64), s)
    cols = {"config": rows, "seed": np.tile(np.arange(s, dtype=np.int64) + cfg.base_seed, n)}
    for name in cfg.swept:
        cols[name] = values[name][rows]
    axis = flat(m.rmse_axis).astype(np.float64)
    metrics = {
        "rmse": flat(m.rmse),
        "tv": flat(m.tv),
        "rmse_x": axis[:, 0],
        "rmse_y": axis[:, 1],
        "rmse_z": axis[:, 2],
        "max_error": flat(m.max_error),
        "saturated_fraction": flat(m.saturated_fraction),
    }
    for k in METRIC_COLUMNS:
        cols[k] = np.asarray(metrics[k], np.float64)
    names = np.asarray(fj.STATUS_NAMES, dtype=object)
    cols["status"] = pa.array(names[flat(m.status)], pa.string())
    table = pa.table(cols)
    return table.replace_schema_metadata(
        {
            "fpid_sweep_config_hash": cfg.hash,
            "fpid_sweep_chunk": str(chunk["index"]),
            "fpid_sweep_rows": f"{chunk['rows'][0]}:{chunk['rows'][1]}",
        }
    )
