"""The paper's controllers (Fig. 3, Section IV): its gains and its eleven configurations
(Tables I-IV), PS-1..PS-9, PID and T1-FPID."""

from __future__ import annotations

from ..params import PAPER_ALPHA_I, PAPER_K_D, PAPER_K_I, PAPER_K_P
from .fpid import FPIDGains
from .mixed import MixedGains, mix_controllers
from .pid import PIDGains
from .t1 import T1Gains

__all__ = [
    "PAPER_ALPHAS",
    "PAPER_ALPHA_I",
    "PAPER_CELLS",
    "PAPER_K_D",
    "PAPER_K_I",
    "PAPER_K_P",
    "cell_alphas",
    "cell_of_row",
    "cell_row",
    "paper_cell",
    "paper_cells",
    "paper_fpid",
    "paper_pid",
    "paper_t1",
]

# PAPER_K_P, PAPER_K_I, PAPER_K_D, PAPER_ALPHA_I: fpid_jax.params (Section IV.B, IV.C).
PAPER_ALPHAS = (0.25, 0.5, 0.75)  # alpha_p and alpha_d of PS-1..PS-9, Section IV.C
# The eleven configurations of Tables I-IV: PS-n has alpha_p = PAPER_ALPHAS[(n - 1) // 3] and
# alpha_d = PAPER_ALPHAS[(n - 1) % 3] (Fig. 6's panels, row-major).
PAPER_CELLS = tuple(f"PS-{i + 1}" for i in range(9)) + ("PID", "T1-FPID")
# The word the tables' CSV files (sims/data/paper_tables.csv, results/paper/tables.csv) write
# in their controller column for each cell that is not a PS-n: kept as committed.
_ROW_WORDS = {"PID": "pid", "T1-FPID": "t1"}
_PS_WORD = "sit2"


def paper_fpid(alpha_p=0.5, alpha_d=0.5, alpha_i=PAPER_ALPHA_I) -> FPIDGains:
    """The paper's SI-IT2-FPID gains with the given FOU parameters (PS-5 by default)."""
    return FPIDGains(PAPER_K_P, PAPER_K_I, PAPER_K_D, alpha_p, alpha_i, alpha_d)


def paper_t1() -> T1Gains:
    """The T1-FPID with the paper's gains (the paper tuned them 'properly' but gives none)."""
    return T1Gains(PAPER_K_P, PAPER_K_I, PAPER_K_D)


def paper_pid() -> PIDGains:
    """The PID with the paper's gains (the paper tuned them 'properly' but gives none)."""
    return PIDGains(PAPER_K_P, PAPER_K_I, PAPER_K_D)


def cell_alphas(label: str) -> tuple[float, float] | tuple[None, None]:
    """``(alpha_p, alpha_d)`` of a PS-n cell, ``(None, None)`` for PID and T1-FPID."""
    if label not in PAPER_CELLS:
        raise ValueError(
            f"{label!r} is not one of the paper's configurations {', '.join(PAPER_CELLS)}"
        )
    if label in _ROW_WORDS:
        return None, None
    n = int(label[3:]) - 1
    return PAPER_ALPHAS[n // 3], PAPER_ALPHAS[n % 3]


def paper_cell(label: str):
    """The controller of one of ``PAPER_CELLS`` with the paper's gains."""
    if label == "PID":
        return paper_pid()
    if label == "T1-FPID":
        return paper_t1()
    a_p, a_d = cell_alphas(label)
    return paper_fpid(a_p, a_d)


def paper_cells() -> MixedGains:
    """The eleven controllers of Tables I-IV as one (11,) batch, in ``PAPER_CELLS`` order."""
    return mix_controllers([paper_cell(label) for label in PAPER_CELLS])


def cell_row(label: str) -> tuple[str, float | None, float | None]:
    """How the tables' CSV files write a cell: ``(controller word, alpha_p, alpha_d)``
    (``'sit2'`` and the alphas for PS-n; ``'pid'``, ``'t1'`` and None for the others)."""
    a_p, a_d = cell_alphas(label)
    return _ROW_WORDS.get(label, _PS_WORD), a_p, a_d


def cell_of_row(word: str, alpha_p, alpha_d) -> str:
    """The cell of a tables' CSV row (the inverse of :func:`cell_row`; alphas as numbers or
    text)."""
    for label, w in _ROW_WORDS.items():
        if word == w:
            return label
    if word != _PS_WORD:
        raise ValueError(
            f"controller {word!r} is not one of {_PS_WORD}, {', '.join(_ROW_WORDS.values())}"
        )
    i, j = PAPER_ALPHAS.index(float(alpha_p)), PAPER_ALPHAS.index(float(alpha_d))
    return f"PS-{3 * i + j + 1}"
