"""The fuzzy core: the closed-form SI-IT2-FLC mapping, the IT2 rule base it comes from, and
the generalised N-set term."""

from .fou import (
    FOUTerm,
    check_term,
    paper_term,
    term_output,
    term_rule_base,
    term_valid,
    uniform_term,
)
from .mapping import (
    ALPHA_C1,
    ALPHA_C2,
    CURVE_CLASSES,
    check_alpha,
    crossover,
    curve_class,
    dphi_dsigma,
    k_gain,
    phi,
)
from .rulebase import (
    IT2RuleBase,
    fire,
    memberships,
    paper_rule_base,
    rule_base_output,
    type1_rule_base,
    type_reduce,
)

__all__ = [
    "FOUTerm",
    "check_term",
    "paper_term",
    "term_output",
    "term_rule_base",
    "term_valid",
    "uniform_term",
    "ALPHA_C1",
    "ALPHA_C2",
    "CURVE_CLASSES",
    "IT2RuleBase",
    "check_alpha",
    "crossover",
    "curve_class",
    "dphi_dsigma",
    "fire",
    "k_gain",
    "memberships",
    "paper_rule_base",
    "phi",
    "rule_base_output",
    "type1_rule_base",
    "type_reduce",
]
