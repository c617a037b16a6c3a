"""Controller families: a controller written as named scalar parameters, and back.

A search works on a vector of named numbers; a flight needs a controller pytree. A
:class:`Family` is the map between the two, for three shapes of the SI-IT2-FPID:

- ``paper``: the six parameters of the paper (``k_p, k_i, k_d, alpha_p, alpha_i, alpha_d``),
  one set for the three axes -> :class:`fpid_jax.FPIDGains`;
- ``per-axis``: those six for the horizontal axes (``k_p_xy``, ..., x and y share them, the
  vehicle is symmetric) and six for the vertical axis (``k_p_z``, ...): 12 parameters ->
  :class:`fpid_jax.AxisFPIDGains`;
- ``pid`` and ``t1``: the three gains of the paper's PID and T1-FPID cells (no FOU to search)
  -> :class:`fpid_jax.PIDGains`, :class:`fpid_jax.T1Gains`;
- ``fou<N>`` (odd N >= 3, e.g. ``fou5``): the gains and, per input (p, i, d), the generalised
  N-set term of :mod:`fpid_jax.fuzzy.fou`: ``M + 1`` lower-MF heights ``h0_p .. hM_p`` (centre
  set first) and ``M - 1`` apex fractions ``a1_p .. a(M-1)_p`` -> :class:`fpid_jax.FOUGains`.

Apex fractions keep the apexes ordered for any values in (0, 1): each apex takes its fraction
of the way from the previous apex to 1, ``c_j = c_{j-1} + a_j (1 - c_{j-1})`` (``c_0 = 0``),
so ``a_j = 1 / (M - j + 1)`` gives the evenly spaced ``c_j = j / M``; for ``fou5`` ``a1`` is
the inner apex itself.

Every value a family builds from is a leaf of any batch shape; the input scalings ``k_e``,
``k_de`` are not searched and are given to :meth:`Family.build`.
"""

from __future__ import annotations

import dataclasses
import re

import jax.numpy as jnp

from .controllers import (
    AxisFPIDGains,
    FOUGains,
    FPIDGains,
    PIDGains,
    T1Gains,
    horizontal_vertical,
)
from .fuzzy.fou import FOUTerm
from .params import ALPHA_NAMES, GAIN_NAMES, SEARCH_NAMES

__all__ = ["APEX_BOX", "FAMILY_NAMES", "GAINS_ONLY", "HEIGHT_BOX", "Family", "family"]

HEIGHT_BOX = (0.01, 1.0)
"""Default search box of a lower-MF height: (0, 1] (1 is a type-1 set), kept off 0 where the
set's lower membership vanishes, as the FOU parameters' box is."""
APEX_BOX = (0.05, 0.95)
"""Default search box of an apex fraction, inside (0, 1): no two apexes closer than 5 % of
the span left to them."""

FAMILY_NAMES = ("paper", "per-axis", "fou5")
"""The families the tools offer by name (``fou<N>`` takes any odd N >= 3)."""
GAINS_ONLY = {"pid": PIDGains, "t1": T1Gains}
"""The gains-only families and their kinds (``fpid tune`` from the PID and T1-FPID cells)."""
AXES = ("xy", "z")
TERMS = ("p", "i", "d")


@dataclasses.dataclass(frozen=True)
class Family:
    """A controller family (see the module docstring); hashable and static.

    Attributes:
      name: ``'paper'``, ``'per-axis'``, ``'pid'``, ``'t1'`` or ``'fou<N>'``.
      n_sets: the sets per input of a ``fou`` family (3 otherwise).
    """

    name: str
    n_sets: int = 3

    @property
    def m(self) -> int:
        return (self.n_sets - 1) // 2

    @property
    def names(self) -> tuple[str, ...]:
        """Every parameter, in the order of a search vector."""
        if self.name == "paper":
            return SEARCH_NAMES
        if self.name in GAINS_ONLY:
            return GAIN_NAMES
        if self.name == "per-axis":
            return tuple(f"{n}_{ax}" for ax in AXES for n in SEARCH_NAMES)
        heights = tuple(f"h{j}_{t}" for t in TERMS for j in range(self.m + 1))
        apexes = tuple(f"a{j}_{t}" for t in TERMS for j in range(1, self.m))
        return GAIN_NAMES + heights + apexes

    def role(self, name: str) -> str:
        """``'gain'``, ``'alpha'``, ``'height'`` or ``'apex'``: what ``name`` is."""
        if name not in self.names:
            raise ValueError(
                f"{name!r} is not a parameter of the {self.name} family; "
                f"allowed: {list(self.names)}"
            )
        base = self.base(name)
        if base in GAIN_NAMES:
            return "gain"
        if base in ALPHA_NAMES:
            return "alpha"
        return "height" if name.startswith("h") else "apex"

    def base(self, name: str) -> str:
        """The paper's name a per-axis parameter copies (``k_p_z`` -> ``k_p``), else ``name``."""
        if self.name == "per-axis":
            return name.rsplit("_", 1)[0]
        return name

    def build(self, values: dict, k_e, k_de):
        """The controller of ``values`` (``{name: array}``, every name of the family; arrays
        of one batch shape) with the input scalings ``k_e``, ``k_de``."""
        if self.name == "paper":
            return FPIDGains(**{n: values[n] for n in SEARCH_NAMES}, k_e=k_e, k_de=k_de)
        if self.name == "pid":  # the plain PID has no input scalings
            return PIDGains(*(values[n] for n in GAIN_NAMES))
        if self.name == "t1":
            return T1Gains(*(values[n] for n in GAIN_NAMES), k_e=k_e, k_de=k_de)
        if self.name == "per-axis":
            h, v = (
                FPIDGains(**{n: values[f"{n}_{ax}"] for n in SEARCH_NAMES}, k_e=k_e, k_de=k_de)
                for ax in AXES
            )
            return horizontal_vertical(h, v)
        terms = []
        for t in TERMS:
            heights = tuple(values[f"h{j}_{t}"] for j in range(self.m + 1))
            apexes, prev = [], 0.0
            for j in range(1, self.m):
                prev = prev + values[f"a{j}_{t}"] * (1.0 - prev)
                apexes.append(prev)
            terms.append(FOUTerm(heights, tuple(apexes)))
        return FOUGains(values["k_p"], values["k_i"], values["k_d"], *terms, k_e=k_e, k_de=k_de)

    def values(self, controller) -> dict:
        """``{name: array}`` of a controller of this family (the inverse of :meth:`build`)."""
        want = {"paper": FPIDGains, "per-axis": AxisFPIDGains, **GAINS_ONLY}.get(
            self.name, FOUGains
        )
        if type(controller) is not want:  # a family is one kind: nothing else inverts
            raise TypeError(
                f"the {self.name} family's controller is a {want.__name__}, not "
                f"{type(controller).__name__}"
            )
        if self.name == "paper":
            return {n: getattr(controller, n) for n in SEARCH_NAMES}
        if self.name in GAINS_ONLY:
            return {n: getattr(controller, n) for n in GAIN_NAMES}
        if self.name == "per-axis":
            out = {}
            for ax, col in zip(AXES, (0, 2), strict=True):
                for n in SEARCH_NAMES:
                    out[f"{n}_{ax}"] = jnp.asarray(getattr(controller, n))[..., col]
            return out
        out = {n: getattr(controller, n) for n in GAIN_NAMES}
        for t in TERMS:
            term = getattr(controller, f"term_{t}")
            if len(term.heights) != self.m + 1:
                raise ValueError(
                    f"term_{t} has {2 * len(term.heights) - 1} sets; the "
                    f"{self.name} family has {self.n_sets}"
                )
            for j, h in enumerate(term.heights):
                out[f"h{j}_{t}"] = h
            prev = 0.0
            for j, c in enumerate(term.apexes, start=1):
                out[f"a{j}_{t}"] = (c - prev) / (1.0 - prev)
                prev = c
        return out

    def defaults(self) -> dict:
        """The paper's controller in this family where it is one (``paper``, ``per-axis``);
        for a ``fou`` family, the paper's gains with every height 1/2 and even apexes."""
        from .controllers import PAPER_ALPHA_I, PAPER_K_D, PAPER_K_I, PAPER_K_P

        base = dict(
            zip(
                SEARCH_NAMES,
                (PAPER_K_P, PAPER_K_I, PAPER_K_D, 0.5, PAPER_ALPHA_I, 0.5),
                strict=True,
            )
        )
        if self.name == "paper":
            return base
        if self.name == "per-axis":
            return {f"{n}_{ax}": base[n] for ax in AXES for n in SEARCH_NAMES}
        out = {n: base[n] for n in GAIN_NAMES}
        if self.name in GAINS_ONLY:
            return out
        for t in TERMS:
            out |= {f"h{j}_{t}": 0.5 for j in range(self.m + 1)}
            out |= {f"a{j}_{t}": 1.0 / (self.m - j + 1) for j in range(1, self.m)}
        return out


_FOU = re.compile(r"fou([0-9]{1,3})")  # ASCII digits, the whole name (no trailing newline)


def family(name: str) -> Family:
    """The family of a name: ``'paper'``, ``'per-axis'``, ``'pid'``, ``'t1'`` or ``'fou<N>'``
    with odd N in [3, 15]; a one-line ``ValueError`` naming the allowed ones otherwise."""
    if name in ("paper", "per-axis", *GAINS_ONLY):
        return Family(name)
    m = _FOU.fullmatch(str(name))
    if m and int(m.group(1)) % 2 == 1 and 3 <= int(m.group(1)) <= 15:
        return Family(name, int(m.group(1)))
    raise ValueError(
        f"space={name!r} is not allowed; allowed: paper, per-axis, pid, t1, fou<N> "
        "with odd N in [3, 15] (e.g. fou5)"
    )
