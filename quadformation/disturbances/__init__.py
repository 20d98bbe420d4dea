"""Disturbance models: wind, sensor errors, model mismatch, motor lag and link delays.

One module per feature (:mod:`.wind`, :mod:`.sensors`, :mod:`.plant`, :mod:`.motors`,
:mod:`.links`); each is a scenario section (declared in
:mod:`quadformation.config.disturbances`) and, where it is random or time-varying, a pure
function that computes its table ahead of the closed loop: arrays in, arrays out, no
state kept here. Every random draw comes from the generator that
:func:`feature_generators` derives for that feature from the scenario seed, so switching
one feature on never changes another feature's draws.

Off means exactly off: a section at its defaults (zero level) makes its table function
return exact zeros or the exact identity table without drawing from its generator, and
:func:`plant_params` returns the controller's own parameter object.

The models, their parameters, units and sources are described in ``docs/disturbances.md``.
"""

from __future__ import annotations

import numpy as np

from quadformation.config.disturbances import (  # noqa: F401 - the sections, with the models
    FIELDS, FOOT, KNOT, SECTIONS, SENSOR_GROUPS, TURBULENCE, TURBULENCE_W20_KT, DrydenParams,
    LinksSection, MotorsSection, PlantSection, SensorsSection, WindSection, dryden_params,
    resolved_section)
from quadformation.disturbances.links import delay_samples, link_table  # noqa: F401
from quadformation.disturbances.motors import (motor_lag_coefficient,  # noqa: F401
                                               motor_step_response)
from quadformation.disturbances.plant import plant_params  # noqa: F401
from quadformation.disturbances.sensors import sensor_noise_table  # noqa: F401
from quadformation.disturbances.wind import (  # noqa: F401
    body_drag_force, dryden_discrete, dryden_psd, dryden_series, dryden_transfer_function,
    gust_profile, hover_tilt, steady_drag, turbulence_axes, wind_table)
from quadformation.errors import ParameterError

#: Feature names in the fixed order their generators are spawned from the scenario seed.
#: Append new features at the end only: the position of a name fixes its random stream.
FEATURES = ("wind", "sensors", "links", "plant", "motors", "obstacles")


def feature_generators(seed: int) -> dict[str, np.random.Generator]:
    """One independent random generator per disturbance feature, from the scenario seed.

    ``numpy.random.SeedSequence(seed).spawn(len(FEATURES))`` gives one child sequence per
    name of :data:`FEATURES`, in that fixed order, so each feature's stream depends only on
    the seed and its own position: turning wind on does not change the sensor draws.

    Parameters
    ----------
    seed : int
        The scenario's ``seed`` (whole number >= 0).

    Returns
    -------
    dict[str, numpy.random.Generator]
        Fresh generators keyed by feature name; nothing is recorded globally.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed = {seed!r}: expected a whole number >= 0")
    children = np.random.SeedSequence(int(seed)).spawn(len(FEATURES))
    return {name: np.random.default_rng(child) for name, child in zip(FEATURES, children)}
