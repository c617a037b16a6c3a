"""The argument types of the ``fpid`` command line (argparse ``type=`` callables and the
merging of repeated options): each refuses a bad value with a one-line message."""

from __future__ import annotations

import argparse

from fpid_jax.params import CONTROLLER, parse_assignments

from .inputs import float_arg
from .surfaces import MAX_ALPHAS

__all__ = [
    "alpha_list",
    "once",
    "frozen_pairs",
    "merged_frozen",
    "pairs_of",
    "set_pairs",
    "tune_frozen",
]


def once(option: str, items) -> None:
    """Refuse a list option that names an item twice (it would be flown or drawn twice)."""
    seen = set()
    for item in items:
        if item in seen:
            raise argparse.ArgumentTypeError(f"{option} gives {item!r} twice; give each once")
        seen.add(item)


def alpha_list(text: str) -> list[float]:
    try:
        values = [float_arg(v.strip()) for v in text.split(",") if v.strip()]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"{text[:60]!r} is not a comma-separated list of numbers"
        ) from None
    once("--alphas", values)
    if not values:
        raise argparse.ArgumentTypeError("give at least one alpha in (0, 1)")
    if len(values) > MAX_ALPHAS:
        raise argparse.ArgumentTypeError(
            f"{len(values)} alphas: at most {MAX_ALPHAS} (Fig. 6 has len(alphas)^2 panels)"
        )
    try:
        for v in values:
            CONTROLLER["alpha_p"].check(v, "alpha")
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return values


def pairs_of(option: str):
    """The argparse type of a ``NAME=VALUE,...`` option named ``option``."""

    def pairs(text: str) -> dict[str, float]:
        try:
            return parse_assignments(text, option)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return pairs


frozen_pairs = pairs_of("--frozen")
set_pairs = pairs_of("--set")


def merged_frozen(frozen: list[dict] | None, option: str = "--frozen") -> dict | None:
    """The ``NAME=VALUE`` options given (repeatable: ``--frozen``, ``--set``) as one mapping; a
    name given twice is refused."""
    if frozen is None:
        return None
    out: dict[str, float] = {}
    for pairs in frozen:
        for name, value in pairs.items():
            if name in out:
                shown = ["the start's value" if v is None else f"{v:g}" for v in (out[name], value)]
                raise ValueError(
                    f"{option} gives {name} twice ({shown[0]} and {shown[1]}); give each name once"
                )
            out[name] = value
    return out


def tune_frozen(text: str) -> dict[str, float | None]:
    """``--frozen`` of fpid tune: names (held at the start's value) or NAME=VALUE pairs."""
    out: dict[str, float | None] = {}
    for item in (i.strip() for i in text.split(",")):
        if not item:
            continue
        if "=" in item:
            pairs = frozen_pairs(item)
        else:
            pairs = {item: None}
        for name, value in pairs.items():
            if name in out:
                raise argparse.ArgumentTypeError(
                    f"--frozen gives {name} twice; give each name once"
                )
            out[name] = value
    if not out:
        raise argparse.ArgumentTypeError("--frozen: give NAME or NAME=VALUE")
    return out
