"""Calibration as data: the control chain and global physical parameters fitted to the lab,
applied to a scenario.

A calibration is a mapping ``{name: value}``: optionally ``"chain"``, a name of
``fpid_jax.bridge.CHAINS``, values of the scenario parameters of :mod:`fpid_jax.params`
named in ``CALIBRATED`` (the same for every controller; ``python -m lab calibrate`` fits the
ones ``FITTED`` lists for its chain on the paper's no-wind tables), and optionally ``"wind"``,
the lab's wind as a model of ``fpid_jax.wind_models`` and its values (``python -m lab
calibrate-wind`` fits it on the wind tables). On disk it is the JSON record the fit writes,
whose ``best`` entry holds the values (a user's record is read by
``sims.inputs.read_calibration`` through its typed schema); :func:`apply_calibration` sets
the chain and the parameters on a scenario and :func:`calibrated_wind` builds its wind.

The package ships one record, ``fpid_jax/data/calibration.json`` (:data:`SHIPPED`, versioned
with the package, its ``version`` entry; earlier versions stay loadable beside it as
``calibration_v<N>.json``, :func:`shipped_calibration` reads either);
:func:`fpid_jax.paper_scenario` applies it unless told ``calibrated=False``.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path

from .bridge import CHAINS, with_chain
from .params import SCENARIO
from .wind_models import build_wind, check_wind

__all__ = [
    "CALIBRATED",
    "FITTED",
    "SHIPPED",
    "apply_calibration",
    "calibrated_wind",
    "check_calibration",
    "shipped_calibration",
    "shipped_version",
]

CALIBRATED = (
    "tilt_max_deg",
    "att_omega",
    "drag_scale",
    "pos_noise_mm",
    "vel_cutoff_hz",
    "vz_max_mps",
    "bridge_max_v",
)
# What the fit frees per chain, at most six: the low-pass cutoff only where the chain uses
# it, the bridge's bound only where there is a bridge.
FITTED = {
    "direct": (
        "tilt_max_deg",
        "att_omega",
        "drag_scale",
        "pos_noise_mm",
        "vel_cutoff_hz",
        "vz_max_mps",
    ),
    "safebebop-2017": (
        "tilt_max_deg",
        "att_omega",
        "drag_scale",
        "pos_noise_mm",
        "vz_max_mps",
        "bridge_max_v",
    ),
    "safebebop-2017-feedback": (
        "tilt_max_deg",
        "att_omega",
        "drag_scale",
        "pos_noise_mm",
        "vz_max_mps",
        "bridge_max_v",
    ),
    "safebebop-2019": (
        "tilt_max_deg",
        "att_omega",
        "drag_scale",
        "pos_noise_mm",
        "vz_max_mps",
        "bridge_max_v",
    ),
}
SHIPPED = Path(__file__).parent / "data" / "calibration.json"


def check_calibration(values: Mapping, where: str = "calibration") -> dict[str, float]:
    """``values`` as ``{name: float}``, every name in ``CALIBRATED`` and every value finite
    and in its parameter's allowed range; otherwise a one-line ``ValueError`` naming
    ``where``, the key and the range."""
    if not isinstance(values, Mapping):
        raise ValueError(
            f"{where} must be a table of {{name: value}} with names in {', '.join(CALIBRATED)}"
        )
    out = {}
    for name, v in values.items():
        if name == "wind":
            out[name] = check_wind(v, f"{where}.wind")
            continue
        if name == "chain":
            if v not in CHAINS:
                raise ValueError(f"{where}.chain={v!r} is not one of {', '.join(CHAINS)}")
            out[name] = v
            continue
        if name not in CALIBRATED:
            raise ValueError(
                f"{where}: unknown parameter {name!r}; allowed: {', '.join(CALIBRATED)}"
            )
        out[name] = SCENARIO[name].check(v, f"{where}.{name}")
    if "chain" in out and CHAINS[out["chain"]][0] is None and "bridge_max_v" in out:
        raise ValueError(
            f"{where}.bridge_max_v is given but chain {out['chain']!r} has no "
            "bridge; drop it or name a safebebop chain"
        )
    return out


def apply_calibration(scenario, values: Mapping | None):
    """The scenario with the calibrated chain and parameters set (``values`` None or empty:
    unchanged). Values may be arrays with a leading batch shape (a batch axis of the
    scenario). The calibration's wind is not applied: a calm scenario stays calm
    (:func:`calibrated_wind` gives it)."""
    if not values:
        return scenario
    unknown = sorted(set(values) - set(CALIBRATED) - {"chain", "wind"})
    if unknown:
        raise ValueError(
            f"calibration has unknown parameter(s) {unknown}; allowed: "
            f"{sorted(CALIBRATED)}, chain and wind"
        )
    if "chain" in values:
        scenario = with_chain(scenario, values["chain"])
    for name, value in values.items():
        if name not in ("chain", "wind"):
            scenario = SCENARIO[name].apply(scenario, value)
    return scenario


def calibrated_wind(values: Mapping | None, dtype=None):
    """The lab's wind of a calibration (``fpid_jax.wind_models``), or None if it has none."""
    if not values or "wind" not in values:
        return None
    return build_wind(values["wind"], dtype or "float32")


def _record_best(path: Path) -> dict:
    """The checked ``best`` values of a record shipped in the package (trusted data, read
    here; a user's files are read by ``sims``, through its typed schemas)."""
    return check_calibration(json.loads(path.read_text())["best"], f"calibration {path.name}")


@functools.cache
def _shipped(version: int | None) -> tuple:
    path = SHIPPED if version is None else SHIPPED.parent / f"calibration_v{version}.json"
    if not path.is_file():
        versions = sorted(
            int(p.stem.rpartition("_v")[2]) for p in SHIPPED.parent.glob("calibration_v*.json")
        )
        raise ValueError(
            f"calibration version={version!r} is not shipped; shipped: "
            f"{', '.join(map(str, versions))} and the current one (None)"
        )
    return tuple(_record_best(path).items())


@functools.cache
def shipped_version() -> int:
    """The version of the calibration shipped with the package (:data:`SHIPPED`)."""
    return int(json.loads(SHIPPED.read_text()).get("version", 1))


def shipped_calibration(version: int | None = None) -> dict:
    """The calibration shipped with the package (:data:`SHIPPED`), or an earlier shipped
    version of it (``calibration_v<version>.json``), read once per process."""
    return dict(_shipped(version))
