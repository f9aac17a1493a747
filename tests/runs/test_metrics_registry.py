"""rastflow.runs.metrics: the generic metrics on signals whose answers are known, windows and
errors; the metric registry and its entry points; the RA metrics of rastflow.ra.sweep_metrics
against what `rastflow report` (rastflow.ra.cases) measures on the same run.

The RA runs use a synthetic stand-in of the RA diagram, as tests/test_report.py does (generic
blocks only, a 4 Hz heave, 1.5 s): its tension is F_set + A sin(2 pi f t) (+ a step of
`bump` at `stop_time`), its supply pressure p_set + dp sin(2 pi f t), so the answers are
known as well as equal to the report's.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

import rastflow
from rastflow.errors import Location, RastflowError
from rastflow.recording.base import ChannelSpec
from rastflow.recording.result import Result
from rastflow.runs import metrics as rm

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
LBF = 4.4482216152605      # N, as rastflow.ra.metrics.LBF (the test checks they agree)
BAR = 1e5                  # Pa
KJ = 1e3                   # J


@dataclass(frozen=True)
class Spec:
    """What evaluate/metric_signals read of a sweep file's MetricSpec (duck typing)."""

    name: str
    kind: str
    signal: str | None = None
    metric: str | None = None
    t_from: float | None = None
    t_to: float | None = None
    options: tuple[tuple[str, Any], ...] = ()
    loc: Location | None = None


# -- generic metrics on a hand-made Result ---------------------------------------------------

F_WAVE = 2.0      # Hz: whole periods of 500 samples at 1 kHz
AMP = 3.0
OFFSET = 0.5


def sine_result(t_end: float = 2.0, rate: float = 1000.0, nan_at: float | None = None
                ) -> Result:
    """``src.y = OFFSET + AMP sin(2 pi F_WAVE t)`` [N] and ``src.ramp = t`` [s], alias
    ``wave`` -> ``src.y``, logged at ``rate`` from 0 to ``t_end``."""
    step = round(1e9 / rate)
    t_ns = np.arange(round(t_end * 1e9) // step + 1, dtype=np.int64) * step
    t = t_ns / 1e9
    y = OFFSET + AMP * np.sin(2 * np.pi * F_WAVE * t)
    if nan_at is not None:
        y[np.argmin(np.abs(t - nan_at))] = np.nan
    return Result(t_ns=t_ns, values=np.column_stack([y, t]),
                  channels=(ChannelSpec("/src", ("y", "ramp"), ("N", "s")),),
                  metadata={"aliases": json.dumps({"wave": "src.y"})})


def value(kind, signal="wave", result=None, model=None, **window) -> float:
    return rm.evaluate(Spec(f"{kind}_{signal}", kind, signal=signal, **window),
                       result if result is not None else sine_result(), model)


def test_generic_metrics_of_a_sine_over_whole_periods():
    window = {"t_from": 0.25, "t_to": 1.25}          # two whole periods of the 2 Hz sine
    # the 1 kHz grid holds the crests (t = 0.625, 1.125) and troughs (0.875): max and min are
    # exact to float rounding; the trapezoidal rule over whole periods of a sampled sine is
    # exact too (the sum of sin and sin^2 over 500 equally spaced phases is 0 and 250)
    assert value("max", **window) == pytest.approx(OFFSET + AMP, abs=1e-12)
    assert value("min", **window) == pytest.approx(OFFSET - AMP, abs=1e-12)
    assert value("peak_to_peak", **window) == pytest.approx(2 * AMP, abs=1e-12)
    assert value("mean", **window) == pytest.approx(OFFSET, abs=1e-12)
    assert value("rms", **window) == pytest.approx(math.sqrt(OFFSET ** 2 + AMP ** 2 / 2),
                                                   abs=1e-12)
    # sin(2 pi 2 Hz 1.25 s) = sin(5 pi) = 0
    assert value("final", **window) == pytest.approx(OFFSET, abs=1e-12)


def test_names_as_result_takes_them_alias_block_port_and_slash_forms():
    window = {"t_from": 0.25, "t_to": 1.25}
    expected = value("max", "wave", **window)
    for name in ("src.y", "/src.y", "src.y"):
        assert value("max", name, **window) == expected


def test_the_window_includes_both_ends_and_final_takes_the_last_sample_at_or_before_to():
    assert value("min", "src.ramp", t_from=0.25, t_to=1.25) == 0.25
    assert value("max", "src.ramp", t_from=0.25, t_to=1.25) == 1.25
    # a bound between log ticks: the first sample after `from`, the last before `to`
    assert value("min", "src.ramp", t_from=0.2505) == 0.251
    assert value("final", "src.ramp", t_to=1.2504) == 1.25
    # no window: the whole run
    assert value("final", "src.ramp") == 2.0
    assert value("min", "src.ramp") == 0.0
    # one sample: from == to; its mean and rms are that sample
    assert value("mean", "src.ramp", t_from=0.5, t_to=0.5) == 0.5
    assert value("rms", "src.ramp", t_from=0.5, t_to=0.5) == 0.5


def test_mean_and_rms_weigh_samples_by_time_on_an_uneven_log():
    # ramp y = t sampled at 0, 0.1, 1: its time mean over [0, 1] is 1/2 (trapezoids are
    # exact on a line), whatever the sample count says (the sample mean would be 0.367)
    t_ns = np.array([0, 100_000_000, 1_000_000_000], dtype=np.int64)
    res = Result(t_ns=t_ns, values=(t_ns / 1e9)[:, None],
                 channels=(ChannelSpec("/src", ("ramp",), ("s",)),))
    assert value("mean", "src.ramp", result=res) == pytest.approx(0.5, abs=1e-15)
    # rms: the trapezoid of t^2 over [0, .1] and [.1, 1]: (.01 * .1 + 1.01 * .9) / 2
    assert value("rms", "src.ramp", result=res) == pytest.approx(
        math.sqrt((0.01 * 0.1 + 1.01 * 0.9) / 2), rel=1e-15)


@pytest.fixture(scope="module")
def msd():
    """The undamped mass-spring of diagrams/examples: x = 0.1 cos(2 pi t) [m], period 1 s
    (k = 4 pi^2 N/m on 1 kg), RK4 at 1 ms for 2.5 s."""
    model = rastflow.load(MSD, [f"k={4 * math.pi ** 2!r} N/m", "c=0 N*s/m",
                                "simulation.t_end=2.5 s"])
    return model, rastflow.simulate(model)


def test_generic_metrics_of_the_mass_spring_run_match_its_solution(msd):
    model, res = msd
    window = {"t_from": 0.25, "t_to": 2.25}                # two whole periods
    # RK4's global error at omega dt = 2 pi 1e-3 is ~ (omega dt)^4 omega t / 120 ~ 1e-12
    # relative; 1e-9 m leaves room and still catches any off-by-one sample (~2e-6 m)
    tol = 1e-9
    assert value("max", "mass.x", res, model, **window) == pytest.approx(0.1, abs=tol)
    assert value("min", "mass.x", res, model, **window) == pytest.approx(-0.1, abs=tol)
    assert value("peak_to_peak", "mass.x", res, model, **window) == pytest.approx(0.2, abs=tol)
    assert value("mean", "mass.x", res, model, **window) == pytest.approx(0.0, abs=tol)
    assert value("rms", "mass.x", res, model, **window) == pytest.approx(0.1 / math.sqrt(2),
                                                                         abs=tol)
    assert value("final", "mass.x", res, model, t_to=2.0) == pytest.approx(0.1, abs=tol)
    # v = -0.2 pi sin(2 pi t): its extremes at t = 1.75 and 1.25
    assert value("max", "mass.v", res, model, **window) == pytest.approx(0.2 * math.pi,
                                                                         abs=1e-8)
    spec = Spec("x_max", "max", signal="mass.x")
    assert rm.metric_signals(spec, model) == ("mass.x",)
    assert rm.metric_unit(spec, model) == "m"


def test_an_element_of_a_shaped_port_is_logged_as_the_port(files):
    doc = files.write("vec.yaml", """
        version: 1
        blocks:
          - {id: vec, type: "rftest_kit:VectorSource"}
        simulation: {t_end: 10 ms, dt: 1 ms}
    """)
    model = rastflow.load(doc.path)
    spec = Spec("y1_max", "max", signal="vec.y[1]", t_to=0.005)
    assert rm.metric_signals(spec, model) == ("vec.y",)
    res = rastflow.simulate(model, log_signals=rm.metric_signals(spec, model))
    assert rm.evaluate(spec, res, model) == pytest.approx(0.010, abs=1e-15)   # y[1] = 2 t
    with pytest.raises(rm.MetricError, match=r"has shape \(2,\); name one element, e\.g\. "
                                             r"`vec\.y\[0\]`"):
        rm.metric_signals(Spec("y", "max", signal="vec.y"), model)
    with pytest.raises(rm.MetricError, match=r"`vec\.y\[2\]` names no element"):
        rm.metric_signals(Spec("y2", "max", signal="vec.y[2]"), model)


# -- errors ----------------------------------------------------------------------------------

def test_an_unknown_signal_names_the_metric_and_suggests_one(msd):
    model, res = msd
    with pytest.raises(rm.MetricError, match=r"metric `top`: no logged signal `src\.yy`; did "
                                             r"you mean `src\.y`\?"):
        rm.evaluate(Spec("top", "max", signal="src.yy"), sine_result())
    # against the model, before any run, at the sweep file's line
    where = Location("sweep.yaml", 7, 3)
    with pytest.raises(rm.MetricError) as info:
        rm.metric_signals(Spec("x_max", "max", signal="mass.xx", loc=where), model)
    assert str(info.value) == ("sweep.yaml:7:3: metric `x_max`: diagram `mass_spring_damper` "
                               "has no signal `mass.xx`; did you mean `mass.x`?")
    # known to the model, but this run did not log it
    with pytest.raises(rm.MetricError, match=r"metric `v`: signal `mass\.v` was not logged"):
        rm.evaluate(Spec("v", "max", signal="mass.v"), sine_result(), model)


@pytest.mark.parametrize(("window", "message"), [
    ({"t_from": 0.3001, "t_to": 0.3009}, r"no sample of `wave` is logged from 0\.3001 s to "
                                          r"0\.3009 s \(the run logs 0 s to 2 s\)"),
    ({"t_from": 1.0, "t_to": 0.5}, r"the window from 1 s to 0\.5 s is empty: `to` comes before"),
    ({"t_from": 3.0}, r"no sample of `wave` is logged from 3 s to the end"),
    ({"t_to": 2.5}, r"the window ends at 2\.5 s, after the run's last sample \(2 s\)"),
], ids=["between-ticks", "reversed", "after-the-run", "ends-after-the-run"])
def test_an_empty_window_or_one_past_the_run_is_an_error(window, message):
    for kind in rm.GENERIC_KINDS:
        with pytest.raises(rm.MetricError, match=f"metric `{kind}_wave`: {message}"):
            value(kind, **window)


def test_a_window_ending_within_one_log_period_of_the_last_sample_is_fine():
    # t_end may fall between log ticks: the last tick is then up to one period before it
    assert value("final", "src.ramp", t_to=2.0009) == 2.0


def test_non_finite_samples_in_the_window_are_an_error_never_a_nan():
    res = sine_result(nan_at=1.0)
    with pytest.raises(rm.MetricError, match=r"metric `max_wave`: signal `wave` has 1 "
                                             r"non-finite sample\(s\) in the window"):
        value("max", result=res, t_from=0.5, t_to=1.5)
    # outside the window it does not matter
    assert value("max", result=res, t_from=0.25, t_to=0.75) == pytest.approx(OFFSET + AMP)


def test_unknown_metric_kind_and_name_suggest_the_nearest():
    with pytest.raises(rm.MetricError, match=r"unknown metric kind `peak_to_peek`.*did you "
                                             r"mean `peak_to_peak`\?"):
        value("peak_to_peek")
    with pytest.raises(rm.MetricError, match=r"^unknown metric `tension_deviaton`; did you "
                                             r"mean `tension_deviation`\?$"):
        rm.get_metric("tension_deviaton")
    with pytest.raises(rm.MetricError, match=r"metric `dev` \(bounce_peek\): unknown metric "
                                             r"`bounce_peek`; did you mean `bounce_peak`\?"):
        rm.evaluate(Spec("dev", "registered", metric="bounce_peek"), sine_result())
    assert issubclass(rm.MetricError, RastflowError)


# -- the registry ----------------------------------------------------------------------------

@pytest.fixture
def scratch_registry(monkeypatch):
    """Metrics registered in a test go into a copy of the registry (RA plugins loaded
    first), so the session's registry keeps only the real ones."""
    rm.list_metrics()
    monkeypatch.setattr(rm, "_METRICS", dict(rm._METRICS))


def test_a_registered_metric_is_evaluated_with_its_options(scratch_registry):
    def needs(model, options):
        return ("wave",)

    @rm.register_metric("wave_span", "N", needs, options=("scale",))
    def wave_span(result, model, options):
        """Scaled max - min of the wave."""
        y = rm.signal_values(result, "wave", model)
        return float(options.get("scale", 1.0)) * (np.max(y) - np.min(y))

    assert ("wave_span", "N") in rm.list_metrics()
    assert rm.get_metric("wave_span").doc == "Scaled max - min of the wave."
    spec = Spec("span", "registered", metric="wave_span", options=(("scale", 2),))
    assert rm.evaluate(spec, sine_result()) == pytest.approx(4 * AMP, abs=1e-12)
    with pytest.raises(rm.MetricError, match=r"metric `span` \(wave_span\): metric `wave_span` "
                                             r"has no option `scal`; did you mean `scale`\?"):
        rm.evaluate(Spec("span", "registered", metric="wave_span", options=(("scal", 2),)),
                    sine_result())


def test_a_registered_metric_returning_nan_or_registered_twice_is_an_error(scratch_registry):
    rm.register_metric("always_nan", "1", lambda model, options: ())(
        lambda result, model, options: math.nan)
    with pytest.raises(rm.MetricError, match=r"metric `n` \(always_nan\): the value is nan, "
                                             r"not a finite number"):
        rm.evaluate(Spec("n", "registered", metric="always_nan"), sine_result())

    def other(result, model, options):
        return 0.0

    with pytest.raises(rm.MetricError, match=r"metric `tension_deviation` is registered twice"):
        rm.register_metric("tension_deviation", "N", lambda model, options: ())(other)


def test_the_entry_point_finds_the_ra_metrics_without_importing_rastflow_ra():
    code = textwrap.dedent("""
        import sys
        import rastflow.runs.metrics as m
        assert 'rastflow.ra' not in sys.modules
        d = m.get_metric('tension_deviation')
        assert 'rastflow.ra.sweep_metrics' in sys.modules
        print(d.unit, m.list_metrics())
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    # the landing study's metrics come in through their own entry point (`landing`)
    assert out.stdout.split(" ", 1) == ["N", "[('bounce_peak', 'N'), ('cable_moment_pct', '1'), "
                                             "('descent_tension_deviation', 'N'), "
                                             "('energy_per_cycle', 'J'), "
                                             "('pressure_band', 'Pa'), "
                                             "('tension_deviation', 'N'), "
                                             "('tension_moment_pct', '1')]\n"]


# -- the RA metrics against rastflow report ---------------------------------------------------

F_SET_LBF = 850.0
RIPPLE_LBF = 100.0
BUMP_LBF = 460.0
DP_BAR = 5.0
P_SET_BAR = 207.0
V_PEAK = 18 * 0.3048      # m/s
HEAVE = 4.0               # Hz

STAND_IN = """\
    version: 1
    name: synth_ra
    parameters:
      tension_set: 850 lbf
      v_peak: 18 ft/s
      heave_rate: 4 Hz
      profile: sine
      stop_time: 0.5 s
      ramp_time: 0.25 s
      p_set: 207 bar
      p0: 2 bar
      dp: 5 bar
      ripple: 100 lbf
      bump: 0 lbf
    blocks:
      - {id: fset, type: constant, params: {value: $tension_set, unit: N}}
      - {id: wave, type: sine, params: {amplitude: $ripple, frequency: $heave_rate, unit: N}}
      - {id: stop, type: step, params: {time: $stop_time, before: 0, after: $bump, unit: N}}
      - {id: tension, type: sum, params: {signs: "+++", unit: N}}
      - {id: speed, type: sine,
         params: {amplitude: $v_peak, frequency: $heave_rate, phase: 1.5707963267948966,
                  unit: m/s}}
      - {id: pset, type: constant, params: {value: $p_set, unit: Pa}}
      - {id: pwave, type: sine, params: {amplitude: $dp, frequency: $heave_rate, unit: Pa}}
      - {id: ps, type: sum, params: {signs: "++", unit: Pa}}
      - {id: qp, type: gain, params: {k: 0.001}}
      - {id: qm, type: gain, params: {k: -0.001}}
    connections:
      - {from: fset.y, to: tension.in1}
      - {from: wave.y, to: tension.in2}
      - {from: stop.y, to: tension.in3}
      - {from: pset.y, to: ps.in1}
      - {from: pwave.y, to: ps.in2}
      - {from: speed.y, to: [qp.u, qm.u]}
    aliases:
      tension: tension.y
      cable_speed: speed.y
      supply_pressure: ps.y
      q_pump: qp.y
      q_motor: qm.y
    simulation: {t_end: 1.5 s, solver: rk4, dt: 0.5 ms, log: {rate: 2 kHz}}
    """

TABLE1 = """\
    version: 1
    metric: {kind: deviation, limit_lbf: 225, paper_lbf: 108}
    """

BOUNCE = """\
    version: 1
    set: {tension_set: 4000 lbf, ripple: 0 lbf, bump: 460 lbf, profile: bounce}
    simulation: {t_end: 1 s}
    metric: {kind: bounce_peak, signal: tension, after: 0.5 s, limit_lbf: 5500,
             paper_lbf: 4460}
    """


def report_case(tmp_path, name: str, part: str, scenario_text: str):
    """Measure a scenario of the stand-in as `rastflow report` does, and read back its
    run: (the report's row, the model, the run's Result from its MCAP file)."""
    from rastflow.ra.cases import Case, measure_case
    from rastflow.recording import read_mcap

    diagram = tmp_path / "synth.yaml"
    if not diagram.exists():
        diagram.write_text(textwrap.dedent(STAND_IN))
    scenario = tmp_path / f"{name}.yaml"
    scenario.write_text(textwrap.dedent(scenario_text))
    mcap = str(tmp_path / f"{name}.mcap")
    row = measure_case(Case(name, part, str(diagram), str(scenario), (), mcap, None))
    assert "error" not in row, row.get("error")
    return row, rastflow.load(str(diagram), scenario=str(scenario)), read_mcap(mcap)


def ra(name: str, result, model, **options) -> float:
    spec = Spec(name, "registered", metric=name, options=tuple(sorted(options.items())))
    return rm.evaluate(spec, result, model)


def test_the_ra_metrics_equal_the_reports_table1_row(tmp_path):
    from rastflow.ra import metrics as mx

    assert mx.LBF == LBF and mx.BAR == BAR and mx.KJ == KJ
    row, model, res = report_case(tmp_path, "table1_850", "table1", TABLE1)
    # the same run, the same functions: equal to the unit conversion's rounding
    dev = ra("tension_deviation", res, model)
    assert dev == pytest.approx(row["deviation_lbf"] * LBF, rel=1e-12)
    # ... and the ripple amplitude, sampled on its crest (2 kHz = 4 Hz x 500)
    assert dev == pytest.approx(RIPPLE_LBF * LBF, rel=1e-9)
    # the stand-in's ripple is symmetric about F_set, so about the mean it is the same
    assert ra("tension_deviation", res, model, measure="deviation_from_mean") == pytest.approx(
        row["deviation_from_mean_lbf"] * LBF, rel=1e-12)
    band = ra("pressure_band", res, model)
    pressure = row["pressure_bar"]
    assert band == pytest.approx((pressure["max"] - pressure["min"]) * BAR, rel=1e-12)
    assert band == pytest.approx(2 * DP_BAR * BAR, rel=1e-9)
    energy = ra("energy_per_cycle", res, model)
    assert energy == pytest.approx(row["energy_kj_per_cycle"]["pump_delivered_kj"] * KJ,
                                   rel=1e-12)
    assert ra("energy_per_cycle", res, model, part="recoverable") == pytest.approx(
        row["energy_kj_per_cycle"]["recoverable_kj"] * KJ, rel=1e-12)
    # the pump delivers (p_s - p0) q over the half cycle q > 0: q = 1e-3 V cos(2 pi f t), so
    # (p_set - p0) 1e-3 V / (pi f) (the dp ripple times q is odd about that half cycle's
    # middle: it cancels). The trapezoid of max(q, 0), kinked where q = 0, is short by
    # (omega h)^2 / 12 = 1.3e-5 relative at h = 0.5 ms: allow 3e-5
    assert energy == pytest.approx((P_SET_BAR - 2) * BAR * 1e-3 * V_PEAK / (math.pi * HEAVE),
                                   rel=3e-5)
    assert rm.metric_signals(Spec("dev", "registered", metric="tension_deviation"), model) == (
        "tension", "cable_speed")
    assert rm.metric_signals(Spec("e", "registered", metric="energy_per_cycle"), model) == (
        "supply_pressure", "q_pump", "q_motor")


def test_the_bounce_peak_equals_the_reports_bounce_row(tmp_path):
    row, model, res = report_case(tmp_path, "bounce", "bounce", BOUNCE)
    peak = ra("bounce_peak", res, model)
    assert peak == pytest.approx(row["peak_lbf"] * LBF, rel=1e-12)
    assert peak == pytest.approx((4000 + BUMP_LBF) * LBF, rel=1e-12)
    # a bounce scenario's pressure is measured after the ramp, as the report does
    band = ra("pressure_band", res, model)
    pressure = row["pressure_bar"]
    assert band == pytest.approx((pressure["max"] - pressure["min"]) * BAR, rel=1e-12)
    # a stop the run does not reach is refused, as by the report
    with pytest.raises(rm.MetricError, match=r"metric `bounce_peak`: the run is too short: it "
                                             r"ends at 1 s, but the stop begins at 2 s"):
        ra("bounce_peak", res, model, after="2 s")


def test_the_ra_metrics_check_the_diagram_before_running(msd):
    model, _ = msd
    with pytest.raises(rm.MetricError, match=r"metric `dev` \(tension_deviation\): diagram "
                                             r"`mass_spring_damper` declares no parameter "
                                             r"`tension_set`, which the sweep metric "
                                             r"`tension_deviation` reads"):
        rm.metric_signals(Spec("dev", "registered", metric="tension_deviation"), model)
    with pytest.raises(rm.MetricError, match=r"option `measure` is `max`; use one of "
                                             r"deviation, deviation_from_mean"):
        rm.metric_signals(Spec("dev", "registered", metric="tension_deviation",
                               options=(("measure", "max"),)), model)


def test_a_window_on_a_registered_metric_or_options_on_a_generic_one_are_errors():
    with pytest.raises(rm.MetricError, match=r"metric `dev` \(tension_deviation\): a "
                                             r"registered metric measures over its own window"):
        rm.evaluate(Spec("dev", "registered", metric="tension_deviation", t_from=1.0),
                    sine_result())
    with pytest.raises(rm.MetricError, match=r"metric `top`: a `max` metric takes no options "
                                             r"\(it has `scale`\)"):
        rm.evaluate(Spec("top", "max", signal="wave", options=(("scale", 2),)), sine_result())
