"""The position controllers, one kind per file behind one protocol (``base``): what a kind
answers (its law, its validity, its axis rank, its curves, its NumPy statement) and the
functions the flight, the curve tables and the NumPy model call instead of testing types.

Kinds: the paper's SI-IT2-FPID (``fpid``), per axis (``axis``), with generalised N-set terms
(``fou``), given by curve tables (``table``), the T1-FPID (``t1``), the PID (``pid``), and
batches of mixed kinds (``mixed``).
"""

from .axis import AxisFPIDGains, horizontal_vertical, per_axis
from .base import (
    CURVE_GAINS,
    CURVE_TERMS,
    PAPER_K_DE,
    PAPER_K_E,
    axis_ndims,
    check_axis_gains,
    controller_init,
    controller_step,
    controller_valid,
    fuzzy_law,
    has_curves,
    oracle_fuzzy_law,
    scaling_valid,
)
from .fou import FOUGains, fou_gains
from .fpid import ROS_KEYS, FPIDGains
from .mixed import MixedGains, mix_controllers
from .pid import PIDGains
from .t1 import T1Gains
from .table import CurveGains

__all__ = [
    "CURVE_GAINS",
    "CURVE_TERMS",
    "PAPER_K_DE",
    "PAPER_K_E",
    "ROS_KEYS",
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
    "fuzzy_law",
    "has_curves",
    "horizontal_vertical",
    "mix_controllers",
    "oracle_fuzzy_law",
    "per_axis",
    "scaling_valid",
]
