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
from pathlib import Path

from pydantic import BaseModel

from fpid_jax.calibration import SHIPPED, check_calibration
from fpid_jax.control import FAMILY_NAMES, PAPER_CELLS, family
from fpid_jax.params import PARAMS
from fpid_jax.trajectory import NAMED

from ..controller_files import resolve_controller
from ..documents import read_document
from ..inputs import read_calibration
from ..options import MIN_SECONDS
from ..schemas import (
    SCENARIO_SWEEPABLE,
    SWEEP_METHODS,
    SWEEP_WINDS,
    SWEEPABLE,
    SweepDocument,
    sweep_parameters,
    validate,
)
from ..waypoints_files import load_waypoints_csv

__all__ = [
    "CONTROLLERS",
    "FORMAT",
    "MAX_FLIGHTS",
    "METHODS",
    "SWEEPABLE",
    "WINDS",
    "ParamSpec",
    "SweepConfig",
    "config_error",
    "config_from_args",
    "load_config",
    "read_config_file",
]

MAX_FLIGHTS = 10**9
FORMAT = "fpid-sweep/1"
METHODS, WINDS = SWEEP_METHODS, SWEEP_WINDS
# The controller specs the command line offers by name (any FILE:NAME is taken too).
CONTROLLERS = FAMILY_NAMES + PAPER_CELLS
# SWEEPABLE (sims.schemas): the paper family's sweepable parameters and the scenario's, in the
# grid's axis order (first slowest); another family's are its ``sweep_order``.


def _allowed_params(fam) -> tuple[str, ...]:
    """The parameters a sweep of family ``fam`` takes, in the grid's axis order."""
    return fam.sweep_order + SCENARIO_SWEEPABLE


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
    # The controller's family (its build) and input scalings: from ``controller`` (a spec).
    family: object = dataclasses.field(default=None, compare=False, repr=False)
    scalings: tuple = ()

    def build_controller(self, values: dict):
        """The controller of ``values`` (``{name: array}``, every parameter of the family)."""
        return self.family.build(values, **dict(self.scalings))

    def calibration_values(self) -> dict | None:
        """The calibration as the mapping ``fpid_jax`` takes (its wind a table again)."""
        if not self.calibration:
            return None
        return {k: dict(v) if k == "wind" else v for k, v in self.calibration}

    @property
    def swept(self) -> tuple[str, ...]:
        """The swept parameters, in the grid's axis order."""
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
        return math.prod(
            len(p.values) if p.values is not None else p.count for p in self.parameters if p.swept
        )

    @property
    def n_flights(self) -> int:
        """Configurations times seeds."""
        return self.n_configs * self.seeds

    def normalised(self) -> dict:
        """Every setting with defaults filled in: what the results depend on (hashed)."""
        fixed = {}
        if self.family is not None and self.family != _named_family(self.family.name):
            # a file's table family: its tables fly, so the hash holds them
            fixed["controller_family"] = hashlib.sha256(repr(self.family).encode()).hexdigest()
        if self.scalings:
            fixed["controller_scalings"] = dict(self.scalings)
        return {
            "format": FORMAT,
            "dtype": "float32",
            "controller": self.controller,
            **fixed,
            "seeds": self.seeds,
            "base_seed": self.base_seed,
            "design": {"method": self.method, "n": self.n},
            "parameters": {p.name: p.normalised() for p in self.parameters},
            "scenario": {
                "trajectory": self.trajectory,
                "waypoints": [list(w) for w in self.waypoints] if self.waypoints else None,
                "wind": self.wind,
                "seconds": self.seconds,
                "calibration": self.calibration_values(),
            },
        }

    @property
    def hash(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`normalised` (sorted keys, no spaces)."""
        text = json.dumps(self.normalised(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()


def _named_family(name: str):
    """The registry's family of ``name``, or None where a family is not one by name alone."""
    try:
        return family(name)
    except ValueError:
        return None


MAX_CONFIG_BYTES = 1 << 20  # a config is a few hundred bytes


def config_error(key: str, text: str) -> ValueError:
    """The one-line error of a config problem at ``key``."""
    return ValueError(f"sweep config: {key}: {text}")


_err = config_error  # the short name of the checks below


def _param_spec(name: str, raw, method: str) -> ParamSpec:
    """One parameter's setting (its types and ranges checked by the schema): how its parts
    fit the design."""
    key = f"parameters.{name}"
    if not isinstance(raw, BaseModel):
        return ParamSpec(name, fixed=float(raw))
    if raw.values is not None:
        if method != "grid":
            raise _err(
                f"{key}.values",
                f"explicit values are only for design.method = 'grid' "
                f"(this design is {method!r}); give low and high",
            )
        extra = [k for k in ("low", "high", "count") if getattr(raw, k) is not None]
        if extra:
            raise _err(f"{key}.{extra[0]}", "give either values or low/high/count, not both")
        if not raw.values:
            raise _err(f"{key}.values", "the list is empty: the design would be empty")
        first = {}
        for i, v in enumerate(raw.values):
            if v in first:  # each copy would fly the same configurations again
                raise _err(
                    f"{key}.values[{i}]",
                    f"{v:g} repeats values[{first[v]}]: the "
                    "design would fly duplicate configurations",
                )
            first[v] = i
        return ParamSpec(name, values=tuple(raw.values))
    for k in ("low", "high"):
        if getattr(raw, k) is None:
            raise _err(f"{key}.{k}", "missing (a swept parameter needs low and high, or values)")
    low, high = raw.low, raw.high
    if low > high:
        raise _err(f"{key}.low", f"{low:g} is above high = {high:g}")
    count = raw.count
    if method == "grid":
        if count is None:
            raise _err(f"{key}.count", "missing (a grid axis needs count points, or values)")
        if count == 0:
            raise _err(f"{key}.count", "is 0: the design would be empty (allowed: >= 1)")
        if count == 1 and low != high:
            raise _err(
                f"{key}.count",
                "is 1 with low != high; give count >= 2 or fix the parameter to one value",
            )
        if count > 1 and low == high:
            raise _err(
                f"{key}.count",
                f"is {count} with low = high = {low:g}: the design "
                "would fly duplicate configurations; fix the parameter to that value",
            )
    elif count is not None:
        raise _err(
            f"{key}.count",
            f"count is only for design.method = 'grid' (this design is "
            f"{method!r}: its size is design.n)",
        )
    return ParamSpec(name, low=low, high=high, count=count)


def _read_source(path_or_dict) -> tuple[dict, Path | None]:
    if isinstance(path_or_dict, dict):
        return path_or_dict, None
    path = Path(path_or_dict)
    return read_document(path, "sweep config", MAX_CONFIG_BYTES, kinds=("toml",)), path


def read_config_file(path) -> dict:
    """The raw table of a TOML sweep config (read, not validated; see :func:`load_config`)."""
    return _read_source(path)[0]


def load_config(path_or_dict) -> SweepConfig:
    """Read and validate a sweep config (a TOML file or the same structure as a dict): its
    structure by ``sims.schemas.SweepDocument``, then how its parts fit.

    Raises:
      ValueError: one line naming the offending key and the allowed values or range
        (unknown key, wrong type, out of range, empty design, bad controller kind, ...).
      FileNotFoundError: the config, waypoints or calibration file does not exist.
    """
    src, path = _read_source(path_or_dict)
    source = "sweep config" + (f" {path}" if path else "")
    doc = validate(SweepDocument, src, source)
    method, n = _design(doc.design)
    trajectory, waypoints, wind, seconds, calibration = _scenario(doc.scenario)
    try:
        resolved = resolve_controller(doc.controller)
    except FileNotFoundError as e:
        raise FileNotFoundError(f"sweep config: controller: {e}") from None
    except ValueError as e:
        raise _err("controller", str(e)) from None
    specs = _parameters(doc.parameters, doc.controller, resolved, wind, method, source)
    base_seed = doc.base_seed
    if base_seed > 2**31 - 1 - doc.seeds:
        raise _err(
            "base_seed",
            f"{base_seed} is outside the allowed range "
            f"0..{2**31 - 1 - doc.seeds} (seeds are int32 keys)",
        )
    cfg = SweepConfig(
        doc.controller,
        doc.seeds,
        base_seed,
        method,
        n,
        tuple(specs),
        trajectory,
        waypoints,
        wind,
        seconds,
        calibration,
        source=src,
        family=resolved.family,
        scalings=resolved.scalings,
    )
    _check_size(cfg)
    return cfg


def _design(des) -> tuple[str, int | None]:
    """``[design]``: the method and, for the random designs, the number of configurations."""
    method = des.method
    if method == "grid":
        if des.n is not None:
            raise _err(
                "design.n",
                "only for method random, sobol or lhs; a grid's size is the "
                "product of its axes' counts",
            )
        return method, None
    if des.n is None:
        raise _err("design.n", f"missing: the number of configurations of the {method} design")
    if des.n == 0:
        raise _err("design.n", "is 0: the design is empty (allowed: >= 1)")
    return method, des.n


def _scenario(sc):
    """``[scenario]``: ``(trajectory, waypoints, wind, seconds, calibration)``."""
    waypoints = None
    if sc.waypoints is not None:
        if sc.trajectory is not None:
            raise _err("scenario.waypoints", "give either trajectory or waypoints, not both")
        try:
            points, hold = load_waypoints_csv(sc.waypoints)
        except FileNotFoundError:
            raise FileNotFoundError(
                f"sweep config: scenario.waypoints: file not found: {sc.waypoints}"
            ) from None
        except ValueError as e:
            raise _err("scenario.waypoints", str(e)) from None
        waypoints = tuple((*map(float, p), float(h)) for p, h in zip(points, hold, strict=True))
        trajectory = "waypoints"
    else:
        trajectory = sc.trajectory or "paper"
        if trajectory not in NAMED:
            raise _err("scenario.trajectory", f"{trajectory!r} is not one of {', '.join(NAMED)}")
    if sc.seconds is not None and sc.seconds < MIN_SECONDS:
        raise _err(
            "scenario.seconds",
            f"{sc.seconds:g} is below the allowed minimum {MIN_SECONDS:g} s (8 controller ticks)",
        )
    # No calibration key: the shipped calibration, as every other command (its values are
    # written into the config, so the manifest records what flew); "none": the literature.
    calibration = _calibration(sc.calibration or str(SHIPPED))
    return trajectory, waypoints, sc.wind, sc.seconds, calibration


def _parameters(raw: dict, controller: str, resolved, wind: str, method: str, source: str):
    """``[parameters]``: every parameter of the controller's family and the scenario's,
    swept or fixed (a controller parameter not given keeps the spec's value)."""
    fam = resolved.family
    allowed = _allowed_params(fam)
    for name in raw:
        if name not in allowed:
            what = "not a parameter of controller" if name in PARAMS else "unknown key for"
            raise _err(
                f"parameters.{name}",
                f"{what} {controller!r} (allowed: {', '.join(allowed)})",
            )
    ranges = tuple((n, fam.param(n) if n in fam.names else PARAMS[n]) for n in allowed)
    params = validate(sweep_parameters(ranges), {"parameters": raw}, source).parameters
    given = {k: v for k, v in params if v is not None}
    if "wind_scale" in given and wind == "none":
        raise _err(
            "parameters.wind_scale", "needs scenario.wind = 'lab' (there is no wind to scale)"
        )
    specs = []
    for name in allowed:
        if name in given:
            specs.append(_param_spec(name, given[name], method))
        elif name in fam.names:
            specs.append(ParamSpec(name, fixed=resolved.values[name]))
        elif not (name == "wind_scale" and wind == "none"):
            specs.append(ParamSpec(name, fixed=PARAMS[name].default))
    if not any(s.swept for s in specs):
        raise _err(
            "parameters",
            "nothing is swept: the design is empty; give at least one "
            "parameter a range, e.g. alpha_p = { low = 0.1, high = 0.9, count = 9 }",
        )
    return specs


def _check_size(cfg: SweepConfig) -> None:
    """At most ``MAX_FLIGHTS`` flights, named by the key that sets the size."""
    if cfg.n_flights > MAX_FLIGHTS:
        if cfg.method != "grid":
            key = "design.n"
        else:  # the grid's largest axis
            axis = max(
                (p for p in cfg.parameters if p.swept),
                key=lambda p: len(p.values) if p.values is not None else p.count,
            )
            key = f"parameters.{axis.name}"
        raise _err(
            key,
            f"{cfg.n_configs} configurations x {cfg.seeds} seeds = "
            f"{cfg.n_flights} flights is above the allowed maximum {MAX_FLIGHTS}",
        )


def _calibration(raw) -> tuple[tuple[str, float | str], ...] | None:
    """The calibration's values (a file's name, its values as a table, or ``'none'``: the
    literature values), as sorted pairs (the config stays hashable; the wind's own values
    pairs again)."""
    key = "scenario.calibration"
    if raw == "none":
        return None
    if isinstance(raw, BaseModel):
        values = check_calibration(raw.model_dump(exclude_none=True), key)
    else:
        try:
            values = read_calibration(raw)
        except FileNotFoundError:
            raise FileNotFoundError(f"sweep config: {key}: file not found: {raw}") from None
        except ValueError as e:
            raise _err(key, str(e)) from None
    return tuple(
        sorted(
            (name, tuple(sorted(v.items())) if name == "wind" else v) for name, v in values.items()
        )
    )


def config_from_args(args) -> dict:
    """The raw config: the TOML file (if given) with the command-line options on top.

    Args:
      args: the namespace of :func:`sims.sweep.cli.build_parser`.
    """
    if args.config is None and args.out.suffix == ".toml":
        raise ValueError(
            f"OUT={args.out} looks like a config file; give CONFIG OUT (the "
            "output folder comes last)"
        )
    raw = copy.deepcopy(read_config_file(args.config) if args.config is not None else {})
    for key, attr in (("controller", "controller"), ("seeds", "seeds"), ("base_seed", "base_seed")):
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
        sc["waypoints"] = str(args.waypoints)
    for key in ("wind", "seconds", "calibration"):
        if (value := getattr(args, key)) is not None:
            sc[key] = str(value) if isinstance(value, Path) else value
    params = raw.setdefault("parameters", {})
    given = set()
    for name, spec in args.param:
        if name in given:  # the later one would silently win
            raise ValueError(f"--param gives {name} twice; give each parameter once")
        given.add(name)
        params[name] = spec
    if args.wind == "none":
        params.pop("wind_scale", None)
    return raw
