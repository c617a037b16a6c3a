"""Controllers of different kinds in one batch (the paper's eleven configurations flown in
one call): each element follows the law of its own kind."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["MixedGains", "mix_controllers"]


def _select(kind, outs, where):
    """Element-wise the output of member ``kind`` (the outputs broadcast over the axes)."""
    out = outs[-1]
    for j in range(len(outs) - 2, -1, -1):
        out = jax.tree.map(lambda a, b, j=j: where(kind == j, a, b), outs[j], out)
    return out


@dataclasses.dataclass(frozen=True)
class MixedGains:
    """A batch whose elements are controllers of different kinds. ``members`` holds one batch
    per kind present, each of the whole batch's shape (an element flies the member its
    ``kind`` names; the other members' values there are fillers, never used). Build it with
    :func:`mix_controllers`.

    Attributes:
      kind: int32, the batch shape: the index in ``members`` of each element's kind.
      members: a tuple of controllers of rank-0 kinds, each with leaves of the batch shape.
    """

    kind: jax.Array
    members: tuple

    axis_rank = 0
    curve = None  # its members have curves, the mix has none of its own

    def step(self, integral, err_p, err_v, dt):
        outs = [m.step(integral, err_p, err_v, dt) for m in self.members]
        return _select(self.kind, outs, jnp.where)

    def oracle_step(self, integral, err_p, err_v, dt):
        outs = [m.oracle_step(integral, err_p, err_v, dt) for m in self.members]
        return _select(self.kind, outs, np.where)

    def valid(self):
        return _select(self.kind, [m.valid() for m in self.members], jnp.where)

    def with_gain(self, name: str, value) -> MixedGains:
        """Every element's gain ``name`` (of every member that has one) set to ``value``."""
        members = tuple(
            m._replace(**{name: jnp.full_like(jnp.asarray(getattr(m, name), float), value)})
            if name in m._fields
            else m
            for m in self.members
        )
        return dataclasses.replace(self, members=members)


jax.tree_util.register_dataclass(MixedGains, data_fields=["kind", "members"], meta_fields=[])


def mix_controllers(controllers) -> MixedGains:
    """Stack unbatched controllers of rank-0 kinds (``FPIDGains``, ``T1Gains``, ``PIDGains``,
    ...) into a (len,) :class:`MixedGains`: one member per kind, in order of first
    appearance."""
    controllers = list(controllers)
    kinds = list(dict.fromkeys(type(c) for c in controllers))
    for k in kinds:
        if getattr(k, "axis_rank", None) != 0 or k is MixedGains:
            raise TypeError(
                f"controller={k.__name__} cannot be mixed: give unbatched "
                "controllers of kinds whose gains the three axes share "
                "(FPIDGains, T1Gains, PIDGains, FOUGains)"
            )
    members = []
    for k in kinds:
        filler = next(c for c in controllers if type(c) is k)
        rows = [c if type(c) is k else filler for c in controllers]
        members.append(jax.tree.map(lambda *xs: jnp.asarray([float(x) for x in xs]), *rows))
    kind = jnp.asarray([kinds.index(type(c)) for c in controllers], jnp.int32)
    return MixedGains(kind, tuple(members))
