"""The Kalman tension estimator: accuracy against the raw load cell, an honest covariance,
the optional cable-end velocity, and the engine contract (errors, pickling, execution)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import scipy.linalg
from click.testing import CliRunner
from rftest_kit import Files, raises_at

import rastflow
import rastflow.blocks.load_cell  # noqa: F401 - registers the block
import rastflow.controllers.kalman  # noqa: F401 - registers the block
from rastflow.cli import main
from rastflow.controllers.kalman import KalmanTensionEstimator
from rastflow.errors import CompileError

LBF = 4.4482216152605
F0 = 850 * LBF
HEAVE_HZ = 9.5 / 60


def _rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


# -- accuracy on the synthetic tension ------------------------------------------

SYNTHETIC = """
    version: 1
    blocks:
      - {id: mean, type: constant, params: {value: 850 lbf, unit: N}}
      - {id: heave, type: sine, params: {amplitude: 100 lbf, frequency: 9.5 1/min, unit: N}}
      - {id: mode, type: sine, params: {amplitude: 30 lbf, frequency: 6 Hz, unit: N}}
      - {id: tension, type: sum, params: {signs: "+++", unit: N}}
      - {id: load_cell, type: load_cell, params: {bandwidth: 200 Hz, noise_std: 20 N,
                                                  period: 1 ms},
         initial: {F_lag: 850 lbf}}
      - {id: estimator, type: kalman_tension_estimator, params: {noise_std: 20 N,
                                                                 period: 1 ms},
         initial: {F: 850 lbf}}
      - {id: filter, type: measurement_filter, params: {tau: 2 ms, unit: N, period: 1 ms},
         initial: {y: 850 lbf}}
    connections:
      - {from: mean.y, to: tension.in1}
      - {from: heave.y, to: tension.in2}
      - {from: mode.y, to: tension.in3}
      - {from: tension.y, to: load_cell.tension}
      - {from: load_cell.F_meas, to: [estimator.F_meas, filter.u]}
    simulation: {t_end: 10 s, solver: rk4, dt: 1 ms, log: {rate: 1 kHz}}
"""


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    doc = Files(tmp_path_factory.mktemp("kalman")).write("d.yaml", SYNTHETIC)
    return rastflow.simulate(rastflow.load(doc.path), seed=1)


def test_estimate_beats_the_raw_load_cell(synthetic):
    # 850 lbf + 100 lbf at 9.5/min + 30 lbf at 6 Hz (the cable-drum mode) through a 200 Hz,
    # 20 N load cell at 1 kHz. Measured (seed 1): raw 20.85 N, estimate 11.24 N, the 2 ms
    # filter 17.49 N; seeds 2 and 3 give estimate / raw 0.53-0.54 and estimate / filter
    # 0.64-0.65. The bounds leave ~15 %: over 9500 samples the RMSE scatters by about 1 %.
    r = synthetic
    keep = r.t > 0.5                       # after the start-up from F_rate = 0
    true = r["tension.y"][keep]
    raw = _rms(r["load_cell.F_meas"][keep] - true)
    est = _rms(r["estimator.F_est"][keep] - true)
    lag = _rms(r["filter.y"][keep] - true)
    assert raw == pytest.approx(20.8, rel=0.05)   # noise 20 N and the load cell's lag
    assert est < 0.62 * raw
    assert est < 0.72 * lag
    assert r.unit("estimator.F_est") == "N" and r.unit("estimator.F_rate_est") == "N/s"


def test_rate_estimate_beats_differencing_the_load_cell(synthetic):
    # against the exact rate of the two sines; differencing the reading amplifies its
    # noise to 20 N * sqrt(2) / 1 ms = 28 kN/s RMS. Measured: estimate 1.6 kN/s RMS (the
    # rate swings by 5 kN/s at the cable mode); bounds leave a factor 1.5 and more
    r = synthetic
    keep = r.t > 0.5

    def rate(t):
        return (100 * LBF * 2 * math.pi * HEAVE_HZ * np.cos(2 * math.pi * HEAVE_HZ * t)
                + 30 * LBF * 2 * math.pi * 6 * np.cos(2 * math.pi * 6 * t))

    est = _rms(r["estimator.F_rate_est"][keep] - rate(r.t[keep]))
    differenced = np.diff(r["load_cell.F_meas"]) / 1e-3 - rate(r.t[1:])
    assert est < 0.1 * _rms(differenced[keep[1:]])
    assert est < 2500.0


def test_reported_std_settles_below_the_raw_noise(synthetic):
    # from F_std0 = 5 kN the first reading pulls sqrt(P_FF) just under the load cell's
    # 20 N; it settles (constant to 1e-6 after 0.2 s, 45 time constants 1 / w_n = 4.5 ms) at the
    # steady-state 10.41 N, half the raw noise
    r = synthetic
    std = r["estimator.F_std"]
    assert std[0] < 20.0
    assert np.ptp(std[r.t > 0.2]) < 1e-6 * std[-1]
    assert std[-1] == pytest.approx(10.41, abs=0.01)


# -- the covariance: consistent, steady state, positive definite ------------------------

def _model_truth(q_jerk, period, n, seed):
    """A tension drawn from the estimator's own model (white jerk, exact discretization)."""
    rng = np.random.default_rng(seed)
    T = period
    Q = q_jerk * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    steps = rng.multivariate_normal(np.zeros(2), Q, size=n - 1)
    x = np.empty((n, 2))
    x[0] = (F0, 0.0)
    for k in range(n - 1):
        x[k + 1] = (x[k, 0] + T * x[k, 1] + steps[k, 0], x[k, 1] + steps[k, 1])
    return x


def test_covariance_is_consistent_and_reaches_the_riccati_solution(files):
    # Truth drawn from the filter's model (q_jerk = 1e7, T = 1 ms) plus 20 N white noise:
    # the normalized error e^2 / P_FF averages 1 if P is honest. Over these 4800 samples
    # (correlated over ~20 ms) it scatters by about 0.08 (1 sigma, measured over 10 seed
    # pairs: 0.86 to 1.05; this pair 0.94), so the bound 0.7..1.3 is ~3.5 sigma; a P off
    # by a factor 1.5 fails it. P settles on the discrete algebraic Riccati solution
    # (scipy) to rounding.
    q_jerk, T, n = 1e7, 1e-3, 5001
    truth = _model_truth(q_jerk, T, n, seed=3)
    rows = "\n".join(f"{k * T!r},{float(truth[k, 0])!r}" for k in range(n))
    files.write("truth.csv", "t [s],F [N]\n" + rows + "\n")
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: truth, type: table, params: {file: truth.csv, column: F, unit: N}}
          - {id: noise, type: white_noise, params: {std: 20 N, unit: N, period: 1 ms}}
          - {id: reading, type: sum, params: {signs: "++", unit: N}}
          - {id: est, type: kalman_tension_estimator,
             params: {noise_std: 20 N, q_jerk: 1e7, period: 1 ms}, initial: {F: 850 lbf}}
        connections:
          - {from: truth.y, to: reading.in1}
          - {from: noise.y, to: reading.in2}
          - {from: reading.y, to: est.F_meas}
        simulation: {t_end: 5 s, solver: rk4, dt: 1 ms, log: {rate: 1 kHz}}
    """)
    r = rastflow.simulate(rastflow.load(doc.path), seed=3)
    keep = r.t > 0.2
    error = r["est.F_est"] - truth[:, 0]
    nees = np.mean(error[keep] ** 2 / r["est.F_std"][keep] ** 2)
    assert 0.7 < nees < 1.3, nees

    A = np.array([[1.0, T], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = q_jerk * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    prior = scipy.linalg.solve_discrete_are(A.T, H.T, Q, np.array([[400.0]]))
    posterior = prior - prior @ H.T @ H @ prior / (H @ prior @ H.T + 400.0)
    assert r["est.F_std"][-1] == pytest.approx(math.sqrt(posterior[0, 0]), rel=1e-9)


@pytest.mark.parametrize("estimate_v_e", [False, True])
@pytest.mark.parametrize(("q_jerk", "noise_std"), [(1e-6, 20.0), (1e9, 20.0), (1e16, 0.01),
                                                   (1e3, 1e4)])
def test_covariance_stays_symmetric_positive_definite(estimate_v_e, q_jerk, noise_std):
    # the update kernel iterated 1500 times on random readings, at extreme ratios of
    # process to measurement noise (a filter that nearly ignores its readings, one that
    # nearly copies them): P, rebuilt from the stored triangle, stays symmetric with a
    # Cholesky factor at every step, and the reported std is its sqrt(P_FF)
    block = KalmanTensionEstimator(KalmanTensionEstimator.Params(
        q_jerk=q_jerk, noise_std=noise_std, estimate_v_e=estimate_v_e))
    update, output = block.kernel("update"), block.kernel("output")
    values = {**{s.name: 0.0 for s in block.discrete_states}, **block.initial()}
    params = block.numeric_params()
    rng = np.random.default_rng(0)
    names = [s.name for s in block.discrete_states]
    for k in range(1500):
        inputs = {"F_meas": F0 + 100 * math.sin(k / 50) + noise_std * rng.standard_normal(),
                  "v_reel": 0.5 * math.cos(k / 50)}
        args = {**values, **inputs, **params}
        bound = [args[a] for a in _arg_names(output)]
        F_est, _rate, F_std, *_ = output(*bound)
        new = update(*[args[a] for a in _arg_names(update)])
        values = dict(zip(names, new, strict=True))
        P = _covariance(values, estimate_v_e)
        assert np.array_equal(P, P.T)
        np.linalg.cholesky(P)                     # raises unless positive definite
        assert F_std == math.sqrt(values["P_FF"]) and F_est == values["F"]


def _arg_names(fn):
    import inspect

    return list(inspect.signature(fn).parameters)


def _covariance(v, estimate_v_e):
    if not estimate_v_e:
        return np.array([[v["P_FF"], v["P_FR"]], [v["P_FR"], v["P_RR"]]])
    return np.array([[v["P_FF"], v["P_FR"], v["P_Fv"]], [v["P_FR"], v["P_RR"], v["P_Rv"]],
                     [v["P_Fv"], v["P_Rv"], v["P_vv"]]])


# -- the cable-end velocity (estimate_v_e) ----------------------------------------------

CABLE = """
    version: 1
    blocks:
      - {id: heave, type: sine, params: {amplitude: 2 m/s, frequency: 9.5 1/min, unit: m/s}}
      - {id: slip, type: sine, params: {amplitude: 1 cm/s, frequency: 9.5 1/min, phase: 1,
                                        unit: m/s}}
      - {id: mode, type: sine, params: {amplitude: 4 mm/s, frequency: 6 Hz, unit: m/s}}
      - {id: reel, type: sum, params: {signs: "-++", unit: m/s}}
      - {id: cable, type: cable, initial: {stretch: 0.0204 m}}
      - {id: load_cell, type: load_cell, initial: {F_lag: 850 lbf}}
      - {id: est, type: kalman_tension_estimator, params: {estimate_v_e: true},
         initial: {F: 850 lbf}}
    connections:
      - {from: heave.y, to: [reel.in1, cable.v_e]}
      - {from: slip.y, to: reel.in2}
      - {from: mode.y, to: reel.in3}
      - {from: reel.y, to: [cable.v_reel, est.v_reel]}
      - {from: cable.tension, to: load_cell.tension}
      - {from: load_cell.F_meas, to: est.F_meas}
    simulation: {t_end: 3 s, solver: rk4, dt: 1 ms, log: {rate: 1 kHz}}
"""


def test_cable_end_velocity_is_estimated_from_the_cable_law(files):
    # the winch follows a 2 m/s heave but for a 1 cm/s slip and a 6 Hz ripple, so the
    # (taut) tension swings between 3.8 and 6.7 kN; from it and v_reel the filter recovers
    # v_e: measured 7 mm/s RMS (0.3 % of the heave); bound 2 cm/s
    doc = files.write("d.yaml", CABLE)
    r = rastflow.simulate(rastflow.load(doc.path))
    keep = r.t > 0.5
    assert r["cable.tension"].min() > 0.0                     # the cable law holds
    assert _rms(r["est.v_e_est"][keep] - r["heave.y"][keep]) < 0.02
    assert r.unit("est.v_e_est") == "m/s"
    raw = _rms(r["load_cell.F_meas"][keep] - r["cable.tension"][keep])
    assert _rms(r["est.F_est"][keep] - r["cable.tension"][keep]) < 0.62 * raw


def test_model_pickles_with_the_estimator_and_runs_identically(files):
    doc = files.write("d.yaml", CABLE)
    model = rastflow.load(doc.path, overrides=["simulation.t_end=0.3 s"])
    copy = pickle.loads(pickle.dumps(model))
    first, second = rastflow.simulate(model, seed=4), rastflow.simulate(copy, seed=4)
    assert first.names == second.names
    assert first.values.tobytes() == second.values.tobytes()


# -- the engine contract ----------------------------------------------------------------

def test_bad_parameter_is_one_located_line(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                "  - {id: est, type: kalman_tension_estimator, "
                                "params: {noise_std: -20 N}}\n")
    with raises_at(CompileError, doc.at("-20 N"), "`est`", "`noise_std`", "positive"):
        rastflow.load(doc.path)


def test_v_reel_is_an_input_only_when_estimating_v_e(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: speed, type: constant, params: {value: 1 m/s, unit: m/s}}
          - {id: est, type: kalman_tension_estimator}
        connections:
          - {from: speed.y, to: est.v_reel}
    """)
    with raises_at(CompileError, doc.at("est.v_reel"), "`est`", "`v_reel`"):
        rastflow.load(doc.path)


def test_estimate_feeds_the_tension_pi(files):
    # the one-wire switch of the secondary unit: F_est (N) into tension_pi.F_m (N)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: tension, type: constant, params: {value: 850 lbf, unit: N}}
          - {id: load_cell, type: load_cell, initial: {F_lag: 850 lbf}}
          - {id: est, type: kalman_tension_estimator, initial: {F: 850 lbf}}
          - {id: tension_pi, type: tension_pi}
        connections:
          - {from: tension.y, to: [load_cell.tension, tension_pi.F_set]}
          - {from: load_cell.F_meas, to: est.F_meas}
          - {from: est.F_est, to: tension_pi.F_m}
        simulation: {t_end: 50 ms, solver: rk4, dt: 1 ms}
    """)
    r = rastflow.simulate(rastflow.load(doc.path))
    # e = F_set - F_m, only the estimate's noise: a few newtons
    assert np.all(np.abs(r["tension_pi.e"]) < 5 * 20.0)


def test_check_runs_the_estimator_in_python_and_the_plant_compiled(files):
    pytest.importorskip("numba")
    doc = files.write("d.yaml", CABLE)
    res = CliRunner().invoke(main, ["check", doc.path], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    line = next(t for t in res.output.splitlines() if t.startswith("execution:"))
    # rk4 runs its sample hits from Python (filterpy is not numba code anyway); the
    # continuous cable's right-hand side stays compiled
    # (what a run picks first: the suite pins auto to python; then what numba compiles)
    assert "with --backend numba: " in line, line
    assert "2 discrete blocks run in Python at their sample hits: load_cell, est" in line, line
    assert "right-hand side compiled" in line, line


# -- the compiled backend's filter cycle ----------------------------------------------------

def _random_cycles(rng, estimate_v_e: bool, n: int = 50):
    """Argument tuples of the block's filter cycle: states, a positive-definite covariance,
    a measurement and the parameters, over the ranges the RA diagrams meet."""
    from rastflow.controllers import kalman

    for _ in range(n):
        dim = 3 if estimate_v_e else 2
        scale = np.array([100.0, 1e4, 1.0][:dim])
        A = rng.normal(size=(dim, dim))
        P = (A @ A.T + 0.1 * np.eye(dim)) * np.outer(scale, scale)
        x = rng.normal(size=dim) * scale + np.array([F0, 0.0, 0.0][:dim])
        F_meas = x[0] + rng.normal() * 20.0
        period = float(rng.choice([2e-4, 1e-3, 5e-3]))
        q_jerk, noise_std = 10 ** rng.uniform(6, 11), rng.uniform(1.0, 100.0)
        if not estimate_v_e:
            yield kalman._cycle_rate, kalman._cycle_rate_compiled, (
                *x, P[0, 0], P[0, 1], P[1, 1], F_meas, period, q_jerk, noise_std)
        else:
            v_reel, q_v, k_f = rng.normal(), rng.uniform(1.0, 100.0), rng.uniform(1e5, 3e5)
            yield kalman._cycle_rate_v_e, kalman._cycle_rate_v_e_compiled, (
                *x, P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2], F_meas, v_reel,
                period, q_jerk, q_v, k_f, noise_std, rng.uniform(100.0, 1e4))


@pytest.mark.parametrize("estimate_v_e", [False, True])
def test_the_compiled_backends_filter_cycle_is_filterpys(estimate_v_e):
    """The stand-in numba compiles (rastflow.block.compiled_as) computes filterpy's cycle:
    in Python and compiled, to rounding."""
    rng = np.random.default_rng(7)
    for with_filterpy, stand_in, args in _random_cycles(rng, estimate_v_e):
        want = np.array(with_filterpy(*args))
        np.testing.assert_allclose(stand_in(*args), want, rtol=1e-12, atol=1e-9)
    pytest.importorskip("numba")
    import numba

    from rastflow.codegen.inner import python_callable
    from rastflow.codegen.jit import _jitify

    compiled = {}
    for with_filterpy, stand_in, args in _random_cycles(rng, estimate_v_e, n=20):
        # the compiled copy a kernel calls (no Python entry point), through a twin
        fn = compiled.setdefault(stand_in, python_callable(_jitify(stand_in, {}, numba)))
        np.testing.assert_allclose(fn(*args), np.array(with_filterpy(*args)), rtol=1e-12,
                                   atol=1e-9)


def test_the_kalman_diagram_runs_its_filter_inside_the_compiled_loop(monkeypatch):
    """With the stand-in the estimator's hits compile: secondary_kalman.yaml runs them in
    the compiled rosenbrock loop, and gives what its hits run from Python (filterpy) give."""
    pytest.importorskip("numba")
    import os

    from rastflow.engine import compiled_variable

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    model = rastflow.load(os.path.join(root, "diagrams", "secondary_kalman.yaml"),
                          ["simulation.t_end=0.3"])
    seen = []
    hits_ok = compiled_variable._compiled_hits_ok
    monkeypatch.setattr(compiled_variable, "_compiled_hits_ok",
                        lambda ev, x: seen.append(hits_ok(ev, x)) or seen[-1])
    signals = ("tension", "sensing/estimator.F_est")
    inside = rastflow.simulate(model, backend="numba", log_signals=signals, seed=3)
    assert seen == [True]
    monkeypatch.setattr(compiled_variable, "_compiled_hits_ok", lambda ev, x: False)
    outside = rastflow.simulate(model, backend="numba", log_signals=signals, seed=3)
    assert inside.stats["steps"] == outside.stats["steps"]
    for name in signals:
        np.testing.assert_allclose(inside[name], outside[name], rtol=1e-9)
