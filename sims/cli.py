"""The ``fpid`` command line: one entry point, one subcommand per job.

It sets up the CPU first (one XLA device per core and the code generation flags,
``fpid_jax.parallel``); subcommands import their jobs lazily, so ``fpid --help`` is fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import optimise.drivers as op
from optimise.drivers import DEFAULT_METHOD as PARETO_DEFAULT
from optimise.drivers import DEFAULT_SPACE as PARETO_SPACE
from optimise.drivers import METHODS as PARETO_METHODS

from .cli_types import alpha_list, frozen_pairs, merged_frozen, tune_frozen
from .inputs import (
    check_out_files,
    check_seed,
    float_arg,
    int_arg,
    one_line,
    os_error_line,
    out_path,
    resolve_calibration,
)
from .options import FlightOptions, add_flight_arguments


def _cmd_pareto(args) -> int:
    from .pareto import run

    run(
        args.out,
        budget=args.budget,
        method=args.method,
        opt_seeds=args.opt_seeds,
        eval_seeds=args.eval_seeds,
        flight=FlightOptions.from_args(args),
        frozen=merged_frozen(args.frozen),
        seed=args.seed,
        progress=not args.quiet,
        population=args.population,
        space=args.space,
        export_knob=args.export_knob,
    )
    return 0


def _cmd_tune(args) -> int:
    from optimise.tune import Goal

    from .tune import run

    given = [
        (k, v)
        for k, v in (("weight", args.weight), ("max_tv", args.max_tv), ("max_rmse", args.max_rmse))
        if v is not None
    ]
    kind, value = given[0] if given else ("weight", 0.5)
    run(
        args.out,
        start=args.start,
        goal=Goal(kind, value),
        steps=args.steps,
        learning_rate=args.learning_rate,
        opt_seeds=args.opt_seeds,
        eval_seeds=args.eval_seeds,
        flight=FlightOptions.from_args(args),
        frozen=merged_frozen(args.frozen),
        mode=args.mode,
        constraint=args.constraint,
        method=args.method,
        margin_se=args.margin_se,
        progress=not args.quiet,
    )
    return 0


def _cmd_surfaces(args) -> int:
    from .surfaces import write_surfaces

    for path in write_surfaces(args.out, args.alphas):
        print(f"wrote {path}")
    return 0


def _cmd_bench(args) -> int:
    import importlib

    from .bench import BENCHMARKS

    module = importlib.import_module(f"sims.bench.{BENCHMARKS[args.name][0]}")
    return module.main(args.rest, prog=f"fpid bench {args.name}")


def _cmd_fly(args) -> int:
    from .fly import build_controller, run

    check_seed("--seed", args.seed)
    given = [
        f"--{k.replace('_', '-')}"
        for k in (*_FLY_GAINS, *_FLY_ALPHAS, "controller")
        if getattr(args, k) is not None
    ]
    if args.curves is not None:
        from .fly import curves_controller_of

        if given:  # the file's tables fly; an option beside them would be ignored
            raise ValueError(
                f"--curves flies the tables of {args.curves}; {given[0]} is not allowed with it"
            )
        controller, label = curves_controller_of(args.curves)
    else:
        for k, v in {**_FLY_GAINS, **dict.fromkeys(_FLY_ALPHAS, 0.5), "controller": "sit2"}.items():
            setattr(args, k, v if getattr(args, k) is None else getattr(args, k))
        controller = build_controller(
            args.controller, args.k_p, args.k_i, args.k_d, args.alpha_p, args.alpha_i, args.alpha_d
        )
        label = (
            f"SI-IT2-FPID (a_p={args.alpha_p:g}, a_i={args.alpha_i:g}, a_d={args.alpha_d:g})"
            if args.controller == "sit2"
            else {"t1": "T1-FPID", "pid": "PID"}[args.controller]
        )
    flight = FlightOptions.from_args(args).check()
    record = run(args.out, controller, flight, args.seed, label)
    if record["status"] != "ok":
        print(
            f"fpid fly: warning: the flight {record['status']} (metrics are inf); see "
            f"{args.out / 'xyz.png'}",
            file=sys.stderr,
        )
    return 0


def _cmd_paper(args) -> int:
    from .paper import check_options, run

    check_options(args.out, args.seeds, args.seconds)
    fits = args.calibrate or args.calibrate_wind
    if fits and args.calibration is not None:  # a named file is checked before a fit too
        resolve_calibration(args.calibration)
    if args.calibrate_wind:
        from .calibrate_wind import check_options as check_wind_fit

        check_wind_fit(args.wind_global_points, args.wind_local_points, args.calibration_seeds)
        if str(args.calibration) == "none" and not args.calibrate:
            raise ValueError(
                "--calibrate-wind fits the wind on a calibration; --calibration "
                "none has none (give a file or leave the default)"
            )
    calibration = args.calibration
    if args.calibrate:
        from .calibrate import fit_and_write as fit_vehicle

        calibration = fit_vehicle(
            args.out / "calibration.json",
            args.global_points,
            args.local_points,
            args.calibration_seeds,
        )
    if args.calibrate_wind:
        from .calibrate_wind import fit_and_write

        calibration = fit_and_write(
            args.out / "calibration.json",
            calibration,
            args.wind_global_points,
            args.wind_local_points,
            args.calibration_seeds,
            args.seconds,
        )
    run(args.out, calibration, n_seeds=args.seeds, seconds=args.seconds)
    return 0


# fpid paper's fits: (flag, type, default, help).
_FIT_OPTIONS = (
    (
        "--calibrate",
        bool,
        None,
        "fit the calibration on Tables I-II first (writes OUT/calibration.json)",
    ),
    (
        "--global-points",
        int_arg,
        384,
        "calibration: random candidates over the whole box (default: 384)",
    ),
    (
        "--local-points",
        int_arg,
        128,
        "calibration: candidates per round around the best one (default: 128)",
    ),
    ("--calibration-seeds", int_arg, 6, "calibration: seeds per candidate and cell (default: 6)"),
    (
        "--calibrate-wind",
        bool,
        None,
        "then fit the lab's wind on Tables III-IV with "
        "cross-validation over the cells, choose the wind model by its out-of-fold score (writes "
        "OUT/calibration.json with the wind added)",
    ),
    (
        "--wind-global-points",
        int_arg,
        512,
        "wind fit: random candidates per model over its box (default: 512)",
    ),
    (
        "--wind-local-points",
        int_arg,
        96,
        "wind fit: candidates per local round of each fold (default: 96)",
    ),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fpid",
        description="Batched simulation and optimisation of SI-IT2 fuzzy PID "
        "quadcopter controllers (JAX).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _pareto_parser(sub)
    _tune_parser(sub)
    _surfaces_parser(sub)
    _fly_parser(sub)
    _paper_parser(sub)
    _sweep_parser(sub)
    _bench_parser(sub)
    return parser


def _pareto_parser(sub) -> None:
    p = sub.add_parser(
        "pareto",
        help="the RMSE/TV trade-off over gains and FOU parameters, robust over wind",
        description="Optimise the trade-off between tracking error (RMSE, eq. 10) and control "
        "effort (TV, eq. 11), mean over --opt-seeds wind seeds of the paper's wind scenario, "
        "over a controller family (--space; the paper's k_p, k_i, k_d, alpha_p, alpha_i, alpha_d "
        "by default); fly the front and the paper's PS-1..PS-9, PID and T1-FPID on --eval-seeds "
        "held-out seeds. Writes front.csv, archive.csv, pareto.png, hv_history.png, "
        "curves.yaml/.json (knee, lowest RMSE, lowest TV as control-curve tables), for the "
        "paper's space controllers.yaml/.json (ROS keys), and summary.json into --out; with "
        "--method psl --export-knob N also knob.yaml/.json/.csv.",
    )
    p.add_argument(
        "--method",
        choices=PARETO_METHODS,
        default=PARETO_DEFAULT,
        help=f"optimiser (default: {PARETO_DEFAULT}, chosen by fpid bench pareto)",
    )
    p.add_argument(
        "--budget",
        type=int_arg,
        default=None,
        help=f"simulated flights of the optimisation (default: {op.FORWARD_BUDGET}; "
        f"{op.DERIVATIVE_BUDGET} for {', '.join(op.GRADIENT_METHODS)})",
    )
    p.add_argument(
        "--population",
        type=int_arg,
        default=None,
        help="even batch size in [4, 4096] (default: 64)",
    )
    p.add_argument("--opt-seeds", type=int_arg, default=4, help="optimisation seeds (default: 4)")
    p.add_argument("--eval-seeds", type=int_arg, default=10, help="held-out seeds (default: 10)")
    add_flight_arguments(p)
    p.add_argument(
        "--space",
        default=PARETO_SPACE,
        help="controller family searched: paper (the six parameters), per-axis (12: "
        "x/y and z apart) or fou<N> (gains and N-set IT2 terms, odd N, e.g. fou5); "
        f"default {PARETO_SPACE}, chosen by fpid bench spaces",
    )
    p.add_argument(
        "--export-knob",
        type=int_arg,
        default=None,
        metavar="N",
        help="with --method psl: the learnt front's controllers at N trade-offs "
        "(knob.yaml/.json, knob.csv)",
    )
    p.add_argument(
        "--frozen",
        type=frozen_pairs,
        action="append",
        default=None,
        help="parameters held fixed, e.g. alpha_i=0.5,k_i=0.1",
    )
    p.add_argument("--seed", type=int_arg, default=0, help="optimiser seed (default: 0)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument(
        "--out",
        type=out_path,
        default=Path("results/pareto"),
        help="output folder (default: results/pareto)",
    )
    p.set_defaults(func=_cmd_pareto)


def _tune_parser(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="tune one controller against a weight or a budget (CMA-ES or gradients)",
        description="Start from one controller (the paper's PS-5 by default) and minimise a "
        "goal over RMSE (eq. 10) and TV (eq. 11), means over --opt-seeds wind seeds: a weight, "
        "or a budget on one objective kept with a margin of --margin-se standard errors. By CMA-ES "
        "(default: a population of 16 a generation, feasibility first) or by gradient steps "
        "through the flights (--method gradient: exact, or smoothed differences on long "
        "flights, where exact ones follow chaotic detail; a weight by Adam, a budget by a "
        "projected step, --constraint). The start and the tuned controller are then flown on "
        "--eval-seeds held-out seeds. Writes tuned.yaml/tuned.json (keys of the authors' ROS "
        "dynamic_reconfigure), tuning.png (goal against step or generation; the path in the "
        "RMSE-TV plane over the paper's configurations and the committed fpid pareto front) "
        "and summary.json into --out.",
    )
    p.add_argument(
        "--start",
        default="PS-5",
        help="PS-1..PS-9 (the six parameters searched), PID or T1-FPID (their "
        "three gains), or FILE:NAME, an entry of a controllers.yaml/.json (e.g. "
        "results/pareto/controllers.yaml:knee); default PS-5",
    )
    goal = p.add_mutually_exclusive_group()
    goal.add_argument(
        "--weight",
        type=float_arg,
        default=None,
        help="minimise (1-W) RMSE/RMSE0 + W TV/TV0, W in [0, 1] (the default, W = 0.5)",
    )
    goal.add_argument(
        "--max-tv", type=float_arg, default=None, help="minimise RMSE subject to TV <= X"
    )
    goal.add_argument(
        "--max-rmse", type=float_arg, default=None, help="minimise TV subject to RMSE <= X metres"
    )
    p.add_argument(
        "--method",
        choices=["cmaes", "gradient"],
        default="cmaes",
        help="CMA-ES (evosax, 16 candidates a generation; the default: it reaches "
        "a budgeted goal sooner and further, fpid bench tune-race) or gradient "
        "steps through the flights; the same goal, budget margin and choice",
    )
    p.add_argument(
        "--steps",
        type=int_arg,
        default=60,
        help="gradient steps or CMA-ES generations (default: 60)",
    )
    p.add_argument(
        "--margin-se",
        type=float_arg,
        default=2.0,
        help="a budget is kept on the optimisation seeds with this many standard "
        "errors of their mean to spare, in [0, 10] (default: 2; smaller reaches "
        "closer to the budget, at more risk of passing it on other seeds)",
    )
    p.add_argument(
        "--learning-rate",
        type=float_arg,
        default=None,
        help="Adam step size in the unconstrained coordinates (default: 0.05)",
    )
    p.add_argument("--opt-seeds", type=int_arg, default=32, help="optimisation seeds (default: 32)")
    p.add_argument("--eval-seeds", type=int_arg, default=10, help="held-out seeds (default: 10)")
    add_flight_arguments(p)
    p.add_argument(
        "--frozen",
        type=tune_frozen,
        action="append",
        default=None,
        help="parameters held fixed: NAME (at the start's value) or NAME=VALUE, "
        "e.g. alpha_i,k_i=0.1",
    )
    p.add_argument(
        "--mode",
        choices=["forward", "reverse", "smoothed"],
        default=None,
        help="gradient: exact in forward or reverse mode, or smoothed central "
        "differences (default: smoothed for flights over 30 s, else forward up to 8 "
        "free parameters; fpid bench gradient-quality)",
    )
    p.add_argument(
        "--constraint",
        choices=["projected", "lagrangian"],
        default=None,
        help="how a budget is kept: a projected step on the linearised budget "
        "(default) or Adam on an augmented Lagrangian (the earlier method; "
        "optimise.tune, fpid bench tune)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.add_argument(
        "--out",
        type=out_path,
        default=Path("results/tune"),
        help="output folder (default: results/tune)",
    )
    p.set_defaults(func=_cmd_tune)


def _surfaces_parser(sub) -> None:
    p = sub.add_parser(
        "surfaces",
        help="plot the control curves (Fig. 5) and control surfaces (Fig. 6)",
        description="Plot the SI-IT2-FLC control curves phi(sigma; alpha) against the identity "
        "(Fig. 5) and the control surfaces phi(sigma_p; alpha_p) + phi(sigma_d; alpha_d) for "
        "every pair of alphas (Fig. 6, panels PS-1..PS-n^2). Writes fig5_control_curves.png and "
        "fig6_control_surfaces.png into --out.",
    )
    p.add_argument(
        "--alphas",
        type=alpha_list,
        default=[0.25, 0.5, 0.75],
        help="comma-separated FOU parameters in (0, 1) (default: 0.25,0.5,0.75)",
    )
    p.add_argument(
        "--out",
        type=out_path,
        default=Path("results/figures"),
        help="output folder (default: results/figures)",
    )
    p.set_defaults(func=_cmd_surfaces)


_FLY_GAINS = {"k_p": 2.0, "k_i": 0.1, "k_d": 0.6}  # the paper's gains
_FLY_ALPHAS = ("alpha_p", "alpha_i", "alpha_d")


def _fly_parser(sub) -> None:
    p = sub.add_parser(
        "fly",
        help="fly one flight, print its metrics, plot it",
        description="Simulate one flight of a controller on a trajectory (default: the "
        "paper's eight waypoints, 80 s) and print its metrics (RMSE eq. 10, total variation "
        "eq. 11, per-axis RMSE, maximum error, saturation, status). Writes xyz.png (x, y, z "
        "against time), path3d.png (3-D path) and metrics.json into --out.",
    )
    p.add_argument(
        "--controller",
        choices=["sit2", "t1", "pid"],
        default=None,
        help="SI-IT2-FPID, T1-FPID or PID (default: sit2)",
    )
    for name, default in _FLY_GAINS.items():
        p.add_argument(
            f"--{name.replace('_', '-')}",
            type=float_arg,
            default=None,
            help=f"gain in [0, 10] (default: the paper's {default})",
        )
    for name in _FLY_ALPHAS:
        p.add_argument(
            f"--{name.replace('_', '-')}",
            type=float_arg,
            default=None,
            help="FOU parameter in (0, 1) (default: 0.5)",
        )
    p.add_argument(
        "--curves",
        default=None,
        metavar="FILE:NAME",
        help="fly an entry of a curves file (curves.yaml/.json or knob.yaml/.json "
        "of fpid pareto: control-curve tables and gains) instead of the options above",
    )
    add_flight_arguments(p, wind="wind")
    p.add_argument(
        "--seed", type=int_arg, default=0, help="wind and sensor-noise seed (default: 0)"
    )
    p.add_argument(
        "--out",
        type=out_path,
        default=Path("results/fly"),
        help="output folder (default: results/fly)",
    )
    p.set_defaults(func=_cmd_fly)


def _paper_parser(sub) -> None:
    p = sub.add_parser(
        "paper",
        help="reproduce the paper's Tables I-IV and Figs. 8-11 in simulation",
        description="Fly PS-1..PS-9, the PID and the T1-FPID with the paper's gains on the "
        "paper's trajectory, without and with wind, --seeds flights each, in one batched call; "
        "compare with the paper's tables. Writes tables.csv, tables.md (Tables I-IV side by "
        "side with the paper, Spearman agreement, the paper's findings checked), summary.json, "
        "fig8/fig10 (x, y, z), fig9/fig11 (3-D) and cells_spread.png into --out. With "
        "--calibrate it first chooses the control chain and fits at most six global simulator "
        "parameters to Tables I-II, and writes calibration.json.",
    )
    p.add_argument("--seeds", type=int_arg, default=10, help="flights per cell (default: 10)")
    p.add_argument(
        "--seconds",
        type=float_arg,
        default=None,
        help="fly only the first SECONDS of the 80 s trajectory (quick runs)",
    )
    p.add_argument(
        "--out",
        type=out_path,
        default=Path("results/paper"),
        help="output folder (default: results/paper)",
    )
    p.add_argument(
        "--calibration",
        type=Path,
        default=None,
        help="calibration JSON (default: the one shipped in the package, or with "
        "--calibrate the fresh OUT/calibration.json; 'none': the literature values)",
    )
    for flag, kind, default, text in _FIT_OPTIONS:
        p.add_argument(
            flag,
            **({"action": "store_true"} if kind is bool else {"type": kind, "default": default}),
            help=text,
        )
    p.set_defaults(func=_cmd_paper)


def _sweep_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        add_help=False,
        help="large parameter sweeps from a TOML config: chunked, resumable, all cores, many "
        "machines; writes manifest.json, chunks/, flights.parquet, configs.parquet "
        "('fpid sweep --help'; 'fpid sweep plot OUT' for heatmaps and the RMSE-TV scatter)",
    )
    p.add_argument(
        "rest", nargs=argparse.REMAINDER, help="the sweep's own options ('fpid sweep --help')"
    )


def _bench_parser(sub) -> None:
    from .bench import BENCHMARKS

    p = sub.add_parser(
        "bench",
        help="measure this machine ('fpid bench NAME --help' for its options)",
        description="Run a benchmark on this machine; it writes its record (JSON) into --out "
        "(default $XDG_DATA_HOME/fpid-jax/bench, which a sweep's estimate reads). The experiments "
        "on the project itself are the lab's, in a checkout: 'python -m lab --help'. "
        + "; ".join(f"'{name}': {text}" for name, (_, text) in BENCHMARKS.items())
        + ".",
    )
    p.add_argument(
        "name", choices=BENCHMARKS, metavar="NAME", help=f"which benchmark: {', '.join(BENCHMARKS)}"
    )
    p.add_argument(
        "rest",
        nargs=argparse.REMAINDER,
        help="the benchmark's own options ('fpid bench NAME --help')",
    )
    p.set_defaults(func=_cmd_bench)


def _outputs(command: str) -> tuple[str, ...]:
    """The files a job writes into its --out folder (its module's ``OUTPUTS``)."""
    import importlib

    module = {
        "pareto": "sims.pareto.job",
        "tune": "sims.tune",
        "surfaces": "sims.surfaces",
        "fly": "sims.fly",
        "paper": "sims.paper",
    }[command]
    return importlib.import_module(module).OUTPUTS


def _use_compilation_cache() -> None:
    """A persistent XLA compilation cache for every run (``JAX_COMPILATION_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/fpid-jax/xla``): a second run skips the first's compilations."""
    import jax

    cache = os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fpid-jax" / "xla"
    )
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


def main(argv=None) -> int:
    from fpid_jax.parallel import use_all_cpu_cores

    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    if args.command == "sweep":
        # The sweep parses its own options (before and after the config, 'plot') and chooses
        # its own layout (worker processes, or one process with a device per core): before
        # JAX starts here.
        from .sweep import main as sweep_main

        return sweep_main(args.rest, prog="fpid sweep")
    use_all_cpu_cores()
    _use_compilation_cache()
    try:
        if hasattr(args, "out"):  # a job writes into --out (a benchmark checks its own)
            check_out_files("--out", args.out, _outputs(args.command))
        return args.func(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"fpid {args.command}: error: {one_line(err)}", file=sys.stderr)
        return 2
    except OSError as err:  # a path the checks could not foresee (a name too long, a loop)
        print(f"fpid {args.command}: error: {os_error_line(err)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
