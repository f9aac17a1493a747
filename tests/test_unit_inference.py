"""Units along wires (issue 17 item 4b): ports declared ``?`` take the unit wires and the
blocks' unit rules give them, so a diagram of generic blocks is checked as far as its
units allow; mismatches are located errors naming both origins, inferred units are logged,
and ``check`` lists the wires left unresolved."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

import rastflow
from rastflow.errors import UnitError


def diagram(files, blocks: str, connections: str, name: str = "d.yaml"):
    return files.write(name, f"""
        version: 1
        blocks:
{blocks}
        connections:
{connections}
        simulation: {{solver: rk4, dt: 10 ms, t_end: 0.1 s}}
    """)


MASS = "          - {id: m, type: mass, params: {m: 1 kg}}\n"


def spring_gain(files):
    """0.01 m through a gain of k = 400 N/m into the mass's force."""
    return diagram(files, """
          - {id: x, type: constant, params: {value: 0.01, unit: m}}
          - {id: k, type: gain, params: {k: 400 N/m}}
""" + MASS, """
          - {from: x.y, to: k.u}
          - {from: k.y, to: m.force}
""")


def test_a_sum_of_a_force_and_a_length_is_refused_at_the_sum(files):
    doc = diagram(files, """
          - {id: f, type: constant, params: {value: 2, unit: N}}
          - {id: x, type: constant, params: {value: 1, unit: m}}
          - {id: net, type: sum, params: {signs: "+-"}}
""" + MASS, """
          - {from: f.y, to: net.in1}
          - {from: x.y, to: net.in2}
          - {from: net.y, to: m.force}
""")
    with pytest.raises(UnitError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert text.startswith(doc.at("{id: net"))
    for part in ("block `net` (sum)", "`in1`, `in2`, `y` carry one unit", "(m)", "N"):
        assert part in text, text
    assert "\n" not in text


def test_a_gain_with_a_unit_carries_it_through(files):
    """k = 400 N/m on a length: N, which the mass takes; the gain's output is logged in N."""
    doc = spring_gain(files)
    model = rastflow.load(doc.path)
    assert model.signal("k.y").unit == "N"
    r = rastflow.simulate(model)
    assert r.unit("k.y") == "N" and r["k.y"][0] == pytest.approx(4.0)
    assert model.unresolved_units == ()


def test_a_gain_with_the_wrong_unit_is_refused(files):
    doc = diagram(files, """
          - {id: v, type: constant, params: {value: 1, unit: m/s}}
          - {id: k, type: gain, params: {k: 400 N/m}}
""" + MASS, """
          - {from: v.y, to: k.u}
          - {from: k.y, to: m.force}
""")
    with pytest.raises(UnitError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert "block `k` (gain)" in text and "N/s" in text.replace("N*s/m/s", "N/s") or \
        "kg/s" in text, text
    assert "`m.force` (N)" in text


def test_a_plain_gain_is_a_unit_conversion_and_carries_nothing(files):
    """k = 1000 from kN-as-number to N: no error, and nothing checked across it."""
    doc = diagram(files, """
          - {id: x, type: constant, params: {value: 1, unit: m}}
          - {id: k, type: gain, params: {k: 1000}}
""" + MASS, """
          - {from: x.y, to: k.u}
          - {from: k.y, to: m.force}
""")
    model = rastflow.load(doc.path)
    assert model.signal("k.y").unit == "N"       # from the wire to the mass


def test_an_integrator_multiplies_by_seconds_both_ways(files):
    """Forward: a rate in m/s integrates to m, refused on a force port. Backward: a spring's
    x (m) downstream makes the integrator's input, and the source before it, m/s."""
    bad = diagram(files, """
          - {id: v, type: constant, params: {value: 1, unit: m/s}}
          - {id: i, type: integrator}
""" + MASS, """
          - {from: v.y, to: i.u}
          - {from: i.y, to: m.force}
""")
    with pytest.raises(UnitError, match="block `i` .integrator.: `i.y` works out as m"):
        rastflow.load(bad.path)
    good = diagram(files, """
          - {id: v, type: constant, params: {value: 1}}
          - {id: i, type: integrator}
          - {id: s, type: spring, params: {k: 100 N/m}}
""", """
          - {from: v.y, to: i.u}
          - {from: i.y, to: s.x}
""", name="good.yaml")
    model = rastflow.load(good.path)
    assert model.signal("v.y").unit == "m/s"
    assert model.signal("i.y").unit == "m"


def test_a_sum_is_resolved_from_what_it_drives(files):
    doc = diagram(files, """
          - {id: a, type: step, params: {time: 0, after: 1}}
          - {id: b, type: constant, params: {value: 2}}
          - {id: net, type: sum}
""" + MASS, """
          - {from: a.y, to: net.in1}
          - {from: b.y, to: net.in2}
          - {from: net.y, to: m.force}
""")
    model = rastflow.load(doc.path)
    assert {model.signal(n).unit for n in ("a.y", "b.y", "net.y")} == {"N"}
    r = rastflow.simulate(model)
    assert r.unit("a.y") == "N"


def test_products_and_quotients_compose_units(files):
    """A force times a speed is a power; over a force again, a speed."""
    doc = diagram(files, """
          - {id: f, type: constant, params: {value: 2, unit: N}}
          - {id: v, type: constant, params: {value: 3, unit: m/s}}
          - {id: p, type: product}
          - {id: q, type: divide}
          - {id: i, type: integrator}
          - {id: s, type: spring, params: {k: 1 N/m}}
""", """
          - {from: f.y, to: p.in1}
          - {from: v.y, to: p.in2}
          - {from: p.y, to: q.num}
          - {from: f.y, to: q.den}
          - {from: q.y, to: i.u}
          - {from: i.y, to: s.x}
""")
    model = rastflow.load(doc.path)
    from rastflow.units import same_dimension

    assert same_dimension(model.signal("p.y").unit, "W")
    assert same_dimension(model.signal("q.y").unit, "m/s")
    wrong = files.write("w.yaml", doc.text.replace("to: q.den", "to: q.den_unused")
                        .replace("- {from: f.y, to: q.den_unused}",
                                 "- {from: v.y, to: q.den}"))
    with pytest.raises(UnitError, match="block `i` .integrator."):
        rastflow.load(wrong.path)           # N m/s / (m/s) = N integrated is not m


def test_an_expression_input_without_a_unit_is_checked_with_its_drivers(files):
    doc = diagram(files, """
          - {id: x, type: constant, params: {value: 1, unit: m}}
          - {id: e, type: expr, params: {expr: "x + 1", inputs: "x"}}
""", """
          - {from: x.y, to: e.x}
""")
    with pytest.raises(UnitError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert text.startswith(doc.at("{id: e,")) and "`x` in m" in text and "`expr`" in text
    ok = diagram(files, """
          - {id: x, type: constant, params: {value: 0.01, unit: m}}
          - {id: e, type: expr, params: {expr: "k*x", inputs: "x", k: 400 N/m}}
""" + MASS, """
          - {from: x.y, to: e.x}
          - {from: e.y, to: m.force}
""", name="ok.yaml")
    model = rastflow.load(ok.path)
    assert model.signal("e.y").unit in ("N", "kg*m/s**2")


def test_one_output_driving_two_units_is_refused_at_the_second_wire(files):
    doc = diagram(files, """
          - {id: c, type: constant, params: {value: 1}}
          - {id: s, type: spring, params: {k: 1 N/m}}
""" + MASS, """
          - {from: c.y, to: m.force}
          - {from: c.y, to: s.x}
""")
    with pytest.raises(UnitError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert text.startswith(f"{doc.path}:{doc.line_of('to: s.x')}:")
    assert "`c.y -> s.x`: `c.y` carries N (as `m.force` (N) says) but `s.x` expects m" in text


def test_check_lists_the_wires_left_unresolved(files):
    """Nothing pins the chain constant -> plain gain -> sum -> plain gain: listed, not
    checked; the mass's side is resolved."""
    doc = diagram(files, """
          - {id: c, type: constant, params: {value: 1}}
          - {id: g, type: gain, params: {k: 2}}
          - {id: net, type: sum, params: {signs: "+"}}
          - {id: h, type: gain, params: {k: 3}}
""" + MASS, """
          - {from: c.y, to: g.u}
          - {from: g.y, to: net.in1}
          - {from: net.y, to: h.u}
          - {from: h.y, to: m.force}
""")
    model = rastflow.load(doc.path)
    assert model.unresolved_units == ("c.y -> g.u", "g.y -> net.in1", "net.y -> h.u")
    from rastflow.cli import main

    runner = CliRunner()
    text = runner.invoke(main, ["check", doc.path]).output
    assert "3 wires without a unit" in text and "c.y -> g.u" in text
    info = json.loads(runner.invoke(main, ["check", doc.path, "--json"]).output)
    assert info["unresolved_units"] == ["c.y -> g.u", "g.y -> net.in1", "net.y -> h.u"]


def test_a_gain_with_a_unit_is_set_in_place_in_its_unit(files):
    doc = spring_gain(files)
    model = rastflow.load(doc.path)
    new = rastflow.with_params(model, {"k.k": "0.5 kN/m"})
    assert rastflow.simulate(new)["k.y"][0] == pytest.approx(5.0)
    with pytest.raises(rastflow.RastflowError, match="N/m"):
        rastflow.with_params(model, {"k.k": "3 m"})
    reloaded = rastflow.load(doc.path, overrides=["k.k=500 N/m"])
    assert rastflow.simulate(reloaded)["k.y"][0] == pytest.approx(5.0)


def test_a_unit_that_is_not_si_is_refused_not_carried_through(files):
    """Ports carry SI values: a constant declared in kN reaching a product would be carried
    through as if it were N (a value 1000x off); a gain's k_unit must be SI too."""
    doc = diagram(files, """
          - {id: f, type: constant, params: {value: 0.4, unit: kN}}
          - {id: one, type: constant, params: {value: 1}}
          - {id: p, type: product}
""" + MASS, """
          - {from: f.y, to: p.in1}
          - {from: one.y, to: p.in2}
          - {from: p.y, to: m.force}
""")
    with pytest.raises(UnitError, match="`in1` is in kN, which is not an SI unit"):
        rastflow.load(doc.path)
    gain = diagram(files, """
          - {id: x, type: constant, params: {value: 0.01, unit: m}}
          - {id: k, type: gain, params: {k: 0.4, k_unit: kN/m}}
""" + MASS, """
          - {from: x.y, to: k.u}
          - {from: k.y, to: m.force}
""", name="g.yaml")
    with pytest.raises(rastflow.RastflowError, match="`k_unit` must be an SI unit"):
        rastflow.load(gain.path)


def test_an_integrator_mismatch_says_what_it_multiplies(files):
    doc = diagram(files, """
          - {id: v, type: integrator, params: {unit: "1"}}
          - {id: x, type: integrator, params: {unit: "1"}}
          - {id: neg, type: gain, params: {k: -1}}
""", """
          - {from: v.y, to: x.u}
          - {from: x.y, to: neg.u}
          - {from: neg.y, to: v.u}
""")
    with pytest.raises(UnitError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert "`x.y` works out as s (`u` (1) times s), but it is declared 1" in text, text


def test_a_run_recorded_before_the_check_replays_as_it_ran(files, tmp_path):
    """x'' = -x with every port in 1 (dimensionally wrong, accepted before units were
    inferred): recorded without the check, the replay goes past it with a note and
    reproduces the signals bit for bit."""
    import numpy as np

    from rastflow.views.replay import replay

    doc = diagram(files, """
          - {id: v, type: integrator, params: {unit: "1"}}
          - {id: x, type: integrator, params: {unit: "1"}, initial: {x: 1}}
          - {id: neg, type: gain, params: {k: -1}}
""", """
          - {from: v.y, to: x.u}
          - {from: x.y, to: neg.u}
          - {from: neg.y, to: v.u}
""")
    with pytest.raises(UnitError):
        rastflow.load(doc.path)
    model = rastflow.load(doc.path, check_units=False)
    assert "works out as s" in model.unit_check_skipped
    run = str(tmp_path / "old.mcap")
    rastflow.simulate(model, out=run)
    report = replay(run, str(tmp_path / "again.mcap"))
    assert report.identical
    assert any("unit check" in n for n in report.notes)
    a, b = rastflow.read_mcap(run), rastflow.read_mcap(str(tmp_path / "again.mcap"))
    assert np.array_equal(a["x.y"], b["x.y"])
