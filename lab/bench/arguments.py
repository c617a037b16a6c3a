"""The argument types of the lab's benchmarks that compare families and optimisers."""

from __future__ import annotations

import argparse

from fpid_jax.control import GAIN_NAMES, family
from optimise.drivers import METHODS
from sims.cli_types import once

__all__ = ["method_list", "space_list"]


def space_list(text: str) -> tuple[str, ...]:
    """Comma-separated controller families with a front to compare (no gains-only family)."""
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    try:
        families = [family(n) for n in names]
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    gains_only = [f.name for f in families if f.names == GAIN_NAMES]
    if gains_only:
        raise argparse.ArgumentTypeError(
            f"{gains_only[0]!r} is a gains-only family; allowed here: paper, per-axis, fou<N>"
        )
    if not names:
        raise argparse.ArgumentTypeError("give at least one space, e.g. paper,fou5")
    once("--spaces", names)
    return names


def method_list(text: str) -> tuple[str, ...]:
    """Comma-separated optimisers of ``optimise.drivers.METHODS``, each once."""
    out = tuple(m.strip() for m in text.split(",") if m.strip())
    bad = [m for m in out if m not in METHODS]
    if bad or not out:
        raise argparse.ArgumentTypeError(
            f"{text!r}: methods must be a comma-separated list of {', '.join(METHODS)}"
        )
    once("--methods", out)
    return out
