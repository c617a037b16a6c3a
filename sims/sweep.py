"""``fpid sweep``: large parameter sweeps, chunked, resumable, on every core and many machines.

A sweep flies every configuration of a design (controller gains, FOU parameters, vehicle and
wind-intensity leaves) with ``seeds`` wind/noise seeds each, in fixed-size chunks of flights,
one batched :func:`fpid_jax.simulate` call per chunk, and writes each finished chunk to disk
atomically. Killed at any moment, the same command continues where it stopped.

Config (TOML; the same options exist on the command line, where they override the file)::

    controller = "sit2"          # sit2 | t1 | pid
    seeds = 10                   # wind/noise seeds per configuration
    base_seed = 0                # flight j of every configuration uses seed base_seed + j

    [design]
    method = "grid"              # grid | random | sobol | lhs
    # n = 4096                   # number of configurations (random, sobol, lhs only)

    [parameters]                 # a number fixes a parameter; a table sweeps it
    alpha_p = { low = 0.05, high = 0.95, count = 11 }   # grid axis (count points)
    alpha_d = { values = [0.25, 0.5, 0.75] }            # grid axis (explicit values)
    alpha_i = 0.5
    # random / sobol / lhs: { low = ..., high = ... } for every swept parameter

    [scenario]
    trajectory = "paper"         # paper | hover | line | circle | figure8
    # waypoints = "route.csv"    # x, y, z, hold CSV (instead of trajectory)
    wind = "paper"               # none | paper
    # seconds = 10.0             # fly only the first SECONDS of the trajectory
    # calibration = "results/paper/calibration.json"  # from `fpid paper --calibrate`

Parameters (``PARAMETERS``): ``alpha_p, alpha_i, alpha_d`` in the open interval (0, 1)
(``sit2`` only); ``k_p, k_i, k_d`` in [0, 10]; ``mass`` in [0.3, 1.0] kg (the simulated
vehicle's; the autopilot keeps its nominal 0.5 kg, so this is a model mismatch);
``drag_scale`` in [0.1, 3] (multiplies the scenario's linear drag, calibrated or not);
``wind_scale`` in [0, 3] (multiplies the mean wind, the turbulence sigmas and the gust peak;
needs ``wind = "paper"``). Unspecified parameters keep the paper's values (k_p 2, k_i 0.1,
k_d 0.6, alphas 0.5, Bebop 2 mass, scales 1). Relative file paths (waypoints, calibration)
are taken from the current directory. Every problem is one ``ValueError`` line naming the key
and the allowed values, raised by :func:`load_config` before anything runs.

Design (:func:`design`): ``grid`` is the Cartesian product of the axes in ``PARAMETERS``
order (first slowest); ``random`` is uniform in the box (NumPy ``default_rng(base_seed)``);
``sobol`` (scrambled; powers of two keep its balance) and ``lhs`` come from
``scipy.stats.qmc`` seeded with ``base_seed``.

Chunks. Chunk c holds configurations ``[c C, (c + 1) C)`` times all seeds (``C S`` flights;
the last chunk is padded by repeating its last configuration and the padding is dropped, so
every chunk has one shape and the program compiles once). ``C S`` is a multiple of
``LANES * local devices`` (16 flights per device): each device's share of a chunk is then a
whole number of SIMD vectors and every flight is computed by the same vector code, so the
results do not depend on the chunk size, bit for bit (XLA's CPU code may give the scalar
tail of a batch slightly different float32 roundings; another CPU type may round
differently). Across device counts they agree to about 1e-6 relative: XLA optimises the
program of several devices a little differently (see ``fpid_jax.flight``).
Chunk size from the memory budget: the estimated peak
``BASE_GIB + flights * BYTES_PER_FLIGHT / 2**30`` must stay within ``memory_gib`` (default
2), with ``BASE_GIB = 0.7`` (JAX runtime, compiled program, Python, pyarrow: measured 0.55 to
0.65 GiB) and ``BYTES_PER_FLIGHT = 16 KiB`` (measured 8.5-11 KB of peak memory per flight at
2k-64k flights: the scan carry plus one 100-tick block of sensor and wind noise per flight);
on CPU a chunk is also at most ``MAX_CHUNK_FLIGHTS = 2048`` flights (``python -m
sims.bench_chunk``, results/bench/chunk.json: from 960 to 2,560 flights per device the time
per flight-tick is 44-49 ns, from 4,160 up 52-54 ns), so the default budget (divided among
the workers) does not bind there: the 1M-flight benchmark's two workers and their launcher
peaked at 1.6 GiB together; on a GPU the budget alone sets it. The chunk layout is fixed
when the folder is created; a resume uses the folder's.

Output folder::

    manifest.json              config as given, its normalised form and hash, fpid-jax version,
                               design size, chunk size, chunk list (rows, file, status), runs
    chunks/chunk_000123.parquet   one per chunk, written to a temporary name and renamed
    flights.parquet            one row per flight (config, seed, swept parameters, rmse, tv,
                               rmse_x/y/z, max_error, saturated_fraction, status)
    configs.parquet            one row per configuration (swept parameters, n_ok, mean / std /
                               worst of rmse and tv over the seeds, worst max_error, mean
                               saturated_fraction)

Flights that are not ok carry inf metrics and their status; a configuration with any failed
seed has inf mean, std and worst (never averaged over the survivors) and ``n_ok`` says how
many ended ok. The std is over seeds with ``ddof = 1`` (0 for one seed). Parquet files read
directly into pandas (``pd.read_parquet``) and polars (``pl.read_parquet``).

Resume: on start, a folder with a manifest of the same config hash continues; a chunk counts
as done if the manifest lists it as done and its file exists and reads back with the right
rows and hash (anything else is flown again, giving the same bytes); leftover temporary files
are ignored and removed at the end. A different config is refused. The manifest is updated
under an ``fcntl`` lock after every chunk, so several processes can share a folder.

Many processes: process ``p`` of ``N`` flies the chunks ``c`` with ``c % N == p`` into the
shared folder. Under ``jax.distributed`` (``--coordinator HOST:PORT --num-processes N
--process-id P``, or ``--distributed`` to let JAX detect SLURM / Open MPI / Kubernetes)
process 0 waits for every chunk and merges; the others wait for the merge. Without a
coordinator (``--num-processes N --process-id P`` only) the processes are independent and the
last to finish merges. On a cluster with a shared filesystem (SLURM example)::

    srun -N 4 --ntasks-per-node=1 fpid sweep sweep.toml /shared/out --distributed

or by hand, one line per machine::

    fpid sweep sweep.toml /shared/out --coordinator node0:4711 --num-processes 4 \\
        --process-id I

Each process shards its chunks over its own local devices (all CPU cores by default; a GPU
where present). Run ``python -m sims.sweep --help`` for every option.

Local workers: on a CPU-only machine the command starts, by default, one worker process per
CPU core (``--workers N`` to choose; ``--workers 1`` for one process sharding over one XLA
device per core). Worker P is process P of N as above, pinned to its own core with one
device and ``memory_gib / N`` of the budget; the command shows the progress of all of them,
and a worker dies with the command (Linux ``PR_SET_PDEATHSIG``), so a killed sweep resumes
like any other. Pinned processes fly faster than one process with a device per core, whose
devices share XLA's thread pool (``python -m sims.bench_sweep`` records the ratio). With an
accelerator plugin installed, or when ``--devices``, the many-process options or
``XLA_FLAGS``' device count are given, the default is one process.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from .files import write_json_atomic, write_parquet_atomic
from .progress import Progress

__all__ = ["BASE_GIB", "BYTES_PER_FLIGHT", "LANES", "MAX_CHUNK_FLIGHTS", "METHODS",
           "ParamSpec", "SWEEPABLE", "SweepConfig", "build_parser", "chunk_plan", "design",
           "load_config", "load_results", "main", "run_sweep"]

LANES = 16  # flights per device per chunk come in multiples of this (16 float32 = AVX-512)
BYTES_PER_FLIGHT = 16 * 1024  # peak memory per flight of a chunk (measured 9-11 KB)
BASE_GIB = 0.7  # the runtime, compiled program, Python, pyarrow (measured 0.55-0.65 GiB)
MAX_CHUNK_FLIGHTS = 2048  # per process on CPU (python -m sims.bench_chunk: flat 960-2560)
DEFAULT_MEMORY_GIB = 2.0
MAX_FLIGHTS = 10**9
FORMAT = "fpid-sweep/1"
METHODS = ("grid", "random", "sobol", "lhs")
CONTROLLERS = ("sit2", "t1", "pid")
WINDS = ("none", "paper")
METRIC_COLUMNS = ("rmse", "tv", "rmse_x", "rmse_y", "rmse_z", "max_error",
                  "saturated_fraction")


# The sweepable parameters of fpid_jax.params, in the grid's axis order (first slowest).
SWEEPABLE = ("alpha_p", "alpha_i", "alpha_d", "k_p", "k_i", "k_d", "mass", "drag_scale",
             "wind_scale")


def _allowed_params(controller: str) -> tuple[str, ...]:
    from fpid_jax.params import ALPHA_NAMES

    return tuple(n for n in SWEEPABLE if controller == "sit2" or n not in ALPHA_NAMES)


# --- the config -----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """How one parameter is set: ``fixed``, a ``low..high`` range (with ``count`` points on a
    grid), or explicit grid ``values``."""

    name: str
    fixed: float | None = None
    low: float | None = None
    high: float | None = None
    count: int | None = None
    values: tuple[float, ...] | None = None

    @property
    def swept(self) -> bool:
        return self.fixed is None

    def normalised(self) -> dict:
        if self.fixed is not None:
            return {"fixed": self.fixed}
        if self.values is not None:
            return {"values": list(self.values)}
        out = {"low": self.low, "high": self.high}
        if self.count is not None:
            out["count"] = self.count
        return out


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A validated sweep (see the module docstring); build it with :func:`load_config`."""

    controller: str
    seeds: int
    base_seed: int
    method: str
    n: int | None
    parameters: tuple[ParamSpec, ...]
    trajectory: str  # a name of fpid_jax.trajectory.NAMED, or "waypoints"
    waypoints: tuple[tuple[float, float, float, float], ...] | None
    wind: str
    seconds: float | None
    calibration: tuple[tuple[str, float], ...] | None
    source: dict = dataclasses.field(compare=False, repr=False)

    @property
    def swept(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters if p.swept)

    @property
    def fixed(self) -> dict[str, float]:
        return {p.name: p.fixed for p in self.parameters if not p.swept}

    def spec(self, name: str) -> ParamSpec:
        return next(p for p in self.parameters if p.name == name)

    @property
    def n_configs(self) -> int:
        if self.method != "grid":
            return int(self.n)
        return math.prod(len(p.values) if p.values is not None else p.count
                         for p in self.parameters if p.swept)

    @property
    def n_flights(self) -> int:
        return self.n_configs * self.seeds

    def normalised(self) -> dict:
        """Every setting with defaults filled in: what the results depend on (hashed)."""
        return {
            "format": FORMAT, "dtype": "float32", "controller": self.controller,
            "seeds": self.seeds, "base_seed": self.base_seed,
            "design": {"method": self.method, "n": self.n},
            "parameters": {p.name: p.normalised() for p in self.parameters},
            "scenario": {"trajectory": self.trajectory,
                         "waypoints": [list(w) for w in self.waypoints] if self.waypoints
                         else None,
                         "wind": self.wind, "seconds": self.seconds,
                         "calibration": dict(self.calibration) if self.calibration else None},
        }

    @property
    def hash(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`normalised` (sorted keys, no spaces)."""
        text = json.dumps(self.normalised(), sort_keys=True, separators=(",", ":"),
                          allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()


_TOP_KEYS = ("controller", "seeds", "base_seed", "design", "parameters", "scenario")
_DESIGN_KEYS = ("method", "n")
_SCENARIO_KEYS = ("trajectory", "waypoints", "wind", "seconds", "calibration")
_SPEC_KEYS = ("low", "high", "count", "values")


def _err(key: str, text: str) -> ValueError:
    return ValueError(f"sweep config: {key}: {text}")


def _unknown(table: dict, allowed, where: str) -> None:
    for k in table:
        if k not in allowed:
            name = f"{where}.{k}" if where else k
            raise _err(name, f"unknown key; allowed keys{' in [' + where + ']' if where else ''}"
                       f": {', '.join(allowed)}")


def _number(key: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _err(key, f"{v!r} is not a number")
    v = float(v)
    if not math.isfinite(v):
        raise _err(key, f"{v!r} is not finite")
    return v


def _integer(key: str, v, low: int, high: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _err(key, f"{v!r} is not an integer (allowed: {low}..{high})")
    if not low <= v <= high:
        raise _err(key, f"{v} is outside the allowed range {low}..{high}")
    return v


def _choice(key: str, v, allowed) -> str:
    if v not in allowed:
        raise _err(key, f"{v!r} is not one of {', '.join(allowed)}")
    return v


def _in_range(key: str, v: float, param) -> float:
    if not param.inside(v):
        raise _err(key, f"{v:g} is outside the allowed range {param.range_text}")
    return v


def _param_spec(name: str, raw, method: str) -> ParamSpec:
    from fpid_jax.params import PARAMS

    key = f"parameters.{name}"
    info = PARAMS[name]
    if not isinstance(raw, dict):
        return ParamSpec(name, fixed=_in_range(key, _number(key, raw), info))
    _unknown(raw, _SPEC_KEYS, key)
    if "values" in raw:
        if method != "grid":
            raise _err(f"{key}.values", f"explicit values are only for design.method = 'grid' "
                       f"(this design is {method!r}); give low and high")
        extra = [k for k in ("low", "high", "count") if k in raw]
        if extra:
            raise _err(f"{key}.{extra[0]}", "give either values or low/high/count, not both")
        vals = raw["values"]
        if not isinstance(vals, list):
            raise _err(f"{key}.values", f"{vals!r} is not a list of numbers")
        if not vals:
            raise _err(f"{key}.values", "the list is empty: the design would be empty")
        out = tuple(_in_range(f"{key}.values[{i}]", _number(f"{key}.values[{i}]", v), info)
                    for i, v in enumerate(vals))
        return ParamSpec(name, values=out)
    for k in ("low", "high"):
        if k not in raw:
            raise _err(f"{key}.{k}", "missing (a swept parameter needs low and high, or values)")
    low = _in_range(f"{key}.low", _number(f"{key}.low", raw["low"]), info)
    high = _in_range(f"{key}.high", _number(f"{key}.high", raw["high"]), info)
    if low > high:
        raise _err(f"{key}.low", f"{low:g} is above high = {high:g}")
    count = None
    if method == "grid":
        if "count" not in raw:
            raise _err(f"{key}.count", "missing (a grid axis needs count points, or values)")
        count = _integer(f"{key}.count", raw["count"], 0, 10**9)
        if count == 0:
            raise _err(f"{key}.count", "is 0: the design would be empty (allowed: >= 1)")
        if count == 1 and low != high:
            raise _err(f"{key}.count", "is 1 with low != high; give count >= 2 or fix the "
                       "parameter to one value")
    elif "count" in raw:
        raise _err(f"{key}.count", f"count is only for design.method = 'grid' (this design is "
                   f"{method!r}: its size is design.n)")
    return ParamSpec(name, low=low, high=high, count=count)


def _read_source(path_or_dict) -> tuple[dict, Path | None]:
    if isinstance(path_or_dict, dict):
        return path_or_dict, None
    path = Path(path_or_dict)
    if not path.is_file():
        raise FileNotFoundError(f"sweep config not found: {path}")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f), path
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"sweep config {path}: not valid TOML ({err})") from None


def read_config_file(path) -> dict:
    """The raw table of a TOML sweep config (not validated; see :func:`load_config`)."""
    return _read_source(path)[0]


def load_config(path_or_dict) -> SweepConfig:
    """Read and validate a sweep config (a TOML file or the same structure as a dict).

    Raises:
      ValueError: one line naming the offending key and the allowed values or range
        (unknown key, wrong type, out of range, empty design, bad controller kind, ...).
      FileNotFoundError: the config, waypoints or calibration file does not exist.
    """
    src, _ = _read_source(path_or_dict)
    if not isinstance(src, dict):
        raise _err("(top level)", "must be a table")
    _unknown(src, _TOP_KEYS, "")
    controller = _choice("controller", src.get("controller", "sit2"), CONTROLLERS)
    seeds = _integer("seeds", src.get("seeds", 10), 1, 100_000)
    base_seed = _integer("base_seed", src.get("base_seed", 0), 0, 2**31 - 1 - seeds)

    des = src.get("design", {})
    if not isinstance(des, dict):
        raise _err("design", "must be a table with keys method, n")
    _unknown(des, _DESIGN_KEYS, "design")
    method = _choice("design.method", des.get("method", "grid"), METHODS)
    n = None
    if method == "grid":
        if "n" in des:
            raise _err("design.n", "only for method random, sobol or lhs; a grid's size is the "
                       "product of its axes' counts")
    else:
        if "n" not in des:
            raise _err("design.n", f"missing: the number of configurations of the {method} "
                       "design")
        n = _integer("design.n", des["n"], 0, MAX_FLIGHTS)
        if n == 0:
            raise _err("design.n", "is 0: the design is empty (allowed: >= 1)")

    sc = src.get("scenario", {})
    if not isinstance(sc, dict):
        raise _err("scenario", f"must be a table with keys {', '.join(_SCENARIO_KEYS)}")
    _unknown(sc, _SCENARIO_KEYS, "scenario")
    wind = _choice("scenario.wind", sc.get("wind", "paper"), WINDS)
    waypoints = None
    if "waypoints" in sc:
        if "trajectory" in sc:
            raise _err("scenario.waypoints", "give either trajectory or waypoints, not both")
        wp = sc["waypoints"]
        if not isinstance(wp, str):
            raise _err("scenario.waypoints", f"{wp!r} is not a file name")
        from fpid_jax.waypoints_io import load_waypoints_csv

        try:
            points, hold = load_waypoints_csv(wp)
        except FileNotFoundError:
            raise FileNotFoundError(f"sweep config: scenario.waypoints: file not found: {wp}"
                                    ) from None
        except ValueError as e:
            raise _err("scenario.waypoints", str(e)) from None
        waypoints = tuple((*map(float, p), float(h)) for p, h in zip(points, hold, strict=True))
        trajectory = "waypoints"
    else:
        from fpid_jax.trajectory import NAMED

        trajectory = _choice("scenario.trajectory", sc.get("trajectory", "paper"), NAMED)
    seconds = None
    if "seconds" in sc:
        seconds = _number("scenario.seconds", sc["seconds"])
        if seconds < 0.08:
            raise _err("scenario.seconds", f"{seconds:g} is below the allowed minimum 0.08 s "
                       "(8 controller ticks)")
    calibration = None
    if "calibration" in sc:
        calibration = _calibration(sc["calibration"])

    from fpid_jax.params import PARAMS

    params = src.get("parameters", {})
    if not isinstance(params, dict):
        raise _err("parameters", "must be a table of parameter = number or {low, high, ...}")
    allowed = _allowed_params(controller)
    for name in params:
        if name not in SWEEPABLE:
            raise _err(f"parameters.{name}", f"unknown parameter; allowed: {', '.join(allowed)}")
        if name not in allowed:
            raise _err(f"parameters.{name}", f"not a parameter of controller {controller!r} "
                       f"(allowed: {', '.join(allowed)})")
    if "wind_scale" in params and wind == "none":
        raise _err("parameters.wind_scale", "needs scenario.wind = 'paper' (there is no wind "
                   "to scale)")
    specs = []
    for name in allowed:
        if name in params:
            specs.append(_param_spec(name, params[name], method))
        elif not (name == "wind_scale" and wind == "none"):
            specs.append(ParamSpec(name, fixed=PARAMS[name].default))
    if not any(s.swept for s in specs):
        raise _err("parameters", "nothing is swept: the design is empty; give at least one "
                   "parameter a range, e.g. alpha_p = { low = 0.1, high = 0.9, count = 9 }")
    cfg = SweepConfig(controller, seeds, base_seed, method, n, tuple(specs), trajectory,
                      waypoints, wind, seconds, calibration, source=src)
    if cfg.n_flights > MAX_FLIGHTS:
        key = "design.n" if method != "grid" else "parameters"
        raise _err(key, f"{cfg.n_configs} configurations x {seeds} seeds = {cfg.n_flights} "
                   f"flights is above the allowed maximum {MAX_FLIGHTS}")
    return cfg


def _calibration(raw) -> tuple[tuple[str, float], ...]:
    from fpid_jax.calibration import check_calibration, load_calibration

    key = "scenario.calibration"
    if isinstance(raw, str):
        try:
            values = load_calibration(raw)
        except FileNotFoundError:
            raise FileNotFoundError(f"sweep config: {key}: file not found: {raw}") from None
        except ValueError as e:
            raise _err(key, str(e)) from None
    elif isinstance(raw, dict):
        values = raw
    else:
        raise _err(key, f"{raw!r} is neither a calibration JSON file name nor a table")
    try:
        check_calibration(values, key)
    except ValueError as e:
        raise ValueError(f"sweep config: {e}") from None
    # Strictly numbers (the registry's check also takes numeric strings and arrays).
    return tuple(sorted((name, _number(f"{key}.{name}", v)) for name, v in values.items()))


# --- the design -----------------------------------------------------------------------------

def design(config: SweepConfig) -> dict[str, np.ndarray]:
    """The swept parameters' values, ``{name: (n_configs,) float64}``, in configuration order.

    grid: Cartesian product of the axes in ``PARAMETERS`` order (the first varies slowest);
    random: uniform in [low, high] from ``numpy.random.default_rng(base_seed)``; sobol
    (scrambled) and lhs: ``scipy.stats.qmc`` engines seeded with ``base_seed``, scaled to
    [low, high].
    """
    specs = [config.spec(n) for n in config.swept]
    if config.method == "grid":
        axes = [np.asarray(s.values, np.float64) if s.values is not None
                else np.linspace(s.low, s.high, s.count) for s in specs]
        mesh = np.meshgrid(*axes, indexing="ij")
        return {s.name: m.reshape(-1) for s, m in zip(specs, mesh, strict=True)}
    d, n = len(specs), config.n
    if config.method == "random":
        u = np.random.default_rng(config.base_seed).random((n, d))
    else:
        import warnings

        from scipy.stats import qmc

        if config.method == "sobol":
            engine = qmc.Sobol(d, scramble=True, rng=config.base_seed)
        else:
            engine = qmc.LatinHypercube(d, rng=config.base_seed)
        with warnings.catch_warnings():  # Sobol's "n is not a power of 2" note
            warnings.simplefilter("ignore", UserWarning)
            u = engine.random(n)
    out = {}
    for k, s in enumerate(specs):
        v = s.low + u[:, k] * (s.high - s.low)
        out[s.name] = np.clip(v, s.low, s.high)
    return out


# --- chunks ---------------------------------------------------------------------------------

def chunk_plan(n_configs: int, n_seeds: int, n_devices: int, memory_gib: float | None = None,
               chunk_flights: int | None = None,
               max_flights: int | None = MAX_CHUNK_FLIGHTS) -> int:
    """Configurations per chunk (see the module docstring for the rule).

    Flights per chunk (``configs * n_seeds``) are a multiple of ``LANES * n_devices``, at most
    what ``memory_gib`` allows and at most ``max_flights`` (``MAX_CHUNK_FLIGHTS`` on CPU,
    None: no cap) or ``chunk_flights`` (rounded down to that multiple) if given, and no more
    than the design needs.
    """
    memory_gib = DEFAULT_MEMORY_GIB if memory_gib is None else float(memory_gib)
    align = LANES * n_devices
    step = align // math.gcd(align, n_seeds)  # configurations per alignment unit
    unit = step * n_seeds  # flights
    budget = int((memory_gib - BASE_GIB) * 2**30 // BYTES_PER_FLIGHT)
    if budget < unit:
        need = BASE_GIB + unit * BYTES_PER_FLIGHT / 2**30
        raise ValueError(f"memory_gib={memory_gib:g} is below the minimum {need:.3g} GiB for "
                         f"chunks of {unit} flights ({n_seeds} seeds, {n_devices} devices)")
    if chunk_flights is not None:
        if isinstance(chunk_flights, bool) or not isinstance(chunk_flights, int) \
                or chunk_flights < 1:
            raise ValueError(f"chunk_flights={chunk_flights!r} must be an integer >= 1")
        if chunk_flights > budget:
            raise ValueError(f"chunk_flights={chunk_flights} needs about "
                             f"{BASE_GIB + chunk_flights * BYTES_PER_FLIGHT / 2**30:.3g} GiB, "
                             f"above memory_gib={memory_gib:g}; raise the memory budget or "
                             "lower chunk_flights")
        target = chunk_flights
    else:
        target = budget if max_flights is None else min(budget, max(max_flights, unit))
    configs = max(step, (target // n_seeds) // step * step)
    return min(configs, -(-n_configs // step) * step)


def _chunk_name(i: int) -> str:
    return f"chunks/chunk_{i:06d}.parquet"


# --- files ----------------------------------------------------------------------------------

def _utc() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _is_temporary(name: str) -> bool:
    """Whether ``name`` is a writer's temporary file (``sims.files``: ``.NAME.tmp-PID-HEX``)."""
    return ".tmp-" in name


@contextlib.contextmanager
def _locked(out_dir: Path):
    """Exclusive lock on the folder (POSIX record lock; released if the process dies)."""
    import fcntl

    fd = os.open(out_dir / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.lockf(fd, fcntl.LOCK_UN)
        os.close(fd)


@contextlib.contextmanager
def _try_merge_lock(out_dir: Path):
    """Yields True if this process holds the merge lock (non-blocking), False if another
    process is merging."""
    import fcntl

    fd = os.open(out_dir / ".merge.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.lockf(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _read_manifest(out_dir: Path) -> dict | None:
    path = out_dir / "manifest.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: unreadable sweep manifest ({e}); delete {out_dir} or use "
                         "another output folder") from None


def _update_manifest(out_dir: Path, change) -> dict:
    with _locked(out_dir):
        m = _read_manifest(out_dir)
        change(m)
        m["updated_utc"] = _utc()
        write_json_atomic(out_dir / "manifest.json", m, indent=1)
    return m


def _chunk_ok(out_dir: Path, chunk: dict, config_hash: str) -> bool:
    import pyarrow.parquet as pq

    try:
        md = pq.read_metadata(out_dir / chunk["file"])
    except Exception:  # noqa: BLE001 - missing, truncated (ArrowInvalid) or unreadable
        return False
    kv = md.metadata or {}
    return (md.num_rows == chunk["rows"][1] - chunk["rows"][0]
            and kv.get(b"fpid_sweep_config_hash") == config_hash.encode()
            and kv.get(b"fpid_sweep_chunk") == str(chunk["index"]).encode())


_OURS = {"manifest.json", ".lock", ".merge.lock", "chunks", "flights.parquet",
         "configs.parquet"}


def _check_folder(out_dir: Path, cfg: SweepConfig, version: str) -> dict | None:
    """The manifest of ``out_dir`` if it holds this sweep, None if the folder is new or
    empty; ValueError if it holds another sweep, another version's, or other files."""
    if not out_dir.is_dir():
        return None
    m = _read_manifest(out_dir)
    if m is not None:
        if m.get("config_hash") != cfg.hash:
            raise ValueError(
                f"{out_dir} holds a sweep of a different config (hash "
                f"{str(m.get('config_hash'))[:12]}, this config {cfg.hash[:12]}); use "
                f"another output folder or delete {out_dir}")
        if m.get("fpid_jax_version") != version:
            raise ValueError(
                f"{out_dir} was started with fpid-jax {m.get('fpid_jax_version')}, this is "
                f"{version}: the chunks would not be comparable; finish it with that "
                "version, or use another output folder")
        return m
    stray = [p.name for p in out_dir.iterdir() if p.name not in _OURS
             and not _is_temporary(p.name)]
    chunks_dir = out_dir / "chunks"
    if not stray and chunks_dir.is_dir():
        stray = [f"chunks/{p.name}" for p in chunks_dir.iterdir()
                 if not _is_temporary(p.name)]
    if stray:
        raise ValueError(f"{out_dir} is not empty and holds no sweep manifest "
                         f"({stray[0]}, ...); use an empty or new folder")
    return None


def _open_folder(out_dir: Path, cfg: SweepConfig, memory_gib, chunk_flights,
                 n_devices: int, version: str, max_flights) -> tuple[dict, bool]:
    """Create the manifest, or check the existing one against ``cfg``; returns it and
    whether it was created now."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with _locked(out_dir):
        m = _check_folder(out_dir, cfg, version)
        if m is not None:
            return m, False
        chunks_dir = out_dir / "chunks"
        chunks_dir.mkdir(exist_ok=True)
        per = chunk_plan(cfg.n_configs, cfg.seeds, n_devices, memory_gib, chunk_flights,
                         max_flights)
        n_chunks = -(-cfg.n_configs // per)
        s = cfg.seeds
        chunks = [{"index": i, "configs": [i * per, min((i + 1) * per, cfg.n_configs)],
                   "rows": [i * per * s, min((i + 1) * per, cfg.n_configs) * s],
                   "file": _chunk_name(i), "status": "pending"} for i in range(n_chunks)]
        m = {
            "format": FORMAT, "status": "running", "config": cfg.source,
            "normalised_config": cfg.normalised(), "config_hash": cfg.hash,
            "fpid_jax_version": version, "created_utc": _utc(), "updated_utc": _utc(),
            "n_configs": cfg.n_configs, "n_seeds": s, "n_flights": cfg.n_flights,
            "swept": list(cfg.swept), "fixed": cfg.fixed,
            "chunk_configs": per, "chunk_flights": per * s, "n_chunks": n_chunks,
            "memory_gib": DEFAULT_MEMORY_GIB if memory_gib is None else memory_gib,
            "estimated_peak_gib": round(BASE_GIB + per * s * BYTES_PER_FLIGHT / 2**30, 3),
            "devices_at_creation": n_devices,
            "chunks": chunks, "runs": [],
            "results": {"flights": "flights.parquet", "configs": "configs.parquet"},
        }
        write_json_atomic(out_dir / "manifest.json", m, indent=1)
        return m, True


# --- the simulation -------------------------------------------------------------------------

def build_scenario(cfg: SweepConfig):
    """The unbatched scenario of ``cfg`` (trajectory, wind preset, calibration)."""
    import jax.numpy as jnp

    import fpid_jax as fj
    from fpid_jax import trajectory as traj
    from fpid_jax.calibration import apply_calibration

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
            raise _err("scenario.seconds", f"{cfg.seconds:g} is longer than the trajectory "
                       f"({total:g} s)") from None
    sc = fj.make_scenario(ref, cfg.wind == "paper", jnp.float32)
    return apply_calibration(sc, dict(cfg.calibration) if cfg.calibration else None)


def chunk_inputs(cfg: SweepConfig, sc, values: dict[str, np.ndarray], idx: np.ndarray):
    """(scenario, controller) for configurations ``idx``: swept parameters as (len(idx),)
    leaves, fixed ones as scalars."""
    import jax.numpy as jnp

    import fpid_jax as fj
    from fpid_jax.params import SCENARIO

    dtype = sc.reference.p.dtype

    def val(name):
        spec = cfg.spec(name)
        v = values[name][idx] if spec.swept else spec.fixed
        return jnp.asarray(v, dtype)

    k = (val("k_p"), val("k_i"), val("k_d"))
    if cfg.controller == "sit2":
        ctrl = fj.FPIDGains(*k, val("alpha_p"), val("alpha_i"), val("alpha_d"))
    elif cfg.controller == "t1":
        ctrl = fj.T1Gains(*k)
    else:
        ctrl = fj.PIDGains(*k)
    for name in ("mass", "drag_scale") + (("wind_scale",) if cfg.wind != "none" else ()):
        sc = SCENARIO[name].apply(sc, val(name))
    return sc, ctrl


def _fly_chunk(cfg, sc, values, chunk, per, seeds):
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
    cols = {"config": rows,
            "seed": np.tile(np.arange(s, dtype=np.int64) + cfg.base_seed, n)}
    for name in cfg.swept:
        cols[name] = values[name][rows]
    axis = flat(m.rmse_axis).astype(np.float64)
    metrics = {"rmse": flat(m.rmse), "tv": flat(m.tv), "rmse_x": axis[:, 0],
               "rmse_y": axis[:, 1], "rmse_z": axis[:, 2], "max_error": flat(m.max_error),
               "saturated_fraction": flat(m.saturated_fraction)}
    for k in METRIC_COLUMNS:
        cols[k] = np.asarray(metrics[k], np.float64)
    names = np.asarray(fj.STATUS_NAMES, dtype=object)
    cols["status"] = pa.array(names[flat(m.status)], pa.string())
    table = pa.table(cols)
    return table.replace_schema_metadata({
        "fpid_sweep_config_hash": cfg.hash, "fpid_sweep_chunk": str(chunk["index"]),
        "fpid_sweep_rows": f"{chunk['rows'][0]}:{chunk['rows'][1]}"})


def _peak_rss_mib() -> float | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


# --- merging --------------------------------------------------------------------------------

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
    cols["saturated_fraction_mean"] = (flights.column("saturated_fraction").to_numpy()
                                       .reshape(n, n_seeds).mean(axis=1))
    return pa.table(cols)


def _merge(out_dir: Path, m: dict, cfg: SweepConfig) -> None:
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
    if (flights.num_rows != cfg.n_flights
            or not np.array_equal(flights.column("config").to_numpy(), expect_cfg)
            or not np.array_equal(flights.column("seed").to_numpy(), expect_seed)):
        raise RuntimeError(f"{out_dir}: the chunks do not cover every flight exactly once; "
                           "delete the folder and run again")
    meta = {"fpid_sweep_config_hash": cfg.hash, "fpid_sweep_manifest": "manifest.json"}
    write_parquet_atomic(out_dir / "flights.parquet", flights.replace_schema_metadata(meta))
    configs = aggregate(flights, s, cfg.swept)
    write_parquet_atomic(out_dir / "configs.parquet", configs.replace_schema_metadata(meta))
    for p in (out_dir / "chunks").iterdir():
        if _is_temporary(p.name):
            with contextlib.suppress(OSError):
                p.unlink()

    merge = {"wall_s": round(time.perf_counter() - t0, 3), "peak_rss_mib": _peak_rss_mib()}

    def done(man):
        man["status"] = "complete"
        man["completed_utc"] = _utc()
        man["merge"] = merge
        man.pop("merge_error", None)

    _update_manifest(out_dir, done)


def _results_ok(out_dir: Path, cfg: SweepConfig) -> bool:
    import pyarrow.parquet as pq

    try:
        f = pq.read_metadata(out_dir / "flights.parquet")
        c = pq.read_metadata(out_dir / "configs.parquet")
    except Exception:  # noqa: BLE001 - missing or unreadable
        return False
    return f.num_rows == cfg.n_flights and c.num_rows == cfg.n_configs


# --- the run --------------------------------------------------------------------------------

def run_sweep(config, out_dir, memory_gib: float | None = None,
              chunk_flights: int | None = None, progress: bool = True, *,
              num_processes: int = 1, process_id: int = 0, coordinated: bool = False,
              pause_s: float = 0.0) -> Path:
    """Fly the sweep into ``out_dir`` (resuming what is there); returns ``out_dir``.

    Args:
      config: a :class:`SweepConfig`, a TOML path or a config dict.
      out_dir: output folder (created; see the module docstring for its layout).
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
    """
    import jax

    import fpid_jax

    cfg = config if isinstance(config, SweepConfig) else load_config(config)
    if not (isinstance(num_processes, int) and num_processes >= 1
            and isinstance(process_id, int) and 0 <= process_id < num_processes):
        raise ValueError(f"process_id={process_id!r} must be in 0..num_processes-1 "
                         f"(num_processes={num_processes!r})")
    out_dir = Path(out_dir)
    sc = build_scenario(cfg)  # validates the trajectory length before anything is written
    n_dev = len(jax.local_devices())
    cap = MAX_CHUNK_FLIGHTS if jax.default_backend() == "cpu" else None
    m, created = _open_folder(out_dir, cfg, memory_gib, chunk_flights, n_dev,
                              fpid_jax.__version__, cap)
    label = f"sweep [{process_id}/{num_processes}]" if num_processes > 1 else "sweep"
    if m["status"] == "complete" and _results_ok(out_dir, cfg):
        with Progress(m["n_flights"], label, "flight", progress, m["n_flights"]) as pr:
            pr.note(f"{label} {out_dir} is complete ({m['n_flights']:,} flights)")
        return out_dir
    layout_kept = not created and (chunk_flights is not None or memory_gib is not None)
    m, done, notes = _resume(out_dir, m, cfg, layout_kept, n_dev)
    mine = [c for c in m["chunks"] if c["index"] not in done
            and c["index"] % num_processes == process_id]
    initial = sum(c["rows"][1] - c["rows"][0] for c in m["chunks"] if c["index"] in done)
    with Progress(m["n_flights"], label, "flight", progress, initial) as pr:

        def note(text: str) -> None:
            pr.note(f"{label} {text}")

        for text in notes:
            note(text)
        run = {"process": process_id, "num_processes": num_processes, "devices": n_dev,
               "platform": jax.default_backend()}
        if _fly_chunks(out_dir, cfg, sc, m["chunk_configs"], mine, run, pr, pause_s):
            _update_manifest(out_dir, lambda man: man["runs"].append(run))
        return _finish(out_dir, cfg, note, num_processes, process_id, coordinated)


def _resume(out_dir: Path, m: dict, cfg: SweepConfig, layout_kept: bool,
            n_dev: int) -> tuple[dict, set[int], list[str]]:
    """The manifest with stale chunks reset to pending, the indices of the chunks that are
    done (listed done, and their files check out), and the notes to show."""
    notes = []
    per = m["chunk_configs"]
    if layout_kept:
        notes.append(f"note: {out_dir} was created with chunks of {m['chunk_flights']} "
                     "flights; the folder's chunk layout is kept")
    if per * cfg.seeds % (LANES * n_dev):
        notes.append(f"note: chunks of {per * cfg.seeds} flights do not split into whole "
                     f"{LANES}-flight blocks on {n_dev} devices; flights run now may differ "
                     "from an uninterrupted run in the last float32 bits")
    done = {c["index"] for c in m["chunks"]
            if c["status"] == "done" and _chunk_ok(out_dir, c, cfg.hash)}
    stale = [c["index"] for c in m["chunks"] if c["status"] == "done" and c["index"] not in done]
    if stale:
        notes.append(f"chunks {stale[:5]}{'...' if len(stale) > 5 else ''} were listed as done "
                     "but their files are missing or unreadable: flying them again")

        def reset(man):
            for c in man["chunks"]:
                if c["index"] in stale:
                    c["status"] = "pending"

        m = _update_manifest(out_dir, reset)
    if done:
        notes.append(f"resuming {out_dir}: {len(done)}/{m['n_chunks']} chunks done")
    return m, done, notes


def _fly_chunks(out_dir: Path, cfg: SweepConfig, sc, per: int, mine: list[dict], run: dict,
                pr: Progress, pause_s: float) -> bool:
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
        table = _fly_chunk(cfg, sc, values, c, per, seeds)
        write_parquet_atomic(out_dir / c["file"], table)
        wall = time.perf_counter() - t0
        t_first = wall if t_first is None else t_first

        def mark(man, i=c["index"], wall=wall):
            man["chunks"][i].update(status="done", process=run["process"],
                                    wall_s=round(wall, 3), finished_utc=_utc())

        _update_manifest(out_dir, mark)
        n = c["rows"][1] - c["rows"][0]
        flights_run += n
        pr.update(n)
        if pause_s:
            time.sleep(pause_s)
    wall = time.perf_counter() - t_start
    first = mine[0]["rows"][1] - mine[0]["rows"][0]
    steady = ((flights_run - first) / (wall - t_first)
              if len(mine) > 1 and wall > t_first else None)
    run.update(started_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - wall)),
               chunks=len(mine), flights=flights_run, wall_s=round(wall, 3),
               first_chunk_s=round(t_first, 3), flights_per_s=round(flights_run / wall, 2),
               steady_flights_per_s=None if steady is None else round(steady, 2),
               peak_rss_mib=_peak_rss_mib())
    return True


def _all_done(out_dir: Path, m: dict) -> bool:
    return all(c["status"] == "done" for c in m["chunks"])


def _finish(out_dir, cfg, note, num_processes, process_id, coordinated) -> Path:
    """Merge when this process is the one to (see the module docstring); ``note(text)``
    shows what it waits for."""
    if coordinated and num_processes > 1:
        if process_id == 0:
            waited = False
            while not _all_done(out_dir, m := _read_manifest(out_dir)):
                if not waited:
                    note("waiting for the other processes' chunks")
                    waited = True
                time.sleep(0.5)
            _merge_checked(out_dir, m, cfg)
        else:
            since = time.time()
            while (m := _read_manifest(out_dir))["status"] != "complete":
                failed = m.get("merge_error")
                if failed and failed["time"] >= since:
                    raise RuntimeError(f"{out_dir}: process 0 could not merge: "
                                       f"{failed['message']}")
                time.sleep(0.5)
        return out_dir
    with _locked(out_dir):
        m = _read_manifest(out_dir)
        complete = m["status"] == "complete" and _results_ok(out_dir, cfg)
        ready = _all_done(out_dir, m)
    if complete:
        return out_dir
    if not ready:
        left = sum(c["status"] != "done" for c in m["chunks"])
        note(f"{left} chunks remain for the other processes; the last one to finish "
                "merges the results")
        return out_dir
    with _try_merge_lock(out_dir) as mine:
        if not mine:
            note("another process is merging the results")
            return out_dir
        m = _read_manifest(out_dir)
        if not (m["status"] == "complete" and _results_ok(out_dir, cfg)):
            _merge_checked(out_dir, m, cfg)
    return out_dir


def _merge_checked(out_dir, m, cfg) -> None:
    bad = [c["index"] for c in m["chunks"] if not _chunk_ok(out_dir, c, cfg.hash)]
    if bad:
        message = (f"chunks {bad[:5]} are missing or unreadable; run the same command again "
                   "to fly them")

        def reset(man):
            for c in man["chunks"]:
                if c["index"] in bad:
                    c["status"] = "pending"
            man["merge_error"] = {"time": time.time(), "message": message}

        _update_manifest(out_dir, reset)
        raise RuntimeError(f"{out_dir}: {message}")
    _merge(out_dir, m, cfg)


def load_results(out_dir):
    """``(flights, configs)`` pyarrow tables of a complete sweep folder."""
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    m = _read_manifest(out_dir)
    if m is None:
        raise FileNotFoundError(f"{out_dir}: no sweep here (manifest.json not found)")
    if m["status"] != "complete":
        done = sum(c["status"] == "done" for c in m["chunks"])
        raise ValueError(f"{out_dir}: the sweep is not complete ({done}/{m['n_chunks']} chunks "
                         "done); run the same sweep command again to finish it")
    return (pq.read_table(out_dir / "flights.parquet"),
            pq.read_table(out_dir / "configs.parquet"))


# --- command line ---------------------------------------------------------------------------

def _param_arg(text: str) -> tuple[str, object]:
    """``NAME=V`` (fixed), ``NAME=LOW:HIGH:COUNT`` (grid axis), ``NAME=LOW:HIGH`` (range) or
    ``NAME=V1,V2,...`` (grid values)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=VALUE, NAME=LOW:HIGH[:COUNT] or "
                                         "NAME=V1,V2,...")
    name, spec = (s.strip() for s in text.split("=", 1))
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) not in (2, 3):
                raise ValueError
            out = {"low": float(parts[0]), "high": float(parts[1])}
            if len(parts) == 3:
                out["count"] = int(parts[2])
            return name, out
        if "," in spec:
            return name, {"values": [float(v) for v in spec.split(",") if v.strip()]}
        return name, float(spec)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {text!r}: {spec!r} is not a number, "
                                         "LOW:HIGH[:COUNT] or V1,V2,...") from None


def build_parser(prog: str = "python -m sims.sweep") -> argparse.ArgumentParser:
    from fpid_jax.trajectory import NAMED

    p = argparse.ArgumentParser(
        prog=prog, description="Fly a parameter sweep in chunks into OUT (resumable: run the same "
        "command again after an interruption). Writes OUT/manifest.json, OUT/chunks/, and at "
        "the end OUT/flights.parquet (one row per flight) and OUT/configs.parquet (one row "
        "per configuration: mean, std and worst over the seeds). Options override the "
        f"config file. Plots: {prog} plot OUT --help.",
        epilog="Config file format, chunk-size rule, resume and cluster use: see the "
        "docstring of sims/sweep.py.")
    p.add_argument("config", nargs="?", type=Path, default=None, metavar="CONFIG",
                   help="TOML sweep config (optional: the options alone can describe a sweep)")
    p.add_argument("out", type=Path, metavar="OUT", help="output folder (resumed if it holds "
                   "this sweep)")
    g = p.add_argument_group("sweep (override the config)")
    g.add_argument("--controller", choices=CONTROLLERS)
    g.add_argument("--seeds", type=int, help="wind/noise seeds per configuration")
    g.add_argument("--base-seed", type=int, help="first seed (default 0)")
    g.add_argument("--method", choices=METHODS, help="design (default grid)")
    g.add_argument("--n", type=int, help="configurations of a random/sobol/lhs design")
    g.add_argument("--param", type=_param_arg, action="append", default=[],
                   metavar="NAME=SPEC",
                   help="NAME=V fixes, NAME=LOW:HIGH:COUNT is a grid axis, NAME=LOW:HIGH a "
                   "range (random/sobol/lhs), NAME=V1,V2,... grid values; repeatable. Names: "
                   + ", ".join(SWEEPABLE))
    g.add_argument("--trajectory", choices=NAMED)
    g.add_argument("--waypoints", type=str, help="CSV of waypoints x,y,z,hold")
    g.add_argument("--wind", choices=WINDS)
    g.add_argument("--seconds", type=float, help="fly only the first SECONDS")
    g.add_argument("--calibration", type=str, help="calibration JSON (fpid paper --calibrate)")
    r = p.add_argument_group("running")
    r.add_argument("--memory-gib", type=float, default=None,
                   help=f"memory budget that sets the chunk size (default "
                   f"{DEFAULT_MEMORY_GIB:g})")
    r.add_argument("--chunk-flights", type=int, default=None,
                   help="flights per chunk instead of the budget's")
    r.add_argument("--devices", type=int, default=None,
                   help="CPU devices to shard over (default: one per core)")
    r.add_argument("--workers", type=int, default=None,
                   help="fly with N local processes, each pinned to its own CPU core with one "
                   "device and 1/N of the memory budget (default on a CPU-only machine: one "
                   "per core; 1 (one process sharding over --devices) with an accelerator "
                   "or when --devices, the many-process options or XLA_FLAGS' device count "
                   "are given)")
    r.add_argument("--no-progress", action="store_true", help="no progress line")
    r.add_argument("--worker-core", type=int, default=None, help=argparse.SUPPRESS)
    r.add_argument("--pause-after-chunk", type=float, default=0.0, metavar="S",
                   help=argparse.SUPPRESS)
    d = p.add_argument_group("many processes")
    d.add_argument("--coordinator", type=str, default=None, metavar="HOST:PORT",
                   help="jax.distributed coordinator (process 0's address; default: env "
                   "JAX_COORDINATOR_ADDRESS)")
    d.add_argument("--num-processes", type=int, default=None,
                   help="number of processes (default: env JAX_NUM_PROCESSES)")
    d.add_argument("--process-id", type=int, default=None,
                   help="this process, 0..N-1 (default: env JAX_PROCESS_ID)")
    d.add_argument("--distributed", action="store_true",
                   help="use jax.distributed even without --coordinator (SLURM, Open MPI, "
                   "Kubernetes are detected by JAX)")
    return p


def build_plot_parser(prog: str = "python -m sims.sweep plot") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog, description="Plot a finished sweep: heatmaps of mean RMSE and mean TV over "
        "two swept parameters (the others averaged, or fixed with --fixed), and the (RMSE, "
        "TV) scatter of every configuration with the non-dominated ones highlighted. Writes "
        "sweep_heatmap_X_Y.png and sweep_pareto.png into --out (default: OUT).")
    p.add_argument("out_dir", type=Path, metavar="OUT", help="the sweep's output folder")
    p.add_argument("--x", default=None, help="parameter on the x axis (default: first swept)")
    p.add_argument("--y", default=None, help="parameter on the y axis (default: second swept)")
    p.add_argument("--fixed", action="append", default=[], metavar="NAME=VALUE",
                   help="hold another swept parameter at VALUE (the nearest swept value) "
                   "instead of averaging over it; repeatable")
    p.add_argument("--out", type=Path, default=None, help="folder for the PNGs (default: OUT)")
    return p


def config_from_args(args) -> dict:
    """The raw config: the TOML file (if given) with the command-line options on top."""
    if args.config is None and args.out.suffix == ".toml":
        raise ValueError(f"OUT={args.out} looks like a config file; give CONFIG OUT (the "
                         "output folder comes last)")
    raw = copy.deepcopy(read_config_file(args.config) if args.config is not None else {})
    for key, attr in (("controller", "controller"), ("seeds", "seeds"),
                      ("base_seed", "base_seed")):
        if getattr(args, attr) is not None:
            raw[key] = getattr(args, attr)
    des = raw.setdefault("design", {})
    if args.method is not None:
        des["method"] = args.method
        if args.method == "grid":
            des.pop("n", None)
    if args.n is not None:
        des["n"] = args.n
    sc = raw.setdefault("scenario", {})
    if args.trajectory is not None:
        sc.pop("waypoints", None)
        sc["trajectory"] = args.trajectory
    if args.waypoints is not None:
        sc.pop("trajectory", None)
        sc["waypoints"] = args.waypoints
    for key in ("wind", "seconds", "calibration"):
        if getattr(args, key) is not None:
            sc[key] = getattr(args, key)
    params = raw.setdefault("parameters", {})
    for name, spec in args.param:
        params[name] = spec
    if args.wind == "none":
        params.pop("wind_scale", None)
    return raw


def _distribution(args) -> tuple[int, int, bool]:
    """(num_processes, process_id, coordinated); initialises jax.distributed if asked."""
    env = os.environ
    coord = args.coordinator or env.get("JAX_COORDINATOR_ADDRESS")
    n = args.num_processes if args.num_processes is not None else (
        int(env["JAX_NUM_PROCESSES"]) if "JAX_NUM_PROCESSES" in env else None)
    pid = args.process_id if args.process_id is not None else (
        int(env["JAX_PROCESS_ID"]) if "JAX_PROCESS_ID" in env else None)
    if coord or args.distributed:
        import jax

        jax.distributed.initialize(coordinator_address=coord, num_processes=n, process_id=pid)
        return jax.process_count(), jax.process_index(), True
    if n is None and pid is None:
        return 1, 0, False
    if n is None or pid is None:
        raise ValueError("--num-processes and --process-id go together")
    if not (n >= 1 and 0 <= pid < n):
        raise ValueError(f"--process-id={pid} must be in 0..{n - 1} for --num-processes={n}")
    return n, pid, False


def _cores() -> list[int]:
    """The CPU cores this process may run on."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return list(range(os.cpu_count() or 1))


def _become_worker(core: int) -> None:
    """For a ``--workers`` process, before JAX starts: run on ``core`` only, and die with the
    command that started it (Linux ``PR_SET_PDEATHSIG``, kept across exec), so a killed sweep
    leaves no worker flying on."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    parent = os.getppid()
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return
    if os.getppid() != parent:  # the command died before the tie was made
        os._exit(137)


_DISTRIBUTED_ENV = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")


def _explicit_layout(args) -> str | None:
    """The option (or environment variable) that already says how to split the work."""
    for name, v in (("--devices", args.devices), ("--num-processes", args.num_processes),
                    ("--process-id", args.process_id), ("--coordinator", args.coordinator)):
        if v is not None:
            return name
    if args.distributed:
        return "--distributed"
    for key in _DISTRIBUTED_ENV:
        if key in os.environ:
            return key
    if "--xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return "XLA_FLAGS (its device count)"
    return None


def _has_accelerator_plugin() -> bool:
    """Whether a JAX accelerator plugin (CUDA, ROCm, TPU, ...) is installed."""
    import importlib.metadata
    import importlib.util

    try:
        if importlib.metadata.entry_points(group="jax_plugins"):
            return True
    except Exception:  # noqa: BLE001 - broken metadata: assume none
        pass
    return importlib.util.find_spec("jax_plugins") is not None or \
        importlib.util.find_spec("libtpu") is not None


def default_workers(args) -> int:
    """``--workers`` when not given: one process per CPU core on a CPU-only machine (faster
    than one process sharding over one device per core: ``python -m sims.bench_sweep``), one
    process when the options or the environment set a layout or an accelerator is there."""
    if _explicit_layout(args) is not None or _has_accelerator_plugin():
        return 1
    return len(_cores())


def _run_workers(argv: list[str], args, prog: str, n: int) -> int:
    """The same sweep as ``n`` independent processes (``--num-processes n --process-id P``),
    worker P pinned to the P-th core with one XLA device and ``memory_gib / n`` of the memory
    budget; this process shows the progress of all of them from the manifest and returns
    when they are done (the last worker to finish merges). A worker's failure stops the
    others."""
    import signal
    import subprocess

    import fpid_jax
    from fpid_jax.parallel import with_device_count

    cores = _cores()
    if not 1 <= n <= len(cores):
        raise ValueError(f"--workers={n} must be between 1 and the {len(cores)} CPU cores "
                         "this process may use")
    clash = _explicit_layout(args)
    if clash:
        raise ValueError(f"--workers starts its own processes; it does not combine with "
                         f"{clash}")
    cfg = load_config(config_from_args(args))  # before anything runs
    build_scenario(cfg)  # the trajectory-length check, once, before the workers start
    _check_folder(args.out, cfg, fpid_jax.__version__)
    memory = DEFAULT_MEMORY_GIB if args.memory_gib is None else args.memory_gib
    try:
        chunk_plan(cfg.n_configs, cfg.seeds, 1, memory / n, args.chunk_flights)
    except ValueError as err:
        raise ValueError(f"{err} (each of the {n} workers gets memory_gib / {n}; use fewer "
                         "--workers or a larger --memory-gib)") from None
    env = {k: v for k, v in os.environ.items() if k not in _DISTRIBUTED_ENV}
    env["XLA_FLAGS"] = with_device_count(env.get("XLA_FLAGS", ""), 1)
    procs = []
    for p in range(n):
        cmd = [sys.executable, "-m", "sims.sweep", *argv, "--workers", "1", "--no-progress",
               "--num-processes", str(n), "--process-id", str(p), "--worker-core",
               str(cores[p]), "--memory-gib", repr(memory / n)]
        procs.append(subprocess.Popen(cmd, env=env))

    def stop(*_):
        for q in procs:
            if q.poll() is None:
                q.terminate()

    old = signal.signal(signal.SIGTERM, lambda *a: (stop(), sys.exit(143)))
    pr, rc = None, 0
    try:
        while True:
            codes = [q.poll() for q in procs]
            m = _read_manifest(args.out) if (args.out / "manifest.json").exists() else None
            if m is not None:
                done = sum(c["rows"][1] - c["rows"][0] for c in m["chunks"]
                           if c["status"] == "done")
                if pr is None:
                    pr = Progress(m["n_flights"], f"sweep ({n} workers)", "flight",
                                  not args.no_progress, done)
                elif done > pr.done:
                    pr.update(done - pr.done)
            failed = [c for c in codes if c not in (None, 0)]
            if failed:
                rc = failed[0]
                break
            if all(c == 0 for c in codes):
                break
            time.sleep(1.0)
    except KeyboardInterrupt:
        rc = 130
    finally:
        stop()
        for q in procs:
            q.wait()
        signal.signal(signal.SIGTERM, old)
        if pr is not None:
            pr.close()
    if rc == 130:
        print(f"{prog}: interrupted; run the same command again to resume", file=sys.stderr)
        return rc
    if rc:
        print(f"{prog}: error: a worker exited with status {rc}; the others were stopped; "
              "run the same command again to resume", file=sys.stderr)
        return rc if 0 < rc < 256 else 1
    m = _read_manifest(args.out)
    if m["status"] != "complete":
        _finish(args.out, cfg, lambda text: None, 1, 0, False)
    _report(args.out, _update_manifest(args.out, lambda man: man.update(
        launcher={"workers": n, "peak_rss_mib": _peak_rss_mib()})))
    return 0


def _report(out: Path, m: dict) -> None:
    """The closing line of a complete sweep."""
    if m["status"] == "complete":
        print(f"wrote {out / 'flights.parquet'} ({m['n_flights']:,} flights) and "
              f"{out / 'configs.parquet'} ({m['n_configs']:,} configurations)")


def main(argv=None, prog: str = "python -m sims.sweep") -> int:
    """``[CONFIG] OUT [options]`` runs a sweep; ``plot OUT [options]`` plots one."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "plot":
        args = build_plot_parser(prog + " plot").parse_args(argv[1:])
        try:
            from .sweep_plot import plot_sweep

            fixed = {}
            for item in args.fixed:
                if "=" not in item:
                    raise ValueError(f"--fixed {item!r} is not NAME=VALUE")
                k, v = item.split("=", 1)
                fixed[k.strip()] = float(v)
            for path in plot_sweep(args.out_dir, args.x, args.y, fixed or None, args.out):
                print(f"wrote {path}")
        except (ValueError, FileNotFoundError) as err:
            print(f"{prog} plot: error: {err}", file=sys.stderr)
            return 2
        return 0
    args = build_parser(prog).parse_args(argv)
    if args.worker_core is not None:
        _become_worker(args.worker_core)
    try:
        workers = args.workers if args.workers is not None else default_workers(args)
        if workers != 1:
            return _run_workers(argv, args, prog, workers)
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    try:
        from fpid_jax.parallel import use_all_cpu_cores, with_device_count

        if args.devices is not None:
            if args.devices < 1:
                raise ValueError(f"--devices={args.devices} must be >= 1")
            os.environ["XLA_FLAGS"] = with_device_count(os.environ.get("XLA_FLAGS", ""),
                                                        args.devices)
        else:
            use_all_cpu_cores()
        cfg = load_config(config_from_args(args))  # before anything runs
        n, pid, coordinated = _distribution(args)
        out = run_sweep(cfg, args.out, args.memory_gib, args.chunk_flights,
                        not args.no_progress, num_processes=n, process_id=pid,
                        coordinated=coordinated, pause_s=args.pause_after_chunk)
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    if args.worker_core is None:  # a worker's launcher reports for it
        _report(out, _read_manifest(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
