"""Controller files: the ``controllers.yaml`` / ``controllers.json`` that ``fpid pareto`` and
``fpid tune`` write, read back into SI-IT2-FPID parameters; and the curves files
(``curves.yaml`` / ``curves.json``, any fuzzy PID as tables: :func:`curves_document` makes
them, :func:`load_curves` reads them).

A controllers file maps entry names to parameter tables, keys as in the authors' ROS
dynamic_reconfigure (``k_p, k_i, k_d, alpha_p, alpha_i, alpha_d``, optionally ``k_e, k_de``)::

    knee:
      k_p: 0.58985
      ...

YAML is read by pyyaml's safe loader, with aliases and repeated keys refused (the file and
line named); the structure must be that table of tables of numbers, and every value is
checked against its range in ``fpid_jax.params``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import yaml

from fpid_jax.control import ROS_KEYS, FPIDGains, check_axis_gains
from fpid_jax.curves import AXES, control_curves, curve_grid
from fpid_jax.curves import DEFAULT_POINTS as CURVE_POINTS
from fpid_jax.params import CONTROLLER

__all__ = ["REQUIRED_KEYS", "SCHEMA", "controller_from_entry", "curves_document",
           "load_controllers", "load_curves", "parse_spec"]

REQUIRED_KEYS = ROS_KEYS
OPTIONAL_KEYS = ("k_e", "k_de")
MAX_FILE_BYTES = 1 << 20  # a controllers file is a few hundred bytes; refuse what is not one



def _read(path: Path) -> str:
    if not path.exists():
        raise FileNotFoundError(f"controllers file {path} not found")
    if not path.is_file():
        raise ValueError(f"controllers file {path}: not a regular file")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ValueError(f"controllers file {path}: larger than {MAX_FILE_BYTES} bytes; not a "
                         "controllers file")
    try:
        return path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"controllers file {path}: not UTF-8 text") from None


class _StrictLoader(yaml.SafeLoader):
    """pyyaml's safe loader refusing aliases (no document here needs one, and an alias bomb
    would expand without bound) and a key given twice (YAML would keep the last)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise _Refused(mark.line + 1, "aliases (*name) are not allowed")
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise _Refused(key_node.start_mark.line + 1, f"{key!r} appears twice")
            seen.add(key)
        return super().construct_mapping(node, deep)


class _Refused(Exception):
    def __init__(self, line: int, what: str):
        super().__init__(what)
        self.line, self.what = line, what


def _parse_yaml(text: str, path: Path):
    """The YAML document of ``text``; one line naming ``path`` and the line otherwise."""
    try:
        loader = _StrictLoader(text)
        try:
            node = loader.get_single_node()
            doc = loader.construct_document(node) if node is not None else None
        finally:
            loader.dispose()
    except _Refused as err:
        raise ValueError(f"{path}:{err.line}: {err.what}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise ValueError(f"{path}{line}: not YAML ({getattr(err, 'problem', err)})") from None
    if not isinstance(doc, dict):
        line = node.start_mark.line + 1 if node is not None else 1
        raise ValueError(f"{path}:{line}: not a table of entries of parameters")
    return doc


def _entries(raw, path: Path) -> dict[str, dict[str, float]]:
    """A table of entries of numbers, as floats."""
    if not isinstance(raw, dict) or not all(isinstance(v, dict) for v in raw.values()):
        raise ValueError(f"controllers file {path}: not a table of entries of parameters")
    out = {}
    for name, table in raw.items():
        out[str(name)] = {}
        for k, v in table.items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ValueError(f"controllers file {path}: {name}.{k} is not a number")
            out[str(name)][str(k)] = float(v)
    return out


def load_controllers(path: str | os.PathLike) -> dict[str, dict[str, float]]:
    """Every entry of a controllers file (``.yaml``/``.yml`` or ``.json``), unchecked values.

    Raises:
      FileNotFoundError: no such file.
      ValueError: not a controllers file (the message names the file and, for YAML, the line).
    """
    path = Path(path)
    text = _read(path)
    if path.suffix.lower() == ".json":
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(f"controllers file {path}: not JSON ({err.msg}, line "
                             f"{err.lineno})") from None
    elif path.suffix.lower() in (".yaml", ".yml"):
        raw = _parse_yaml(text, path)
    else:
        raise ValueError(f"controllers file {path}: the name must end in .yaml, .yml or .json")
    out = _entries(raw, path)
    if not out:
        raise ValueError(f"controllers file {path}: no entries")
    return out


def controller_from_entry(entry: dict[str, float], where: str) -> FPIDGains:
    """SI-IT2-FPID parameters of one entry, every key known and every value in its range
    (``where`` names the entry in messages)."""
    unknown = sorted(set(entry) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; allowed: "
                         f"{list(REQUIRED_KEYS + OPTIONAL_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in entry]
    if missing:
        raise ValueError(f"{where}: missing keys {missing}")
    values = {}
    for k in REQUIRED_KEYS + OPTIONAL_KEYS:
        values[k] = CONTROLLER[k].check(entry.get(k, CONTROLLER[k].default), f"{where}: {k}")
    return FPIDGains(**values)


def parse_spec(spec: str) -> tuple[Path, str]:
    """``FILE:NAME`` (an entry of a controllers file) split into the path and the name."""
    path, sep, name = str(spec).rpartition(":")
    if not sep or not path or not name:
        raise ValueError(f"{spec!r} is not FILE:NAME (e.g. results/pareto/controllers.yaml:knee)")
    return Path(path), name


MAX_CURVES_BYTES = 16 << 20  # a few controllers of three 401-point tables per axis: < 1 MiB


def _curves_text(path: Path) -> dict:
    if not path.exists():
        raise FileNotFoundError(f"curves file {path} not found")
    if not path.is_file():
        raise ValueError(f"curves file {path}: not a regular file")
    if path.stat().st_size > MAX_CURVES_BYTES:
        raise ValueError(f"curves file {path}: larger than {MAX_CURVES_BYTES} bytes")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"curves file {path}: not UTF-8 text") from None
    suffix = path.suffix.lower()
    if suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(f"curves file {path}: not JSON ({err.msg}, line {err.lineno})"
                             ) from None
    if suffix in (".yaml", ".yml"):
        try:
            return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            line = f", line {mark.line + 1}" if mark is not None else ""
            raise ValueError(f"curves file {path}: not YAML{line}") from None
    raise ValueError(f"curves file {path}: the name must end in .yaml, .yml or .json")


def _numbers(x, where: str, n: int | None = None) -> np.ndarray:
    if not isinstance(x, list) or not all(isinstance(v, int | float) and
                                          not isinstance(v, bool) for v in x):
        raise ValueError(f"{where} is not a list of numbers")
    a = np.asarray(x, np.float64)
    if n is not None and a.shape != (n,):
        raise ValueError(f"{where} has {a.size} values; the grid sigma has {n}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where} holds a value that is not finite")
    return a


def load_curves(path: str | os.PathLike) -> dict[str, dict]:
    """Every controller of a curves file (schema ``fpid-jax-curves/1``, see
    :func:`curves_document`), checked, in the form of
    ``fpid_jax.curves.control_curves`` (``curves_controller`` flies it).

    Checks: the schema line; ``sigma`` strictly increasing from -1 to 1; every axis's gains
    in their ranges (``fpid_jax.params``); every table as long as ``sigma``, finite, inside
    [-1, 1], non-decreasing (the curve's reading by Remark 2 needs a monotone curve) and
    through (-1, -1) and (1, 1).

    Raises:
      FileNotFoundError: no such file.
      ValueError: one line naming the file, the entry and what is wrong.
    """
    path = Path(path)
    doc = _curves_text(path)
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ValueError(f"curves file {path}: not a curves file (schema must be {SCHEMA!r})")
    sigma = _numbers(doc.get("sigma"), f"curves file {path}: sigma")
    if sigma.size < 3 or sigma[0] != -1.0 or sigma[-1] != 1.0 or np.any(np.diff(sigma) <= 0):
        raise ValueError(f"curves file {path}: sigma must rise strictly from -1 to 1 (at "
                         "least 3 points)")
    entries = doc.get("controllers")
    if not isinstance(entries, dict) or not entries:
        raise ValueError(f"curves file {path}: no controllers")
    out = {}
    for name, entry in entries.items():
        where = f"curves file {path}: {name}"
        axes = entry.get("axes") if isinstance(entry, dict) else None
        if not isinstance(axes, dict) or sorted(axes) != sorted(AXES):
            raise ValueError(f"{where}: axes must hold x, y and z")
        c = {"sigma": sigma}
        for axis in AXES:
            table = axes[axis]
            if not isinstance(table, dict):
                raise ValueError(f"{where}.{axis} is not a table")
            row = {}
            for k in ("k_p", "k_i", "k_d", "k_e", "k_de"):
                if k not in table:
                    raise ValueError(f"{where}.{axis}: missing {k}")
                row[k] = CONTROLLER[k].check(table[k], f"{where}.{axis}: {k}")
            for t in ("p", "i", "d"):
                key = f"phi_{t}"
                if key not in table:
                    raise ValueError(f"{where}.{axis}: missing {key}")
                v = _numbers(table[key], f"{where}.{axis}.{key}", sigma.size)
                if np.any(np.abs(v) > 1.0) or np.any(np.diff(v) < 0):
                    raise ValueError(f"{where}.{axis}.{key}: the curve must stay in [-1, 1] "
                                     "and never decrease")
                if abs(v[0] + 1.0) > 1e-9 or abs(v[-1] - 1.0) > 1e-9:
                    raise ValueError(f"{where}.{axis}.{key}: the curve must pass through "
                                     "(-1, -1) and (1, 1)")
                row[key] = v
            c[axis] = row
        out[str(name)] = c
    return out


SCHEMA = "fpid-jax-curves/1"


def curves_document(entries: dict, points: int = CURVE_POINTS, note: str = "",
                    parameters: dict | None = None, family: str | None = None) -> dict:
    """The curves file's content (plain JSON/YAML types) for named controllers.

    Schema ``fpid-jax-curves/1``::

        schema: fpid-jax-curves/1
        note: what made it
        sigma: [-1.0, ..., 1.0]          # the grid, shared by every table (odd count, 0 on it)
        controllers:
          NAME:
            family: paper | per-axis | fou<N> | t1   (optional)
            parameters: {name: value}   # the family's parameters (optional)
            ros: {x: {k_p, k_i, k_d, alpha_p, alpha_i, alpha_d}, y: ..., z: ...}
                                        # the authors' ROS keys, for an SI-IT2-FPID
            axes:
              x: {k_p, k_i, k_d, k_e, k_de, phi_p: [...], phi_i: [...], phi_d: [...]}
              y: ...
              z: ...

    Each ``phi_*`` table holds the curve at every ``sigma``; between grid points a reader
    interpolates linearly (what ``fpid_jax.curves.curves_controller`` flies).

    Args:
      entries: ``{name: controller}``, each one unbatched controller (see
        ``fpid_jax.curves.control_curves``).
      points: grid size.
      note: a line saying what made the file.
      parameters: optional ``{name: {parameter: value}}`` written with each entry.
      family: the controllers' family name, written with each entry.
    """
    doc = {"schema": SCHEMA, "note": note, "sigma": [float(v) for v in curve_grid(points)],
           "controllers": {}}
    for name, controller in entries.items():
        c = control_curves(controller, points)
        entry: dict = {}
        if family is not None:
            entry["family"] = family
        if parameters is not None and name in parameters:
            entry["parameters"] = {k: float(v) for k, v in parameters[name].items()}
        if hasattr(controller, "ros"):  # a kind with the authors' ROS keys
            entry["ros"] = check_axis_gains(controller).ros()
        entry["axes"] = {axis: {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                for k, v in c[axis].items()} for axis in AXES}
        doc["controllers"][name] = entry
    return doc
