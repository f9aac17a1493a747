"""The expression, product and divide blocks (issue 17 item 1).

Van der Pol (mu = 1000) and Robertson's kinetics written in YAML with ``expr`` and
``product``, solved by rastflow's own rosenbrock and dopri5, against scipy's Radau at rtol
1e-11 on right-hand sides written by hand here (not through the diagram); and the
expression's rules: a whitelisted tree, dimensions checked at load, located errors.
"""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.codegen.jit import numba_available
from rastflow.errors import CompileError, RastflowError
from rastflow.expr import MAX_EXPR_CHARS, ExprError, parse_expression

MU = 1000.0

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VDP = os.path.join(ROOT, "diagrams", "examples", "van_der_pol.yaml")
ROBERTSON = os.path.join(ROOT, "diagrams", "examples", "robertson.yaml")
#: a short fixed-step run of Robertson's kinetics, every part of the model exercised
SHORT = ["simulation.solver=rk4", "simulation.dt=1e-4", "simulation.t_end=0.05",
         "simulation.log.rate=1000 Hz"]


def _radau(f, jac, y0, t_end, atol):
    from scipy.integrate import solve_ivp

    sol = solve_ivp(f, (0.0, t_end), y0, method="Radau", rtol=1e-11, atol=atol, jac=jac)
    assert sol.success
    return sol.y[:, -1]


def _vdp_reference():
    def f(_t, y):
        return [y[1], MU * (1.0 - y[0] ** 2) * y[1] - y[0]]

    def jac(_t, y):
        return [[0.0, 1.0], [-2.0 * MU * y[0] * y[1] - 1.0, MU * (1.0 - y[0] ** 2)]]

    return _radau(f, jac, [2.0, 0.0], 3000.0, 1e-13)


def _relative(got, want):
    return np.abs((np.asarray(got) - want) / want)


@pytest.fixture(scope="module")
def vdp_reference():
    return _vdp_reference()


def test_van_der_pol_in_yaml_matches_radau_with_rosenbrock(vdp_reference):
    model = rastflow.load(VDP, ["simulation.log.rate=0.1 Hz"])
    r = rastflow.simulate(model)
    assert r.status.state == "completed"
    got = [r["pos.y"][-1], r["vel.y"][-1]]
    assert np.all(_relative(got, vdp_reference) <= 1e-5), (got, vdp_reference)


@pytest.mark.skipif(not numba_available(), reason="1.7 M explicit steps: the numba loop")
def test_van_der_pol_in_yaml_matches_radau_with_dopri5(vdp_reference):
    model = rastflow.load(VDP, ["simulation.solver=dopri5", "simulation.log.rate=0.1 Hz"])
    r = rastflow.simulate(model, backend="numba")
    assert r.status.state == "completed"
    got = [r["pos.y"][-1], r["vel.y"][-1]]
    assert np.all(_relative(got, vdp_reference) <= 1e-5), (got, vdp_reference)


def test_robertson_in_yaml_matches_radau():
    def f(_t, y):
        return [-0.04 * y[0] + 1e4 * y[1] * y[2],
                0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
                3e7 * y[1] ** 2]

    def jac(_t, y):
        return [[-0.04, 1e4 * y[2], 1e4 * y[1]],
                [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],
                [0.0, 6e7 * y[1], 0.0]]

    want = _radau(f, jac, [1.0, 0.0, 0.0], 1e5, 1e-20)
    model = rastflow.load(ROBERTSON)
    r = rastflow.simulate(model)
    got = [r["a.y"][-1], r["b.y"][-1], r["c.y"][-1]]
    assert np.all(_relative(got, want) <= 1e-5), (got, want)
    # mass is conserved by the kinetics: a + b + c = 1
    assert abs(sum(got) - 1.0) < 1e-7


@pytest.mark.skipif(not numba_available(), reason="compares the numba backend")
def test_the_compiled_code_computes_what_the_python_code_does():
    """The expression and the product are inlined in the numba code too (not called as
    Python): the compiled RK4 run follows the Python one to rounding."""
    model = rastflow.load(ROBERTSON, SHORT)
    a = rastflow.simulate(model, backend="python")
    b = rastflow.simulate(model, backend="numba")
    assert np.allclose(a.values, b.values, rtol=1e-12, atol=1e-15)
    assert b.status.stats.get("backend", "numba") == "numba"


def test_product_and_divide_values(files):
    doc = files.write("p.yaml", """
        version: 1
        blocks:
          - {id: a, type: constant, params: {value: 6}}
          - {id: b, type: constant, params: {value: 4}}
          - {id: c, type: constant, params: {value: 8}}
          - {id: p, type: product, params: {ops: "*/*"}}
          - {id: q, type: product, params: {ops: "/*"}}
          - {id: d, type: divide}
        connections:
          - {from: a.y, to: p.in1}
          - {from: b.y, to: p.in2}
          - {from: c.y, to: p.in3}
          - {from: a.y, to: q.in1}
          - {from: b.y, to: q.in2}
          - {from: a.y, to: d.num}
          - {from: c.y, to: d.den}
        simulation: {solver: rk4, dt: 0.1, t_end: 0.2}
    """)
    r = rastflow.simulate(rastflow.load(doc.path))
    assert r["p.y"][-1] == 6.0 / 4.0 * 8.0
    assert r["q.y"][-1] == 4.0 / 6.0
    assert r["d.y"][-1] == 0.75


def test_an_expression_computes_its_output_unit_and_constants_are_si(files):
    doc = files.write("u.yaml", """
        version: 1
        blocks:
          - {id: x, type: constant, params: {value: 2 cm, unit: m}}
          - id: f
            type: expr
            params: {expr: "k*x + where(x > x0, 1, 0)*f0", inputs: "x [m]",
                     k: 3 N/mm, x0: 1 cm, f0: 0.5 kN}
          - {id: g, type: gain, params: {k: 1, unit: N}}
        connections:
          - {from: x.y, to: f.x}
          - {from: f.y, to: g.u}
        simulation: {solver: rk4, dt: 0.1, t_end: 0.2}
    """)
    model = rastflow.load(doc.path)
    r = rastflow.simulate(model)
    assert r["f.y"][-1] == pytest.approx(3000.0 * 0.02 + 500.0)
    assert model.signal("f.y").unit in ("kg*m/s**2", "N")
    # a constant is a parameter like any other: set in place, in its own unit
    variant = rastflow.with_params(model, {"f.k": "1 N/m"})
    assert rastflow.simulate(variant)["f.y"][-1] == pytest.approx(0.02 + 500.0)
    with pytest.raises(RastflowError, match="is in s, but the parameter is in kg/s"):
        rastflow.with_params(model, {"f.k": "1 s"})
    # a plain number is dimensionless, as a reload reads it: not 3 of the constant's unit
    with pytest.raises(RastflowError, match="is in 1, but the parameter is in kg/s"):
        rastflow.with_params(model, {"f.k": 3})
    # what a run file and the metrics read changes with the slot
    assert dict((n, v) for n, v, _u in variant.resolved_params["f"]["constants"])["k"] == 1.0
    reloaded = rastflow.load(doc.path, ["f.k=1 N/m"])
    assert rastflow.simulate(reloaded)["f.y"][-1] == rastflow.simulate(variant)["f.y"][-1]


def test_a_model_with_expressions_pickles_for_worker_processes():
    model = rastflow.load(ROBERTSON, SHORT)
    again = pickle.loads(pickle.dumps(model))
    a, b = rastflow.simulate(model), rastflow.simulate(again)
    assert np.array_equal(a.values, b.values)


BAD = """
    version: 1
    blocks:
      - {id: src, type: constant, params: {value: 1, unit: m}}
      - id: e
        type: expr
        params:
          expr: "EXPR"
          inputs: "x [m], v [m/s]"
          k: 2 s
    connections:
      - {from: src.y, to: e.x}
      - {from: src.y, to: e.v}
    simulation: {solver: rk4, dt: 0.1, t_end: 1}
"""


@pytest.mark.parametrize("expr,message", [
    ("x + v", "`expr`: a sum of m and m/s: the dimensions differ"),
    ("x*exp(v)", "exp() takes a dimensionless argument, not m/s"),
    ("x**k", "a power's exponent must be dimensionless"),
    ("x + v*kk", "unknown name `kk`; did you mean `k`?"),
    ("x + (v*k", "invalid expression: '(' was never closed"),
    ("__import__('os')", "`__import__` cannot be called"),
    ("x.real", "attribute access is not allowed"),
    ("x ^ 2", "write powers as **"),
    ("[x, v]", "a list is not allowed"),
    ("sqrt(x, v)", "sqrt() takes 1 argument, not 2"),
    ("x if v > k else 2*x", "a comparison of m/s and s: the dimensions differ"),
    ("x + 1e400", "a number beyond the range of a float"),
    ("x + " + "9" * 400, "a number beyond the range of a float"),
    ("+".join(["x"] * 210), "nests more than 100 operations deep"),
    ("-" * 300 + "x", "nests more than 100 operations deep"),
])
def test_a_bad_expression_is_a_located_error(files, expr, message):
    doc = files.write("bad.yaml", BAD.replace("EXPR", expr))
    with raises_at(CompileError, f"{doc.path}:{doc.line_of('expr: ')}:", "block `e` (expr)",
                   message):
        rastflow.load(doc.path)


@pytest.mark.parametrize("change,message", [
    (('"x [m], v [m/s]"', '"x [m**(9**9**9)], v [m/s]"'), "a power of a power is not read"),
    (('"x [m], v [m/s]"', '"x [furlongz], v [m/s]"'), "`inputs`: `x`: unknown unit"),
    (('"x [m], v [m/s]"', '"x [m], lambda [m/s]"'), "`lambda` cannot name an input"),
    (("k: 2 s", "np: 2 s"), "`np` cannot name an input or a parameter"),
])
def test_bad_names_and_units_of_an_expression_are_located_errors(files, change, message):
    """Refused before pint or Python sees them (a unit like m**(9**9**9) hung pint)."""
    doc = files.write("bad.yaml", BAD.replace("EXPR", "x").replace(*change))
    with raises_at(CompileError, f"{doc.path}:", "block `e` (expr)", message):
        rastflow.load(doc.path)


def test_a_negative_base_to_a_fractional_power_is_a_non_finite_run(files):
    """numpy's power: NaN, a non-finite run as with numba, not Python's complex number."""
    doc = files.write("neg.yaml", """
        version: 1
        blocks:
          - {id: x, type: constant, params: {value: -4}}
          - {id: e, type: expr, params: {expr: "x**0.5", inputs: "x [1]"}}
          - {id: i, type: integrator}
        connections:
          - {from: x.y, to: e.x}
          - {from: e.y, to: i.u}
        simulation: {solver: rk4, dt: 0.1, t_end: 0.2}
    """)
    with pytest.raises(RastflowError, match="non-finite"):
        rastflow.simulate(rastflow.load(doc.path), backend="python")


def test_the_output_unit_must_match_what_the_expression_computes(files):
    doc = files.write("bad.yaml", BAD.replace("EXPR", "x + v*k").replace(
        "          k: 2 s", "          k: 2 s\n          unit: N"))
    with raises_at(CompileError, f"{doc.path}:", "computes m, but `unit` is N"):
        rastflow.load(doc.path)


def test_an_expression_is_bounded_and_never_evaluated_as_written():
    with pytest.raises(ExprError, match="characters long"):
        parse_expression("x+" * MAX_EXPR_CHARS + "x", ["x"])
    with pytest.raises(ExprError, match="parts"):
        parse_expression("+".join(["x"] * 600), ["x"])
    expr = parse_expression("where(x > 0, x, -x) + max(x, 1, 2) + pi", ["x"])
    assert set(expr.names) == {"x", "pi"}
    # the source that runs is written from the checked tree: no name of the text but the
    # declared ones, numpy's functions and Python's conditional
    assert expr.source == ("((x if (x > 0.0) else (-x)) + max(x, 1.0, 2.0)) + "
                           "3.141592653589793").join("()")


@pytest.mark.long
@pytest.mark.parametrize("solver", ["trbdf2", "backward_euler"])
def test_van_der_pol_at_a_fixed_10_ms_step_passes_the_first_relaxation(solver):
    """The implicit fixed-step solvers failed at t = 807 s here (the first fast jump of x)
    with "the Newton iteration did not converge"; the recovery (full Newton, sub-steps)
    carries them through. (100,000 steps on the Python backend: 15 s each.) The short
    always-on version is Robertson at dt = 1 s in tests/solvers/test_stiff.py."""
    model = rastflow.load(VDP, [f"simulation.solver={solver}", "simulation.dt=10 ms",
                                "simulation.t_end=1000", "simulation.log.rate=1 Hz"])
    r = rastflow.simulate(model, backend="python")
    assert r.status.state == "completed" and r.status.stats["newton_substeps"] > 0
    # past the jump x is on the lower slow branch, -2 < x < -1. Not close to Radau's
    # -1.864 at t = 1000: 10 ms steps cross a jump of about a millisecond, and land 0.3
    # further along the branch (trbdf2 -1.543, backward_euler -1.582; at dt = 1 ms trbdf2
    # gives -1.886, with no recovery needed)
    assert -2.0 < r["pos.y"][-1] < -1.0


def test_the_stiffness_hint_says_it_is_a_t0_figure():
    """Robertson is not stiff at t0 (B and C are 0) and stiffens within a millisecond: the
    hint must not promise dopri5 without saying it only looked at t0 (issue 17 item 8)."""
    from click.testing import CliRunner

    from rastflow.cli import main

    out = CliRunner().invoke(main, ["check", ROBERTSON]).output
    hint = next(line for line in out.splitlines() if line.startswith("suggestion:"))
    assert "not stiff at t0" in hint and "A t0 figure only" in hint and "rosenbrock" in hint


def test_the_diagram_atol_reaches_integrator_states_and_scales_declared_ones(files):
    """simulation.atol was ignored for integrator states (their default 1e-9 counted as
    declared and won): now an integrator without an `atol` takes the diagram's, a block's
    declared tolerance is a scale of it, and `check` prints each state's (issue 17 item 5)."""
    from click.testing import CliRunner

    from rastflow.cli import main

    steps = {}
    for atol in ("1e-6", "1e-12"):
        model = rastflow.load(VDP, [f"simulation.atol={atol}", "simulation.t_end=50",
                                    "simulation.log.rate=1 Hz", "simulation.rtol=1e-3"])
        steps[atol] = rastflow.simulate(model).status.stats["steps"]
        out = CliRunner().invoke(main, ["check", VDP, "--set", f"simulation.atol={atol}"])
        assert (f"absolute tolerance per state (variable-step runs): {float(atol):g} for "
                f"`vel.x`, `pos.x`") in out.output
    assert steps["1e-12"] > steps["1e-6"]
    ball = os.path.join(ROOT, "diagrams", "examples", "bouncing_ball.yaml")
    out = CliRunner().invoke(main, ["check", ball]).output      # atol 1e-12; contact 1e-9
    assert "1e-12 for `ball.x`, `ball.v`" in out
    out = CliRunner().invoke(main, ["check", ROBERTSON]).output  # written: as written
    assert "1e-14 for `a.x`, `b.x`, `c.x`" in out


def test_sin_of_an_angle_in_radians_is_accepted(files):
    """rastflow's radian has a dimension of its own (cc/rev is m^3/rad): sin, cos and tan
    take it, as a pendulum's angle is written."""
    doc = files.write("pend.yaml", """
        version: 1
        blocks:
          - {id: th, type: constant, params: {value: 0.5, unit: rad}}
          - {id: acc, type: expr,
             params: {expr: "-g/L*sin(th)", inputs: "th [rad]", g: 9.81 m/s^2, L: 1 m}}
        connections:
          - {from: th.y, to: acc.th}
        simulation: {solver: rk4, dt: 0.1, t_end: 0.2}
    """)
    r = rastflow.simulate(rastflow.load(doc.path))
    assert r["acc.y"][-1] == pytest.approx(-9.81 * np.sin(0.5))
    bad = files.write("p2.yaml", doc.text.replace("sin(th)", "exp(th)"))
    with raises_at(CompileError, f"{bad.path}:", "exp() takes a dimensionless argument, "
                                                 "not rad"):
        rastflow.load(bad.path)
