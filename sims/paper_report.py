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
from fpid_jax.control import PAPER_CELLS, paper_cells

from .lab import WINDS, lab_tables
from .response import step_responses, steps_of

__all__ = [
    "BOOTSTRAP",
    "agreement_stats",
    "fidelity_markdown",
    "response_markdown",
    "response_table",
    "shape_checks",
    "spearman_rows",
    "wind_effect",
    "wind_effect_markdown",
    "wind_fit_markdown",
]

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


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks along the last axis (ties broken by order; the cells' means rarely tie)."""
    return np.argsort(np.argsort(x, axis=-1, kind="stable"), axis=-1).astype(float)


def spearman_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spearman rho of every row of ``a`` (P, C) with ``b`` (C,)."""
    ra, rb = _ranks(a), _ranks(b)
    ra = ra - ra.mean(-1, keepdims=True)
    rb = rb - rb.mean()
    return (ra * rb).sum(-1) / np.sqrt((ra * ra).sum(-1) * (rb * rb).sum())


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
        boot = {
            "rmse": np.take_along_axis(rm[None], idx, -1).mean(-1),
            "tv": np.take_along_axis(tv[None], idx, -1).mean(-1),
        }
        res = {}
        for key, sim, lab in (("rmse", rm.mean(-1), lab_rm), ("tv", tv.mean(-1), lab_tv)):
            for n in (11, 9):
                rho = float(spearman_rows(sim[None, :n], lab[:n])[0])
                b = spearman_rows(boot[key][:, :n], lab[:n])
                res[f"rho_{key}_{n}"] = rho
                res[f"rho_{key}_{n}_ci90"] = [
                    float(np.nanpercentile(b, 5)),
                    float(np.nanpercentile(b, 95)),
                ]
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
    lines = [
        "## The models side by side",
        "",
        "Each model flies the 11 cells ten times without and with wind (the same seeds). "
        "rho: Spearman rank correlation of the cells' mean with the lab's, over the 11 "
        "cells (in brackets a 90 % bootstrap interval over the flights of each cell) and "
        "over the 9 SI-IT2 cells; |d|: mean (worst) |simulated - lab| / lab over the 11 "
        "cells. The vehicle and the chain are fitted on the no-wind tables only; a model "
        "with a fitted wind (`python -m lab calibrate-wind`) saw the wind tables, so its "
        "wind rows are in-sample and its held-out fidelity is the out-of-fold table of "
        "the wind fit below. Targets of the project: RMSE rho >= 0.8 and TV rho >= 0.85 "
        "over the 11 cells with and without wind, mean |d| RMSE <= 15 %.",
        "",
    ]
    head = (
        "| model | wind | RMSE rho 11 | RMSE rho 9 | TV rho 11 | TV rho 9 | RMSE |d| | "
        "TV |d| | findings held |"
    )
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
                f"{r['worst_cell_tv']}) | {sum(f.values())} of {len(f)} |"
            )
    return lines + [""]


def response_table(
    calib: dict | None,
    n_seeds: int = 10,
    seconds: float | None = None,
    base_seed: int = 0,
    k_i: float | None = None,
) -> dict:
    """Per paper cell, the step-response shape of its no-wind flights on the model
    ``calib``: medians over the horizontal steps of every flight (``sims.response``);
    ``k_i`` replaces every cell's integral gain (to show what the integral does). Empty when
    the flown part of the trajectory (``seconds``) holds no step."""
    ref = traj.paper()
    if seconds is not None:
        ref = traj.first_seconds(ref, seconds, fj.scenario.CONTROL_DT)
    if not steps_of(np.asarray(ref.p)):
        return {}
    sc = fj.lab_scenario(ref, False, calib)
    cells = paper_cells()
    if k_i is not None:
        cells = cells.with_gain("k_i", k_i)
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
        "oscillation falls from aggressive to smooth alpha_p (row means)": bool(
            osc[0] > osc[1] > osc[2]
        ),
        "rise time grows from aggressive to smooth alpha_p (row means)": bool(
            rise[0] < rise[1] < rise[2]
        ),
        f"PS-7 overshoots least of the nine (least: {least})": least == "PS-7",
        "PS-5 settles within the 10 s hold (every step of every flight)": table["PS-5"][
            "settled_fraction"
        ]
        == 1.0,
    }


def response_markdown(tables: dict[str, dict]) -> list[str]:
    """The response-shape table of one or more models (``{label: response_table}``)."""
    lines = [
        "## The shape of the responses (no wind)",
        "",
        "Per horizontal 1 m step of the paper's trajectory (7 per flight, ten flights per "
        "cell): median overshoot past the target (% of the step), median rise time (10 % "
        "to 90 %), median settling time into +-5 % of the step (and the share of steps "
        "that settle within the 10 s hold), and the mean number of swings from one side "
        "of the +-5 % band to the other (0: no overshoot beyond the band). Made by "
        "`sims.paper_report.response_table` (definitions in `sims/response.py`).",
        "",
    ]
    for label, table in tables.items():
        if not table:
            lines += [f"### {label}", "", "No set-point step in the flown seconds.", ""]
            continue
        lines += [
            f"### {label}",
            "",
            "| cell | overshoot | rise | settling (settled) | swings | the paper |",
            "|---|---|---|---|---|---|",
        ]
        for c in PAPER_CELLS:
            r = table[c]
            lines.append(
                f"| {c} | {r['overshoot_pct']:.0f} % | {r['rise_s']:.2f} s | "
                f"{r['settling_s']:.1f} s ({100 * r['settled_fraction']:.0f} %) | "
                f"{r['crossings']:.1f} | {PAPER_SHAPE.get(c, '')} |"
            )
        lines.append("")
        for text, held in shape_checks(table).items():
            lines.append(f"- {text}: **{'holds' if held else 'does not hold'}**")
        lines.append("")
    return lines


def wind_effect(m: fj.Metrics) -> dict:
    """What the wind does to each cell of metrics ``(2, 11, S)`` (calm, wind; common seeds):
    the wind/calm ratio of the cells' mean RMSE and TV, beside the lab's."""
    (lab_rm0, lab_tv0), (lab_rm1, lab_tv1) = lab_tables("none"), lab_tables("wind")
    rm, tv = np.asarray(m.rmse).mean(-1), np.asarray(m.tv).mean(-1)
    out = {
        "cells": list(PAPER_CELLS),
        "rmse_rise": (rm[1] / rm[0]).tolist(),
        "tv_rise": (tv[1] / tv[0]).tolist(),
        "lab_rmse_rise": (lab_rm1 / lab_rm0).tolist(),
        "lab_tv_rise": (lab_tv1 / lab_tv0).tolist(),
    }
    for key in ("rmse_rise", "tv_rise", "lab_rmse_rise", "lab_tv_rise"):
        out[f"mean_{key}"] = float(np.mean(out[key]))
    return out


def wind_effect_markdown(effect: dict) -> list[str]:
    """Per cell, the wind's rise of RMSE and TV in simulation against the lab's, and the
    settings it hurts most."""
    lines = [
        "## What the wind does",
        "",
        "Per cell, wind / no wind of the mean over the seeds (the same seeds in both, so "
        "the ratio is the wind's own effect) against the lab's ratio of Tables III-IV to "
        "I-II.",
        "",
        "| cell | RMSE rise | lab | TV rise | lab |",
        "|---|---|---|---|---|",
    ]
    for i, c in enumerate(effect["cells"]):
        lines.append(
            f"| {c} | x{effect['rmse_rise'][i]:.2f} | x{effect['lab_rmse_rise'][i]:.2f}"
            f" | x{effect['tv_rise'][i]:.2f} | x{effect['lab_tv_rise'][i]:.2f} |"
        )
    lines.append(
        f"| mean | x{effect['mean_rmse_rise']:.2f} | x{effect['mean_lab_rmse_rise']:.2f}"
        f" | x{effect['mean_tv_rise']:.2f} | x{effect['mean_lab_tv_rise']:.2f} |"
    )
    lines.append("")
    for key, name in (("rmse_rise", "RMSE"), ("tv_rise", "TV")):
        sim = np.asarray(effect[key])
        lab = np.asarray(effect[f"lab_{key}"])
        top = lambda a: ", ".join(effect["cells"][i] for i in np.argsort(-a)[:3])  # noqa: E731
        rho = float(spearman_rows(sim[None], lab)[0])
        lines.append(
            f"- the wind raises the {name} most for {top(sim)} in simulation, "
            f"{top(lab)} in the lab (rank correlation of the rises {rho:+.2f})"
        )
    return lines + [""]


def _seeds(fit: dict) -> str:
    """The seeds the held-out cells were flown on, as a record says."""
    lo_hi = fit.get("score_seeds")
    return "the fit's own seeds" if lo_hi is None else f"seeds {lo_hi[0]}-{lo_hi[1]}"


def wind_fit_markdown(fit: dict) -> list[str]:
    """The wind fit's cross-validation (``python -m lab calibrate-wind``): each model's
    out-of-fold figures, their spread over random splits, what the model can reach at all,
    and the chosen one against the targets."""
    lines = [
        "## The wind fit, judged out of fold",
        "",
        f"Each wind model's four parameters fitted on the wind tables "
        f"({fit['n_seeds']} seeds a cell, {fit['n_global']} global candidates, two local "
        f"rounds of {fit['n_local']} per fold; objective: {fit['objective']}). Leave one "
        "cell out: each cell predicted by the fit on the other ten, flown on seeds the fit "
        f"never saw ({_seeds(fit)}); rho, |d| and the mean rises over those 11 "
        "predictions. In brackets the mean and std of the same figures on the five "
        f"held-out cells of {fit['splits']} random six/five splits. Last column: the "
        "out-of-fold objective and RMSE rho with the held-out cells flown on the fit's "
        "own seeds, which reward a fit for learning their noise. "
        "Targets: RMSE rho >= 0.8, TV rho >= 0.85, RMSE |d| <= 15 %, mean rises RMSE "
        "x1.07-x1.20 and TV x1.21-x1.63.",
        "",
        "| model | RMSE rho | TV rho | RMSE |d| | TV |d| | RMSE rise | TV rise | "
        "objective | largest TV rise at RMSE rise x1.07-x1.20 | on the fit's seeds |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, f in fit["models"].items():
        o, s, r = f["out_of_fold"], f["splits_test"], f["reach"]
        cell = lambda k, pct=False, f=o, s=s: (  # noqa: E731
            f"{100 * f[k]:.0f} % ({100 * s[k]['mean']:.0f} +- {100 * s[k]['std']:.0f})"
            if pct
            else f"{f[k]:+.2f} ({s[k]['mean']:+.2f} +- {s[k]['std']:.2f})"
        )
        reach = (
            "none in the band"
            if r["max_tv_rise_in_band"] is None
            else (f"x{r['max_tv_rise_in_band']:.2f} ({r['in_band']} of {r['candidates']})")
        )
        chosen = " (chosen)" if name == fit["chosen"] else ""
        own = f.get("out_of_fold_fit_seeds")
        own = "" if own is None else f"{own['objective']:.3f}, rho {own['rmse_rho']:+.2f}"
        lines.append(
            f"| {name}{chosen} | {cell('rmse_rho')} | {cell('tv_rho')} | "
            f"{cell('rmse_error', True)} | {cell('tv_error', True)} | "
            f"x{o['rmse_rise']:.2f} | x{o['tv_rise']:.2f} | {o['objective']:.3f} | "
            f"{reach} | {own} |"
        )
    chosen = fit["models"][fit["chosen"]]
    lines += [
        "",
        f"Shipped: {fit['chosen']} fitted on all 11 cells, "
        + ", ".join(f"{k} = {v:.3g}" for k, v in chosen["all_cells"]["values"].items())
        + "; over the leave-one-out folds the values ranged "
        + ", ".join(
            f"{k} {r['min']:.3g}-{r['max']:.3g}" for k, r in chosen["fold_values_range"].items()
        )
        + f". Fit wall time {fit['wall_s']:.0f} s.",
        "",
    ]
    return lines
