"""Linearization (rastflow.analysis.linear) against analytic matrices, closed forms and
python-control."""

from __future__ import annotations

import json
import os

import control
import numpy as np
import pytest

import rastflow
from rastflow.analysis.equivalent import AnalysisError
from rastflow.analysis.linear import frequency_response, linearize, loop_gain, margins, modes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
RA = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
RA_PIN = ["secondary/motor.phi", "secondary/drum.theta", "secondary/cylinder.p_a"]

MSD_A = np.array([[0.0, 1.0], [-100.0, -2.0]])     # k = 100 N/m, c = 2 N s/m, m = 1 kg


def test_mass_spring_damper_matrices_are_the_analytic_ones():
    assert rastflow.linearize is linearize
    sys_ = linearize(rastflow.load(MSD), inputs=["mass.force"], outputs=["mass.x", "mass.v"])
    assert np.max(np.abs(sys_.A - MSD_A)) < 1e-9
    assert np.max(np.abs(sys_.B - [[0.0], [1.0]])) < 1e-9
    assert np.max(np.abs(sys_.C - np.eye(2))) < 1e-9
    assert np.max(np.abs(sys_.D)) < 1e-9
    assert sys_.state_labels == ["mass:x", "mass:v"]
    assert sys_.input_labels == ["mass:force"] and sys_.output_labels == ["mass:x", "mass:v"]
    assert sys_.state_units == ["m", "m/s"] and sys_.input_units == ["N"]
    assert set(sys_.derivative_method.values()) == {"complex-step"}


def test_complex_step_is_exact_where_central_differences_round():
    # the same model both ways: the complex step has no cancellation (exact here, a
    # linear model), central differences carry rounding of order eps / h
    model = rastflow.load(MSD, overrides=["k=12345.678 N/m", "c=0.0321 N*s/m"])
    exact = np.array([[0.0, 1.0], [-12345.678, -0.0321]])
    cs = linearize(model, inputs=["mass.force"], outputs=["mass.x"], method="complex",
                   at="initial")
    cd = linearize(model, inputs=["mass.force"], outputs=["mass.x"], method="central",
                   at="initial")
    err_cs = np.max(np.abs(cs.A - exact) / np.maximum(np.abs(exact), 1.0))
    err_cd = np.max(np.abs(cd.A - exact) / np.maximum(np.abs(exact), 1.0))
    assert err_cs < 1e-14
    assert 1e-14 < err_cd < 1e-6


def test_a_kernel_whose_complex_step_is_wrong_falls_back_on_central(files):
    doc = files.write("quad.yaml", """
        version: 1
        name: quad
        blocks:
          - {id: mass, type: mass, params: {m: 2 kg}, initial: {x: 0, v: 1.5}}
          - {id: drag, type: "rftest_kit:AbsDamper"}
          - {id: force, type: gain, params: {k: -1, unit: N}}
        connections:
          - {from: mass.v, to: drag.v}
          - {from: drag.force, to: force.u}
          - {from: force.y, to: mass.force}
        simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}
        """)
    sys_ = linearize(rastflow.load(doc.path), inputs=["mass.force"], outputs=["drag.force"],
                     at="initial")
    # d(c v |v|)/dv = 2 c |v| = 1.2 at v = 1.5; dv/dt = -F/m -> -0.6
    assert sys_.derivative_method["mass.v"] == "central"
    assert sys_.A[1, 1] == pytest.approx(-0.6, rel=1e-8)
    assert sys_.C[0, 1] == pytest.approx(1.2, rel=1e-8)


def test_a_kink_at_the_operating_point_is_reported_with_both_slopes(files):
    doc = files.write("kink.yaml", """
        version: 1
        name: kink
        blocks:
          - {id: mass, type: mass, params: {m: 2 kg}, initial: {x: 0, v: 0}}
          - {id: drag, type: "rftest_kit:AbsValue"}
          - {id: force, type: gain, params: {k: -1, unit: N}}
        connections:
          - {from: mass.v, to: drag.u}
          - {from: drag.y, to: force.u}
          - {from: force.y, to: mass.force}
        simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}
        """)
    sys_ = linearize(rastflow.load(doc.path), at="initial")
    # dv/dt = -|v| / m: slope -0.5 above v = 0, +0.5 below, their mean 0 in A
    kink = next(k for k in sys_.kinks if k["row"] == "mass.v")
    assert kink["column"] == "mass.v"
    assert kink["forward"] == pytest.approx(-0.5, rel=1e-9)
    assert kink["backward"] == pytest.approx(0.5, rel=1e-9)
    assert sys_.A[1, 1] == pytest.approx(0.0, abs=1e-9)
    from rastflow.views.linear import analyse, summary_lines

    text = "\n".join(summary_lines(analyse(sys_, opened=False, name="kink")))
    assert "Not differentiable here" in text and "`mass.v`" in text
    # a smooth model has none, curvature included (the winch servo at its start)
    smooth = linearize(rastflow.load(os.path.join(ROOT, "diagrams/benchmarks/winch_servo.yaml")),
                       at="initial")
    assert smooth.kinks == []


def test_second_order_bode_against_the_closed_form(files):
    doc = files.write("so.yaml", """
        version: 1
        name: so
        blocks:
          - {id: src, type: constant, params: {value: 0}}
          - {id: lag, type: second_order, params: {omega: 20 rad/s, zeta: 0.3}}
        connections:
          - {from: src.y, to: lag.u}
        simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}
        """)
    sys_ = linearize(rastflow.load(doc.path), inputs=["lag.u"], outputs=["lag.y"])
    f = np.logspace(-1, 2, 50)
    h = frequency_response(sys_, f)[:, 0, 0]
    s = 2j * np.pi * f
    closed = 400.0 / (s ** 2 + 2 * 0.3 * 20.0 * s + 400.0)
    assert np.max(np.abs(np.abs(h) / np.abs(closed) - 1.0)) < 1e-9
    assert np.max(np.abs(np.angle(h) - np.angle(closed))) < 1e-9


def test_margins_of_a_textbook_loop_match_python_control():
    loop = control.ss(control.tf([10.0], [1.0, 6.0, 5.0, 0.0]))   # 10 / (s (s+1) (s+5))
    ours = margins(loop)
    gm, pm, _sm, wpc, wgc, _ = control.stability_margins(loop)
    assert ours["gain_margin_db"] == pytest.approx(20 * np.log10(gm), abs=1e-9)
    assert ours["gain_margin_db"] == pytest.approx(20 * np.log10(3.0), abs=1e-9)  # K = 30
    assert ours["phase_margin_deg"] == pytest.approx(pm, abs=1e-7)
    assert ours["phase_crossover_hz"] == pytest.approx(wpc / (2 * np.pi), rel=1e-9)
    assert ours["phase_crossover_hz"] == pytest.approx(np.sqrt(5.0) / (2 * np.pi), rel=1e-9)
    assert ours["gain_crossover_hz"] == pytest.approx(wgc / (2 * np.pi), rel=1e-9)


def test_modes_name_the_states_that_take_part():
    sys_ = linearize(rastflow.load(MSD), inputs=["mass.force"], outputs=["mass.x"])
    (mode,) = modes(sys_)
    assert mode["damping"] == pytest.approx(0.1, rel=1e-12)
    assert mode["frequency_hz"] == pytest.approx(10.0 / (2 * np.pi), rel=1e-12)
    assert {s["state"] for s in mode["states"]} == {"mass:x", "mass:v"}


def test_a_pole_at_the_eigensolvers_noise_is_zero_not_unstable():
    from types import SimpleNamespace

    # +4e-14 beside -5000 is zero to double precision (as a pinned level's pole comes out)
    a = np.diag([4e-14, -1.0, -5000.0])
    rows = modes(SimpleNamespace(A=a, state_labels=["z:a", "z:b", "z:c"]))
    zero = next(r for r in rows if r["states"][0]["state"] == "z:a")
    assert zero["pole"] == [0.0, 0.0] and zero["damping"] == 1.0 and not zero["stable"]
    slow = np.diag([-1e-6, -5000.0])      # a slow pole well above the noise stays itself
    assert modes(SimpleNamespace(A=slow, state_labels=["s", "f"]))[0]["pole"][0] == -1e-6


def test_opening_a_loop_returns_its_driver_and_loop_gain_closes_it():
    # opened at the mass's force input, the loop is the mass, spring and damper in a ring:
    # L = -G = (c s + k) / (m s^2), so 1 / (1 + L) has the closed loop's poles
    model = rastflow.load(MSD)
    opened = linearize(model, open_at="mass.force")
    assert opened.output_labels == ["force:y"]
    loop = loop_gain(opened)
    f = np.array([0.3, 1.0, 4.0])
    s = 2j * np.pi * f
    expected = (2.0 * s + 100.0) / s ** 2
    assert np.allclose(frequency_response(loop, f)[:, 0, 0], expected, rtol=1e-9)
    closed = control.feedback(loop, 1)
    assert np.allclose(sorted(np.linalg.eigvals(closed.A), key=np.imag)[-1],
                       complex(-1.0, np.sqrt(99.0)), rtol=1e-9)


def test_bad_names_say_what_exists():
    model = rastflow.load(MSD)
    with pytest.raises(AnalysisError, match="did you mean `mass.force`"):
        linearize(model, inputs=["mass.forc"], outputs=["mass.x"])
    with pytest.raises(AnalysisError, match="no signal `mass.q`"):
        linearize(model, inputs=["mass.force"], outputs=["mass.q"])


def test_discrete_blocks_enter_as_continuous_equivalents(files):
    # a 1 kHz unit delay fed back through a gain of 0.5: x+ = 0.5 x, whose continuous
    # equivalent (update - x) / T moves at (0.5 - 1) / T = -500 1/s; its rest is x = 0
    doc = files.write("dloop.yaml", """
        version: 1
        name: dloop
        blocks:
          - {id: delay, type: unit_delay, params: {period: 1 ms}, initial: {x: 0.5}}
          - {id: fb, type: gain, params: {k: 0.5}}
        connections:
          - {from: delay.y, to: fb.u}
          - {from: fb.y, to: delay.u}
        simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}
        """)
    model = rastflow.load(doc.path)
    sys_ = linearize(model, inputs=["fb.u"], outputs=["delay.y"])
    assert sys_.state_labels == ["delay:x"]
    assert sys_.A[0, 0] == pytest.approx(-500.0, rel=1e-9)
    assert sys_.B[0, 0] == pytest.approx(500.0, rel=1e-9)   # 0.5 du / T
    assert sys_.operating_point[0] == pytest.approx(0.0, abs=1e-12)
    assert sys_.sample_periods == [pytest.approx(1e-3)]


def test_the_ra_tension_loop_is_stable_with_margins():
    model = rastflow.load(RA)
    opened = linearize(model, open_at="secondary/tension_pi.F_m", pin=RA_PIN)
    m = margins(loop_gain(opened))
    assert m["phase_margin_deg"] > 30 and m["gain_margin_db"] > 6
    closed = linearize(model, inputs=["secondary/tension_pi.F_set"], outputs=["tension"],
                       pin=RA_PIN)
    moving = [md for md in modes(closed) if md["frequency_hz"] > 1e-3]
    assert all(md["stable"] for md in moving)


# -- the command ------------------------------------------------------------------------

def _cli(*args):
    from click.testing import CliRunner

    from rastflow.cli import main

    return CliRunner().invoke(main, ["linearize", *args], catch_exceptions=False)


def test_the_command_writes_json_summary_and_figures(tmp_path):
    out = tmp_path / "lin"
    res = _cli(MSD, "--open-at", "mass.force", "--sweep", "c=0.5:4 N*s/m:3", "-o", str(out))
    assert res.exit_code == 0, res.output
    info = json.loads((out / "linear.json").read_text())
    # L = (c s + k) / (m s^2): never reaches -180 deg (no gain margin), |L| = 1 near 1.6 Hz
    assert info["margins"]["gain_margin_db"] == float("inf")
    assert 1.5 < info["margins"]["gain_crossover_hz"] < 1.7
    assert [r["value"] for r in info["root_locus"]["rows"]] == ["0.5 N*s/m", "2.25 N*s/m",
                                                                 "4 N*s/m"]
    # the closed loop's rightmost pole is -c / (2 m) for each damping
    assert [r["rightmost"][0] for r in info["root_locus"]["rows"]] == pytest.approx(
        [-0.25, -1.125, -2.0], rel=1e-9)
    for name in ("summary.md", "bode.png", "root_locus.png"):
        assert (out / name).stat().st_size > 0
    assert "phase margin" in (out / "summary.md").read_text()


def test_the_command_rejects_bad_names_and_sweeps_in_one_line():
    # a name given on the command line that names nothing: a usage error, exit 2
    res = _cli(MSD, "--in", "mass.forse", "--out", "mass.x")
    assert res.exit_code == 2
    assert res.output.strip() == "error: no block input port `mass.forse`; did you mean " \
                                 "`mass.force`?"
    res = _cli(MSD, "--in", "mass.force", "--out", "mass.xx")
    assert res.exit_code == 2 and "did you mean `mass.x`" in res.output
    res = _cli(MSD, "--in", "mass.force", "--sweep", "c=1:2")
    assert res.exit_code == 2 and "PARAM=A:B:N" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_the_linear_step_response_follows_a_small_signal_run_of_the_ra_diagram():
    """A 20 N (0.5 %) step of the tension set point at rest (heave off): the linear model's
    response against the nonlinear diagram's from the same equilibrium, over the first
    second, within 2 % of the response's peak."""
    from rastflow.analysis.equivalent import with_z, z_of
    from rastflow.diagram import load_diagram
    from rastflow.model.compile import compile_model

    still = ("v_peak=0 ft/s",)
    rest = rastflow.load(RA, still)
    z0 = z_of(rest)
    f_set = 850 * 4.4482216152605   # 850 lbf in N, the diagram's set point
    step = 20.0
    sys_ = linearize(rest, inputs=["tension_command.u"], outputs=["tension"], at=z0)
    assert sys_.kinks and all(k["column"] == "secondary/servo.y2" for k in sys_.kinks)
    stepped = compile_model(load_diagram(
        RA, still + (f"tension_setpoint.value={f_set + step!r} N",)))
    run = rastflow.simulate(with_z(stepped, z0), t_end=1.0, log_rate=2000.0,
                            log_signals=["tension"], rtol=1e-9)
    nonlinear = run["tension"] - f_set
    lin = control.forced_response(sys_, run.t, np.full(run.t.size, step))
    linear = np.asarray(lin.outputs).ravel()
    assert np.max(np.abs(linear)) > 0.9 * step   # the set point is reached within 1 s
    assert np.max(np.abs(nonlinear - linear)) < 0.02 * np.max(np.abs(linear))


def test_bandwidth_of_a_first_order_lag_is_its_corner():
    from rastflow.analysis.linear import bandwidth

    lag = control.ss([[-2 * np.pi * 5.0]], [[2 * np.pi * 5.0]], [[1.0]], [[0.0]])
    assert bandwidth(lag) == pytest.approx(5.0, rel=1e-9)
    # second order, zeta = 1/sqrt(2): the -3 dB point is the natural frequency
    wn = 2 * np.pi * 3.0
    butter = control.ss([[0, 1], [-wn**2, -np.sqrt(2) * wn]], [[0], [wn**2]], [[1, 0]], [[0]])
    assert bandwidth(butter) == pytest.approx(3.0, rel=1e-9)
