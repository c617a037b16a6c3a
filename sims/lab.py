"""The lab's numbers: the paper's Tables I-IV as data (``sims/data/paper_tables.csv``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from fpid_jax.control import PAPER_CELLS, cell_of_row

__all__ = ["PAPER_TABLES_CSV", "WINDS", "lab_tables", "load_paper_tables"]

WINDS = ("none", "wind")  # the tables' two conditions, in their order

PAPER_TABLES_CSV = Path(__file__).parent / "data" / "paper_tables.csv"


def load_paper_tables(path: Path = PAPER_TABLES_CSV) -> dict:
    """The paper's Tables I-IV: ``{(wind, controller label): (rmse_m, tv)}``."""
    out = {}
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    header, body = rows[0], rows[1:]
    for r in body:
        d = dict(zip(header, r, strict=True))
        out[(d["wind"], cell_of_row(d["controller"], d["alpha_p"], d["alpha_d"]))] = (
            float(d["rmse_m"]),
            float(d["tv"]),
        )
    return out


def lab_tables(wind: str = "none") -> tuple[np.ndarray, np.ndarray]:
    """The lab's (RMSE, TV) of the 11 cells, PAPER_CELLS order."""
    paper = load_paper_tables()
    return (
        np.array([paper[(wind, c)][0] for c in PAPER_CELLS]),
        np.array([paper[(wind, c)][1] for c in PAPER_CELLS]),
    )
