"""The paper's controllers (Fig. 3, Section IV): its gains, its eleven configurations, and
the controller kinds of ``fpid_jax.control`` under the names every module imports.

The same gains act on the three axes x, y, z independently, as in the paper; the kinds, their
law (the SI-IT2-FPID as the authors deployed it) and the protocol they answer are in
``fpid_jax.control``.
"""

from __future__ import annotations

from .control import (
    CURVE_GAINS,
    CURVE_TERMS,
    PAPER_K_DE,
    PAPER_K_E,
    AxisFPIDGains,
    CurveGains,
    FOUGains,
    FPIDGains,
    MixedGains,
    PIDGains,
    T1Gains,
    axis_ndims,
    check_axis_gains,
    controller_init,
    controller_step,
    controller_valid,
    fou_gains,
    horizontal_vertical,
    mix_controllers,
    per_axis,
)

__all__ = [
    "CURVE_GAINS",
    "CURVE_TERMS",
    "PAPER_ALPHAS",
    "PAPER_ALPHA_I",
    "PAPER_CELLS",
    "PAPER_K_D",
    "PAPER_K_DE",
    "PAPER_K_E",
    "PAPER_K_I",
    "PAPER_K_P",
    "AxisFPIDGains",
    "CurveGains",
    "FOUGains",
    "FPIDGains",
    "MixedGains",
    "PIDGains",
    "T1Gains",
    "axis_ndims",
    "check_axis_gains",
    "controller_init",
    "controller_step",
    "controller_valid",
    "fou_gains",
    "horizontal_vertical",
    "mix_controllers",
    "paper_cell",
    "paper_cells",
    "paper_fpid",
    "paper_pid",
    "paper_t1",
    "per_axis",
]

PAPER_K_P, PAPER_K_I, PAPER_K_D = 2.0, 0.1, 0.6  # Section IV.B
PAPER_ALPHA_I = 0.5  # Section IV.C
PAPER_ALPHAS = (0.25, 0.5, 0.75)  # alpha_p and alpha_d of PS-1..PS-9, Section IV.C
# The eleven configurations of Tables I-IV: PS-n has alpha_p = PAPER_ALPHAS[(n - 1) // 3] and
# alpha_d = PAPER_ALPHAS[(n - 1) % 3] (Fig. 6's panels, row-major).
PAPER_CELLS = tuple(f"PS-{i + 1}" for i in range(9)) + ("PID", "T1-FPID")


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
        raise ValueError(
            f"{label!r} is not one of the paper's configurations {', '.join(PAPER_CELLS)}"
        )
    n = int(label[3:]) - 1
    return paper_fpid(PAPER_ALPHAS[n // 3], PAPER_ALPHAS[n % 3])


def paper_cells() -> MixedGains:
    """The eleven controllers of Tables I-IV as one (11,) batch, in ``PAPER_CELLS`` order."""
    return mix_controllers([paper_cell(label) for label in PAPER_CELLS])
