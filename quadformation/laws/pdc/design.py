"""The PDC's design pipeline, ahead of the loop: rule base, T-S model, one LQR per rule,
and the pre-flight check of the blend.

``control.law = "pdc"`` designs on the scenario's rule base (``[fuzzy]``);
``control.law = "lqr"`` on a single rule at hover with the same widths, Q and R (the
single-model baseline). Both fly :class:`~quadformation.laws.pdc.law.PDCController`.
"""

from __future__ import annotations

import warnings

import numpy as np

from quadformation.errors import ParameterError
from quadformation.fuzzy import TSModel
from quadformation.laws.pdc.law import (PDCController, blended_hover_max_eig, design_lqr,
                                        hover_rule_base)

#: Pre-flight check: the PDC blend linearized at hover at the leader's heading must decay
#: at least this fast, 1/s (a 10 s time constant); see blended_hover_max_eig.
PREFLIGHT_MARGIN = 0.1


class PreflightWarning(UserWarning):
    """A design the pre-flight check predicts unstable, flown because control.preflight = 'warn'."""


def design(sc, *, single_rule: bool = False):
    """(model, gains, max Re eig of the hover blend at the leader's heading, 1/s) of a
    scenario's PDC (or single LQR), with ``control.integral`` and ``control.frame``."""
    rules = sc.rule_base()
    if single_rule:
        rules = hover_rule_base(rules)
    model = TSModel.build(rules, sc.quadrotor)
    gains = design_lqr(model, sc.lqr, integral=sc.control.integral)
    eig = blended_hover_max_eig(model, gains, np.deg2rad(sc.leader.yaw_deg),
                                heading=sc.control.frame == "heading")
    return model, gains, eig


def preflight_max_eig(sc) -> float | None:
    """1/s, what the pre-flight check finds for a scenario of law pdc or lqr (None for
    other laws): the metric ``preflight_max_eig`` of a run with control.preflight = 'warn'."""
    if sc.control.law not in ("pdc", "lqr"):
        return None
    return design(sc, single_rule=sc.control.law == "lqr")[2]


def build_pdc(sc, *, single_rule: bool = False) -> PDCController:
    """The PDC of a scenario (the single hover LQR with ``single_rule``), its gains
    designed on ``[quadrotor]`` (the controller's model) with the ``[lqr]`` weights.

    Raises
    ------
    ParameterError
        when the design fails or the blend is unstable in hover at the leader's heading.
    """
    model, gains, eig = design(sc, single_rule=single_rule)
    rules = model.rules
    if eig > -PREFLIGHT_MARGIN:
        what = (f"[leader] yaw_deg = {sc.leader.yaw_deg:g} with these [lqr] weights"
                f"{_changed_weights(sc.lqr)}, [fuzzy] "
                f"rules and [quadrotor] values: at this heading the PDC blend of the "
                f"{rules.name!r} rule base is unstable or too slow even in hover "
                f"(max Re eig {eig:+.2f} 1/s; needs < -{PREFLIGHT_MARGIN:g}). Near 0 deg the "
                "cause is the weights or the model (e.g. tiny position or huge angle or thrust "
                "weights); the paper's rule base (yaw rules at 0 and +-60 deg) holds headings "
                "within about +-95 deg: fly another heading, or use a rule base whose yaw "
                "centres cover it (fuzzy.rule_base = 'custom', centres_deg every 60 deg)")
        if single_rule and sc.control.frame == "world":
            what += ("; the single hover LQR acts on world-frame errors, which hold only near "
                     "0 deg: control.frame = 'heading' rotates them into the leader's heading")
        if sc.control.preflight == "refuse":
            raise ParameterError(what + "; or set control.preflight = 'warn' to fly it and "
                                 "record the value (metric preflight_max_eig)")
        warnings.warn(f"flown with control.preflight = 'warn': {what}", PreflightWarning,
                      stacklevel=2)
    return PDCController(model, gains, trim=sc.control.trim,
                         name="lqr" if single_rule else "pdc",
                         heading=sc.control.frame == "heading",
                         dt=1.0 / sc.sim.control_rate, int_limit=sc.lqr.int_limit,
                         preflight_max_eig=eig)


def _changed_weights(lqr) -> str:
    """" ([lqr] vel_xy = 401, ...)": the weights set away from their defaults, which the
    user changed (empty when none is)."""
    import dataclasses

    default = type(lqr)()
    changed = [f"{f.name} = {getattr(lqr, f.name)!r}" for f in dataclasses.fields(lqr)
               if getattr(lqr, f.name) != getattr(default, f.name)]
    return f" ([lqr] {', '.join(changed)})" if changed else ""


def build_lqr(sc) -> PDCController:
    """The single-model baseline: :func:`build_pdc` with one rule at hover."""
    return build_pdc(sc, single_rule=True)
