"""The RA cable (eq 17 with a slack clamp): hand values and the tension >= 0 invariant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.cable  # noqa: F401 - registers the blocks
import rastflow.blocks.heave  # noqa: F401
from rastflow.blocks.cable import Cable
from rastflow.errors import CompileError, UnitError

K_F, C_F = 1.85e5, 4000.0  # physics.md §2


def _cable(files, v_end_block, v_reel, stretch0, sim):
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {v_end_block}
          - {{id: reel, type: constant, params: {{value: {v_reel}, unit: m/s}}}}
          - {{id: cable, type: cable, initial: {{stretch: {stretch0}}}}}
        connections:
          - {{from: end.v_e, to: cable.v_e}}
          - {{from: reel.y, to: cable.v_reel}}
        simulation: {sim}
    """)
    return rastflow.simulate(rastflow.load(doc.path))


def test_taut_cable_hand_computed(files):
    # stretch 10 mm growing at v_e + v_reel = 0.1 + 0.05 m/s:
    # F = 1.85e5 * (0.01 + 0.15 t) + 4000 * 0.15 (RK4 is exact on the linear stretch)
    result = _cable(files, "{id: end, type: cable_end_velocity, params: {profile: bounce, "
                           "v_bounce: 0.1 m/s, ramp_time: 0, stop_time: 1 s}}",
                    0.05, "10 mm", "{t_end: 20 ms, dt: 1 ms}")
    t = result.t
    np.testing.assert_allclose(result["cable.stretch"], 0.01 + 0.15 * t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(result["cable.stretch_rate"], 0.15, rtol=0, atol=1e-15)
    np.testing.assert_allclose(result["cable.tension"], K_F * (0.01 + 0.15 * t) + C_F * 0.15,
                               rtol=1e-12)
    assert result["cable.tension"][0] == pytest.approx(2450.0, rel=1e-12)
    np.testing.assert_allclose(result["cable.energy"],
                               0.5 * K_F * result["cable.stretch"]**2, rtol=1e-12)


def test_slack_cable_carries_no_load_and_never_pushes(files):
    # the cable end moves towards the winch, v_e = -sin(2 pi t) m/s, drum still: the stretch
    # 0.05 - (1 - cos 2 pi t)/(2 pi) goes down to -0.268 m (slack) and back
    result = _cable(files, "{id: end, type: cable_end_velocity, params: {V_pk: -1 m/s, "
                           "frequency: 1 Hz, ramp_time: 0}}",
                    0.0, "50 mm", "{t_end: 1 s, solver: dopri5, rtol: 1e-10, max_step: 5 ms, "
                                  "log: {rate: 1 kHz}}")
    t = result.t
    stretch, tension = result["cable.stretch"], result["cable.tension"]
    w = 2 * math.pi
    # stretch is geometric: it keeps integrating while slack (a closed-form check, 1e-10)
    np.testing.assert_allclose(stretch, 0.05 - (1 - np.cos(w * t)) / w, rtol=0, atol=1e-10)
    assert np.all(tension >= 0.0)                 # the invariant
    assert np.all(tension[stretch <= 0.0] == 0.0)  # slack carries nothing
    rate = -np.sin(w * t)
    expected = np.where(stretch > 0, np.maximum(0.0, K_F * stretch + C_F * rate), 0.0)
    np.testing.assert_allclose(tension, expected, rtol=0, atol=1e-3)
    assert np.any(stretch < -0.2) and tension[-1] > 0.0
    events = [m["message"] for _, m in result.events]
    assert [e.split()[1] for e in events] == ["cable.slack", "cable.taut"]
    # slack where k s + c s' = 0 while unloading (the damper stops pushing first);
    # taut again where the stretch returns through 0 (t = 1 - acos(1 - 0.05 w)/w)
    t_slack = float(events[0].split("= ")[1].split()[0])
    s_at = 0.05 - (1 - math.cos(w * t_slack)) / w
    assert K_F * s_at - C_F * math.sin(w * t_slack) == pytest.approx(0.0, abs=1e-4)
    t_taut = float(events[1].split("= ")[1].split()[0])
    assert t_taut == pytest.approx(1 - math.acos(1 - 0.05 * w) / w, abs=1e-9)


def test_slack_cable_being_retightened_takes_no_damper_load():
    # slack by 1 cm but closing at 2 m/s: physics.md's bare max(0, k s + c s') would pull
    # with 1.85e5 * -0.01 + 4000 * 2 = 6150 N from a slack cable; this cable gives 0
    assert Cable.output(-0.01, 2.0, 0.0, K_F, C_F)[0] == 0.0
    # and once straight it snaps to the damper load c s' at once
    assert Cable.output(1e-12, 2.0, 0.0, K_F, C_F)[0] == pytest.approx(8000.0, rel=1e-6)


@pytest.mark.parametrize(("param", "value", "error", "word"), [
    ("k_f", "0 N/m", CompileError, "positive"),
    ("c_f", "-4000 N*s/m", CompileError, "negative"),
    ("k_f", "5 N", UnitError, "dimension"),
])
def test_bad_parameter_is_one_located_line(files, param, value, error, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: c, type: cable, params: {{{param}: {value}}}}}\n")
    with raises_at(error, doc.at(value), "`c`", f"`{param}`", word):
        rastflow.load(doc.path)
