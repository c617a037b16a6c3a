"""Wind-fit experiments beside ``fpid paper --calibrate-wind`` (``sims.calibrate_wind``): each
writes its own record to ``results/paper/`` with the command that makes it, and changes no
calibration.

- :func:`fit_and_record`: cross-validate named fits (keys of ``FITS``, staged ones too);
- :func:`stage_two_levels`: a staged fit's leave-one-out jets flown at fixed levels of its
  stage-2 parameter (does stage 1 or stage 2 set a figure?);
- :func:`reseeded`, :func:`reseed_and_record`: a fit's leave-one-out winds flown again on
  fresh seed sets (how much of its out-of-fold figures is the flights' noise).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import fpid_jax as fj
from fpid_jax.control import PAPER_CELLS
from fpid_jax.wind_models import WIND_MODELS

from .calibrate_wind import FITS, Lab, calibrate_wind, calm_lab, fidelity, print_fits
from .files import write_json_atomic
from .inputs import check_int, resolve_calibration
from .wind_fit import Flyer, Pool

__all__ = ["fit_and_record", "reseed_and_record", "reseeded", "stage_two_levels"]


def fit_and_record(
    out,
    models: Sequence[str],
    calibration=None,
    n_global: int = 512,
    n_local: int = 96,
    n_seeds: int = 6,
    seconds: float | None = None,
) -> dict:
    """An experiment: cross-validate the fits ``models`` (keys of :data:`FITS`) on the
    calibration file ``calibration`` (None: the shipped one), print their out-of-fold figures
    and write the wind fit's record alone to ``out`` (no calibration is written or changed)."""
    calib, _ = resolve_calibration(calibration)
    record = calibrate_wind(calib, n_global, n_local, n_seeds, seconds=seconds, models=models)
    record["command"] = (
        'python -c "from fpid_jax.parallel import use_all_cpu_cores; use_all_cpu_cores(); '
        f"from sims.wind_experiments import fit_and_record; fit_and_record({str(out)!r}, "
        f"{list(models)!r}, n_global={n_global}, n_local={n_local}, n_seeds={n_seeds}, "
        f'seconds={seconds!r})"'
    )
    print_fits(record)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, record)
    print(f"wrote {out}")
    return record


def _record_base(record: dict, calibration):
    """The calm scenario an experiment's ``record`` was fitted on (its flight length)."""
    calib, _ = resolve_calibration(calibration)
    ref = fj.trajectory.paper()
    if record["seconds"] is not None:
        ref = fj.trajectory.first_seconds(ref, record["seconds"], fj.scenario.CONTROL_DT)
    return fj.lab_scenario(ref, False, calib)


def _held_out(record: dict, name: str, base, seeds, pts: dict, lab: Lab, per_fold: int):
    """The out-of-fold figures of candidates ``pts``, ``per_fold`` of them per leave-one-out
    fold (fold-major): each fold's candidate scored on the cell that fold held out."""
    names = WIND_MODELS[FITS[name].model].params
    rm, tv, _ = Flyer(base, FITS[name].model, seeds, Pool(names))(pts)
    n = len(PAPER_CELLS)
    rm, tv = rm.reshape(n, per_fold, n), tv.reshape(n, per_fold, n)
    cells = np.arange(n)
    return [
        fidelity(rm[cells, i, cells], tv[cells, i, cells], lab, list(range(n)))
        for i in range(per_fold)
    ]


def stage_two_levels(record: dict, name: str, levels: Sequence[float], calibration=None) -> dict:
    """What stage 2 of the staged fit ``name`` of an experiment's ``record`` can do at all:
    its leave-one-out jets flown with every fold at the same value of the stage-2 parameter,
    for each of ``levels``, and the out-of-fold figures of each (the held-out cells'
    predictions); so whether stage 1 or stage 2 sets a figure can be read off."""
    fit = FITS[name]
    base = _record_base(record, calibration)
    seeds = jnp.arange(record["n_seeds"])
    lab = calm_lab(base, fit.model, seeds)
    names = WIND_MODELS[fit.model].params
    jets = [f["values"] for f in record["models"][name]["leave_one_out"]]
    levels = np.asarray(levels, float)
    pts = {k: np.repeat([j[k] for j in jets], len(levels)) for k in names if k != fit.last}
    pts[fit.last] = np.tile(levels, len(jets))
    figures = _held_out(record, name, base, seeds, pts, lab, len(levels))
    return {
        "fit": name,
        "parameter": fit.last,
        "n_seeds": record["n_seeds"],
        "levels": [{"value": float(v), **f} for v, f in zip(levels, figures, strict=True)],
    }


def reseeded(record: dict, name: str, n_sets: int, calibration=None) -> dict:
    """How much of a fit's out-of-fold figures is the flights' noise: its leave-one-out winds
    (fitted on seeds ``0 .. n_seeds - 1``) flown again, each on the cell its fold held out,
    with ``n_sets`` disjoint seed sets of the fit's size after every seed the record flew
    (the fit's and those it scored on), the calm flights too; the out-of-fold figures of each
    set, with their mean and std, beside the record's own."""
    fit = FITS[name]
    check_int("n_sets", n_sets, 1, 64)
    base = _record_base(record, calibration)
    names = WIND_MODELS[fit.model].params
    winds = [f["values"] for f in record["models"][name]["leave_one_out"]]
    pts = {k: np.asarray([w[k] for w in winds]) for k in names}
    k = record["n_seeds"]
    first = record.get("score_seeds", [0, k - 1])[1] + 1
    sets = []
    for i in range(n_sets):
        lo = first + i * k
        seeds = jnp.arange(lo, lo + k)
        lab = calm_lab(base, fit.model, seeds)
        sets.append(
            {"seeds": [lo, lo + k - 1], **_held_out(record, name, base, seeds, pts, lab, 1)[0]}
        )
    spread = {
        f: {
            "mean": float(np.mean([s[f] for s in sets])),
            "std": float(np.std([s[f] for s in sets], ddof=1)) if n_sets > 1 else 0.0,
        }
        for f in sets[0]
        if f != "seeds"
    }
    return {
        "fit": name,
        "n_seeds": k,
        "fitted_on_seeds": [0, k - 1],
        "recorded_scored_on_seeds": record.get("score_seeds", [0, k - 1]),
        "recorded": record["models"][name]["out_of_fold"],
        "sets": sets,
        "spread": spread,
    }


def reseed_and_record(
    out, sources: Sequence[tuple[str, str]], n_sets: int = 4, calibration=None
) -> dict:
    """An experiment: :func:`reseeded` for each ``(record file, fit name)`` of ``sources`` (a
    calibration file's ``wind_fit`` or an experiment's record), printed and written to
    ``out`` with the command that makes it."""
    results = []
    for path, name in sources:
        record = json.loads(Path(path).read_text())
        record = record.get("wind_fit", record)
        r = {"record": str(path), **reseeded(record, name, n_sets, calibration)}
        results.append(r)
        sp, recorded = r["spread"], r["recorded"]
        print(
            f"{name}: out-of-fold RMSE rho {recorded['rmse_rho']:+.2f} as recorded; "
            f"on {n_sets} fresh seed sets {sp['rmse_rho']['mean']:+.2f} +- "
            f"{sp['rmse_rho']['std']:.2f} (TV rho {sp['tv_rho']['mean']:+.2f} +- "
            f"{sp['tv_rho']['std']:.2f}, TV rise x{sp['tv_rise']['mean']:.2f})"
        )
    doc = {
        "command": (
            'python -c "from sims.wind_experiments import reseed_and_record; '
            f'reseed_and_record({str(out)!r}, {[tuple(s) for s in sources]!r}, {n_sets})"'
        ),
        "what": reseeded.__doc__.split("\n\n")[0].replace("\n    ", " "),
        "results": results,
    }
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, doc)
    print(f"wrote {out}")
    return doc
