"""Operating points: rastflow.analysis.steady.steady_state against analytic equilibria."""

from __future__ import annotations

import os

import numpy as np
import pytest

import rastflow
from rastflow.analysis.equivalent import Equivalent, z_of
from rastflow.analysis.steady import SteadyStateError, state_names, steady_state
from rastflow.codegen.jit import numba_available

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SERVO = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")

LOADED_MSD = """
version: 1
name: loaded_msd
parameters:
  k: {value: "250 N/m", chosen: "test"}
  F: {value: "30 N", chosen: "test"}
blocks:
  - {id: mass, type: mass, params: {m: 2 kg}, initial: {x: 0.5, v: 0.3}}
  - {id: spring, type: spring, params: {k: $k}}
  - {id: damper, type: damper, params: {c: 3 N*s/m}}
  - {id: load, type: constant, params: {value: $F}}
  - {id: force, type: sum, params: {signs: "+--", unit: N}}
connections:
  - {from: mass.x, to: spring.x}
  - {from: mass.v, to: damper.v}
  - {from: load.y, to: force.in1}
  - {from: spring.force, to: force.in2}
  - {from: damper.force, to: force.in3}
  - {from: force.y, to: mass.force}
simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}
"""


def test_a_loaded_spring_rests_at_f_over_k(files):
    model = rastflow.load(files.write("msd.yaml", LOADED_MSD).path)
    point = steady_state(model)
    assert point["mass.x"] == pytest.approx(30.0 / 250.0, rel=1e-12, abs=1e-15)
    assert point["mass.v"] == pytest.approx(0.0, abs=1e-12)
    assert point.residual < 1e-9
    # and the model started there stays there
    run = rastflow.simulate(point.model)
    assert np.max(np.abs(run["mass.x"] - 0.12)) < 1e-12


def test_the_winch_servo_rests_at_its_set_tension():
    # v_d(0) = 0: the drum stops, the PI integrator holds the actuator where the cable
    # carries 3800 N; x = F R / 2000, stretch = F / k, the PI state 0 (e = 0, u = 0)
    model = rastflow.load(SERVO)
    point = steady_state(model)
    assert point.residual < 1e-9
    tension = 3800.0
    assert point["stretch.x"] == pytest.approx(tension / 2e5, rel=1e-9)
    assert point["act.x"] == pytest.approx(tension * 0.25 / 2000.0, rel=1e-9)
    assert point["omega.x"] == pytest.approx(0.0, abs=1e-12)
    assert point["pi_int.x"] == pytest.approx(0.0, abs=1e-9)


def test_a_state_without_equilibrium_is_named_and_can_be_pinned(files):
    text = LOADED_MSD.replace("  - {id: force, type: sum, params: {signs: \"+--\", unit: N}}",
                              "  - {id: force, type: sum, params: {signs: \"+--\", unit: N}}\n"
                              "  - {id: drift, type: integrator}\n  - {id: one, type: constant,"
                              " params: {value: 1}}")
    text = text.replace("  - {from: force.y, to: mass.force}",
                        "  - {from: force.y, to: mass.force}\n  - {from: one.y, to: drift.u}")
    model = rastflow.load(files.write("drift.yaml", text).path)
    with pytest.raises(SteadyStateError, match=r"`drift\.x`.*pinned"):
        steady_state(model)
    point = steady_state(model, pin=["drift.x"])
    assert point["mass.x"] == pytest.approx(0.12, rel=1e-12)
    assert point.pinned == ("drift.x",)
    with pytest.raises(SteadyStateError, match="did you mean `drift.x`"):
        steady_state(model, pin=["drift.xx"])
    with pytest.raises(SteadyStateError, match="the states are `mass.x`, `mass.v`, `drift.x`"):
        steady_state(model, pin=["nothing_like_it"])


RA = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
RA_PIN = ["secondary/motor.phi", "secondary/drum.theta",   # angles: no equilibrium
          "secondary/cylinder.p_a"]   # the chamber level a centred valve leaves free


def test_the_ra_cable_with_a_doubled_stiffness_starts_at_rest():
    # the hand-written start (cable_stretch0 = tension_start / k_f) is stale once k_f is
    # doubled alone; the steady state halves the stretch and finds the rest of the plant
    assert rastflow.steady_state is steady_state
    model = rastflow.load(RA, overrides=["k_f=3.7e5 N/m"])
    point = steady_state(model, pin=RA_PIN)
    assert point.residual < 1e-9
    tension = 850 * 4.4482216152605
    assert point["cable.stretch"] == pytest.approx(tension / 3.7e5, rel=1e-6)
    assert point["secondary/motor.omega"] == pytest.approx(0.0, abs=1e-12)
    assert set(point.pinned) == set(RA_PIN)


@pytest.mark.skipif(not numba_available(), reason="5 s of the RA model")
def test_the_ra_diagram_starts_at_rest_whatever_the_cable_stiffness():
    # measured: the old hand-written start with k_f doubled deviated 100 % (the cable
    # started at twice the tension); the diagram's steady start holds it within 1e-4 %
    model = rastflow.load(RA, overrides=["k_f=3.7e5 N/m", "v_peak=0 ft/s",
                                         "simulation.t_end=5 s"])
    assert model.simulation["initial"] == "steady"
    run = rastflow.simulate(model, log_signals=["tension"], backend="numba")
    tension = 850 * 4.4482216152605
    assert np.max(np.abs(run["tension"] / tension - 1.0)) < 0.01


def test_the_ra_diagrams_carry_no_hand_computed_start():
    for name in ("secondary_control.yaml", "secondary_load_cell.yaml", "secondary_kalman.yaml"):
        model = rastflow.load(os.path.join(ROOT, "diagrams", name))
        written = {p.name for p in model.spec.parameters}
        assert not written & {"cable_stretch0", "gear_twist0", "swash_x2_0", "tension_start",
                              "x1_0", "p_v0", "y1_0"}, name
        # each starts at rest: every solved derivative is zero to the solver's tolerance
        dz = Equivalent(model).evaluate(z_of(model))[0]
        names = state_names(model)
        solved = [i for i, n in enumerate(names) if n not in RA_PIN and
                  not n.startswith(("sensing/estimator", "sensing/load_cell"))]
        scale = np.maximum(np.abs(z_of(model)), 1e-6)
        assert np.max(np.abs(dz[solved]) / scale[solved]) < 1e-3, name


LEGACY = ("legacy_pump_control.yaml", "legacy_no_accumulator.yaml", "legacy_scheduled.yaml")


@pytest.mark.parametrize("scenario", ["table1_850.yaml", "table1_4000.yaml"])
@pytest.mark.parametrize("name", LEGACY)
def test_the_legacy_diagrams_start_at_rest_from_a_cold_guess(name, scenario):
    # every state written as zero (the blocks' defaults): the downhill walk and Newton alone
    # stall (the set-point filter's command and the loop build up together), the settling
    # walk reaches the rest
    model = rastflow.load(os.path.join(ROOT, "diagrams", name),
                          scenario=os.path.join(ROOT, "diagrams", "scenarios", scenario))
    written = {p.name for p in model.spec.parameters}
    assert not written & {"cable_stretch0", "gear_twist0", "p_A0", "p_B0", "tension_start"}
    assert model.simulation["initial"] == "steady"
    names = state_names(model)
    # solved again from the start it loaded with: already there (no Newton step moves a
    # state by 1e-9 of its scale); its polish moves it by rounding only
    again = steady_state(model, pin=model.simulation["pin"])
    assert again.residual < 1e-9
    np.testing.assert_allclose(again.z, z_of(model), rtol=1e-12, atol=1e-15)
    # the set-point filter rests on the set point; the loop carries a tension just below it
    # (a proportional regulator)
    x = dict(zip(names, model.x0, strict=True))
    set_point = float(scenario.split("_")[1].split(".")[0]) * 4.4482216152605
    assert x["tension_command.y"] == pytest.approx(set_point, rel=1e-12)
    tension = model.block("cable").block.params.k_f * x["cable.stretch"]
    assert 0.85 * set_point < tension < set_point


def _set_point_filter(omega: float = 6.0):
    """A critically damped set-point filter from y = 0 towards u = 1, as the walks see it:
    (residual, its Jacobian)."""
    def residual(z):
        y, v = z
        return np.array([v, omega ** 2 * (1.0 - y) - 2.0 * omega * v])

    def jac(z):
        return np.array([[0.0, 1.0], [-omega ** 2, -2.0 * omega]])

    return residual, jac


def test_the_settling_walk_goes_on_where_the_residual_rises():
    # the filter's rate builds before it decays, so the downhill walk stops at once, the
    # settling one arrives
    from rastflow.analysis.steady import _pseudo_transient

    residual, jac = _set_point_filter()
    start = np.zeros(2)
    downhill = _pseudo_transient(residual, jac, start)
    settled = _pseudo_transient(residual, jac, start, settle=True)
    assert np.linalg.norm(residual(settled)) < 1e-9
    assert np.linalg.norm(residual(downhill)) > 1e-3


def test_a_walk_ends_where_the_solve_finds_it_at_rest():
    # asked after its residual has fallen, the walk stops at the first point that passes
    # the solve's test, not when its step reaches the 1e12 s cap
    from rastflow.analysis.steady import _pseudo_transient

    residual, jac = _set_point_filter()
    full = _pseudo_transient(residual, jac, np.zeros(2), settle=True)
    asked = []

    def at_rest(z):
        asked.append(float(np.linalg.norm(residual(z))))
        return asked[-1] < 1e-6

    early = _pseudo_transient(residual, jac, np.zeros(2), settle=True, at_rest=at_rest)
    assert asked[-1] < 1e-6 and all(a >= 1e-6 for a in asked[:-1])
    assert np.linalg.norm(residual(early)) == asked[-1]          # where the test passed
    assert np.linalg.norm(residual(full)) < 1e-12 < asked[-1]    # the whole walk goes on


def test_the_settling_walk_ends_where_it_wanders():
    # a residual that changes by factor(k) at the k-th step, whatever the point (factor 1:
    # a derivative no state cancels, an integrator of a constant). The settling walk
    # accepts every step, its step growing by MIN_GROWTH; once past STALL_DT it ends after
    # STALL_STEPS steps with no twofold fall there, not at its 400-step budget
    from rastflow.analysis import steady

    def calls(factor) -> int:
        norm, count = [1.0], [0]

        def residual(z):
            count[0] += 1
            if count[0] > 1:
                norm[0] *= factor(count[0] - 1)
            return np.array([norm[0]])

        steady._pseudo_transient(residual, lambda z: np.zeros((1, 1)), np.zeros(1),
                                 settle=True)
        return count[0]

    dt, past = 1e-4, 0
    while dt <= steady.STALL_DT:       # the accepted steps until the step passes STALL_DT
        dt *= steady.MIN_GROWTH
        past += 1
    to_cap = past
    while dt < 1e12:                   # and until it reaches the walk's 1e12 s cap
        dt = min(dt * steady.MIN_GROWTH, 1e12)
        to_cap += 1
    # one residual at the start and one per accepted step: the first past STALL_DT marks
    # the residual, STALL_STEPS more end the walk
    assert calls(lambda k: 1.0) == 1 + past + steady.STALL_STEPS < 1 + to_cap
    # halving every 46 steps, fewer than STALL_STEPS: still settling, so the walk goes on
    # to the cap
    assert 0.985 ** 46 < 0.5 < 0.985 ** 45 and 46 < steady.STALL_STEPS
    assert calls(lambda k: 0.985) == 1 + to_cap
    # a transient: the residual rises 9000-fold over 50 steps, then halves every 14; it
    # never gets back under its start before STALL_DT, and still goes on to the cap
    assert calls(lambda k: 1.2 if k <= 50 else 0.5 ** (1 / 14)) == 1 + to_cap


def test_minpack_finds_the_rest_where_neither_walk_nor_newton_does(monkeypatch):
    # the last resort, forced: walks that go nowhere and no Newton step before it
    from rastflow.analysis import steady

    model = rastflow.load(SERVO)
    monkeypatch.setattr(steady, "_pseudo_transient", lambda residual, jac, z, **kw: z)
    monkeypatch.setattr(steady, "NEWTON_STEPS", 0)
    called = []
    real = steady._minpack
    monkeypatch.setattr(steady, "_minpack", lambda *a, **k: called.append(1) or real(*a, **k))
    point = steady_state(model)
    assert called and point.residual < 1e-9
    assert point["stretch.x"] == pytest.approx(3800.0 / 2e5, rel=1e-9)


def test_a_non_smooth_friction_starts_from_the_smooth_laws_rest():
    # `steady_set: [friction=tanh, ...]`: sign friction's rest is a kink (stuck with zero
    # drive); the smooth law's rest is one of its rests, and the states carry over by name
    smooth = rastflow.load(RA)
    exact = rastflow.load(RA, overrides=["friction=sign"])
    assert np.array_equal(smooth.x0, exact.x0)
    # at rest to rounding (the solve leaves 1e-33 rad/s: the first step's stop event sticks it)
    assert abs(exact.x0[state_names(exact).index("secondary/drum.theta_dot")]) < 1e-20


def test_a_steady_set_the_diagram_already_has_loads_no_companion():
    # the RA diagram's own steady_set (friction=tanh, the plain filter) is what it sets:
    # its start solves the model itself, bit for bit what the companion would give
    from rastflow.api import start_steady, steady_companion
    from rastflow.diagram.parse import load_diagram
    from rastflow.model.compile import compile_model

    assert steady_companion(rastflow.load(RA), RA, (), None) is None
    exact = rastflow.load(RA, overrides=["friction=sign"])
    assert steady_companion(exact, RA, ["friction=sign"], None) is not None
    spelled = rastflow.load(RA, overrides=["friction= tanh "])     # the same text, spaced
    assert steady_companion(spelled, RA, ["friction= tanh "], None) is None
    model = compile_model(load_diagram(RA))
    twin = compile_model(load_diagram(RA, tuple(model.simulation["steady_set"])))
    assert z_of(start_steady(model, twin)).tobytes() == z_of(start_steady(model)).tobytes()


def test_a_diagram_can_ask_to_start_at_steady_state(files):
    text = LOADED_MSD.replace("simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}",
                              "simulation: {t_end: 1 s, solver: rk4, dt: 1 ms, initial: steady}")
    model = rastflow.load(files.write("steady.yaml", text).path)
    assert model.x0[0] == pytest.approx(0.12, rel=1e-12)
    # and a --set of the stiffness moves the start with it
    stiffer = rastflow.load(files.write("steady2.yaml", text).path, overrides=["k=500 N/m"])
    assert stiffer.x0[0] == pytest.approx(30.0 / 500.0, rel=1e-12)


def test_a_bad_pin_in_a_diagram_is_a_located_diagram_error(files):
    doc = files.write("pin.yaml", LOADED_MSD.replace(
        "simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}",
        "simulation: {t_end: 1 s, solver: rk4, dt: 1 ms, initial: steady, pin: [mass.q]}"))
    with pytest.raises(rastflow.RastflowError) as info:
        rastflow.load(doc.path)
    assert str(info.value.loc).startswith(doc.path) and "cannot pin `mass.q`" in str(info.value)
    bad = files.write("bad.yaml", LOADED_MSD.replace(
        "simulation: {t_end: 1 s, solver: rk4, dt: 1 ms}",
        "simulation: {t_end: 1 s, solver: rk4, dt: 1 ms, initial: stedy}"))
    with pytest.raises(rastflow.RastflowError, match="one of given, steady"):
        rastflow.load(bad.path)


def test_from_a_cold_guess_the_ra_cable_still_finds_its_rest():
    # cable stretch, gear twist and swash stroke at 0 (no hand-computed start): Newton alone
    # stalls 100 state scales away; the pseudo-transient walk brings it where Newton converges
    import dataclasses

    from rastflow.analysis.steady import state_names

    model = rastflow.load(RA)
    names = state_names(model)
    cold = model.x0.copy()
    for name in ("cable.stretch", "secondary/gear.twist", "secondary/cylinder.x2"):
        cold[names.index(name)] = 0.0
    # the walk follows the plant's own settling, the chambers' included: their level is left
    # free here (the diagram pins p_a for its start, which is cold in x2 and the stretch too)
    angles = RA_PIN[:2]
    warm = steady_state(model, pin=angles)
    point = steady_state(dataclasses.replace(model, x0=cold), pin=angles)
    assert point.residual < 1e-9
    # the swash cylinder's trapped chamber pressure is not fixed at rest (a zero-leak,
    # critically centred valve at null holds any level, p_a = p_b): every other state is
    # the same rest
    free_level = [names.index("secondary/cylinder.p_a"), names.index("secondary/cylinder.p_b")]
    assert point.z[free_level[0]] == pytest.approx(point.z[free_level[1]], rel=1e-9)
    same = np.setdiff1d(np.arange(len(names)), free_level)
    scale = np.maximum(np.abs(warm.z), 1e-6)[same]
    assert np.max(np.abs(point.z[same] - warm.z[same]) / scale) < 1e-6
    assert point["cable.stretch"] == pytest.approx(850 * 4.4482216152605 / 1.85e5, rel=1e-6)


@pytest.mark.parametrize("name", ["secondary_control.yaml", "legacy_pump_control.yaml"])
def test_the_wiring_pattern_holds_every_dependency_of_a_model_with_modes(name):
    # the steady solve groups Jacobian columns by the wiring's pattern also when the model
    # holds modes (end stops, stick/slip): no derivative may depend on a state outside it
    from rastflow.model.checks import state_sparsity

    model = rastflow.load(os.path.join(ROOT, "diagrams", name))
    assert model.xd0.size and Equivalent(model).n == model.n_states   # modes only
    eq = Equivalent(model)
    z = z_of(model)
    pattern = state_sparsity(model)
    for j in range(z.size):
        h = 1e-6 * max(abs(z[j]), 1.0)
        up, down = z.copy(), z.copy()
        up[j] += h
        down[j] -= h
        changed = eq.evaluate(up)[0] != eq.evaluate(down)[0]
        outside = np.flatnonzero(changed & ~pattern[:, j])
        assert outside.size == 0, (state_names(model)[j],
                                   [state_names(model)[i] for i in outside])


@pytest.mark.parametrize("name", ["secondary_control.yaml", "legacy_pump_control.yaml"])
def test_the_generated_derivative_is_the_equivalent_bit_for_bit(name):
    # the steady solve's fast residual: the same kernels in the same order as the
    # interpreted equivalent, so the operating points are the same bits
    from rastflow.analysis.steady import generated_derivative

    model = rastflow.load(os.path.join(ROOT, "diagrams", name))
    eq = Equivalent(model)
    fast = generated_derivative(eq, model)
    assert fast is not None
    rng = np.random.default_rng(7)
    z0 = z_of(model)
    for _ in range(20):
        z = z0 * (1.0 + 0.05 * rng.standard_normal(z0.size)) + 1e-3 * rng.standard_normal(z0.size)
        assert np.array_equal(fast(z), eq.evaluate(z)[0])


def test_the_generated_derivative_stands_aside_for_discrete_blocks_and_inputs():
    from rastflow.analysis.steady import generated_derivative

    kalman = rastflow.load(os.path.join(ROOT, "diagrams", "secondary_kalman.yaml"))
    assert generated_derivative(Equivalent(kalman), kalman) is None
    model = rastflow.load(SERVO)
    blk = next(b for b in model.blocks if b.block.inputs)
    assert generated_derivative(Equivalent(model), model) is not None
    port = f"{blk.path}.{blk.block.inputs[0].name}"
    assert generated_derivative(Equivalent(model, inputs=(port,)), model) is None
