"""Vehicle parameter sets as data (vehicles/*.toml) and the Crazyflie flying the x case.

The Crazyflie values are checked against closed forms and against the published numbers they
were taken from (docs/vehicles.md gives each source); the flight against the paper case's
thresholds scaled to the Crazyflie scenario's 0.4 x size.
"""

import math
import tomllib
from pathlib import Path

import pytest

from quadformation.config.vehicle import QuadrotorParams

REPO = Path(__file__).resolve().parents[1]
VEHICLES = REPO / "vehicles"
DESCRIPTIVE = {"name", "description"}

# Published Crazyflie 2.x numbers (docs/vehicles.md, "Sources")
FIRMWARE_THRUST2TORQUE = 0.005964552  # m; bitcraze/crazyflie-firmware platform_defaults_cf2.h
ROTORPY_K_ETA, ROTORPY_K_M = 2.3e-8, 7.8e-10  # rotorpy crazyflie_params.py, SI per rotor
DM_RPM2THRUST = (0.0, -5.382196214637237e-7, 2.4582929831265485e-10)  # drone-models cf2x_L250
DM_RPM2TORQUE = (0.0, 1.410454111996297e-9, 1.4592584373980652e-12)  # N m, rpm
DM_THRUST2TORQUE = 0.007350862856566459  # m; drone-models cf2x_L250
FORSTER_KAPPA_XY, FORSTER_KAPPA_Z = 9.1785e-7, 10.311e-7  # kg/rad; gym-pybullet-drones cf2x.urdf
# Largest total thrust over weight, as each source gives it: firmware 4 x THRUST_MAX 0.1125 N
# at CF_MASS 0.029 kg (1.58); drone-models 4 x 0.12 N at 0.0319 kg (1.53); rotorpy 14.5 g per
# rotor at 30 g (1.93); gym-pybullet-drones cf2x.urdf thrust2weight 2.25.
THRUST_TO_WEIGHT_PUBLISHED = (1.5, 2.3)
RPM = 2.0 * math.pi / 60.0  # rad/s per rpm


def _vehicle(name: str) -> tuple[dict, dict]:
    """(descriptive keys, QuadrotorParams fields) of vehicles/<name>.toml."""
    data = tomllib.loads((VEHICLES / f"{name}.toml").read_text(encoding="utf-8"))
    return ({k: v for k, v in data.items() if k in DESCRIPTIVE},
            {k: v for k, v in data.items() if k not in DESCRIPTIVE})


@pytest.fixture(scope="module")
def cf() -> QuadrotorParams:
    _, values = _vehicle("crazyflie2")
    return QuadrotorParams(**values)


@pytest.mark.parametrize("name", ["table1", "crazyflie2"])
def test_vehicle_file_is_a_flat_table_of_every_field(name):
    info, values = _vehicle(name)
    assert info["name"] == name and isinstance(info["description"], str) and info["description"]
    assert set(values) == set(QuadrotorParams.field_names()), (
        f"vehicles/{name}.toml: missing {set(QuadrotorParams.field_names()) - set(values)}, "
        f"extra {set(values) - set(QuadrotorParams.field_names())}")
    # plain numbers only: a data file never holds tables, strings or anything to run
    assert all(type(v) in (int, float) for v in values.values())


def test_table1_file_is_the_default_parameter_set():
    _, values = _vehicle("table1")
    defaults = QuadrotorParams().as_dict()
    for key, default in defaults.items():
        assert values[key] == default, f"vehicles/table1.toml {key} = {values[key]} != {default}"
    assert QuadrotorParams(**values) == QuadrotorParams()


def test_every_value_has_a_comment_with_its_unit_and_source():
    for name in ("table1", "crazyflie2"):
        lines = (VEHICLES / f"{name}.toml").read_text(encoding="utf-8").splitlines()
        for field in QuadrotorParams.field_names():
            (line,) = [ln for ln in lines if ln.split("=")[0].strip() == field]
            comment = line.partition("#")[2]
            unit = QuadrotorParams.__dataclass_fields__[field].metadata["unit"]
            assert unit.split()[0] in comment, f"{name}.toml {field}: no unit in {comment!r}"
            assert ";" in comment, f"{name}.toml {field}: no source after the unit"


# --- the Crazyflie against closed forms and its sources ---------------------------------

def test_crazyflie_hovers_below_its_rotor_limit_with_a_published_thrust_to_weight(cf):
    hover = math.sqrt(cf.mass * cf.gravity / (4.0 * cf.thrust_coeff))
    assert hover == pytest.approx(cf.hover_rotor_speed)
    assert hover < cf.max_rotor_speed
    ratio = 4.0 * cf.thrust_coeff * cf.max_rotor_speed**2 / (cf.mass * cf.gravity)
    lo, hi = THRUST_TO_WEIGHT_PUBLISHED
    assert lo <= ratio <= hi
    assert (cf.max_rotor_speed / hover) ** 2 == pytest.approx(ratio)


def test_crazyflie_hover_speed_agrees_with_the_measured_thrust_curve(cf):
    # drone-models' quadratic thrust curve f(rpm) = c0 + c1 rpm + c2 rpm^2 (cf2x_L250), solved
    # for one rotor's share of the weight: the pure b w^2 model hovers within 10 % of it
    c0, c1, c2 = DM_RPM2THRUST
    f = cf.mass * cf.gravity / 4.0
    rpm = (-c1 + math.sqrt(c1 * c1 - 4.0 * c2 * (c0 - f))) / (2.0 * c2)
    assert cf.hover_rotor_speed == pytest.approx(rpm * RPM, rel=0.10)
    # and b is the curve's own rpm^2 coefficient in SI units within 5 %
    assert cf.thrust_coeff == pytest.approx(c2 / RPM**2, rel=0.05)
    assert cf.thrust_coeff == ROTORPY_K_ETA


def test_crazyflie_yaw_torque_ratio_is_the_measured_one(cf):
    assert cf.drag_coeff / cf.thrust_coeff == pytest.approx(FIRMWARE_THRUST2TORQUE, rel=1e-3)
    # drone-models' fits on its own Crazyflie bracket it: the ratio of its quadratic terms
    # (0.00594 m) and its direct torque-on-thrust fit (0.00735 m)
    assert DM_RPM2TORQUE[2] / DM_RPM2THRUST[2] <= cf.yaw_torque_per_thrust <= DM_THRUST2TORQUE
    # rotorpy's k_m / k_eta is the 4.6 x outlier ("k_drag is mostly made up" in its header)
    assert ROTORPY_K_M / ROTORPY_K_ETA / DM_THRUST2TORQUE == pytest.approx(4.61, abs=0.01)
    assert ROTORPY_K_M / ROTORPY_K_ETA > 4.0 * cf.yaw_torque_per_thrust


def test_crazyflie_friction_and_drag_follow_their_stated_derivations(cf):
    table1 = QuadrotorParams()
    # linear drag: Förster's rotor drag kappa (kg/rad) times the four rotors' hover speed
    assert cf.Kftx == pytest.approx(4 * FORSTER_KAPPA_XY * cf.hover_rotor_speed, rel=1e-3)
    assert cf.Kfty == cf.Kftx
    assert cf.Kftz == pytest.approx(4 * FORSTER_KAPPA_Z * cf.hover_rotor_speed, rel=1e-3)
    # assumed: rotational friction scaled from Table 1 by size^5, drag areas by size^2
    s = cf.arm_length / table1.arm_length
    for key, power in (("Kfax", 5), ("Kfay", 5), ("Kfaz", 5),
                       ("drag_area_x", 2), ("drag_area_y", 2), ("drag_area_z", 2)):
        assert getattr(cf, key) == pytest.approx(getattr(table1, key) * s**power, rel=0.01), key
    # a rotor's inertia is far below the body's (the loader's check, with a margin of 100)
    assert 100 * cf.rotor_inertia < min(cf.inertia)


def test_crazyflie_scenario_carries_the_vehicle_file():
    from quadformation.scenario import load_scenario

    _, values = _vehicle("crazyflie2")
    sc = load_scenario("x_crazyflie")
    assert sc.vehicle == "crazyflie2"
    assert sc.quadrotor == QuadrotorParams(**values)
    # the paper's x case at 0.4 x: radius, start, goal and step scaled together
    assert sc.formation.radius == pytest.approx(0.4 * 1.5)
    assert sc.leader.step == pytest.approx(0.4 * 1.0)
    assert min(p[2] for p in sc.initial_positions) >= 0.3


# --- the Crazyflie flies the x case and holds its formation ----------------------------

@pytest.fixture(scope="module")
def crazyflie_flight():
    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    res = simulate(load_scenario("x_crazyflie"), progress=False)
    return res, compute_metrics(res)


@pytest.mark.slow
def test_crazyflie_x_case_holds_its_formation(crazyflie_flight):
    res, m = crazyflie_flight
    assert m.status == "completed"
    assert m.sim_time_s == pytest.approx(res.scenario.sim.duration)
    # the paper cases' thresholds (tests/test_scenarios_e2e.py: 5 cm radius, 10 cm neighbour
    # error for R = 1.5 m) scaled with the formation to R = 0.6 m
    assert m.formation_radius_error_m <= 0.4 * 0.05
    assert m.neighbour_distance_error_m <= 0.4 * 0.10
    assert m.leader_final_error_m <= 0.4 * 0.05
    assert m.rotor_saturation_fraction == 0.0  # R is scaled to the vehicle: no saturation
    assert m.max_tilt_deg < 30.0  # inside the T-S rule base's envelope
    assert m.min_separation_m >= 0.5  # the loader's start spacing is kept in flight
    assert m.min_altitude_m >= 0.3  # well above the floor
    # the leader flew the scaled path (2.4 m)
    start = res.scenario.leader.start
    travelled = max(abs(p[0] - start[0]) for p in res.positions[:, 0])
    assert travelled == pytest.approx(2.4, abs=0.05)


@pytest.mark.slow
def test_default_weights_saturate_the_crazyflie():
    # why x_crazyflie.toml scales R: the default weights (tuned in newtons for a 0.486 kg
    # body) leave a 30 g vehicle's inputs nearly free, and the gains saturate its rotors
    from quadformation.laws.pdc.law import LqrWeights
    from quadformation.metrics import compute_metrics
    from quadformation.scenario import load_scenario
    from quadformation.sim import simulate

    d = LqrWeights()
    sc = load_scenario("x_crazyflie", [f"lqr.thrust={d.thrust}", f"lqr.torque={d.torque}",
                                       f"lqr.yaw_torque={d.yaw_torque}"])
    m = compute_metrics(simulate(sc, progress=False))
    assert m.rotor_saturation_fraction > 0.1


def test_vehicle_key_selects_a_parameter_set_that_other_keys_override(tmp_path, monkeypatch):
    from quadformation.errors import ScenarioError
    from quadformation.scenario import load_scenario

    _, values = _vehicle("crazyflie2")
    sc = load_scenario("x_crazyflie", ["quadrotor.mass=0.033"])
    assert sc.quadrotor.mass == 0.033 and sc.quadrotor.Ix == values["Ix"]
    # the resolved scenario reloads to the same vehicle
    import tomli_w

    (tmp_path / "again.toml").write_text(tomli_w.dumps(sc.resolved()))
    assert load_scenario(tmp_path / "again.toml").quadrotor == sc.quadrotor
    # table1 is the default set; an unknown name says what is accepted
    assert load_scenario("x", ["vehicle=table1"]).quadrotor == QuadrotorParams()
    with pytest.raises(ScenarioError, match=r"--set vehicle: vehicle = 'crazyfly'.*"
                                            r"'crazyflie2', 'table1'"):
        load_scenario("x", ["vehicle=crazyfly"])
    # a vehicle file of one's own: a path, relative to the scenario; values still validated
    (tmp_path / "heavy.toml").write_text('name = "heavy"\nmass = 0.6\n')
    (tmp_path / "s.toml").write_text('vehicle = "heavy.toml"\n')
    assert load_scenario(tmp_path / "s.toml").quadrotor.mass == 0.6
    (tmp_path / "bad.toml").write_text('mass = -1.0\n')
    (tmp_path / "s2.toml").write_text('vehicle = "bad.toml"\n')
    with pytest.raises(ScenarioError, match=r"\[quadrotor\] mass = -1.0: must be > 0") as bad:
        load_scenario(tmp_path / "s2.toml")
    # ... named in the file it is in
    assert str(bad.value).startswith(f"{tmp_path / 'bad.toml'} (the vehicle of ")
    # a rule tying the file's values to defaults names the file too (the rotors cannot lift
    # 2 kg at the default gravity); given by --set, it says so
    (tmp_path / "lead.toml").write_text('mass = 2.0\n')
    (tmp_path / "s3.toml").write_text('vehicle = "lead.toml"\n')
    with pytest.raises(ScenarioError, match=r"quadrotor.mass, quadrotor.gravity.* together") \
            as bad:
        load_scenario(tmp_path / "s3.toml")
    assert str(bad.value).startswith(f"{tmp_path / 'lead.toml'} (the vehicle of ")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError, match=r"must be > 0") as bad:
        load_scenario("x", ["vehicle=bad.toml"])
    assert str(bad.value).startswith(f"{tmp_path / 'bad.toml'} (--set vehicle, on ")
    # a key the scenario gave is the scenario's, with the file's
    with pytest.raises(ScenarioError, match="together") as bad:
        load_scenario(tmp_path / "s3.toml", ["quadrotor.gravity=9.81"])
    assert str(bad.value).startswith("--set quadrotor.gravity")
    # its descriptive keys are strings (name = 5 was accepted)
    (tmp_path / "num.toml").write_text('name = 5\nmass = 0.6\n')
    with pytest.raises(ScenarioError, match=r"num.toml: name = 5: expected a string"):
        load_scenario("x", ["vehicle=num.toml"])


def test_a_run_with_a_vehicle_file_reloads_and_reruns_from_anywhere(tmp_path, monkeypatch):
    """The resolved scenario of a vehicle file of one's own writes every [quadrotor] value
    and not the file's path (relative to a folder the run is not in): it reloads from any
    folder, and a SimResult.load of the run folder works; the path is kept absolute on the
    Scenario and noted in scenario.toml. A path given by --set is relative to the folder
    the command runs in."""
    from quadformation import cli
    from quadformation.results import SimResult
    from quadformation.scenario import load_scenario

    (tmp_path / "heavy.toml").write_text('name = "heavy"\nmass = 0.6\n')
    (tmp_path / "s.toml").write_text('vehicle = "heavy.toml"\n')
    sc = load_scenario(tmp_path / "s.toml")
    assert sc.vehicle == str((tmp_path / "heavy.toml").resolve())
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "runs" / "heavy"
    assert cli.main(["run", "s.toml", "--no-video", "--no-progress", "--duration", "0.5",
                     "--out", str(out)]) == 0
    text = (out / "scenario.toml").read_text()
    assert "vehicle =" not in text and f"from the vehicle file {sc.vehicle}" in text
    again = load_scenario(out / "scenario.toml")
    assert again.quadrotor == sc.quadrotor and again.quadrotor.mass == 0.6
    assert SimResult.load(out).scenario.quadrotor == sc.quadrotor
    assert cli.main(["run", str(out / "scenario.toml"), "--no-video", "--no-progress",
                     "--out", str(tmp_path / "runs" / "again")]) == 0
    # --set vehicle=PATH: from the folder the command runs in, not the scenario's
    assert load_scenario("x", ["vehicle=heavy.toml"]).quadrotor.mass == 0.6
