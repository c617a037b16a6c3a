"""The side-by-side report of ``fpid paper``: how well each model of the lab reproduces the
paper's tables (rank correlations with bootstrap intervals, per-cell errors, the paper's
findings), how much the fit leans on each parameter, and the shape of the step responses
beside the paper's description of Fig. 8.

Every number here is flown by the functions below from the calibration records they are
given; ``fpid paper`` writes them into ``tables.md`` and ``summary.json``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

import fpid_jax as fj
from fpid_jax import trajectory as traj
from fpid_jax.controllers import PAPER_CELLS, paper_cells

from .calibrate import spearman_rows
from .lab import WINDS, lab_tables
from .response import step_responses, steps_of

__all__ = ["BOOTSTRAP", "agreement_stats", "fidelity_markdown", "response_markdown",
           "response_table", "shape_checks"]

BOOTSTRAP = 2000  # resamples of the flights per cell for the rank correlations' intervals

# Section IV.C of the paper on Fig. 8 (no wind) and Section III's expectations, in short.
PAPER_SHAPE = {
    "PS-1": "aggressive: oscillatory (Fig. 8)",
    "PS-3": "aggressive, the most aggressive setting: oscillatory (Fig. 8)",
    "PS-5": "fast with small oscillations and overshoots (Fig. 8)",
    "PS-6": "faster than PS-5 (Section III)",
    "PS-7": "no overshoot, relatively bigger rise time; the smoothest (Section III, Fig. 8)",
    "PS-8": "faster than PS-7 (Section III)",
    "PS-9": "smooth: relatively slow in converging (Fig. 8)",
}


def agreement_stats(m: fj.Metrics, seed: int = 0) -> dict:
    """Per wind condition of metrics ``(2, 11, S)``: Spearman rho of the cells' mean RMSE and
    TV with the lab's over the 11 and the 9 SI-IT2 cells, each with a 90 % bootstrap
    interval over the flights of every cell, and the mean and worst |sim - lab| / lab."""
    rng = np.random.default_rng(seed)
    out = {}
    for w, wind in enumerate(WINDS):
        lab_rm, lab_tv = lab_tables(wind)
        rm, tv = np.asarray(m.rmse[w], float), np.asarray(m.tv[w], float)  # (11, S)
        n_cells, n_seeds = rm.shape
        idx = rng.integers(0, n_seeds, size=(BOOTSTRAP, n_cells, n_seeds))
        boot = {"rmse": np.take_along_axis(rm[None], idx, -1).mean(-1),
                "tv": np.take_along_axis(tv[None], idx, -1).mean(-1)}
        res = {}
        for key, sim, lab in (("rmse", rm.mean(-1), lab_rm), ("tv", tv.mean(-1), lab_tv)):
            for n in (11, 9):
                rho = float(spearman_rows(sim[None, :n], lab[:n])[0])
                b = spearman_rows(boot[key][:, :n], lab[:n])
                res[f"rho_{key}_{n}"] = rho
                res[f"rho_{key}_{n}_ci90"] = [float(np.nanpercentile(b, 5)),
                                              float(np.nanpercentile(b, 95))]
            rel = np.abs(sim - lab) / lab
            res[f"mean_rel_{key}"] = float(rel.mean())
            res[f"worst_rel_{key}"] = float(rel.max())
            res[f"worst_cell_{key}"] = PAPER_CELLS[int(rel.argmax())]
        res["all_ok"] = bool(np.all(np.asarray(m.status[w]) == 0))
        out[wind] = res
    return out


def _ci(r: dict, key: str) -> str:
    lo, hi = r[f"{key}_ci90"]
    return f"{r[key]:+.2f} [{lo:+.2f}, {hi:+.2f}]"


def fidelity_markdown(models: list[dict]) -> list[str]:
    """The side-by-side table of models: each ``{"label", "stats", "findings"}``."""
    lines = ["## The models side by side", "",
             "Each model flies the 11 cells ten times without and with wind (the same seeds). "
             "rho: Spearman rank correlation of the cells' mean with the lab's, over the 11 "
             "cells (in brackets a 90 % bootstrap interval over the flights of each cell) and "
             "over the 9 SI-IT2 cells; |d|: mean (worst) |simulated - lab| / lab over the 11 "
             "cells. Fitted on the no-wind tables only: the wind columns are held out. "
             "Targets of the project: RMSE rho >= 0.8 and TV rho >= 0.85 over the 11 cells "
             "with and without wind, mean |d| RMSE <= 15 %.", ""]
    head = ("| model | wind | RMSE rho 11 | RMSE rho 9 | TV rho 11 | TV rho 9 | RMSE |d| | "
            "TV |d| | findings held |")
    lines += [head, "|---|---|---|---|---|---|---|---|---|"]
    for mod in models:
        for wind in WINDS:
            r = mod["stats"][wind]
            f = mod["findings"][wind]
            ok = "" if r["all_ok"] else " (flights lost)"
            lines.append(
                f"| {mod['label']}{ok} | {'yes' if wind == 'wind' else 'no'} | "
                f"{_ci(r, 'rho_rmse_11')} | {r['rho_rmse_9']:+.2f} | {_ci(r, 'rho_tv_11')} | "
                f"{r['rho_tv_9']:+.2f} | {100 * r['mean_rel_rmse']:.0f} % "
                f"({100 * r['worst_rel_rmse']:.0f} % {r['worst_cell_rmse']}) | "
                f"{100 * r['mean_rel_tv']:.0f} % ({100 * r['worst_rel_tv']:.0f} % "
                f"{r['worst_cell_tv']}) | {sum(f.values())} of {len(f)} |")
    return lines + [""]


def response_table(calib: dict | None, n_seeds: int = 10, seconds: float | None = None,
                   base_seed: int = 0, k_i: float | None = None) -> dict:
    """Per paper cell, the step-response shape of its no-wind flights on the model
    ``calib``: medians over the horizontal steps of every flight (``sims.response``);
    ``k_i`` replaces every cell's integral gain (to show what the integral does). Empty when
    the flown part of the trajectory (``seconds``) holds no step."""
    ref = traj.paper()
    if seconds is not None:
        ref = traj.first_seconds(ref, seconds, fj.scenario.CONTROL_DT)
    if not steps_of(np.asarray(ref.p)):
        return {}
    sc = fj.apply_calibration(fj.make_scenario(ref, False), calib)
    cells = paper_cells()
    if k_i is not None:
        cells = cells._replace(k_i=jnp.full_like(cells.k_i, k_i))
    _, tr = fj.fly(sc, cells, jnp.arange(base_seed, base_seed + n_seeds))
    pos = np.asarray(jax.device_get(tr.pos))  # (11, S, n, 3)
    shape = step_responses(pos, np.asarray(ref.p), sc.dt)
    horizontal = shape.axis < 2
    out = {}
    for c, label in enumerate(PAPER_CELLS):
        pick = lambda a, c=c: np.asarray(a)[c][:, horizontal].reshape(-1)  # noqa: E731
        settle = pick(shape.settling_s)
        out[label] = {
            "overshoot_pct": float(np.median(pick(shape.overshoot_pct))),
            "rise_s": float(np.median(pick(shape.rise_s))),
            "settling_s": float(np.median(settle)),
            "settled_fraction": float(np.mean(np.isfinite(settle))),
            "crossings": float(np.mean(pick(shape.crossings))),
            "n_steps": int(settle.size),
        }
    return out


def shape_checks(table: dict) -> dict:
    """The orderings the paper describes, held or not by a response table."""
    rows = [[f"PS-{3 * i + j + 1}" for j in range(3)] for i in range(3)]
    mean = lambda key, row: float(np.mean([table[c][key] for c in row]))  # noqa: E731
    osc = [mean("crossings", r) for r in rows]
    rise = [mean("rise_s", r) for r in rows]
    sit2 = [c for r in rows for c in r]
    least = min(sit2, key=lambda c: table[c]["overshoot_pct"])
    return {
        "oscillation falls from aggressive to smooth alpha_p (row means)":
            bool(osc[0] > osc[1] > osc[2]),
        "rise time grows from aggressive to smooth alpha_p (row means)":
            bool(rise[0] < rise[1] < rise[2]),
        f"PS-7 overshoots least of the nine (least: {least})": least == "PS-7",
        "PS-5 settles within the 10 s hold (every step of every flight)":
            table["PS-5"]["settled_fraction"] == 1.0,
    }


def response_markdown(tables: dict[str, dict]) -> list[str]:
    """The response-shape table of one or more models (``{label: response_table}``)."""
    lines = ["## The shape of the responses (no wind)", "",
             "Per horizontal 1 m step of the paper's trajectory (7 per flight, ten flights per "
             "cell): median overshoot past the target (% of the step), median rise time (10 % "
             "to 90 %), median settling time into +-5 % of the step (and the share of steps "
             "that settle within the 10 s hold), and the mean number of swings from one side "
             "of the +-5 % band to the other (0: no overshoot beyond the band). Made by "
             "`sims.paper_report.response_table` (definitions in `sims/response.py`).", ""]
    for label, table in tables.items():
        if not table:
            lines += [f"### {label}", "", "No set-point step in the flown seconds.", ""]
            continue
        lines += [f"### {label}", "",
                  "| cell | overshoot | rise | settling (settled) | swings | the paper |",
                  "|---|---|---|---|---|---|"]
        for c in PAPER_CELLS:
            r = table[c]
            lines.append(f"| {c} | {r['overshoot_pct']:.0f} % | {r['rise_s']:.2f} s | "
                         f"{r['settling_s']:.1f} s ({100 * r['settled_fraction']:.0f} %) | "
                         f"{r['crossings']:.1f} | {PAPER_SHAPE.get(c, '')} |")
        lines.append("")
        for text, held in shape_checks(table).items():
            lines.append(f"- {text}: **{'holds' if held else 'does not hold'}**")
        lines.append("")
    return lines
