"""The basic block library against hand-computed values and closed forms.

Every run is fixed-step RK4 with dt = 1 ms and logs every step unless said otherwise, so the
log times are exactly k ms (integer nanoseconds). Sources are functions of t only and are
compared at round-off level (abs 1e-12 on O(1) values); integrating blocks carry RK4's
truncation error, bounded in each test's comment.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.errors import CompileError, DiagramError, UnitError

ROUNDOFF = 1e-12  # absolute, on values of order 1: a few float operations


def _run(files, blocks: str, connections: str = "", sim: str = "{t_end: 10 ms, dt: 1 ms}",
         **kwargs):
    text = "version: 1\nblocks:\n" + blocks
    if connections:
        text += "connections:\n" + connections
    text += f"simulation: {sim}\n"
    doc = files.write("d.yaml", text)
    return rastflow.simulate(rastflow.load(doc.path), **kwargs)


# -- sources ----------------------------------------------------------------------------


def test_constant_with_unit(files):
    result = _run(files, "  - {id: c, type: constant, params: {value: 3 lbf, unit: N}}\n")
    assert np.all(result["c.y"] == pytest.approx(3 * 4.4482216152605, rel=1e-12))
    assert result.unit("c.y") == "N"


def test_constant_without_unit_takes_base_si(files):
    result = _run(files, "  - {id: c, type: constant, params: {value: 25 mm}}\n")
    assert np.all(result["c.y"] == pytest.approx(0.025, rel=1e-12))


def test_constant_in_the_wrong_unit(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant, params: {value: 3 kg, unit: N}}
    """)
    with raises_at(UnitError, doc.at("3 kg"), "`c`", "`value`"):
        rastflow.load(doc.path)


def test_step(files):
    result = _run(files, "  - {id: s, type: step, params: {time: 5 ms, before: 1 m, "
                         "after: 2 m, unit: m}}\n")
    expected = [1.0 if k < 5 else 2.0 for k in range(11)]   # y = after from t = time on
    assert result["s.y"].tolist() == expected


def test_step_declares_its_breakpoint(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                "  - {id: s, type: step, params: {time: 0.5 s}}\n")
    assert 0.5 in rastflow.load(doc.path).breakpoints


def test_ramp(files):
    result = _run(files, "  - {id: r, type: ramp, params: {start: 2 ms, slope: 3, "
                         "initial: 1 m, unit: m}}\n")
    t = result.t
    np.testing.assert_allclose(result["r.y"], 1.0 + 3.0 * np.maximum(0.0, t - 2e-3),
                               rtol=0, atol=ROUNDOFF)


@pytest.mark.parametrize("frequency", ["9.5 1/min", "9.5 cycle/min", "0.158333333333333333 Hz"])
def test_sine(files, frequency):
    result = _run(files, f"  - {{id: s, type: sine, params: {{amplitude: 2 m, frequency: "
                         f"{frequency}, phase: 0.5 rad, bias: 1 m, unit: m}}}}\n",
                  sim="{t_end: 10 s, dt: 10 ms, log: {rate: 4 Hz}}")
    t = result.t
    assert len(t) == 41
    expected = 1.0 + 2.0 * np.sin(2 * math.pi * (9.5 / 60.0) * t + 0.5)
    np.testing.assert_allclose(result["s.y"], expected, rtol=0, atol=ROUNDOFF)


def test_sine_refuses_an_angular_frequency(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                "  - {id: s, type: sine, params: {frequency: 1 rad/s}}\n")
    with raises_at(UnitError, doc.at("1 rad/s"), "`frequency`", "[angle]"):
        rastflow.load(doc.path)


_CSV = "t [s],v [ft/s],w\n0,0,1\n1,10,2\n2,10,0\n"


def _table(files, params: str):
    files.write("profile.csv", _CSV)
    return _run(files, f"  - {{id: tab, type: table, params: {{file: profile.csv, {params}}}}}\n",
                sim="{t_end: 3 s, dt: 10 ms, log: {rate: 4 Hz}}")


def test_table_linear_with_header_units(files):
    result = _table(files, "column: v, unit: m/s")
    ft = 0.3048
    # knots (0, 0), (1 s, 10 ft/s), (2 s, 10 ft/s); the end value holds after 2 s
    expected = [0, 2.5, 5, 7.5, 10, 10, 10, 10, 10, 10, 10, 10, 10]
    np.testing.assert_allclose(result["tab.y"], np.array(expected) * ft, rtol=0, atol=ROUNDOFF)


def test_table_hold(files):
    result = _table(files, "column: v, unit: m/s, interpolation: hold")
    expected = [0, 0, 0, 0, 10, 10, 10, 10, 10, 10, 10, 10, 10]
    np.testing.assert_allclose(result["tab.y"], np.array(expected) * 0.3048, rtol=0,
                               atol=ROUNDOFF)


def test_table_column_without_unit_is_si(files):
    result = _table(files, "column: w")
    expected = [1, 1.25, 1.5, 1.75, 2, 1.5, 1, 0.5, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(result["tab.y"], expected, rtol=0, atol=ROUNDOFF)


def test_table_time_column_in_milliseconds(files):
    files.write("fast.csv", "time [ms],y\n0,0\n10,1\n")
    result = _run(files, "  - {id: tab, type: table, params: {file: fast.csv}}\n")
    np.testing.assert_allclose(result["tab.y"], np.arange(11) / 10.0, rtol=0, atol=ROUNDOFF)


def test_table_breakpoints(files):
    files.write("profile.csv", _CSV)
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: tab, type: table, params: "
                                "{file: profile.csv, column: v, interpolation: hold}}\n")
    assert rastflow.load(doc.path).breakpoints == (0.0, 1.0, 2.0)


def test_table_header_unit_of_the_wrong_dimension(files):
    csv = files.write("profile.csv", _CSV)
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: tab, type: table, params: "
                                "{file: profile.csv, column: v, unit: N}}\n")
    # table locations give the CSV *field* number as the column (here field 2, `v [ft/s]`)
    with raises_at(DiagramError, f"{csv.path}:1:2: ", "ft/s"):
        rastflow.load(doc.path)


def test_table_unknown_column(files):
    csv = files.write("profile.csv", _CSV)
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: tab, type: table, params: "
                                "{file: profile.csv, column: vv}}\n")
    with raises_at(DiagramError, f"{csv.path}:1:1: ", "`vv`", "t, v, w"):
        rastflow.load(doc.path)


def test_table_bad_number(files):
    csv = files.write("bad.csv", "t,v\n0,1\n1,x\n")
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: tab, type: table, params: "
                                "{file: bad.csv, column: v}}\n")
    with raises_at(DiagramError, f"{csv.path}:3:2: ", "`x`", "`v`"):  # line 3, field 2
        rastflow.load(doc.path)


def test_table_times_must_increase(files):
    csv = files.write("bad.csv", "t,v\n0,1\n1,2\n1,3\n")
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: tab, type: table, params: "
                                "{file: bad.csv, column: v}}\n")
    with raises_at(DiagramError, f"{csv.path}:{csv.line_of('1,3')}:", "increase"):
        rastflow.load(doc.path)


def test_table_missing_file(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: tab, type: table, params: "
                                "{file: nope.csv}}\n")
    with raises_at(CompileError, doc.at("nope.csv"), "`tab`", "`nope.csv`", "not found"):
        rastflow.load(doc.path)


def test_table_file_is_relative_to_the_subsystem_that_names_it(files):
    files.write("sub/profile.csv", _CSV)
    files.write("sub/s.yaml", """
        version: 1
        blocks:
          - {id: tab, type: table, params: {file: profile.csv, column: w}}
        ports:
          outputs: {y: tab.y}
    """)
    doc = files.write("d.yaml", "version: 1\nsubsystems:\n  - {id: s, file: sub/s.yaml}\n"
                                "simulation: {t_end: 1 s, dt: 10 ms, log: {rate: 4 Hz}}\n")
    model = rastflow.load(doc.path)
    assert any(name.endswith("profile.csv") for name in model.input_files)
    result = rastflow.simulate(model)
    np.testing.assert_allclose(result["s/tab.y"], [1, 1.25, 1.5, 1.75, 2], rtol=0,
                               atol=ROUNDOFF)


# -- white noise ------------------------------------------------------------------------

_NOISE = ("  - {id: n1, type: white_noise, params: {mean: 1, std: 2, period: 1 ms}}\n"
          "  - {id: n2, type: white_noise, params: {mean: 1, std: 2, period: 1 ms}}\n")
_NOISE_SIM = "{t_end: 2 s, dt: 1 ms, seed: 3}"


def test_white_noise_same_seed_same_samples(files):
    first = _run(files, _NOISE, sim=_NOISE_SIM)
    second = _run(files, _NOISE, sim=_NOISE_SIM)
    assert np.array_equal(first["n1.y"], second["n1.y"])
    assert np.array_equal(first["n2.y"], second["n2.y"])


def test_white_noise_different_seed_different_samples(files):
    first = _run(files, _NOISE, sim=_NOISE_SIM)
    other = _run(files, _NOISE, sim=_NOISE_SIM, seed=4)
    assert not np.any(first["n1.y"][1:] == other["n1.y"][1:])


def test_two_white_noise_blocks_are_independent(files):
    result = _run(files, _NOISE, sim=_NOISE_SIM)
    a, b = result["n1.y"][1:], result["n2.y"][1:]
    assert not np.any(a == b)
    # for independent samples the correlation coefficient has std 1/sqrt(N) = 0.022 at
    # N = 2000; 0.15 is a 6.7-sigma bound
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.15


def test_white_noise_statistics(files):
    samples = _run(files, _NOISE, sim=_NOISE_SIM)["n1.y"][1:]
    # N = 2000 draws: the sample mean has std 2/sqrt(N) = 0.045 (bound 0.25 is 5.6 sigma);
    # the sample std has std about 2/sqrt(2N) = 0.032 (bound 0.2 is 6.3 sigma)
    assert abs(np.mean(samples) - 1.0) < 0.25
    assert abs(np.std(samples) - 2.0) < 0.2


def test_adding_a_noise_block_does_not_change_another(files):
    alone = _run(files, _NOISE.splitlines()[0] + "\n", sim=_NOISE_SIM)
    together = _run(files, _NOISE, sim=_NOISE_SIM)
    assert np.array_equal(alone["n1.y"], together["n1.y"])


def test_white_noise_holds_between_samples(files):
    result = _run(files, "  - {id: n, type: white_noise, params: {period: 4 ms}}\n",
                  sim="{t_end: 20 ms, dt: 1 ms, seed: 1}")
    y = result["n.y"]
    for k in range(0, 20, 4):
        assert np.all(y[k:k + 4] == y[k])
    assert len(set(y[4::4].tolist())) == len(y[4::4])


def test_white_noise_first_sample_is_a_draw(files):
    result = _run(files, "  - {id: n, type: white_noise, params: {mean: 5, std: 0}}\n",
                  sim="{t_end: 3 ms, dt: 1 ms}")
    assert result["n.y"].tolist() == [5.0, 5.0, 5.0, 5.0]


# -- linear blocks ----------------------------------------------------------------------


def test_gain(files):
    result = _run(files, "  - {id: r, type: ramp, params: {slope: 1}}\n"
                         "  - {id: g, type: gain, params: {k: 2.5}}\n",
                  "  - {from: r.y, to: g.u}\n")
    np.testing.assert_allclose(result["g.y"], 2.5 * result.t, rtol=0, atol=ROUNDOFF)


def test_sum_with_signs(files):
    result = _run(files, "  - {id: a, type: constant, params: {value: 1}}\n"
                         "  - {id: b, type: constant, params: {value: 2}}\n"
                         "  - {id: c, type: constant, params: {value: 4}}\n"
                         "  - {id: s, type: sum, params: {signs: '+-+'}}\n",
                  "  - {from: a.y, to: s.in1}\n  - {from: b.y, to: s.in2}\n"
                  "  - {from: c.y, to: s.in3}\n")
    assert result["s.y"].tolist() == [3.0] * 11   # 1 - 2 + 4, exact


def test_integrator_of_a_constant(files):
    result = _run(files, "  - {id: c, type: constant, params: {value: 2 m/s, unit: m/s}}\n"
                         "  - {id: i, type: integrator, params: {unit: m}, initial: {x: 1 m}}\n",
                  "  - {from: c.y, to: i.u}\n", sim="{t_end: 1 s, dt: 1 ms}")
    # RK4 is exact for a linear x(t); only round-off of 1000 additions remains
    np.testing.assert_allclose(result["i.y"], 1.0 + 2.0 * result.t, rtol=0, atol=1e-12)


def test_integrator_of_a_sine(files):
    result = _run(files, "  - {id: s, type: sine, params: {frequency: 1 Hz}}\n"
                         "  - {id: i, type: integrator}\n",
                  "  - {from: s.y, to: i.u}\n", sim="{t_end: 1 s, dt: 1 ms}")
    w = 2 * math.pi
    # RK4 on dx/dt = f(t) is Simpson's rule: global error h^4 / 2880 * max|f''''| * T
    # = 1e-12 / 2880 * 1559 * 1 = 5e-13
    np.testing.assert_allclose(result["i.y"], (1 - np.cos(w * result.t)) / w, rtol=0,
                               atol=1e-11)


def test_first_order_lag_step_response(files):
    result = _run(files, "  - {id: u, type: constant, params: {value: 1}}\n"
                         "  - {id: lag, type: first_order_lag, params: {tau: 20 ms}}\n",
                  "  - {from: u.y, to: lag.u}\n", sim="{t_end: 0.2 s, dt: 1 ms}")
    # RK4's per-step error on y' = (1 - y)/tau is |z|^5/120 = 2.6e-9 with z = h/tau = 0.05;
    # summed over the decaying response it stays below tau/h * 2.6e-9 = 5e-8
    np.testing.assert_allclose(result["lag.y"], 1.0 - np.exp(-result.t / 0.02), rtol=0,
                               atol=1e-7)


def test_first_order_lag_starts_from_its_initial_value(files):
    result = _run(files, "  - {id: u, type: constant}\n"
                         "  - {id: lag, type: first_order_lag, params: {tau: 0.1 s}, "
                         "initial: {y: 2}}\n",
                  "  - {from: u.y, to: lag.u}\n", sim="{t_end: 0.1 s, dt: 1 ms}")
    # same RK4 bound as above with z = 0.01: far below 1e-9
    np.testing.assert_allclose(result["lag.y"], 2.0 * np.exp(-result.t / 0.1), rtol=0,
                               atol=1e-9)


# -- discrete blocks --------------------------------------------------------------------


def test_unit_delay_and_zero_order_hold_timing(files):
    result = _run(files,
                  "  - {id: d, type: unit_delay, params: {period: 10 ms}, initial: {x: 5}}\n"
                  "  - {id: z, type: zero_order_hold, params: {period: 10 ms, offset: 5 ms}}\n"
                  "  - {id: r, type: ramp, params: {slope: 1}}\n",
                  "  - {from: r.y, to: [d.u, z.u]}\n", sim="{t_end: 50 ms, dt: 1 ms}")
    delay, hold = [], []
    for ms in range(51):
        k = ms // 10
        delay.append(5.0 if k == 0 else (k - 1) * 0.01)        # y[k] = u[k-1], y[0] = x0
        hold.append(0.0 if ms < 5 else (5 + 10 * ((ms - 5) // 10)) / 1000)  # u at last hit
    np.testing.assert_allclose(result["d.y"], delay, rtol=0, atol=ROUNDOFF)
    np.testing.assert_allclose(result["z.y"], hold, rtol=0, atol=ROUNDOFF)


def test_fast_block_sees_the_slow_block_of_the_same_hit(files):
    # listed fast-first on purpose: execution follows the data flow, not the file order
    result = _run(files,
                  "  - {id: fast, type: zero_order_hold, params: {period: 2 ms}}\n"
                  "  - {id: slow, type: zero_order_hold, params: {period: 10 ms}}\n"
                  "  - {id: r, type: ramp, params: {slope: 1}}\n",
                  "  - {from: slow.y, to: fast.u}\n  - {from: r.y, to: slow.u}\n",
                  sim="{t_end: 30 ms, dt: 1 ms}")
    expected = [(ms // 10) * 0.01 for ms in range(31)]
    np.testing.assert_allclose(result["fast.y"], expected, rtol=0, atol=ROUNDOFF)


def test_unit_delay_after_a_hold_of_the_same_rate(files):
    result = _run(files,
                  "  - {id: d, type: unit_delay, params: {period: 10 ms}}\n"
                  "  - {id: z, type: zero_order_hold, params: {period: 10 ms}}\n"
                  "  - {id: r, type: ramp, params: {slope: 1}}\n",
                  "  - {from: r.y, to: z.u}\n  - {from: z.y, to: d.u}\n",
                  sim="{t_end: 40 ms, dt: 1 ms}")
    expected = [max(0, ms // 10 - 1) * 0.01 for ms in range(41)]
    np.testing.assert_allclose(result["d.y"], expected, rtol=0, atol=ROUNDOFF)


# -- bad parameters ---------------------------------------------------------------------


@pytest.mark.parametrize(("block", "param", "value", "word"), [
    ("mass", "m", "-1 kg", "positive"),
    ("mass", "m", "0 kg", "positive"),
    ("spring", "k", "-5 N/m", "negative"),
    ("damper", "c", "-1 N*s/m", "negative"),
    ("first_order_lag", "tau", "0 s", "positive"),
    ("unit_delay", "period", "-1 ms", "positive"),
    ("white_noise", "std", "-1", "negative"),
    ("sine", "frequency", "-1 Hz", "negative"),
    ("step", "time", "-1 s", "negative"),
    ("ramp", "start", "-1 s", "negative"),
    ("integrator", "atol", "-1e-9", "negative"),
    ("gain", "k", ".nan", "finite"),
])
def test_bad_parameter_is_one_located_line(files, block, param, value, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: {block}, params: {{{param}: {value}}}}}\n")
    with raises_at(CompileError, doc.at(value), "`b`", f"({block})", f"`{param}`", word):
        rastflow.load(doc.path)


def test_block_missing_a_required_parameter(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: tab, type: table}\n")
    with raises_at(CompileError, doc.at("{id: tab"), "`tab`", "`file`"):
        rastflow.load(doc.path)
