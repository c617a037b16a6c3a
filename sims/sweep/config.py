"""The sweep config: its validated form (:class:`SweepConfig`) and the checks that build it.

Every problem is one ``ValueError`` line naming the key and the allowed values, raised by
:func:`load_config` before anything runs. Parameter ranges and defaults come from
:mod:`fpid_jax.params`, calibration checks from :mod:`fpid_jax.calibration`.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import tomllib
from pathlib import Path

from fpid_jax.calibration import SHIPPED, check_calibration, load_calibration
from fpid_jax.params import ALPHA_NAMES, PARAMS
from fpid_jax.trajectory import NAMED

from ..options import MIN_SECONDS
from ..waypoints_files import load_waypoints_csv

__all__ = ["CONTROLLERS", "FORMAT", "MAX_FLIGHTS", "METHODS", "SWEEPABLE", "WINDS", "ParamSpec",
           "SweepConfig", "config_error", "config_from_args", "load_config", "read_config_file"]

MAX_FLIGHTS = 10**9
FORMAT = "fpid-sweep/1"
METHODS = ("grid", "random", "sobol", "lhs")
CONTROLLERS = ("sit2", "t1", "pid")
WINDS = ("none", "paper")
# The sweepable parameters of fpid_jax.params, in the grid's axis order (first slowest).
SWEEPABLE = ("alpha_p", "alpha_i", "alpha_d", "k_p", "k_i", "k_d", "mass", "drag_scale",
             "wind_scale")


def _allowed_params(controller: str) -> tuple[str, ...]:
    return tuple(n for n in SWEEPABLE if controller == "sit2" or n not in ALPHA_NAMES)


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
        """Whether the parameter varies across the design."""
        return self.fixed is None

    def normalised(self) -> dict:
        """The setting as the normalised config records it."""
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
    """A validated sweep (see the package docstring); build it with :func:`load_config`."""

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
    calibration: tuple[tuple[str, float | str], ...] | None
    source: dict = dataclasses.field(compare=False, repr=False)

    def calibration_values(self) -> dict | None:
        """The calibration as the mapping ``fpid_jax`` takes (its wind a table again)."""
        if not self.calibration:
            return None
        return {k: dict(v) if k == "wind" else v for k, v in self.calibration}

    @property
    def swept(self) -> tuple[str, ...]:
        """The swept parameters, in ``SWEEPABLE`` order."""
        return tuple(p.name for p in self.parameters if p.swept)

    @property
    def fixed(self) -> dict[str, float]:
        """The fixed parameters and their values."""
        return {p.name: p.fixed for p in self.parameters if not p.swept}

    def spec(self, name: str) -> ParamSpec:
        """The setting of parameter ``name``."""
        return next(p for p in self.parameters if p.name == name)

    @property
    def n_configs(self) -> int:
        """The number of configurations of the design."""
        if self.method != "grid":
            return int(self.n)
        return math.prod(len(p.values) if p.values is not None else p.count
                         for p in self.parameters if p.swept)

    @property
    def n_flights(self) -> int:
        """Configurations times seeds."""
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
                         "calibration": self.calibration_values()},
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


def config_error(key: str, text: str) -> ValueError:
    """The one-line error of a config problem at ``key``."""
    return ValueError(f"sweep config: {key}: {text}")


_err = config_error  # the short name of the checks below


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

    method, n = _design(src.get("design", {}))
    trajectory, waypoints, wind, seconds, calibration = _scenario(src.get("scenario", {}))
    specs = _parameters(src.get("parameters", {}), controller, wind, method)
    cfg = SweepConfig(controller, seeds, base_seed, method, n, tuple(specs), trajectory,
                      waypoints, wind, seconds, calibration, source=src)
    _check_size(cfg)
    return cfg


def _design(des) -> tuple[str, int | None]:
    """``[design]``: the method and, for the random designs, the number of configurations."""
    if not isinstance(des, dict):
        raise _err("design", "must be a table with keys method, n")
    _unknown(des, _DESIGN_KEYS, "design")
    method = _choice("design.method", des.get("method", "grid"), METHODS)
    if method == "grid":
        if "n" in des:
            raise _err("design.n", "only for method random, sobol or lhs; a grid's size is the "
                       "product of its axes' counts")
        return method, None
    if "n" not in des:
        raise _err("design.n", f"missing: the number of configurations of the {method} "
                   "design")
    n = _integer("design.n", des["n"], 0, MAX_FLIGHTS)
    if n == 0:
        raise _err("design.n", "is 0: the design is empty (allowed: >= 1)")
    return method, n


def _scenario(sc):
    """``[scenario]``: ``(trajectory, waypoints, wind, seconds, calibration)``."""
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
        trajectory = _choice("scenario.trajectory", sc.get("trajectory", "paper"), NAMED)
    seconds = None
    if "seconds" in sc:
        seconds = _number("scenario.seconds", sc["seconds"])
        if seconds < MIN_SECONDS:
            raise _err("scenario.seconds", f"{seconds:g} is below the allowed minimum "
                       f"{MIN_SECONDS:g} s (8 controller ticks)")
    # No calibration key: the shipped calibration, as every other command (its values are
    # written into the config, so the manifest records what flew); "none": the literature.
    calibration = _calibration(sc.get("calibration", str(SHIPPED)))
    return trajectory, waypoints, wind, seconds, calibration


def _parameters(params, controller: str, wind: str, method: str) -> list:
    """``[parameters]``: every parameter of the controller, swept or fixed."""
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
    return specs


def _check_size(cfg: SweepConfig) -> None:
    """At most ``MAX_FLIGHTS`` flights, named by the key that sets the size."""
    if cfg.n_flights > MAX_FLIGHTS:
        if cfg.method != "grid":
            key = "design.n"
        else:  # the grid's largest axis
            axis = max((p for p in cfg.parameters if p.swept),
                       key=lambda p: len(p.values) if p.values is not None else p.count)
            key = f"parameters.{axis.name}"
        raise _err(key, f"{cfg.n_configs} configurations x {cfg.seeds} seeds = "
                   f"{cfg.n_flights} flights is above the allowed maximum {MAX_FLIGHTS}")


def _calibration(raw) -> tuple[tuple[str, float | str], ...] | None:
    key = "scenario.calibration"
    if raw == "none":
        return None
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
    # Strictly numbers (the registry's check also takes numeric strings and arrays), the
    # chain's name, and the wind's model and numbers as pairs (the config stays hashable).
    def entry(name, v):
        if name == "chain":
            return v
        if name == "wind":
            return tuple(sorted((k, w if k == "model" else _number(f"{key}.wind.{k}", w))
                                for k, w in v.items()))
        return _number(f"{key}.{name}", v)

    return tuple(sorted((name, entry(name, v)) for name, v in values.items()))


def config_from_args(args) -> dict:
    """The raw config: the TOML file (if given) with the command-line options on top.

    Args:
      args: the namespace of :func:`sims.sweep.cli.build_parser`.
    """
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
