"""docs/extending.md section 3 runs as written: its complete plain-Python law flies (shortened
to a few seconds), its constants are the vehicle's real fields and its sign table agrees with
the mixer (Eq. 3)."""

import re
from pathlib import Path

import numpy as np
import pytest

import quadformation as qf

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


def section_3() -> str:
    text = DOC.read_text(encoding="utf-8")
    return text.split("## 3. A law in plain Python or NumPy")[1].split("\n## ")[0]


def the_law_block() -> str:
    blocks = re.findall(r"```python\n(.*?)```", section_3(), re.S)
    return next(b for b in blocks if "qf.simulate(sc, law=update)" in b)


def test_the_pages_law_flies(monkeypatch, capsys):
    real = qf.load_scenario

    def short(name, overrides=()):  # the page's flight, 4 s of it
        return real(name, [*overrides, "sim.duration=4", "sim.final_window=2"])

    monkeypatch.setattr(qf, "load_scenario", short)
    scope: dict = {}
    exec(compile(the_law_block(), f"{DOC}:section 3", "exec"), scope)
    res, metrics = scope["res"], scope["metrics"]
    assert res.status == "completed" and res.sim_time_s == pytest.approx(4.0, abs=0.01)
    # measured: tilt 7.4 deg, leader 3.3 cm from its reference at 4 s (a sign error diverges)
    assert metrics.max_tilt_deg < 15 and metrics.leader_final_error_m < 0.1
    assert capsys.readouterr().out.startswith("completed radius error")
    # the law's commands at hover: u1 = m g, no torque
    p = scope["p"]
    x = np.zeros((2, 12))
    x[:, 10] = 2.0
    u = scope["update"](0.0, x, x.copy(), 0.0)
    np.testing.assert_allclose(u, [[p.mass * p.gravity, 0, 0, 0]] * 2, atol=1e-12)


def test_the_named_constants_are_the_vehicles_fields():
    text = section_3()
    fields = set(qf.QuadrotorParams.__dataclass_fields__) | {"hover_thrust"}
    named = set(re.findall(r"`(\w+)` \(", text.split("**The vehicle's constants**")[1]
                           .split("**The inputs")[0]))
    named |= set(re.findall(r"(?<![\w.])p\.(\w+)", the_law_block()))
    assert named and named <= fields, named - fields
    assert {"mass", "gravity", "arm_length", "Ix", "Iy", "Iz"} <= named


def test_the_sign_table_agrees_with_the_mixer():
    """u2 = f4 - f2 and u3 = f3 - f1 (N), as the page says, from the mixer's own matrix; a
    positive u2 rolls +phi and a positive u3 pitches +theta in the model (torque l u)."""
    from quadformation.dynamics import paper_f
    from quadformation.mixer import Mixer

    p = qf.QuadrotorParams()
    mixer = Mixer(p)
    f = np.array([1.0, 2.0, 3.0, 4.5])   # rotor thrusts, N
    u = mixer.inputs_from_speeds(np.sqrt(f / p.thrust_coeff)[None])[0]
    assert u[0] == pytest.approx(f.sum()) and u[1] == pytest.approx(f[3] - f[1])
    assert u[2] == pytest.approx(f[2] - f[0])
    text = section_3()
    assert "| u2 | f4 − f2, N | roll torque l u2" in text
    assert "| u3 | f3 − f1, N | pitch torque l u3" in text
    x = np.zeros(12)
    for k, (name, idx) in enumerate((("u2", 1), ("u3", 3))):
        du = np.array([p.mass * p.gravity, 0.0, 0.0, 0.0])
        du[k + 1] = 0.1
        xdot = paper_f(x, du, p)
        # roll (phi_ddot, index 1) or pitch (theta_ddot, index 3) acceleration l u / I
        assert xdot[idx] == pytest.approx(p.arm_length * 0.1 / p.Ix, rel=1e-6), name
