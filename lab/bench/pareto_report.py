"""The table and figure of ``python -m lab pareto`` (``results/pareto/compare.md`` and
``compare.png``), made from its record alone, so both can be made again without flying."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sims.files import write_png_atomic, write_text_atomic

__all__ = ["render"]


def _table(summary: dict) -> list[str]:
    lines = [
        "| method | runs | held-out HV mean ± std [min, max] | optimisation-seed HV mean | "
        "wall s (median) | flights/s | runs dominating all 11 |",
        "|---|---|---|---|---|---|---|",
    ]
    for method, s in sorted(summary.items(), key=lambda kv: -kv[1]["hv_heldout"]["mean"]):
        h = s["hv_heldout"]
        lines.append(
            f"| {method} | {s['runs']} | {h['mean']:.2f} ± {h['std']:.2f} "
            f"[{h['min']:.2f}, {h['max']:.2f}] | {s['hv_opt']['mean']:.2f} | "
            f"{s['wall_s']['median']:.1f} | {s['flights_per_s']['median']:.0f} | "
            f"{s['runs_strictly_dominating_all']}/{s['runs']} |"
        )
    return lines


def _gradient_cost(summary: dict) -> str:
    if "gradient" not in summary or "random" not in summary:
        return ""
    ratio = (
        summary["random"]["flights_per_s"]["median"]
        / summary["gradient"]["flights_per_s"]["median"]
    )
    return (
        f" Measured here, one costs {ratio:.1f} forward flights of wall time (flights/s of "
        "random search over those of the gradient method)."
    )


def _pairs_text(v: dict) -> str:
    n = v.get("wall_pairs", 0)
    return (
        f"over {n} seeds run side by side" if n else "of the medians; no seed was run side by side"
    )


def _markdown(record: dict) -> str:
    cfg, t = record["config"], record["targets"]
    lines = [
        "# Optimisers compared at equal budgets",
        "",
        f"Made by `{'`, then `'.join(record['commands'])}` on "
        f"{record['machine']['cpu_count']} CPU cores ({len(record['machine']['devices'])} JAX "
        f"devices); each command reuses the runs already in the record "
        f"`{cfg['out_json']}` and adds the missing ones.",
        "",
        f"Scenario: the paper's wind scenario ({cfg['seconds']:g} s), calibrated by "
        f"`{cfg['calibration_file']}`. Objectives: mean over {cfg['opt_seeds']} optimisation "
        f"wind seeds of RMSE (eq. 10, m) and TV (eq. 11). Each front is flown again on "
        f"{cfg['eval_seeds']} held-out seeds; hypervolume (HV, m x TV) against the reference "
        f"point RMSE {record['hv_reference'][0]:.4g} m, TV {record['hv_reference'][1]:.4g} "
        f"(1.1 x the worst of the paper's eleven configurations on the held-out seeds), whose "
        f"own HV is {record['hv_paper']:.2f}.",
        "",
        f"## Budget {cfg['budget']} flights (runs: optimiser seeds 0, 1, ...)",
        "",
        *_table(record["summary"]),
        "",
        "Wall time is the optimisation alone, after every batch shape was compiled. A gradient "
        "flight (forward and adjoint) counts as one flight." + _gradient_cost(record["summary"]),
        "",
    ]
    for b, summary in record.get("summary_long", {}).items():
        lines += [f"## {int(b) / cfg['budget']:g}x budget ({b} flights)", "", *_table(summary), ""]
    lines += ["## Targets", ""]
    if "dominates_paper" in t:
        d, h = t["dominates_paper"], t["hv_fraction_of_best"]
        b = t["best_hv_heldout"]
        lines += [
            f"- Default method `{t['default_method']}`: its held-out front strictly dominates "
            f"all eleven paper configurations in {d['runs_met']}/{d['runs']} runs "
            f"({'met' if d['met'] else 'NOT met'}).",
            f"- Its mean held-out HV is {100 * h['mean']:.1f} % (worst run "
            f"{100 * h['worst_run']:.1f} %) of the best HV of any run, {b['hv_heldout']:.2f} "
            f"({b['method']}, budget {b['budget']}, seed {b['seed']}); target "
            f"{100 * h['target']:.0f} % ({'met' if h['met'] else 'NOT met'}).",
        ]
    if "versus_pymoo" in t:
        v = t["versus_pymoo"]
        lines.append(
            f"- Against pymoo's NSGA-II at equal budget: HV difference "
            f"{v['hv_mean_difference']:+.2f} (standard error {v['hv_difference_se']:.2f}), "
            f"median wall-time ratio {v['wall_median_ratio']:.2f} "
            f"({_pairs_text(v)}): "
            f"{'met' if v['met'] else 'NOT met'} (better on one, not worse on the other; the "
            "rule is in `sims/bench/pareto.py`)."
        )
        for hv in t.get("versus_pymoo_halves", []):
            lines.append(
                f"  - Seeds {hv['seeds'][0]}-{hv['seeds'][1]} alone: HV difference "
                f"{hv['hv_mean_difference']:+.2f} (standard error {hv['hv_difference_se']:.2f}), "
                f"wall-time ratio {hv['wall_median_ratio']:.2f} ({_pairs_text(hv)})."
            )
    lines += ["", "![hypervolume and fronts per method](compare.png)", ""]
    return "\n".join(lines)


def _figure(path: Path, record: dict) -> None:
    from sims.plots import pyplot

    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5))
    budget = record["config"]["budget"]
    runs = record["runs"]
    colours = {m: f"C{i}" for i, m in enumerate(dict.fromkeys(r["method"] for r in runs))}
    labelled = set()
    for r in runs:
        long = r["budget"] != budget
        label = f"{r['method']}{' (long)' if long else ''}"
        ax1.plot(
            r["flights_history"],
            r["hv_history"],
            "--" if long else "-",
            c=colours[r["method"]],
            lw=1,
            alpha=0.8,
            label=None if label in labelled else label,
        )
        labelled.add(label)
    ax1.axhline(record["hv_paper"], c="k", ls=":", lw=1, label="paper's 11 configurations")
    ax1.set(
        xscale="log",
        xlabel="simulated flights",
        ylabel="HV of the archive front (optimisation seeds)",
        title="Hypervolume against flights, every run",
    )
    ax1.grid(alpha=0.3, which="both")
    ax1.legend(fontsize=7)
    for method, c in colours.items():  # the held-out front of each method's best run
        same = [r for r in runs if r["method"] == method and r["budget"] == budget]
        if not same:
            continue
        f = np.asarray(max(same, key=lambda r: r["hv_heldout"])["front_heldout"])
        f = f[np.argsort(f[:, 0])]
        ax2.plot(f[:, 0], f[:, 1], "-o", ms=2, lw=1, c=c, label=method)
    paper = np.array([[p["rmse"], p["tv"]] for p in record["paper"].values()])
    ok = np.all(np.isfinite(paper), axis=1)
    ax2.scatter(paper[ok, 0], paper[ok, 1], marker="^", c="k", s=30, label="paper's configs")
    ax2.set(
        xscale="log",
        yscale="log",
        xlabel="RMSE [m], held-out seeds",
        ylabel="TV, held-out seeds",
        title=f"Held-out front of each method's best run ({budget} flights)",
    )
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    write_png_atomic(path, fig)
    plt.close(fig)


def render(record: dict, out_md: Path) -> None:
    """The table ``out_md`` and ``compare.png`` beside it, from a complete record (so that
    both can be made again from ``results/bench/pareto.json`` without flying)."""
    out_md = Path(out_md)
    out_md.parent.mkdir(parents=True, exist_ok=True)
    _figure(out_md.with_name("compare.png"), record)
    write_text_atomic(out_md, _markdown(record))
