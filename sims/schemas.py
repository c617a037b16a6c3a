"""One typed schema per file kind the tool reads, declared once (pydantic v2, strict) and used
by every reader, the Python API and the ``fpid`` command alike.

Strict means: no string taken as a number, no true/false as a number, no list or table where a
scalar belongs, every number finite and inside its range of the parameter registry
(``fpid_jax.params``: the range is written there and nowhere else), every key known, every
list and table bounded in length. The documents reach the schemas parsed and bounded in size
and depth by ``sims.documents``. :func:`validate` turns the first problem into one line
naming the file, the key path and what is allowed.

Kinds: :class:`CalibrationRecord` (``python -m lab calibrate`` records), :class:`CurvesFile`
(``curves.yaml``/``knob.yaml`` of ``fpid pareto``), :data:`ControllersFile`
(``controllers.yaml``, ``tuned.yaml``), :class:`SweepDocument` (``fpid sweep`` configs),
:class:`Waypoint` (one row of a waypoints CSV), :class:`SweepManifest` (a sweep folder's
``manifest.json``, read back to resume), :class:`ComparisonRecord` (``python -m lab pareto``'s
record, read back to continue). pydantic was chosen over msgspec by ``python -m lab schemas``
(docs/performance.md).
"""

from __future__ import annotations

import functools
from typing import Annotated, Any, Literal, Union

import pydantic
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, JsonValue, StringConstraints

from fpid_jax.bridge import CHAINS
from fpid_jax.calibration import CALIBRATED
from fpid_jax.params import CONTROLLER, PARAMS, SCENARIO, WIND
from fpid_jax.wind_models import PEAK_MPS, WIND_MODELS

from .validation import STRICT, Finite, Name, Text, bounded, integer, number, validate

__all__ = [
    "CalibrationRecord",
    "CalibrationValues",
    "ComparisonRecord",
    "ControllersFile",
    "CurvesFile",
    "SimBenchRecord",
    "SweepDocument",
    "SweepManifest",
    "Waypoint",
    "validate",
]

MAX_ENTRIES = 1000  # controllers in one file, keys in one provenance table
MAX_POINTS = 100_001  # a curve table's grid (the tool writes 401)
MAX_VALUES = 100_000  # explicit grid values of one swept parameter
WAYPOINT_LIMIT_M = 1000.0  # float32 keeps 0.06 mm steps there; a lab is ten metres across


# --- calibration ---------------------------------------------------------------------------


def _wind_model(name: str) -> type[BaseModel]:
    model = WIND_MODELS[name]

    def peak(self):
        p = float(model.peak(self.model_dump()))
        if p > PEAK_MPS + 1e-9:
            raise ValueError(
                f"the wind peaks at {p:g} m/s where the drone flies; the paper's "
                f"is at most {PEAK_MPS:g} m/s"
            )
        return self

    fields = {k: (number(WIND[k]), ...) for k in model.params}
    return pydantic.create_model(
        f"Wind_{name}",
        __config__=STRICT,
        model=(Literal[name], ...),
        __validators__={"peak": pydantic.model_validator(mode="after")(peak)},
        **fields,
    )


WIND_SCHEMAS = {name: _wind_model(name) for name in WIND_MODELS}
Wind = Annotated[Union[tuple(WIND_SCHEMAS.values())], Field(discriminator="model")]  # noqa: UP007


def _bridge_consistent(self):
    if self.chain is not None and CHAINS[self.chain][0] is None and self.bridge_max_v is not None:
        raise ValueError(
            f"bridge_max_v is given but chain {self.chain!r} has no bridge; drop "
            "it or name a safebebop chain"
        )
    return self


CalibrationValues = pydantic.create_model(
    "CalibrationValues",
    __config__=STRICT,
    __validators__={"bridge": pydantic.model_validator(mode="after")(_bridge_consistent)},
    chain=(Literal[tuple(CHAINS)], None),
    wind=(Wind, None),
    **{k: (number(SCENARIO[k]), None) for k in CALIBRATED},
)

Provenance = Annotated[dict[Name, JsonValue], Field(max_length=MAX_ENTRIES)]


class CalibrationRecord(BaseModel):
    """A calibration record: its ``best`` values are what a flight takes; the rest says how
    the fit was made (kept as written)."""

    model_config = STRICT
    best: CalibrationValues
    command: Text | None = None
    version: integer(1, 1000) | None = None
    fitted_on: Text | None = None
    objective: Text | None = None
    n_seeds: integer(1, 100_000) | None = None
    seed: integer(0, 2**31 - 1) | None = None
    seconds: Finite | None = None
    wall_s: Finite | None = None
    parameters: Provenance | None = None
    chains: Provenance | None = None
    best_objective: Finite | None = None
    fixed_at_literature: Provenance | None = None
    wind_fit: Provenance | None = None
    history: Annotated[list[JsonValue], Field(max_length=MAX_ENTRIES)] | None = None
    uncalibrated_objective: Finite | None = None
    defaults: Provenance | None = None


# --- controllers and curves files ------------------------------------------------------------

_ROS = ("k_p", "k_i", "k_d", "alpha_p", "alpha_i", "alpha_d")

ControllerEntry = pydantic.create_model(
    "ControllerEntry",
    __config__=STRICT,
    **{k: (number(CONTROLLER[k]), ...) for k in _ROS},
    **{k: (number(CONTROLLER[k]), None) for k in ("k_e", "k_de")},
)
# Another family's entry (fpid pareto --space pid, fpid tune --space per-axis write them): its
# family and its parameters by name, checked against the family's ranges by
# sims.controller_files (the names depend on the family).
FamilyEntry = pydantic.create_model(
    "FamilyEntry",
    __config__=ConfigDict(strict=True, extra="allow", frozen=True),
    family=(Name, ...),
)
AnyControllerEntry = Annotated[
    Union[  # noqa: UP007
        Annotated[ControllerEntry, pydantic.Tag("~ros")],
        Annotated[FamilyEntry, pydantic.Tag("~family")],
    ],
    pydantic.Discriminator(
        lambda v: "~family" if isinstance(v, dict) and "family" in v else "~ros"
    ),
]
ControllersFile = Annotated[
    dict[Name, AnyControllerEntry], Field(min_length=1, max_length=MAX_ENTRIES)
]

Table = Annotated[list[Finite], Field(min_length=3, max_length=MAX_POINTS)]


def _curve_problem(v: list[float]) -> str | None:
    """What keeps a table from being a curve Remark 2 can read, or None."""
    if any(abs(x) > 1.0 for x in v) or any(b < a for a, b in zip(v, v[1:], strict=False)):
        return "the curve must stay in [-1, 1] and never decrease"
    if abs(v[0] + 1.0) > 1e-9 or abs(v[-1] - 1.0) > 1e-9:
        return "the curve must pass through (-1, -1) and (1, 1)"
    return None


AxisCurves = pydantic.create_model(
    "AxisCurves",
    __config__=STRICT,
    **{k: (number(CONTROLLER[k]), ...) for k in ("k_p", "k_i", "k_d", "k_e", "k_de")},
    **{f"phi_{t}": (Table, ...) for t in "pid"},
)
AxisRos = pydantic.create_model(
    "AxisRos", __config__=STRICT, **{k: (number(CONTROLLER[k]), ...) for k in _ROS}
)


class Axes(BaseModel):
    model_config = STRICT
    x: AxisCurves
    y: AxisCurves
    z: AxisCurves


class RosAxes(BaseModel):
    model_config = STRICT
    x: AxisRos
    y: AxisRos
    z: AxisRos


class CurvesEntry(BaseModel):
    model_config = STRICT
    axes: Axes
    family: Name = None
    parameters: Annotated[dict[Name, Finite], Field(max_length=MAX_ENTRIES)] = None
    ros: RosAxes = None


def _sigma(v: list[float]) -> list[float]:
    if v[0] != -1.0 or v[-1] != 1.0 or any(b <= a for a, b in zip(v, v[1:], strict=False)):
        raise ValueError("sigma must rise strictly from -1 to 1 (at least 3 points)")
    return v


class Knob(BaseModel):
    """How a learnt front's controllers were made (``fpid pareto --export-knob``)."""

    model_config = STRICT
    model: Text
    control_points_z: Annotated[
        list[Annotated[list[Finite], Field(max_length=MAX_ENTRIES)]], Field(max_length=MAX_ENTRIES)
    ]


class CurvesFile(BaseModel):
    """``fpid-jax-curves/1`` (``sims.controller_files.curves_document``; a knob file adds
    ``knob``)."""

    model_config = STRICT
    schema_: Literal["fpid-jax-curves/1"] = Field(alias="schema")
    sigma: Annotated[Table, AfterValidator(_sigma)]
    controllers: Annotated[dict[Name, CurvesEntry], Field(min_length=1, max_length=MAX_ENTRIES)]
    note: Text = None
    knob: Knob = None

    @pydantic.model_validator(mode="after")
    def _tables(self):
        n = len(self.sigma)
        for name, entry in self.controllers.items():
            for axis in "xyz":
                for t in "pid":
                    table = getattr(getattr(entry.axes, axis), f"phi_{t}")
                    where = f"controllers.{name}.axes.{axis}.phi_{t}"
                    if len(table) != n:
                        raise ValueError(f"{where} has {len(table)} values; the grid sigma has {n}")
                    problem = _curve_problem(table)
                    if problem:
                        raise ValueError(f"{where}: {problem}")
        return self


# --- sweep configs -------------------------------------------------------------------------

SCENARIO_SWEEPABLE = ("mass", "drag_scale", "wind_scale")  # beside the controller's
# The paper family's sweepable parameters with the scenario's, in the grid's axis order (first
# slowest): what a sweep of controller = "paper" takes (another family: its own, the same way).
SWEEPABLE = (
    "alpha_p",
    "alpha_i",
    "alpha_d",
    "k_p",
    "k_i",
    "k_d",
    *SCENARIO_SWEEPABLE,
)
SWEEP_METHODS = ("grid", "random", "sobol", "lhs")
# The air, as every command spells it (sims.options.AIRS; tests/test_options.py holds them equal).
SWEEP_WINDS = ("lab", "none")


def _spec(name: str, p=None) -> Any:
    p = PARAMS[name] if p is None else p
    rng = pydantic.create_model(
        f"Range_{name}",
        __config__=STRICT,
        low=(number(p), None),
        high=(number(p), None),
        count=(integer(0, 10**9), None),
        values=(Annotated[list[number(p)], Field(max_length=MAX_VALUES)], None),
    )
    kind = pydantic.Discriminator(lambda v: "~range" if isinstance(v, dict) else "~fixed")
    return Annotated[
        Union[  # noqa: UP007
            Annotated[number(p), pydantic.Tag("~fixed")],
            Annotated[rng, pydantic.Tag("~range")],
        ],
        kind,
    ]


class SweepDesign(BaseModel):
    model_config = STRICT
    method: Literal[SWEEP_METHODS] = "grid"
    n: integer(0, 10**9) = None


class SweepScenario(BaseModel):
    model_config = STRICT
    trajectory: Name = None
    waypoints: Annotated[str, StringConstraints(min_length=1, max_length=4096)] = None
    wind: Literal[SWEEP_WINDS] = "lab"
    seconds: Finite = None
    calibration: Annotated[
        Union[  # noqa: UP007
            Annotated[
                Annotated[str, StringConstraints(min_length=1, max_length=4096)],
                pydantic.Tag("~file"),
            ],
            Annotated[CalibrationValues, pydantic.Tag("~table")],
        ],
        pydantic.Discriminator(lambda v: "~table" if isinstance(v, dict) else "~file"),
    ] = None


@functools.cache
def sweep_parameters(params: tuple) -> type[BaseModel]:
    """A document ``{parameters: {...}}``: the ``[parameters]`` table of a sweep of a family
    (``params`` its ``(name, Param)`` pairs, the controller's and the scenario's, each a number
    or a range in its range), alone under its key for the messages' key paths."""
    table = pydantic.create_model(
        "SweepParameters", __config__=STRICT, **{n: (_spec(n, p), None) for n, p in params}
    )
    return pydantic.create_model(
        "SweepParametersDocument", __config__=STRICT, parameters=(table, ...)
    )


class SweepDocument(BaseModel):
    """A sweep config's structure (``sims.sweep.config`` checks how its parts fit, and its
    ``[parameters]`` by :func:`sweep_parameters` of the controller's family)."""

    model_config = STRICT
    controller: Name = "paper"
    seeds: integer(1, 100_000) = 10
    base_seed: integer(0, 2**31 - 1) = 0
    design: SweepDesign = SweepDesign()
    parameters: Annotated[dict[Name, JsonValue], Field(max_length=MAX_ENTRIES)] = {}
    scenario: SweepScenario = SweepScenario()


# --- waypoints -------------------------------------------------------------------------------


class Waypoint(BaseModel):
    """One waypoint row: a position (m, world frame, z up) and the time held there (s)."""

    model_config = STRICT
    x: bounded(-WAYPOINT_LIMIT_M, WAYPOINT_LIMIT_M, "m")
    y: bounded(-WAYPOINT_LIMIT_M, WAYPOINT_LIMIT_M, "m")
    z: bounded(0.0, WAYPOINT_LIMIT_M, "m")
    hold: bounded(0.0, 86_400.0, "s", low_open=True)


# --- records read back ---------------------------------------------------------------------

Span = Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=2, max_length=2)]


class ManifestChunk(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    index: integer(0, 10**9)
    status: Literal["pending", "done"]
    file: Annotated[str, StringConstraints(pattern=r"^chunks/chunk_\d{6}\.parquet$")]
    rows: Span
    configs: Span


class SweepManifest(BaseModel):
    """The keys a sweep folder's ``manifest.json`` must hold to be resumed (the rest are the
    sweep's own records and are kept as written)."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    format: Name
    config_hash: Name
    status: Name
    chunks: Annotated[list[ManifestChunk], Field(max_length=10**7)]
    n_flights: integer(0, 10**12)
    n_configs: integer(0, 10**12)
    n_chunks: integer(0, 10**7)
    chunk_configs: integer(0, 10**12)
    runs: list[JsonValue]

    @pydantic.model_validator(mode="after")
    def _count(self):
        if len(self.chunks) != self.n_chunks:
            raise ValueError(f"{len(self.chunks)} chunks listed, n_chunks is {self.n_chunks}")
        for i, c in enumerate(self.chunks):
            if c.index != i:
                raise ValueError(f"chunk entry {i} has index {c.index}")
        return self


class _RateTarget(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    value: bounded(0.0, 1e12, "flight-s/s", low_open=True)


class _SimTargets(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    jax_sim_s_per_s_at_4096: _RateTarget


class SimBenchRecord(BaseModel):
    """What a sweep's time estimate reads of ``fpid bench sim``'s record: the measured rate."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    targets: _SimTargets


class ComparisonRecord(BaseModel):
    """What ``python -m lab pareto`` needs of its record to continue it."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)
    config: Annotated[dict[Name, JsonValue], Field(max_length=MAX_ENTRIES)]
