"""The wind models a scenario can fly: each builds the wind of a flight from at most four named
numbers, the ones a wind calibration fits (``python -m lab calibrate-wind``).

- ``dryden-gusts``: wind uniform in space, a mean along +x, Dryden turbulence and 1-cosine
  gusts (``fpid_jax.wind``; :func:`fpid_jax.wind.paper_wind` is its literature preset);
- ``fan-jet``: the lab's fan as a round free jet the drone flies in and out of
  (``fpid_jax.fan``);
- ``fan-jet-buffet``: the same jet at the textbook turbulence intensity, and the airframe's
  buffeting in it (``fpid_jax.fan``);
- ``fan-jet-shaken``: the same jet peaking at the paper's 4.5 m/s where the drone flies, its
  turbulence intensity free, and the airframe's buffeting in it (``fpid_jax.fan``).

A model's values are a mapping ``{name: value}`` with names of its ``params`` (ranges, units
and sources in ``fpid_jax.params.WIND``); values may be arrays of one batch shape (the
candidates of a fit), which becomes a batch axis of the wind. :func:`check_wind` checks a
model and its values in one line per error; :func:`build_wind` builds the ``WindParams``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import jax.numpy as jnp
import numpy as np

from .fan import fan_wind
from .params import WIND
from .wind import (
    PAPER_GUST_PEAK_MPS,
    PAPER_GUST_RATE_HZ,
    PAPER_MEAN_WIND_MPS,
    PAPER_TURB_SIGMA_U_MPS,
    WindParams,
    paper_wind,
)

__all__ = ["PAPER_PRESET", "PEAK_MPS", "WIND_MODELS", "WindModel", "build_wind", "check_wind"]

PEAK_MPS = 4.5  # "the maximum wind speed is 4.5 m/s" (the paper, Section IV.D)


@dataclasses.dataclass(frozen=True)
class WindModel:
    """One wind model.

    Attributes:
      name: its key in :data:`WIND_MODELS`.
      params: the names of its parameters (``fpid_jax.params.WIND``), in order.
      build: ``(values, dtype) -> WindParams`` for a checked mapping of ``params``.
      peak: ``values -> m/s``, the highest wind speed its values put where the drone flies
        (checked against :data:`PEAK_MPS`).
      doc: what it is, in a line.
    """

    name: str
    params: tuple[str, ...]
    build: Callable[[Mapping, object], WindParams]
    peak: Callable[[Mapping], float]
    doc: str


def _uniform(v: Mapping, dtype) -> WindParams:
    base = paper_wind(dtype)
    mean = jnp.asarray(v["wind_mean_mps"], dtype)
    sigma = jnp.asarray(v["wind_turb_mps"], dtype)
    gust = jnp.asarray(v["wind_gust_mps"], dtype)
    rate = jnp.asarray(v["wind_gust_rate_hz"], dtype)
    shape = jnp.broadcast_shapes(mean.shape, sigma.shape, gust.shape, rate.shape)
    b = lambda a: jnp.broadcast_to(a, shape + a.shape)  # noqa: E731
    unit = base.turb_sigma / base.turb_sigma[0]  # the Dryden sigmas' ratios at 1 m
    return WindParams(
        jnp.broadcast_to(mean, shape)[..., None] * b(base.gust_direction),
        jnp.broadcast_to(sigma, shape)[..., None] * b(unit),
        b(base.turb_length),
        jnp.broadcast_to(gust, shape),
        jnp.broadcast_to(rate, shape),
        b(base.gust_duration),
        b(base.gust_direction),
    )


def _fan(v: Mapping, dtype) -> WindParams:
    return fan_wind(
        v["fan_peak_mps"],
        v["fan_distance_m"],
        v["fan_azimuth_deg"],
        v["fan_intensity"],
        dtype=dtype,
    )


def _fan_buffet(v: Mapping, dtype) -> WindParams:
    # Four numbers at most: the turbulence intensity stays at the round jet's textbook value.
    return fan_wind(
        v["fan_peak_mps"],
        v["fan_distance_m"],
        v["fan_azimuth_deg"],
        WIND["fan_intensity"].default,
        v["fan_buffet_mm_per_mps"],
        dtype=dtype,
    )


def _fan_shaken(v: Mapping, dtype) -> WindParams:
    # Four numbers at most: the peak is the paper's maximum wind speed, not fitted.
    return fan_wind(
        PEAK_MPS,
        v["fan_distance_m"],
        v["fan_azimuth_deg"],
        v["fan_intensity"],
        v["fan_buffet_mm_per_mps"],
        dtype=dtype,
    )


WIND_MODELS: dict[str, WindModel] = {
    m.name: m
    for m in (
        WindModel(
            "dryden-gusts",
            ("wind_mean_mps", "wind_turb_mps", "wind_gust_mps", "wind_gust_rate_hz"),
            _uniform,
            lambda v: v["wind_mean_mps"] + v["wind_gust_mps"] + v["wind_turb_mps"],
            "uniform mean along +x, Dryden turbulence and 1-cosine gusts (fpid_jax.wind)",
        ),
        WindModel(
            "fan-jet",
            ("fan_peak_mps", "fan_distance_m", "fan_azimuth_deg", "fan_intensity"),
            _fan,
            lambda v: v["fan_peak_mps"],
            "a fan's round free jet the drone flies in and out of (fpid_jax.fan)",
        ),
        WindModel(
            "fan-jet-buffet",
            ("fan_peak_mps", "fan_distance_m", "fan_azimuth_deg", "fan_buffet_mm_per_mps"),
            _fan_buffet,
            lambda v: v["fan_peak_mps"],
            "the fan's jet at the textbook turbulence intensity, and the airframe's "
            "buffeting in it (fpid_jax.fan)",
        ),
        WindModel(
            "fan-jet-shaken",
            ("fan_distance_m", "fan_azimuth_deg", "fan_intensity", "fan_buffet_mm_per_mps"),
            _fan_shaken,
            lambda v: np.full(np.shape(v["fan_distance_m"]), PEAK_MPS),
            "the fan's jet peaking at the paper's 4.5 m/s, its turbulence intensity free, "
            "and the airframe's buffeting in it (fpid_jax.fan)",
        ),
    )
}

#: The literature preset of the uniform model, :func:`fpid_jax.wind.paper_wind`, as values.
PAPER_PRESET = {
    "wind_mean_mps": PAPER_MEAN_WIND_MPS,
    "wind_turb_mps": PAPER_TURB_SIGMA_U_MPS,
    "wind_gust_mps": PAPER_GUST_PEAK_MPS,
    "wind_gust_rate_hz": PAPER_GUST_RATE_HZ,
}


def check_wind(entry, where: str = "wind") -> dict:
    """``entry`` (``{"model": name, <its parameters>: value}``) checked: a known model, every
    one of its parameters given once, finite and in range, and the peak at most
    :data:`PEAK_MPS`; otherwise a one-line ``ValueError`` naming ``where`` and the key."""
    if not isinstance(entry, Mapping):
        raise ValueError(
            f"{where} must be a table with a model (one of "
            f"{', '.join(WIND_MODELS)}) and its parameters"
        )
    name = entry.get("model")
    if not isinstance(name, str) or name not in WIND_MODELS:
        raise ValueError(f"{where}.model={name!r} is not one of {', '.join(WIND_MODELS)}")
    model = WIND_MODELS[name]
    extra = sorted(set(entry) - set(model.params) - {"model"})
    if extra:
        raise ValueError(
            f"{where}: unknown parameter {extra[0]!r} of wind model {name!r}; "
            f"allowed: {', '.join(model.params)}"
        )
    missing = [k for k in model.params if k not in entry]
    if missing:
        raise ValueError(f"{where}: wind model {name!r} needs {', '.join(missing)}")
    out = {"model": name}
    for k in model.params:
        out[k] = WIND[k].check(entry[k], f"{where}.{k}")
    peak = float(model.peak(out))
    if peak > PEAK_MPS + 1e-9:
        raise ValueError(
            f"{where}: the wind peaks at {peak:g} m/s where the drone flies; the "
            f"paper's is at most {PEAK_MPS:g} m/s"
        )
    return out


def build_wind(entry: Mapping, dtype=jnp.float32) -> WindParams:
    """The ``WindParams`` of a wind entry (``{"model": name, ...}``; values may be arrays of
    one batch shape, unchecked, as a fit's candidates are)."""
    model = WIND_MODELS[entry["model"]]
    return model.build({k: entry[k] for k in model.params}, dtype)
