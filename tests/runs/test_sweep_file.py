"""Sweep files -> SweepSpec: what a good file becomes, and one located error per mistake.

Every error test writes a small sweep file next to a diagram (and, for limit tables, a CSV
file), loads it and checks that ``str(exc)`` is one line starting with the
``path:line:col:`` of the offending text, in the sweep file or in the CSV file, and naming
what is wrong. The schema tests reuse the draft 2020-12 checks of test_schema.py.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import test_schema as schema_kit
from rftest_kit import raises_at

from rastflow.diagram.yamlio import load_yaml_text
from rastflow.errors import DiagramError
from rastflow.model.schema import DIALECT, UNDESCRIBED
from rastflow.runs.sweep_axes import AXIS_KEYS, format_quantity
from rastflow.runs.sweep_file import SAVE_KEYS, SWEEP_KEYS, load_sweep
from rastflow.runs.sweep_limits import GENERIC_METRICS, TABLE_KEYS
from rastflow.runs.sweep_schema import sweep_schema
from rastflow.runs.sweep_spec import LIMIT_KEYS, Axis, LimitTable, MetricSpec, SaveSpec
from rastflow.units import to_si

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LBF = to_si("1 lbf", "N")

DIAGRAM = """
    version: 1
    blocks:
      - {id: src, type: constant, params: {value: 1}}
"""

HEAD = "version: 1\ndiagram: d.yaml\n"

# Uses every top-level key the loader accepts (test_schema_lists_the_loaders_keys).
FULL = """
    version: 1
    diagram: d.yaml
    scenario: scen.yaml
    set: ["simulation.t_end=20 s"]
    seed: 7
    design: random
    samples: 16
    parameters:
      tension_set: {uniform: ["850 lbf", "4 kN"]}
      cable.k: {normal: {mean: "1e5 N/m", std: "1e4 N/m"}}
      mu: {lognormal: {median: 0.1, sigma: 0.2}}
      friction: {choice: [sign, karnopp]}
    metrics:
      tension_max: {max: cable.tension, from: "5 s", to: 20, unit: lbf}
      dev: {metric: tension_deviation, unit: lbf, window: [1, 2], band: "3 s"}
      p_band: {peak_to_peak: supply.p}
    limits:
      dev: {max: "75 lbf"}
      p_band: {min: 0, max: "10 bar"}
      tension_max:
        min: {table: lim.csv, x: tension_set, column: low}
        max: {table: ./lim.csv, x: tension_set, column: high}
    save: {mcap: failed, signals: [cable.tension]}
"""

# A limit table: comment lines, units in the header (here not those of the metric).
LIM = """
    # limits for the tests
    tension [lbf],low [lbf],high [kN]
    850,100,1
    2000,200,2
    # a comment between rows
    4000,400,2.5
"""


@pytest.fixture
def write(files):
    """``write(text)``: the sweep file ``s.yaml`` beside ``d.yaml``, ``scen.yaml`` and the
    limit table ``lim.csv``."""
    files.write("d.yaml", DIAGRAM)
    files.write("scen.yaml", "version: 1\nset: {}\n")
    files.write("lim.csv", LIM)

    def _write(text: str, name: str = "s.yaml"):
        return files.write(name, text)

    return _write


# -- what a good file becomes -----------------------------------------------------------


def test_random_design_without_parameters_is_a_monte_carlo_over_seeds(write):
    from rastflow.runs.design import design_rows

    for text in (HEAD + "design: random\nsamples: 5\nseed: 3\n",
                 HEAD + "design: random\nsamples: 5\nseed: 3\nparameters: {}\n"):
        spec = load_sweep(write(text).path)
        assert spec.axes == ()
        rows = design_rows(spec)
        assert [r.index for r in rows] == [0, 1, 2, 3, 4]
        assert all(r.written == () for r in rows)
        assert len({r.seed for r in rows}) == 5          # each run its own seed
    if schema_kit.jsonschema is not None:
        schema_kit.jsonschema.validate({"version": 1, "diagram": "d.yaml",
                                        "design": "random", "samples": 5}, sweep_schema())
        with pytest.raises(schema_kit.jsonschema.ValidationError):
            schema_kit.jsonschema.validate({"version": 1, "diagram": "d.yaml",
                                            "design": "grid"}, sweep_schema())


def test_full_file(write):
    doc = write(FULL)
    spec = load_sweep(doc.path)
    folder = os.path.dirname(doc.path)
    assert spec.path == doc.path and spec.text == doc.text
    assert spec.diagram == os.path.join(folder, "d.yaml")
    assert spec.scenario == os.path.join(folder, "scen.yaml")
    assert spec.sets == ("simulation.t_end=20 s",)
    assert (spec.seed, spec.design, spec.samples) == (7, "random", 16)
    tension, k, mu, friction = spec.axes
    # distribution arguments are floats in the unit the first one is written in
    assert tension == Axis("tension_set", distribution="uniform",
                           args=(850.0, to_si("4 kN", "lbf")), unit="lbf",
                           loc=tension.loc)
    assert tension.loc.line == doc.line_of("tension_set:")
    assert (k.distribution, k.args, k.unit) == ("normal", (1e5, 1e4), "N/m")
    assert (mu.distribution, mu.args, mu.unit) == ("lognormal", (0.1, 0.2), "")
    assert (friction.distribution, friction.args) == ("choice", ("sign", "karnopp"))
    tmax, dev, band = spec.metrics
    assert (tmax.kind, tmax.signal, tmax.t_from, tmax.t_to, tmax.unit) == \
        ("max", "cable.tension", 5.0, 20.0, "lbf")
    assert (dev.kind, dev.metric, dev.unit) == ("registered", "tension_deviation", "lbf")
    assert dev.options == (("band", "3 s"), ("window", (1, 2)))  # sorted, lists as tuples
    assert dev.limit_min is None
    assert dev.limit_max == pytest.approx(75 * 4.4482216152605, rel=1e-12)  # SI newtons
    assert (band.kind, band.signal, band.limit_min, band.limit_max) == \
        ("peak_to_peak", "supply.p", 0.0, 1e6)
    assert spec.save == SaveSpec("failed", ("cable.tension",))
    # both table limits name lim.csv (once as ./lim.csv): one normalised path, one file
    table = os.path.join(folder, "lim.csv")
    with open(table, "rb") as fh:
        assert spec.files == {table: fh.read()}
    low, high = tmax.limit_min_table, tmax.limit_max_table
    assert (tmax.limit_min, tmax.limit_max) == (None, None)
    assert (low.path, high.path, low.x, low.x_unit, low.y_unit, high.y_unit) == \
        (table, table, "tension_set", "lbf", "lbf", "kN")
    assert low.xs == high.xs == tuple(to_si(f"{v} lbf", "N") for v in (850, 2000, 4000))
    assert low.ys == tuple(to_si(f"{v} lbf", "N") for v in (100, 200, 400))
    assert high.ys == (1000.0, 2000.0, 2500.0)
    assert low.loc.line == doc.line_of("min: {table") and \
        low.loc.col == doc.pos("lim.csv")[1]
    hash(spec)  # frozen all the way down (the lead keys resume state on it)


def test_defaults(write):
    spec = load_sweep(write(HEAD + "design: grid\nparameters:\n  a: {values: [1]}\n").path)
    assert (spec.scenario, spec.sets, spec.seed, spec.samples) == (None, (), 0, None)
    assert spec.metrics == () and spec.save == SaveSpec()


def test_paths_stay_relative_to_the_sweep_folder(files, monkeypatch):
    files.write("d.yaml", DIAGRAM)
    files.write("sweeps/s.yaml", "version: 1\ndiagram: ../d.yaml\ndesign: list\n"
                                 "parameters:\n  a: {values: [1, 2]}\n")
    monkeypatch.chdir(files.root)
    spec = load_sweep(os.path.join("sweeps", "s.yaml"))
    assert spec.diagram == "d.yaml"  # normalised, still relative
    absolute = os.path.join(files.root, "d.yaml")
    files.write("sweeps/t.yaml", f"version: 1\ndiagram: {absolute}\ndesign: list\n"
                                 "parameters:\n  a: {values: [1]}\n")
    assert load_sweep(os.path.join("sweeps", "t.yaml")).diagram == absolute


def test_values_as_written(write):
    spec = load_sweep(write(HEAD + """design: grid
parameters:
  a: {values: ["850 lbf", 2000, 2.5, 1e-3, true, karnopp, "$other"]}
""").path)
    assert spec.axes[0].values == ("850 lbf", "2000", "2.5", "0.001", "true", "karnopp",
                                   "$other")


def test_grid_range_is_linspace_in_the_unit_of_start(write):
    spec = load_sweep(write(HEAD + """design: grid
parameters:
  tension_set: {start: "850 lbf", stop: "4 kN", num: 4}
  ratio: {start: 0, stop: 1, num: 3}
""").path)
    tension, ratio = spec.axes
    # linspace to 15 significant digits: the written values carry no float noise
    expected = np.linspace(850.0, to_si("4 kN", "lbf"), 4)
    assert tension.values == tuple(f"{float(f'{x:.15g}')!r} lbf" for x in expected)
    assert tension.values[0] == "850.0 lbf"
    stop = float(f"{to_si('4 kN', 'lbf'):.15g}")
    assert tension.values[-1] == format_quantity(stop, "lbf")
    assert ratio.values == ("0.0", "0.5", "1.0")
    ki = load_sweep(write(HEAD + """design: grid
parameters:
  Ki: {start: 2.5e-4, stop: 4e-3, num: 6}
""").path).axes[0]
    assert ki.values[3] == "0.0025"               # not 0.0025000000000000005


# -- limits from a table ----------------------------------------------------------------


def test_limit_table_interpolates_and_holds_the_end_rows():
    table = LimitTable("t.csv", "a", xs=(1.0, 2.0, 4.0), ys=(10.0, 20.0, 0.0))
    at = [table.at({"a": x, "other": "karnopp"}) for x in (1.0, 2.0, 4.0)]
    assert at == [10.0, 20.0, 0.0]                       # the rows themselves, exactly
    assert table.at({"a": 1.5}) == pytest.approx(15.0, rel=1e-15)   # linear between rows
    assert table.at({"a": 3.0}) == pytest.approx(10.0, rel=1e-15)
    assert table.at({"a": -7.0}) == 10.0 and table.at({"a": 1e9}) == 0.0  # ends held
    assert isinstance(table.at({"a": 3.0}), float)


def test_loaded_table_limit_in_si(write):
    spec = load_sweep(write(FULL).path)
    high = spec.metrics[0].limit_max_table   # kN column over a tension axis in lbf
    assert high.at({"tension_set": 850 * LBF}) == pytest.approx(1000.0, rel=1e-12)
    assert high.at({"tension_set": 1425 * LBF}) == pytest.approx(1500.0, rel=1e-12)
    assert high.at({"tension_set": 3000 * LBF}) == pytest.approx(2250.0, rel=1e-12)
    assert high.at({"tension_set": 100 * LBF}) == pytest.approx(1000.0, rel=1e-12)
    assert high.at({"tension_set": 9000 * LBF}) == pytest.approx(2500.0, rel=1e-12)


def test_table_over_plain_numbers_and_a_metric_without_unit(files):
    """A parameter of plain numbers is SI, so any x unit fits; a metric without display
    unit takes a column in any unit (converted to SI) or none (SI)."""
    files.write("d.yaml", DIAGRAM)
    files.write("t.csv", "k [kN/m],limit [bar],plain\n1,2,3\n3,4,5\n")
    spec = load_sweep(files.write("s.yaml", HEAD + """design: list
parameters:
  c.k: {values: [1000, 2500]}
metrics:
  p: {max: a.b}
  q: {max: a.c}
limits:
  p: {min: {table: t.csv, x: c.k, column: limit}}
  q: {max: {table: t.csv, x: c.k, column: plain}, min: 0}
""").path)
    p_table, q_table = spec.metrics[0].limit_min_table, spec.metrics[1].limit_max_table
    assert (p_table.xs, p_table.ys, p_table.y_unit) == ((1e3, 3e3), (2e5, 4e5), "bar")
    assert (q_table.ys, q_table.y_unit, spec.metrics[1].limit_min) == ((3.0, 5.0), "", 0.0)
    assert p_table.at({"c.k": 2500.0}) == pytest.approx(3.5e5, rel=1e-12)


def test_fixed_and_table_limit_on_one_side_is_refused():
    table = LimitTable("t.csv", "a", xs=(0.0, 1.0), ys=(1.0, 2.0))
    with pytest.raises(ValueError, match="fixed and a table `max`"):
        MetricSpec("dev", "max", signal="a.b", limit_max=1.0, limit_max_table=table)
    assert MetricSpec("dev", "max", signal="a.b", limit_min=0.0,
                      limit_max_table=table).limit_max_table is table


def test_shipped_mil_envelope(monkeypatch):
    """diagrams/sweeps/mil_envelope.yaml: MIL-R-85111A's limits as data, over tension_set."""
    monkeypatch.chdir(ROOT)
    spec = load_sweep(os.path.join("diagrams", "sweeps", "mil_envelope.yaml"))
    # paths normalised, still relative (not diagrams/sweeps/../secondary_control.yaml)
    assert spec.diagram == os.path.join("diagrams", "secondary_control.yaml")
    assert spec.scenario == os.path.join("diagrams", "scenarios", "table1_850.yaml")
    csv_path = os.path.join("diagrams", "sweeps", "mil_r_85111a.csv")
    (deviation,) = [m for m in spec.metrics if m.name == "deviation"]
    limit = deviation.limit_max_table
    assert (deviation.limit_max, deviation.limit_min_table) == (None, None)
    assert (limit.path, limit.x, limit.x_unit, limit.y_unit) == \
        (csv_path, "tension_set", "lbf", "lbf")
    with open(csv_path, "rb") as fh:
        assert spec.files == {csv_path: fh.read()}
    # 850 lbf is a row; 1750 lbf is halfway between 1500 (225) and 2000 lbf (300)
    assert limit.at({"tension_set": 850 * LBF}) == pytest.approx(225 * LBF, rel=1e-12)
    assert limit.at({"tension_set": 1750 * LBF}) == pytest.approx(262.5 * LBF, rel=1e-12)
    other = load_sweep(os.path.join("diagrams", "sweeps", "winch_servo_k.yaml"))
    assert other.diagram == os.path.join("diagrams", "benchmarks", "winch_servo.yaml")



# -- one located error per mistake ------------------------------------------------------

_GRID = "design: grid\nparameters:\n  a: {values: [1, 2]}\n"

# (file text, the text blamed, words the message must name)
ERRORS = {
    "unknown top key": (HEAD + "desgin: grid\n" + _GRID, "desgin", ["did you mean `design`?"]),
    "wrong version": ("version: 2\ndiagram: d.yaml\n" + _GRID, "2", ["version 1"]),
    "missing diagram": ("version: 1\n" + _GRID, None, ["`diagram:`"]),
    "diagram not found": ("version: 1\ndiagram: nope.yaml\n" + _GRID, "nope.yaml",
                          ["`nope.yaml` not found"]),
    "scenario not found": (HEAD + "scenario: scen2.yaml\n" + _GRID, "scen2.yaml",
                           ["`scen2.yaml` not found"]),
    "missing design": (HEAD + "parameters:\n  a: {values: [1]}\n", None, ["`design:`"]),
    "unknown design": (HEAD + "design: grd\nparameters:\n  a: {values: [1]}\n", "grd",
                       ["did you mean `grid`?"]),
    "samples missing": (HEAD + "design: random\nparameters:\n  a: {uniform: [0, 1]}\n",
                        "random", ["`samples: N`"]),
    "samples forbidden": (HEAD + "samples: 4\n" + _GRID, "samples", ["random and lhs"]),
    "samples not positive": (HEAD + "design: lhs\nsamples: 0\n"
                             "parameters:\n  a: {uniform: [0, 1]}\n", "0",
                             ["positive integer"]),
    "negative seed": (HEAD + "seed: -1\n" + _GRID, "-1", ["non-negative"]),
    "missing parameters": (HEAD + "design: grid\n", None, ["`parameters:`"]),
    "empty parameters": (HEAD + "design: grid\nparameters: {}\n", "{}", ["empty"]),
    "no parameters in lhs": (HEAD + "design: lhs\nsamples: 3\n", None,
                             ["`parameters:`", "seeds alone"]),
    "duplicate parameter": (HEAD + "design: grid\nparameters:\n  a: {values: [1]}\n"
                            "  a: {values: [2]}\n", ("a: {values", 2), ["duplicate key `a`"]),
    "same path twice": (HEAD + "design: grid\nparameters:\n  c.k: {values: [1]}\n"
                        "  c/k: {values: [2]}\n", "c/k", ["same --set path as `c.k`"]),
    "bad parameter path": (HEAD + "design: grid\nparameters:\n  a b: {values: [1]}\n",
                           "a b", ["--set path"]),
    "parameter also in set": (HEAD + "set: [\"a=3\"]\n" + _GRID, "a: {values",
                              ["also fixed by `set`"]),
    "bad set entry": (HEAD + "set: [t_end]\n" + _GRID, "t_end", ["NAME=value"]),
    "unknown axis key": (HEAD + "design: grid\nparameters:\n  a: {valuse: [1]}\n", "valuse",
                         ["did you mean `values`?"]),
    "distribution in grid": (HEAD + "design: grid\nparameters:\n  a: {uniform: [0, 1]}\n",
                             "uniform", ["`uniform` is for random and lhs"]),
    "values in random": (HEAD + "design: random\nsamples: 3\n"
                         "parameters:\n  a: {values: [1]}\n", "values",
                         ["for grid and list", "uniform"]),
    "range in list": (HEAD + "design: list\nparameters:\n  a: {start: 0, stop: 1, num: 2}\n",
                      "start", ["`start` is for grid"]),
    "choice in lhs": (HEAD + "design: lhs\nsamples: 3\n"
                      "parameters:\n  a: {choice: [x, y]}\n", "choice",
                      ["lhs", "design: random"]),
    "two distributions": (HEAD + "design: random\nsamples: 3\n"
                          "parameters:\n  a: {uniform: [0, 1], normal: {mean: 0, std: 1}}\n",
                          "normal", ["one distribution"]),
    "values and range": (HEAD + "design: grid\nparameters:\n  a: {values: [1], num: 2}\n",
                         "num", ["either `values`"]),
    "range incomplete": (HEAD + "design: grid\nparameters:\n  a: {start: 0, num: 2}\n",
                         "{start", ["missing `stop`"]),
    "empty values": (HEAD + "design: grid\nparameters:\n  a: {values: []}\n", "[]",
                     ["non-empty list"]),
    "list of unequal length": (HEAD + "design: list\nparameters:\n  a: {values: [1, 2, 3]}\n"
                               "  b: {values: [1, 2]}\n", "[1, 2]",
                               ["`b` has 2 values", "`a` has 3"]),
    "unknown unit in values": (HEAD + "design: grid\nparameters:\n"
                               "  a: {values: [\"850 lbf\", \"850 lbz\"]}\n", "\"850 lbz\"",
                               ["cannot read quantity"]),
    "values of two dimensions": (HEAD + "design: grid\nparameters:\n"
                                 "  a: {values: [1, \"850 lbf\", karnopp, \"2 m\"]}\n",
                                 "\"2 m\"", ["does not fit '850 lbf'", "dimension"]),
    "value that is no --set value": (HEAD + "design: grid\nparameters:\n"
                                     "  a: {values: [\"x: 1\"]}\n", "\"x: 1\"",
                                     ["does not read back"]),
    "unknown unit in a range": (HEAD + "design: grid\nparameters:\n"
                                "  a: {start: \"1 lbz\", stop: \"2 lbf\", num: 2}\n",
                                "\"1 lbz\"", ["unknown unit"]),
    "range stop without unit": (HEAD + "design: grid\nparameters:\n"
                                "  a: {start: \"1 lbf\", stop: 2, num: 2}\n", "2,",
                                ["has no unit"]),
    "uniform of two dimensions": (HEAD + "design: random\nsamples: 2\nparameters:\n"
                                  "  a: {uniform: [\"1 N\", \"2 m\"]}\n", "\"2 m\"",
                                  ["dimension"]),
    "uniform reversed": (HEAD + "design: random\nsamples: 2\nparameters:\n"
                         "  a: {uniform: [\"2 kN\", \"1 kN\"]}\n", "\"1 kN\"", ["below high"]),
    "normal std not positive": (HEAD + "design: random\nsamples: 2\nparameters:\n"
                                "  a: {normal: {mean: \"1 m\", std: \"0 m\"}}\n", "\"0 m\"",
                                ["`std` must be positive"]),
    "normal without std": (HEAD + "design: random\nsamples: 2\nparameters:\n"
                           "  a: {normal: {mean: \"1 m\"}}\n", "{mean", ["no `std`"]),
    "lognormal sigma with unit": (HEAD + "design: random\nsamples: 2\nparameters:\n"
                                  "  a: {lognormal: {median: \"1 m\", sigma: \"1 m\"}}\n",
                                  "\"1 m\"}", ["sigma", "dimension"]),
    "lognormal median negative": (HEAD + "design: random\nsamples: 2\nparameters:\n"
                                  "  a: {lognormal: {median: -1, sigma: 0.1}}\n", "-1",
                                  ["`median` must be positive"]),
    "unknown metric kind": (HEAD + _GRID + "metrics:\n  top: {mx: cable.tension}\n", "mx",
                            ["unknown metric kind `mx`", "did you mean `max`?"]),
    "metric measures nothing": (HEAD + _GRID + "metrics:\n  top: {unit: N}\n", "{unit",
                                ["names nothing"]),
    "two metric kinds": (HEAD + _GRID + "metrics:\n  top: {max: a.b, min: a.b}\n", "min",
                         ["not both"]),
    "unknown window key": (HEAD + _GRID + "metrics:\n  top: {max: a.b, form: 5 s}\n", "form",
                           ["did you mean `from`?"]),
    "from after to": (HEAD + _GRID + "metrics:\n  top: {max: a.b, from: 20 s, to: 5 s}\n",
                      "20 s", ["`from`", "before `to`"]),
    "window not a time": (HEAD + _GRID + "metrics:\n  top: {max: a.b, to: 5 m}\n", "5 m",
                          ["dimension"]),
    "unknown display unit": (HEAD + _GRID + "metrics:\n  top: {max: a.b, unit: lbz}\n",
                             "lbz", ["unknown unit"]),
    "metric named like a parameter": (HEAD + _GRID + "metrics:\n  a: {max: a.b}\n",
                                      "a: {max", ["swept parameter"]),
    "limit of no metric": (HEAD + _GRID + "metrics:\n  top: {max: a.b}\n"
                           "limits:\n  tpo: {max: 1}\n", "tpo", ["did you mean `top`?"]),
    "unknown limit key": (HEAD + _GRID + "metrics:\n  top: {max: a.b}\n"
                          "limits:\n  top: {maximum: 1}\n", "maximum",
                          ["did you mean `max`?"]),
    "limit of the wrong dimension": (HEAD + _GRID + "metrics:\n  top: {max: a.b, unit: lbf}\n"
                                     "limits:\n  top: {max: \"75 m\"}\n", "\"75 m\"",
                                     ["dimension", "lbf"]),
    "limit without the unit": (HEAD + _GRID + "metrics:\n  top: {max: a.b, unit: lbf}\n"
                               "limits:\n  top: {max: 75}\n", "75}",
                               ["has no unit", "\"75 lbf\""]),
    "limit min above max": (HEAD + _GRID + "metrics:\n  top: {max: a.b}\n"
                            "limits:\n  top: {min: 5, max: 1}\n", "1}", ["above `max`"]),
    "bad mcap mode": (HEAD + _GRID + "save: {mcap: failde}\n", "failde",
                      ["did you mean `failed`?"]),
    "unknown save key": (HEAD + _GRID + "save: {signal: [a.b]}\n", "signal",
                         ["did you mean `signals`?"]),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_error_is_located(write, case):
    text, blamed, words = ERRORS[case]
    doc = write(text)
    if blamed is None:
        prefix = f"{doc.path}:1:1: "
    elif isinstance(blamed, tuple):
        prefix = doc.at(*blamed)
    else:
        prefix = doc.at(blamed)
    with raises_at(DiagramError, prefix, *words):
        load_sweep(doc.path)


# A table limit's errors: the sweep file's limit line and the CSV text (None: t.csv not
# written), what is blamed in which file (needle or (needle, nth)), the words it must name.
_TABLE_SWEEP = HEAD + """design: grid
parameters:
  tension_set: {values: ["850 lbf", "2000 lbf"]}
  friction: {values: [sign, karnopp]}
metrics:
  dev: {max: a.b, unit: lbf}
limits:
"""
_LIMIT = "  dev: {max: {table: t.csv, x: tension_set, column: limit}}\n"
_CSV = "# MIL limits\ntension [lbf],limit [lbf]\n850,225\n2000,300\n"

TABLE_ERRORS = {
    "table not found": (_LIMIT.replace("t.csv", "none.csv"), None, "sweep", "none.csv",
                        ["`none.csv` not found"]),
    "unknown table key": (_LIMIT.replace("column:", "colum:"), _CSV, "sweep", "colum",
                          ["did you mean `column`?"]),
    "table key missing": ("  dev: {max: {table: t.csv, x: tension_set}}\n", _CSV, "sweep",
                          "{table", ["missing `column`"]),
    "unknown x": (_LIMIT.replace("x: tension_set", "x: tension_st"), _CSV, "sweep",
                  "tension_st", ["no swept parameter", "did you mean `tension_set`?"]),
    "x not numeric": (_LIMIT.replace("x: tension_set", "x: friction"), _CSV, "sweep",
                      "friction, column", ["'sign'", "numeric parameter"]),
    "no such column": (_LIMIT.replace("column: limit", "column: limt"), _CSV, "sweep",
                       "limt", ["no column `limt`", "it has tension, limit",
                                "did you mean `limit`?"]),
    "column is the x column": (_LIMIT.replace("column: limit", "column: tension"), _CSV,
                               "sweep", "tension}", ["first column", "x column"]),
    "fixed and table on one side": ("  dev: {max: \"75 lbf\", max: {table: t.csv}}\n", _CSV,
                                    "sweep", ("max", 3), ["duplicate key `max`"]),
    "limit neither quantity nor table": ("  dev: {max: [1, 2]}\n", _CSV, "sweep", "[1, 2]",
                                         ["quantity", "table"]),
    "cell not a number": (_LIMIT, _CSV.replace("2000,300", "2000,lots"), "csv", "lots",
                          ["`lots`", "column `limit`", "not a number"]),
    "cell not finite": (_LIMIT, _CSV.replace("2000,300", "2000,nan"), "csv", "nan",
                        ["`nan`", "not a number"]),
    "row too short": (_LIMIT, _CSV.replace("2000,300", "2000"), "csv", "2000",
                      ["1 cell", "`limit`"]),
    "x not increasing": (_LIMIT, _CSV.replace("2000,300", "850,300"), "csv", ("850", 2),
                         ["`tension`", "increase strictly"]),
    "x unit of the wrong dimension": (_LIMIT, _CSV.replace("tension [lbf]", "tension [m]"),
                                      "csv", "tension [m]",
                                      ["dimension", "parameter `tension_set`"]),
    "x column without unit": (_LIMIT, _CSV.replace("tension [lbf]", "tension"), "csv",
                              "tension,", ["no unit", "`tension [lbf]`"]),
    "limit unit of the wrong dimension": (_LIMIT, _CSV.replace("limit [lbf]", "limit [bar]"),
                                          "csv", "limit [bar]", ["dimension", "lbf"]),
    "limit column without unit": (_LIMIT, _CSV.replace("limit [lbf]", "limit"), "csv",
                                  ("limit", 2), ["no unit", "metric is in lbf",
                                                 "`limit [lbf]`"]),
    "unknown unit in the header": (_LIMIT, _CSV.replace("[lbf],", "[lbz],"), "csv",
                                   "tension [lbz]", ["unknown unit"]),
    "duplicate column": (_LIMIT, _CSV.replace("limit [lbf]", "limit [lbf],limit [N]"), "csv",
                         "limit [N]", ["`limit` twice"]),
    "one data row": (_LIMIT, _CSV.replace("2000,300\n", ""), "csv", "tension",
                     ["1 data row", "at least two"]),
    "empty table": (_LIMIT, "# nothing here\n\n", "csv", None, ["empty"]),
}


@pytest.mark.parametrize("case", sorted(TABLE_ERRORS))
def test_table_error_is_located(files, case):
    limit, table, blamed_file, blamed, words = TABLE_ERRORS[case]
    files.write("d.yaml", DIAGRAM)
    csv_doc = files.write("t.csv", table) if table is not None else None
    sweep_doc = files.write("s.yaml", _TABLE_SWEEP + limit)
    doc = sweep_doc if blamed_file == "sweep" else csv_doc
    if blamed is None:
        prefix = f"{doc.path}:1:1: "
    elif isinstance(blamed, tuple):
        prefix = doc.at(*blamed)
    else:
        prefix = doc.at(blamed)
    with raises_at(DiagramError, prefix, *words):
        load_sweep(sweep_doc.path)


def test_missing_version(write):
    doc = write("diagram: d.yaml\n" + _GRID)
    with raises_at(DiagramError, f"{doc.path}:1:1: ", "`version: 1`"):
        load_sweep(doc.path)


def test_missing_file(files):
    path = os.path.join(files.root, "none.yaml")
    with raises_at(DiagramError, path, "cannot read file"):
        load_sweep(path)


# -- the schema -------------------------------------------------------------------------


def test_schema_is_valid_draft_2020_12():
    schema = sweep_schema()
    assert schema["$schema"] == DIALECT
    assert json.loads(json.dumps(schema, allow_nan=False)) == schema  # plain JSON
    for where, sub in schema_kit._subschemas(schema):
        assert not set(sub) - schema_kit.KEYWORDS, where
        assert sub.get("description") != UNDESCRIBED, f"{where} has no meaning"
        if "$ref" in sub:
            schema_kit._resolve(schema, sub["$ref"])  # KeyError when dangling
    if schema_kit.jsonschema is not None:
        schema_kit.jsonschema.Draft202012Validator.check_schema(schema)


def test_schema_lists_the_loaders_keys(write):
    schema = sweep_schema()
    doc = write(FULL)
    load_sweep(doc.path)  # the loader accepts every key of FULL ...
    keys = set(load_yaml_text(doc.text, doc.path))
    assert keys == SWEEP_KEYS  # ... which are all the keys it accepts
    assert set(schema["properties"]) == keys
    assert all(schema["properties"][k]["description"] for k in keys)
    defs = schema["$defs"]
    axis_keys = {k for name, d in defs.items() if name.startswith("axis.")
                 for k in d["properties"]}
    assert axis_keys == {k for keys in AXIS_KEYS.values() for k in keys}
    kinds = {k for branch in defs["metric"]["anyOf"] for k in branch["required"]}
    assert kinds == set(GENERIC_METRICS) | {"metric"}
    assert set(defs["limit"]["properties"]) == set(LIMIT_KEYS)
    assert set(defs["limit.table"]["properties"]) == set(TABLE_KEYS)
    assert defs["limit.table"]["required"] == list(TABLE_KEYS)  # the loader needs all three
    assert set(schema["properties"]["save"]["properties"]) == set(SAVE_KEYS)


def test_full_file_validates_and_mistakes_do_not(write):
    schema = sweep_schema()
    good = load_yaml_text(write(FULL).text, "s.yaml")
    assert schema_kit.check(good, schema) == []
    for bad_text in (FULL.replace("design: random", "design: grid"),       # grid: no samples
                     FULL.replace("seed: 7", "sede: 7"),                   # unknown key
                     FULL.replace("{max: cable", "{mx: cable"),            # unknown kind
                     FULL.replace("mcap: failed", "mcap: some"),           # bad mode
                     FULL.replace("column: low", "col: low")):             # table key
        doc = write(bad_text, "bad.yaml")
        assert schema_kit.check(load_yaml_text(doc.text, doc.path), schema), bad_text
        with pytest.raises(DiagramError):  # the loader refuses it too
            load_sweep(doc.path)
    lhs_choice = FULL.replace("design: random", "design: lhs")
    assert schema_kit.check(load_yaml_text(write(lhs_choice, "lhs.yaml").text, "x"), schema)
