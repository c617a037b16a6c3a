"""When are exact gradients through a flight useful? The seed-averaged forward-mode gradient
against a smoothed finite-difference gradient, by flight length, seed count and region.

For random points of the paper's search space (uniform in its box, "typical") and of its
aggressive corner (alpha_p and alpha_d in [0.01, 0.2], k_p in [3, 8], k_d in [0.2, 1]: the
limit cycles of PS-1 and PS-3), on the wind scenario ``fpid pareto`` and ``fpid tune`` fly
(with their calibration), flights of 10 to 80 s and 16 wind seeds: the exact gradient of each
flight's RMSE and TV with respect to the six unconstrained coordinates (forward mode, one
call per length gives every flight's), averaged over k = 1, 2, 4, 8, 16 seeds (disjoint
groups of the 16), is compared with the central difference of the 16-seed mean objective
(common random numbers) at steps h = 0.01 and 0.1 in the unconstrained coordinates, the
gradient of the objective smoothed over the step. Recorded per region, length, objective
and k: the median over points and groups of the cosine and of the relative error
``|AD - FD| / |FD|``, for the plain mean over seeds and for a clipped mean (each flight's
gradient clipped to the median norm of its group first); per region and length the spread
of the per-seed gradients ``|std over seeds| / |mean over seeds|``; and the cosine of a
one-tangent forward gradient (Baydin et al. 2022: ``(g . v) v`` with v standard normal, from
the same Jacobian) with the FD gradient. Points with a failed flight at a length are left
out there (counted).

``fpid bench gradient-quality`` writes ``results/bench/gradient_quality.json`` and
``results/bench/gradient_quality.png``.
"""

from __future__ import annotations

import sys

if __name__ == "__main__":  # two host devices and the flags, before JAX starts
    from fpid_jax.parallel import use_all_cpu_cores

    use_all_cpu_cores(2)

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

__all__ = ["aggressive_points", "measure", "run"]

SEEDS = 16
GROUPS = (1, 2, 4, 8, 16)
LENGTHS = (10.0, 20.0, 40.0, 80.0)
STEPS = (0.01, 0.1)
OBJECTIVES = ("rmse", "tv")


def aggressive_points(space, key, n):
    """``n`` unconstrained points of the aggressive corner (see the module docstring)."""
    import jax
    import jax.numpy as jnp

    import fpid_jax as fj
    import optimise as op

    u = jax.random.uniform(key, (6, n))
    g = fj.FPIDGains(k_p=3 + 5 * u[0], k_i=0.05 + 0.2 * u[1], k_d=0.2 + 0.8 * u[2],
                     alpha_p=0.01 + 0.19 * u[3], alpha_i=0.05 + 0.9 * u[4],
                     alpha_d=0.01 + 0.19 * u[5])
    return op.from_params(space, jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), g))


def _clipped_mean(groups):
    """Mean over the seed axis (-2) of per-seed gradients whose norms are first clipped to
    the median norm of their group: a few flights whose gradients explode cannot dominate."""
    norm = np.linalg.norm(groups, axis=-1, keepdims=True)
    cap = np.median(norm, axis=-2, keepdims=True)
    return (groups * np.minimum(1.0, cap / np.maximum(norm, 1e-300))).mean(axis=-2)


def _cos(a, b):
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    return np.sum(a * b, axis=-1) / np.maximum(na * nb, 1e-300)


def _compare(g, fd: dict, r: str, length: float, rng, rows, spread, forward_gradient):
    """The gradients ``g`` (c, 2, S, d) of one region and flight length against the smoothed
    differences ``fd[h]`` (c, 2, d): seed spread, cosines and errors by seed groups and
    estimators, and the one-tangent forward gradient; appended to the three lists."""
    d = g.shape[-1]
    mean = g.mean(axis=2)
    spread.append({"region": r, "flight_s": length, "points": int(g.shape[0]),
                   **{f"{o}_seed_spread": float(np.median(
                       np.linalg.norm(g[:, j].std(axis=1), axis=-1)
                       / np.maximum(np.linalg.norm(mean[:, j], axis=-1), 1e-300)))
                      for j, o in enumerate(OBJECTIVES)}})
    for h in STEPS:
        ref = fd[h]  # (c, 2, d)
        for k in GROUPS:
            groups = g.reshape(g.shape[0], 2, SEEDS // k, k, d)
            for est_name, ad in (("mean", groups.mean(axis=3)),
                                 ("clipped", _clipped_mean(groups))):
                for j, o in enumerate(OBJECTIVES):
                    cos = _cos(ad[:, j], ref[:, j, None])
                    rel = (np.linalg.norm(ad[:, j] - ref[:, j, None], axis=-1)
                           / np.maximum(np.linalg.norm(ref[:, j, None], axis=-1),
                                        1e-300))
                    rows.append({"region": r, "flight_s": length, "fd_step": h,
                                 "seeds": k, "estimator": est_name, "objective": o,
                                 "points": int(g.shape[0]),
                                 "cosine_median": float(np.median(cos)),
                                 "cosine_q25": float(np.quantile(cos, 0.25)),
                                 "relative_error_median": float(np.median(rel))})
        # one-tangent forward gradient from the 16-seed gradient, 8 draws per point
        v = rng.standard_normal((8,) + mean.shape[:1] + (d,))
        for j, o in enumerate(OBJECTIVES):
            est = np.sum(mean[None, :, j] * v, -1, keepdims=True) * v
            forward_gradient.append({
                "region": r, "flight_s": length, "fd_step": h, "objective": o,
                "cosine_median": float(np.median(_cos(est, ref[None, :, j])))})


def _differences(mean_fn, z, sc, d: int):
    """Central differences of the mean objectives at every step of STEPS:
    ``({h: (c, 2, d)}, ok (c,))``, ok False where a shifted flight failed."""
    import jax.numpy as jnp

    fd, ok = {}, np.ones(z.shape[0], bool)
    for h in STEPS:
        shifted = z[:, None, :] + h * jnp.concatenate([jnp.eye(d), -jnp.eye(d)])[None]
        objs, n_failed = (np.asarray(a) for a in mean_fn(shifted.reshape(-1, d), sc))
        objs = objs.astype(np.float64).reshape(z.shape[0], 2, d, 2)
        fd[h] = np.moveaxis((objs[:, 0] - objs[:, 1]) / (2 * h), -1, 1)  # (C, 2, d)
        ok &= np.all(np.asarray(n_failed).reshape(z.shape[0], 2 * d) == 0, axis=1)
    return fd, ok


def measure(n_typical: int = 32, n_aggressive: int = 16, lengths=LENGTHS,
            calibration: Path | None = None) -> dict:
    import jax
    import jax.numpy as jnp

    import optimise as op
    from fpid_jax import sensitivity as se
    from fpid_jax.batch import flights
    from fpid_jax.metrics import STATUS_OK

    from ..options import FlightOptions

    flight = FlightOptions(calibration=calibration).check()
    space = op.SearchSpace()
    z = jnp.concatenate([op.sample(space, jax.random.key(1), n_typical),
                         aggressive_points(space, jax.random.key(2), n_aggressive)])
    region = np.array(["typical"] * n_typical + ["aggressive"] * n_aggressive)
    n, d = z.shape
    seeds = jnp.arange(SEEDS)

    def per_flight(z, sc):  # (C, 2 S): RMSE of every seed, then TV of every seed
        m = flights(sc, op.to_params(space, z), seeds, False)
        ok = m.status == STATUS_OK
        return jnp.concatenate([jnp.where(ok, m.rmse, jnp.nan),
                                jnp.where(ok, m.tv, jnp.nan)], axis=-1)

    def mean_objectives(z, sc):
        return op.objectives_from_metrics(flights(sc, op.to_params(space, z), seeds, False))

    jac_fn = jax.jit(lambda z, sc: se.value_and_jacobian(per_flight, z, sc))
    mean_fn = jax.jit(mean_objectives)
    rng = np.random.default_rng(0)
    rows, spread, forward_gradient, excluded = [], [], [], {}
    for length in lengths:
        sc = flight.first(float(length)).scenario()
        values, jac = (np.asarray(a, np.float64) for a in jac_fn(z, se.for_gradients(sc)))
        grads = jac.reshape(n, 2, SEEDS, d)  # (C, 2S, d) -> per-flight gradients
        ok = np.all(np.isfinite(values), axis=1) & np.all(np.isfinite(grads), axis=(1, 2, 3))
        excluded[str(length)] = {r: int(np.sum(~ok & (region == r)))
                                 for r in ("typical", "aggressive")}
        fd, fd_ok = _differences(mean_fn, z, sc, d)
        ok &= fd_ok
        for r in ("typical", "aggressive"):
            sel = ok & (region == r)
            if sel.any():
                _compare(grads[sel], {h: fd[h][sel] for h in STEPS}, r, length, rng, rows,
                         spread, forward_gradient)
        print(f"{length:g} s done", file=sys.stderr, flush=True)
    return {"points": {"typical": n_typical, "aggressive": n_aggressive}, "seeds": SEEDS,
            "calibration": flight.calibration, "calibration_file": flight.calibration_label,
            "excluded_points": excluded, "agreement": rows, "seed_spread": spread,
            "forward_gradient": forward_gradient}


def figure(record: dict, path: Path) -> None:
    from ..files import write_png_atomic
    from ..plots import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    rows = record["agreement"]
    for ax, r in zip(axes[:2], ("typical", "aggressive"), strict=True):
        for i, length in enumerate(sorted({x["flight_s"] for x in rows})):
            for o, ls in (("rmse", "-"), ("tv", "--")):
                pts = sorted((x["seeds"], x["cosine_median"]) for x in rows
                             if x["region"] == r and x["flight_s"] == length
                             and x["objective"] == o and x["fd_step"] == 0.1
                             and x["estimator"] == "mean")
                if pts:
                    ax.plot(*zip(*pts, strict=True), ls, marker="o", ms=3, c=f"C{i}",
                            label=f"{length:g} s, {o.upper()}")
        ax.set_xscale("log", base=2)
        ax.set_ylim(-1.02, 1.02)
        ax.axhline(0.9, c="0.7", lw=0.6, ls=":")
        ax.set_xlabel("seeds averaged")
        ax.set_ylabel("median cosine with the smoothed FD gradient (h = 0.1)")
        ax.set_title(f"{r} points")
        ax.legend(fontsize=7, ncol=2)
    ax = axes[2]
    for r, m in (("typical", "o"), ("aggressive", "s")):
        pts = sorted((x["flight_s"], x["rmse_seed_spread"], x["tv_seed_spread"])
                     for x in record["seed_spread"] if x["region"] == r)
        if pts:
            t, a, b = zip(*pts, strict=True)
            ax.plot(t, a, "-" + m, label=f"{r}, RMSE")
            ax.plot(t, b, "--" + m, label=f"{r}, TV")
    ax.set_yscale("log")
    ax.set_xlabel("flight length (s)")
    ax.set_ylabel("|std over seeds| / |mean| of the per-flight gradient")
    ax.set_title("spread of one flight's gradient over wind seeds")
    ax.legend(fontsize=7)
    fig.suptitle("Exact (forward-mode) gradients through flights against smoothed finite "
                 "differences (python -m sims.bench.gradient_quality)", fontsize=10)
    fig.tight_layout()
    write_png_atomic(path, fig)
    plt.close(fig)


def run(out: Path, n_typical: int, n_aggressive: int) -> dict:
    from .records import write_bench_record

    record = measure(n_typical, n_aggressive)
    write_bench_record(out, "gradient-quality", __doc__, **record)
    figure(record, out.with_suffix(".png"))
    return record


def main(argv=None, prog: str = "fpid bench gradient-quality") -> int:
    from .records import add_out_argument, record_file

    p = argparse.ArgumentParser(prog=prog, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--typical", type=int, default=32, help="random points (default 32)")
    p.add_argument("--aggressive", type=int, default=16,
                   help="points of the aggressive corner (default 16)")
    add_out_argument(p, "gradient_quality.json")
    args = p.parse_args(argv)
    if args.typical < 1 or args.aggressive < 1:
        p.error("--typical and --aggressive must be at least 1")
    args.out = record_file(p, args.out, "gradient_quality.json")
    record = run(args.out, args.typical, args.aggressive)
    for x in record["agreement"]:
        if x["fd_step"] == 0.1 and x["seeds"] in (1, 16):
            print(f"{x['region']:>10} {x['flight_s']:>4g} s {x['objective']:>4} "
                  f"{x['estimator']:>7} "
                  f"{x['seeds']:>2} seeds: cosine {x['cosine_median']:.3f}, rel. error "
                  f"{x['relative_error_median']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
