"""The paper's T-S PDC (``control.law = "pdc"``) and its single-model baseline
(``control.law = "lqr"``), declared as laws.

This module is the declaration only (light: no numba); the kernel is
:mod:`quadformation.laws.pdc.law`, the design pipeline :mod:`quadformation.laws.pdc.design`.
Both laws read ``[lqr]`` (:class:`LqrWeights`) and the scenario's ``[fuzzy]`` rule base.
"""

from __future__ import annotations

from quadformation.config.registry import Law
from quadformation.laws.pdc.weights import LqrWeights


def _build_pdc(sc):
    from quadformation.laws.pdc.design import build_pdc

    return build_pdc(sc)


def _build_lqr(sc):
    from quadformation.laws.pdc.design import build_lqr

    return build_lqr(sc)


def _rule_count(sc) -> int:
    return sc.rule_base().size


PDC = Law(name="pdc", build=_build_pdc, sections={"lqr": LqrWeights}, log_name="mu",
          log_size=_rule_count,
          doc="the paper's T-S PDC (one LQR per rule, blended)")
LQR = Law(name="lqr", build=_build_lqr, sections={"lqr": LqrWeights}, log_name="mu",
          log_size=1, doc="one LQR at hover with the same Q and R (the single-model baseline)")

__all__ = ["LQR", "PDC", "LqrWeights"]
