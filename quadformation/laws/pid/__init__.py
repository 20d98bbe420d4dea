"""The cascaded PID baseline (``control.law = "pid"``), declared as a law.

This module is the declaration only (light: no numba); the kernel and its controller are
:mod:`quadformation.laws.pid.law`; the ``[pid]`` gains :mod:`quadformation.laws.pid.gains`.
"""

from __future__ import annotations

from quadformation.config.registry import Law
from quadformation.laws.pid.gains import LOG_FIELDS, PIDGains


def _build(sc):
    from quadformation.laws.pid.law import PIDController

    return PIDController.from_scenario(sc)


PID = Law(name="pid", build=_build, sections={"pid": PIDGains}, log_name="pid",
          log_size=len(LOG_FIELDS),
          doc="a cascaded position-attitude-rate PID ([pid] gains)")

__all__ = ["PID", "PIDGains"]
