"""Position controllers of the paper (Fig. 3): SI-IT2-FPID, T1-FPID and PID.

Each controller is a NamedTuple of gains (the pytree one sweeps, vmaps and differentiates;
every leaf may carry any leading batch shape) and pure functions ``init`` / ``step`` written
for one vehicle. The same gains act on the three axes x, y, z independently, as in the paper;
:class:`AxisFPIDGains` gives each axis its own gains and FOUs (the vehicle is symmetric in x
and y, so :func:`horizontal_vertical` builds the 12-parameter controller that shares them).

SI-IT2-FPID, as deployed by the authors (reference notes), per axis at the controller step dt:

    sigma   = clip(k_e  * (p_ref - p), -1, 1)
    sigma_d = clip(k_de * (v_ref - v), -1, 1)          (derivative input: velocity error)
    I      += phi(sigma; alpha_i) * dt                 (integral of the mapped error)
    u       = (k_p phi(sigma; alpha_p) + k_i I) / k_e + k_d phi(sigma_d; alpha_d) / k_de

The T1-FPID is the same structure with phi(s) = s; the PID is
``u = k_p e + k_i int(e) dt + k_d (v_ref - v)`` with no normalisation or clipping. The output is
the raw command; the simulator clips it to [-1, 1] as the Bebop driver does.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .fuzzy.fou import FOUTerm, paper_term, term_output, term_valid
from .fuzzy.mapping import clip_unit, phi

__all__ = ["KIND_PID", "KIND_SIT2", "KIND_T1", "KINDS", "PAPER_ALPHAS", "PAPER_CELLS",
           "AxisFPIDGains", "CurveGains", "FOUGains", "FPIDGains", "MixedGains", "PIDGains",
           "T1Gains", "fou_gains",
           "axis_ndims", "check_axis_gains", "controller_init", "horizontal_vertical",
           "per_axis",
           "controller_step", "controller_valid", "mix_controllers", "paper_cell",
           "paper_cells", "paper_fpid", "paper_pid", "paper_t1"]

KIND_SIT2, KIND_T1, KIND_PID = 0, 1, 2
KINDS = ("sit2", "t1", "pid")

PAPER_K_P, PAPER_K_I, PAPER_K_D = 2.0, 0.1, 0.6  # Section IV.B
PAPER_K_E = 0.5  # 1 / (maximum position error of 2 m), Section IV.B
PAPER_K_DE = 0.5  # velocity-error scaling of the deployed code (reference notes)
PAPER_ALPHA_I = 0.5  # Section IV.C
PAPER_ALPHAS = (0.25, 0.5, 0.75)  # alpha_p and alpha_d of PS-1..PS-9, Section IV.C
# The eleven configurations of Tables I-IV: PS-n has alpha_p = PAPER_ALPHAS[(n - 1) // 3] and
# alpha_d = PAPER_ALPHAS[(n - 1) % 3] (Fig. 6's panels, row-major).
PAPER_CELLS = tuple(f"PS-{i + 1}" for i in range(9)) + ("PID", "T1-FPID")


class FPIDGains(NamedTuple):
    """SI-IT2-FPID parameters; any leaf may have a leading batch shape.

    Attributes:
      k_p: proportional gain (eq. 3).
      k_i: integral gain.
      k_d: derivative gain.
      alpha_p: FOU parameter of the proportional mapping, in (0, 1).
      alpha_i: FOU parameter of the integral mapping, in (0, 1).
      alpha_d: FOU parameter of the derivative mapping, in (0, 1).
      k_e: 1/m, input scaling of the position error (paper: 1/2).
      k_de: s/m, input scaling of the velocity error (deployed code: 1/2).
    """

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray
    alpha_p: jnp.ndarray
    alpha_i: jnp.ndarray
    alpha_d: jnp.ndarray
    k_e: jnp.ndarray = PAPER_K_E
    k_de: jnp.ndarray = PAPER_K_DE


# The fields of FPIDGains, without defaults: a per-axis leaf has no scalar default.
AxisFPIDGains = NamedTuple("AxisFPIDGains", [(f, jnp.ndarray) for f in FPIDGains._fields])
AxisFPIDGains.__doc__ = """SI-IT2-FPID parameters per axis: the fields of :class:`FPIDGains`,
each leaf ending with an axis of 3 (x, y, z) after any leading batch shape. Inside the flight
loop the axis comes first (``(3,)`` for one flight, ``(3, B)`` for B flights), as the errors'
axes do; ``fpid_jax.simulate`` moves it there. Build it with :func:`per_axis` or
:func:`horizontal_vertical`."""


def per_axis(gains: FPIDGains) -> AxisFPIDGains:
    """The same controller with its gains written per axis (every leaf broadcast to
    ``(..., 3)``): it flies the same flights."""
    return AxisFPIDGains(*(jnp.broadcast_to(jnp.asarray(x)[..., None],
                                            jnp.shape(x) + (3,)) for x in gains))


def horizontal_vertical(horizontal: FPIDGains, vertical: FPIDGains) -> AxisFPIDGains:
    """The 12-parameter controller: ``horizontal`` on x and y, ``vertical`` on z (leaves of
    the two broadcast together)."""
    def stack(h, v):
        h, v = jnp.broadcast_arrays(jnp.asarray(h), jnp.asarray(v))
        return jnp.stack([h, h, v], axis=-1)

    return AxisFPIDGains(*(stack(h, v) for h, v in zip(horizontal, vertical, strict=True)))


def check_axis_gains(gains):
    """``gains`` (``AxisFPIDGains`` or ``CurveGains``) with scalar leaves broadcast to the
    three axes; a one-line ``ValueError`` for a leaf whose last axis is not the 3 axes."""
    kind = type(gains).__name__
    if isinstance(gains, CurveGains):
        fields = CURVE_GAINS
    else:
        fields = AxisFPIDGains._fields
    out = []
    for name in fields:
        x = getattr(gains, name)
        shape = jnp.shape(x)
        if not shape:
            x = jnp.broadcast_to(jnp.asarray(x), (3,))
        elif shape[-1] != 3:
            raise ValueError(f"{kind}.{name} has shape {shape}; its last axis must be "
                             "the 3 axes x, y, z (a scalar is taken for all three)")
        out.append(x)
    if isinstance(gains, CurveGains):
        return dataclasses.replace(gains, **dict(zip(fields, out, strict=True)))
    return AxisFPIDGains(*out)


def axis_ndims(gains):
    """The rank of one controller's leaves: 1 (the axis) for :class:`AxisFPIDGains` and
    ``CurveGains``, else 0 (a batch of controllers adds its shape in front)."""
    return 1 if isinstance(gains, AxisFPIDGains | CurveGains) else 0


class FOUGains(NamedTuple):
    """The SI-IT2-FPID with a generalised IT2 term per input (``fpid_jax.fuzzy.fou``): the
    law of :class:`FPIDGains` with ``phi(.; alpha_x)`` replaced by ``term_output(., term_x)``.
    Every leaf (gains, each term's heights and apexes) may have a leading batch shape; the
    terms' set counts are the pytree's structure (static).

    Attributes:
      k_p, k_i, k_d: gains as in :class:`FPIDGains`.
      term_p, term_i, term_d: :class:`fpid_jax.fuzzy.FOUTerm` of the proportional, integral
        and derivative mappings.
      k_e, k_de: input scalings as in :class:`FPIDGains`.
    """

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray
    term_p: FOUTerm
    term_i: FOUTerm
    term_d: FOUTerm
    k_e: jnp.ndarray = PAPER_K_E
    k_de: jnp.ndarray = PAPER_K_DE


def fou_gains(gains: FPIDGains) -> FOUGains:
    """The paper's controller written with three-set generalised terms: it flies the same
    flights (eq. 9 is the term's special case)."""
    return FOUGains(gains.k_p, gains.k_i, gains.k_d, paper_term(gains.alpha_p),
                    paper_term(gains.alpha_i), paper_term(gains.alpha_d), gains.k_e,
                    gains.k_de)


CURVE_TERMS = ("p", "i", "d")
CURVE_GAINS = ("k_p", "k_i", "k_d", "k_e", "k_de")


@dataclasses.dataclass(frozen=True)
class CurveGains:
    """A fuzzy PID given by tables (``fpid_jax.curves`` makes them from any fuzzy PID):
    per-axis gains (leaves ``(..., 3)``) and, per axis and term, a table of the curve on
    ``sigma`` (static, a tuple of floats: part of the compiled program).

    The law is that of :class:`fpid_jax.FPIDGains` with ``phi(.; alpha_t)`` replaced by the
    linear interpolation of ``tables[axis][t]`` (the grid's end values outside it).
    """

    k_p: jax.Array
    k_i: jax.Array
    k_d: jax.Array
    k_e: jax.Array
    k_de: jax.Array
    sigma: tuple = ()
    tables: tuple = ()  # ((phi_p, phi_i, phi_d) per axis x, y, z), each a tuple of floats

    def curve(self, term: str, s):
        """The interpolated curve ``term`` ('p', 'i', 'd') of every axis at ``s (3, ...)``."""
        j = CURVE_TERMS.index(term)
        grid = jnp.asarray(self.sigma, s.dtype)
        return jnp.stack([jnp.interp(s[a], grid, jnp.asarray(self.tables[a][j], s.dtype))
                          for a in range(3)])


jax.tree_util.register_dataclass(CurveGains, data_fields=list(CURVE_GAINS),
                                 meta_fields=["sigma", "tables"])


class T1Gains(NamedTuple):
    """T1-FPID parameters: the SI-IT2-FPID structure with phi(s) = s."""

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray
    k_e: jnp.ndarray = PAPER_K_E
    k_de: jnp.ndarray = PAPER_K_DE


class PIDGains(NamedTuple):
    """Plain PID parameters (no normalisation, no clipping)."""

    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray


class MixedGains(NamedTuple):
    """Controllers of different kinds in one batch (e.g. PS-1..PS-9, the PID and the T1-FPID
    flown in one call). ``kind`` selects the law per element: ``KIND_SIT2``, ``KIND_T1`` or
    ``KIND_PID``; the fields a kind does not use are ignored (alphas for T1 and PID, k_e and
    k_de for PID). Build it with :func:`mix_controllers`.
    """

    kind: jnp.ndarray
    k_p: jnp.ndarray
    k_i: jnp.ndarray
    k_d: jnp.ndarray
    alpha_p: jnp.ndarray
    alpha_i: jnp.ndarray
    alpha_d: jnp.ndarray
    k_e: jnp.ndarray
    k_de: jnp.ndarray


def mix_controllers(controllers) -> MixedGains:
    """Stack unbatched ``FPIDGains`` / ``T1Gains`` / ``PIDGains`` into a (len,) ``MixedGains``."""
    rows = []
    for c in controllers:
        if isinstance(c, FPIDGains):
            rows.append((KIND_SIT2, c.k_p, c.k_i, c.k_d, c.alpha_p, c.alpha_i, c.alpha_d,
                         c.k_e, c.k_de))
        elif isinstance(c, T1Gains):
            rows.append((KIND_T1, c.k_p, c.k_i, c.k_d, 0.5, 0.5, 0.5, c.k_e, c.k_de))
        elif isinstance(c, PIDGains):
            rows.append((KIND_PID, c.k_p, c.k_i, c.k_d, 0.5, 0.5, 0.5, 1.0, 1.0))
        else:
            raise TypeError(f"controller={type(c).__name__} is not one of FPIDGains, T1Gains, "
                            "PIDGains")
    cols = list(zip(*rows, strict=True))
    kind = jnp.asarray(cols[0], jnp.int32)
    return MixedGains(kind, *(jnp.asarray([float(v) for v in col]) for col in cols[1:]))


def paper_fpid(alpha_p=0.5, alpha_d=0.5, alpha_i=PAPER_ALPHA_I) -> FPIDGains:
    """The paper's SI-IT2-FPID gains with the given FOU parameters (PS-5 by default)."""
    return FPIDGains(PAPER_K_P, PAPER_K_I, PAPER_K_D, alpha_p, alpha_i, alpha_d)


def paper_t1() -> T1Gains:
    """The T1-FPID with the paper's gains (the paper tuned them 'properly' but gives none)."""
    return T1Gains(PAPER_K_P, PAPER_K_I, PAPER_K_D)


def paper_pid() -> PIDGains:
    """The PID with the paper's gains (the paper tuned them 'properly' but gives none)."""
    return PIDGains(PAPER_K_P, PAPER_K_I, PAPER_K_D)


def paper_cell(label: str):
    """The controller of one of ``PAPER_CELLS`` with the paper's gains."""
    if label == "PID":
        return paper_pid()
    if label == "T1-FPID":
        return paper_t1()
    if label not in PAPER_CELLS:
        raise ValueError(f"{label!r} is not one of the paper's configurations "
                         f"{', '.join(PAPER_CELLS)}")
    n = int(label[3:]) - 1
    return paper_fpid(PAPER_ALPHAS[n // 3], PAPER_ALPHAS[n % 3])


def paper_cells() -> MixedGains:
    """The eleven controllers of Tables I-IV as one (11,) batch, in ``PAPER_CELLS`` order."""
    return mix_controllers([paper_cell(label) for label in PAPER_CELLS])


def controller_valid(gains):
    """Whether each controller's parameters lie in their domain (works on traced values, any
    batch shape): every gain finite, the input scalings k_e, k_de finite and > 0, and for the
    SI-IT2-FPID every alpha in the open (0, 1), where eqs. (8)-(9) are defined. Per-axis
    gains are taken in the flight loop's layout (axis first) and valid when every axis is."""
    def finite(*xs):
        ok = True
        for x in xs:
            ok = ok & jnp.isfinite(x)
        return ok

    def scaling(g):
        return finite(g.k_e, g.k_de) & (g.k_e > 0) & (g.k_de > 0)

    def alphas(g):
        ok = True
        for a in (g.alpha_p, g.alpha_i, g.alpha_d):
            ok = ok & (a > 0) & (a < 1)
        return ok

    gains_ok = finite(gains.k_p, gains.k_i, gains.k_d)
    if isinstance(gains, CurveGains):
        ok = gains_ok & scaling(gains)
        return ok[0] & ok[1] & ok[2]
    if isinstance(gains, AxisFPIDGains):
        ok = gains_ok & scaling(gains) & alphas(gains)
        return ok[0] & ok[1] & ok[2]
    if isinstance(gains, FPIDGains):
        return gains_ok & scaling(gains) & alphas(gains)
    if isinstance(gains, FOUGains):
        return (gains_ok & scaling(gains) & term_valid(gains.term_p)
                & term_valid(gains.term_i) & term_valid(gains.term_d))
    if isinstance(gains, T1Gains):
        return gains_ok & scaling(gains)
    if isinstance(gains, MixedGains):
        fuzzy = gains.kind != KIND_PID
        sit2 = gains.kind == KIND_SIT2
        return gains_ok & (~fuzzy | scaling(gains)) & (~sit2 | alphas(gains))
    return gains_ok


def controller_init(gains, dtype=jnp.float32):
    """Controller state: the integral of the (mapped) error per axis, (3,)."""
    del gains
    return jnp.zeros(3, dtype)


def _fuzzy_pid(gains, integral, err_p, err_v, dt, curve):
    """The normalised fuzzy PID law of every fuzzy controller, ``curve(term, sigma)`` its
    proportional ('p'), integral ('i') and derivative ('d') mappings (the module docstring)."""
    s = clip_unit(gains.k_e * err_p)
    sd = clip_unit(gains.k_de * err_v)
    integral = integral + curve("i", s) * dt
    u = ((gains.k_p * curve("p", s) + gains.k_i * integral) / gains.k_e
         + gains.k_d * curve("d", sd) / gains.k_de)
    return integral, u


def controller_step(gains, integral, err_p, err_v, dt):
    """One controller update for the three axes.

    Args:
      gains: ``FPIDGains``, ``AxisFPIDGains``, ``FOUGains``, ``CurveGains``, ``T1Gains``,
        ``PIDGains`` or ``MixedGains``
        for one controller (per-axis leaves (3,)).
      integral: (3,) the controller state from the previous step.
      err_p: (3,) m, position error ``p_ref - p_measured``.
      err_v: (3,) m/s, velocity error ``v_ref - v_estimated``.
      dt: () s, controller period.

    Returns:
      ``(integral (3,), u (3,))``: the new state and the raw (unclipped) command.
    """
    if isinstance(gains, FPIDGains | AxisFPIDGains):
        return _fuzzy_pid(gains, integral, err_p, err_v, dt,
                          lambda t, x: phi(x, getattr(gains, f"alpha_{t}")))
    if isinstance(gains, FOUGains):
        return _fuzzy_pid(gains, integral, err_p, err_v, dt,
                          lambda t, x: term_output(x, getattr(gains, f"term_{t}")))
    if isinstance(gains, CurveGains):
        return _fuzzy_pid(gains, integral, err_p, err_v, dt, gains.curve)
    if isinstance(gains, T1Gains):
        return _fuzzy_pid(gains, integral, err_p, err_v, dt, lambda t, x: x)
    if isinstance(gains, PIDGains):
        integral = integral + err_p * dt
        u = gains.k_p * err_p + gains.k_i * integral + gains.k_d * err_v
    elif isinstance(gains, MixedGains):
        s = clip_unit(gains.k_e * err_p)
        sd = clip_unit(gains.k_de * err_v)
        is_sit2, is_t1 = gains.kind == KIND_SIT2, gains.kind == KIND_T1
        # Every law reads its inputs through one select; the alphas of non-fuzzy rows are
        # ignored (their mapping is replaced by the identity or the raw error).
        m_i = jnp.where(is_sit2, phi(s, gains.alpha_i), s)
        m_p = jnp.where(is_sit2, phi(s, gains.alpha_p), s)
        m_d = jnp.where(is_sit2, phi(sd, gains.alpha_d), sd)
        fuzzy = is_sit2 | is_t1
        integral = integral + jnp.where(fuzzy, m_i, err_p) * dt
        u_fuzzy = ((gains.k_p * m_p + gains.k_i * integral) / gains.k_e
                   + gains.k_d * m_d / gains.k_de)
        u_pid = gains.k_p * err_p + gains.k_i * integral + gains.k_d * err_v
        u = jnp.where(fuzzy, u_fuzzy, u_pid)
    else:
        raise TypeError(f"controller={type(gains).__name__} is not one of FPIDGains, "
                        "AxisFPIDGains, FOUGains, CurveGains, T1Gains, PIDGains, MixedGains")
    return integral, u
