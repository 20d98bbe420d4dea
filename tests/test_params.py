import math

import pytest

from quadformation.errors import ParameterError
from quadformation.config.vehicle import QuadrotorParams


def test_table1_values(params):
    assert params.mass == 0.486
    assert params.arm_length == 0.225
    assert (params.Ix, params.Iy, params.Iz) == (4.856e-3, 4.856e-3, 8.801e-3)
    assert params.thrust_coeff == 2.923e-5
    assert params.drag_coeff == 1.12e-6


def test_hover_speed_closed_form(params):
    # Eq. (16): w_eq = sqrt(m g / 4 b) ~ 202 rad/s (docs/model.md)
    assert params.hover_rotor_speed == pytest.approx(math.sqrt(0.486 * 9.81 / (4 * 2.923e-5)))
    assert 201 < params.hover_rotor_speed < 203
    assert params.max_rotor_speed > params.hover_rotor_speed


@pytest.mark.parametrize("key,value,fragment", [
    ("mass", 0.0, "mass"),
    ("mass", -1.0, "mass"),
    ("Ix", -1e-3, "Ix"),
    ("Iz", 1.0, "triangle"),
    ("thrust_coeff", 0.0, "thrust_coeff"),
    ("Kfax", -1e-4, "friction"),
    ("max_rotor_speed", 150.0, "hover"),
    ("mass", float("nan"), "finite"),
    ("mass", "heavy", "number"),
])
def test_non_physical_values_are_rejected(key, value, fragment):
    with pytest.raises(ParameterError, match=fragment):
        QuadrotorParams(**{key: value})


def test_unknown_key_names_the_key_and_accepted_values():
    with pytest.raises(ParameterError, match=r"unknown key\(s\) massss.*accepted: mass"):
        QuadrotorParams.from_mapping({"massss": 1.0})


def test_every_field_has_unit_and_source():
    import dataclasses
    for f in dataclasses.fields(QuadrotorParams):
        assert f.metadata["unit"] and f.metadata["source"], f.name
        assert f.metadata["source"].startswith(("Table 1", "assumed")), f.name


def test_every_field_is_documented_with_its_source():
    """docs/model.md's parameter table lists every field; the assumed ones have their
    reasons in its "Errata and readings" section."""
    import dataclasses
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "model.md").read_text()
    table, errata = doc.split("## Parameters")[1].split("\n## ")[0], doc.split(
        "## Errata and readings")[1]
    for f in dataclasses.fields(QuadrotorParams):
        assert f"`{f.name}`" in table, f.name
    for symbol in ("J_r", "K_fa", "K_ft", "ω_max", "g = 9.81"):
        assert symbol in errata, symbol
