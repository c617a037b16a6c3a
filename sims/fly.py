"""``fpid fly``: one flight, its metrics, and its x/y/z and 3-D plots."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import fpid_jax as fj
from fpid_jax.curves import curves_controller
from fpid_jax.params import CONTROLLER

from .controller_files import load_curves, parse_spec
from .files import write_json_atomic
from .flight import Flight
from .inputs import check_out_files, check_seed
from .plots import path3d_figure, xyz_figure

# What the job writes into its folder (checked before it flies).
OUTPUTS = ("xyz.png", "path3d.png", "metrics.json")


def build_controller(
    kind: str, k_p: float, k_i: float, k_d: float, alpha_p: float, alpha_i: float, alpha_d: float
):
    """Controller parameters from command-line values, checked against their ranges
    (``fpid_jax.params``)."""
    gains = {"k_p": k_p, "k_i": k_i, "k_d": k_d}
    alphas = {"alpha_p": alpha_p, "alpha_i": alpha_i, "alpha_d": alpha_d}
    for name, v in (gains | (alphas if kind == "sit2" else {})).items():
        CONTROLLER[name].check(v)
    if kind == "sit2":
        return fj.FPIDGains(k_p, k_i, k_d, alpha_p, alpha_i, alpha_d)
    if kind == "t1":
        return fj.T1Gains(k_p, k_i, k_d)
    if kind == "pid":
        return fj.PIDGains(k_p, k_i, k_d)
    raise ValueError(f"controller={kind!r} is not one of sit2, t1, pid")


def curves_controller_of(spec: str):
    """``(controller, label)`` of ``FILE:NAME``, an entry of a curves file (checked by
    ``sims.controller_files.load_curves``; a one-line ``ValueError`` on an unknown name)."""
    path, name = parse_spec(spec)
    entries = load_curves(path)
    if name not in entries:
        raise ValueError(f"curves file {path}: no entry {name!r}; entries: {', '.join(entries)}")
    return curves_controller(entries[name]), f"{name} ({path.name}, tables)"


def run(out_dir: Path, controller, flight: Flight, seed: int, label: str) -> dict:
    """Fly ``controller`` once as ``flight`` says (a checked ``sims.flight.FlightOptions``),
    print and return the metrics, write ``xyz.png``, ``path3d.png`` and ``metrics.json``
    into ``out_dir``."""
    out_dir = check_out_files("out", out_dir, OUTPUTS)
    seed = check_seed("seed", seed)
    wind = flight.wind
    sc = flight.scenario()
    metrics, tr = fj.fly(sc, controller, jnp.asarray([seed]))
    metrics = jax.tree.map(lambda a: np.asarray(a)[0], metrics)
    tr = jax.tree.map(lambda a: np.asarray(a)[0], tr)
    record = {
        "controller": label,
        "wind": bool(wind),
        "seed": int(seed),
        "duration_s": sc.duration,
        "status": fj.STATUS_NAMES[int(metrics.status)],
        "rmse_m": float(metrics.rmse),
        "tv": float(metrics.tv),
        "rmse_axis_m": [float(v) for v in metrics.rmse_axis],
        "max_error_m": float(metrics.max_error),
        "saturated_fraction": float(metrics.saturated_fraction),
        "calibration": flight.calibration_label,
        "chain": sc.chain,
    }
    out_dir = Path(out_dir)
    title = f"{label}, {'wind' if wind else 'no wind'}, seed {seed}: RMSE {record['rmse_m']:.3f} m"
    xyz_figure({label: tr}, out_dir / "xyz.png", title)
    path3d_figure({label: tr}, out_dir / "path3d.png", title)
    write_json_atomic(out_dir / "metrics.json", record)
    for k, v in record.items():
        print(f"{k:>20}: {v}")
    print(f"wrote {out_dir / 'xyz.png'}, {out_dir / 'path3d.png'}, {out_dir / 'metrics.json'}")
    return record
