"""The SI-IT2-FPID with gains and FOU parameters of its own on every axis (the vehicle is
symmetric in x and y, so :func:`horizontal_vertical` builds the 12-parameter controller that
shares them)."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp

from .base import PAPER_K_DE, PAPER_K_E, SEARCH_NAMES, all_axes
from .family import Family
from .fpid import FPIDGains

__all__ = ["AxisFPIDGains", "AxisFamily", "horizontal_vertical", "per_axis"]

# The fields of FPIDGains, without defaults: a per-axis leaf has no scalar default.
_Fields = NamedTuple("_Fields", [(f, jnp.ndarray) for f in FPIDGains._fields])


class AxisFPIDGains(_Fields):
    """SI-IT2-FPID parameters per axis: the fields of :class:`FPIDGains`, each leaf ending with
    an axis of 3 (x, y, z) after any leading batch shape. Inside the flight loop the axis
    comes first (``(3,)`` for one flight, ``(3, B)`` for B flights), as the errors' axes do;
    ``fpid_jax.simulate`` moves it there. Build it with :func:`per_axis` or
    :func:`horizontal_vertical`."""

    __slots__ = ()
    axis_rank = 1

    # The law is the SI-IT2-FPID's, its leaves per axis: the same methods.
    curve = FPIDGains.curve
    oracle_curve = FPIDGains.oracle_curve
    step = FPIDGains.step
    oracle_step = FPIDGains.oracle_step
    ros = FPIDGains.ros

    def valid(self):
        return all_axes(FPIDGains.valid(self))

    def checked_axes(self):
        """Scalar leaves broadcast to the three axes; one line for a leaf whose last axis is
        not the 3 axes."""
        out = []
        for name in self._fields:
            x = getattr(self, name)
            shape = jnp.shape(x)
            if not shape:
                x = jnp.broadcast_to(jnp.asarray(x), (3,))
            elif shape[-1] != 3:
                raise ValueError(
                    f"{type(self).__name__}.{name} has shape {shape}; its last "
                    "axis must be the 3 axes x, y, z (a scalar is taken for all "
                    "three)"
                )
            out.append(x)
        return type(self)(*out)


def per_axis(gains: FPIDGains) -> AxisFPIDGains:
    """The same controller with its gains written per axis (every leaf broadcast to
    ``(..., 3)``): it flies the same flights."""
    return AxisFPIDGains(
        *(jnp.broadcast_to(jnp.asarray(x)[..., None], jnp.shape(x) + (3,)) for x in gains)
    )


def horizontal_vertical(horizontal: FPIDGains, vertical: FPIDGains) -> AxisFPIDGains:
    """The 12-parameter controller: ``horizontal`` on x and y, ``vertical`` on z (leaves of
    the two broadcast together)."""

    def stack(h, v):
        h, v = jnp.broadcast_arrays(jnp.asarray(h), jnp.asarray(v))
        return jnp.stack([h, h, v], axis=-1)

    return AxisFPIDGains(*(stack(h, v) for h, v in zip(horizontal, vertical, strict=True)))


AXES = ("xy", "z")  # the per-axis family's two parameter sets: x and y share theirs


@dataclasses.dataclass(frozen=True)
class AxisFamily(Family):
    """``per-axis``: the paper's six for the horizontal axes (``k_p_xy``, ..., x and y share
    them, the vehicle is symmetric) and six for the vertical axis (``k_p_z``, ...): 12
    parameters -> :class:`AxisFPIDGains`."""

    name: str = "per-axis"
    kind = AxisFPIDGains
    label = "SI-IT2-FPID per axis"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"{n}_{ax}" for ax in AXES for n in SEARCH_NAMES)

    def base(self, name: str) -> str:
        return name.rsplit("_", 1)[0]

    def build(self, values, k_e=PAPER_K_E, k_de=PAPER_K_DE):
        h, v = (
            FPIDGains(**{n: values[f"{n}_{ax}"] for n in SEARCH_NAMES}, k_e=k_e, k_de=k_de)
            for ax in AXES
        )
        return horizontal_vertical(h, v)

    def values(self, controller) -> dict:
        self.check_kind(controller)
        out = {}
        for ax, col in zip(AXES, (0, 2), strict=True):
            for n in SEARCH_NAMES:
                out[f"{n}_{ax}"] = jnp.asarray(getattr(controller, n))[..., col]
        return out

    def express(self, controller) -> dict:
        """Also the paper's :class:`FPIDGains` (its gains on both parameter sets)."""
        if type(controller) is FPIDGains:
            return {f"{n}_{ax}": getattr(controller, n) for ax in AXES for n in SEARCH_NAMES}
        return super().express(controller)
