"""Subsystems: files with ``ports`` flattened into block paths like ``osc/mass``.

The reference for the numbers is the same model written flat: flattening must not change a
single operation, so the results are compared bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.errors import DiagramError, PortError

# A damped oscillator driven through its input port `force` (net = force - k x - c v).
_OSC = """
    version: 1
    parameters:
      k: 100 N/m
      c: 2 N*s/m
      m: 1 kg
    blocks:
      - {id: mass, type: mass, params: {m: $m}, initial: {x: 0.1 m}}
      - {id: spring, type: spring, params: {k: $k}}
      - {id: damper, type: damper, params: {c: $c}}
      - {id: net, type: sum, params: {signs: "+--", unit: N}}
    connections:
      - {from: mass.x, to: spring.x}
      - {from: mass.v, to: damper.v}
      - {from: spring.force, to: net.in2}
      - {from: damper.force, to: net.in3}
      - {from: net.y, to: mass.force}
    ports:
      inputs: {force: net.in1}
      outputs: {x: mass.x, v: mass.v}
"""

_PARENT = """
    version: 1
    blocks:
      - {id: push, type: step, params: {time: 50 ms, after: 3 N, unit: N}}
      - {id: probe, type: gain, params: {k: 2, unit: m}}
    subsystems:
      - id: osc
        file: parts/osc.yaml
        parameters: {k: 200 N/m}
        params: {mass.m: 2 kg}
    connections:
      - {from: push.y, to: osc.force}
      - {from: osc.x, to: probe.u}
    aliases:
      position: osc.x
    simulation: {t_end: 0.2 s, dt: 1 ms}
"""

_FLAT = """
    version: 1
    blocks:
      - {id: push, type: step, params: {time: 50 ms, after: 3 N, unit: N}}
      - {id: probe, type: gain, params: {k: 2, unit: m}}
      - {id: mass, type: mass, params: {m: 2 kg}, initial: {x: 0.1 m}}
      - {id: spring, type: spring, params: {k: 200 N/m}}
      - {id: damper, type: damper, params: {c: 2 N*s/m}}
      - {id: net, type: sum, params: {signs: "+--", unit: N}}
    connections:
      - {from: mass.x, to: spring.x}
      - {from: mass.v, to: damper.v}
      - {from: spring.force, to: net.in2}
      - {from: damper.force, to: net.in3}
      - {from: net.y, to: mass.force}
      - {from: push.y, to: net.in1}
      - {from: mass.x, to: probe.u}
    simulation: {t_end: 0.2 s, dt: 1 ms}
"""


@pytest.fixture
def parent(files):
    files.write("parts/osc.yaml", _OSC)
    return files.write("d.yaml", _PARENT)


def test_flattens_to_paths(parent):
    spec = rastflow.load_diagram(parent.path)
    assert sorted(b.path for b in spec.blocks) == [
        "osc/damper", "osc/mass", "osc/net", "osc/spring", "probe", "push"]
    conns = {(c.src, c.dst) for c in spec.connections}
    assert ("push.y", "osc/net.in1") in conns and ("osc/mass.x", "probe.u") in conns
    assert ("osc/mass.x", "osc/spring.x") in conns
    assert spec.aliases == {"position": "osc/mass.x"}


def test_block_locations_point_into_the_subsystem_file(parent):
    spec = rastflow.load_diagram(parent.path)
    mass = next(b for b in spec.blocks if b.path == "osc/mass")
    assert mass.loc.file.endswith("osc.yaml")


def test_parent_sets_parameters_and_block_params(parent):
    params = rastflow.load(parent.path).resolved_params
    assert params["osc/spring"]["k"] == 200.0   # subsystem parameter from the parent
    assert params["osc/mass"]["m"] == 2.0       # block parameter from the parent
    assert params["osc/damper"]["c"] == 2.0     # the subsystem's own default


def test_subsystem_gives_the_same_numbers_as_the_flat_diagram(parent, files):
    flat = files.write("flat.yaml", _FLAT)
    nested = rastflow.simulate(rastflow.load(parent.path))
    plain = rastflow.simulate(rastflow.load(flat.path))
    assert np.array_equal(nested.t_ns, plain.t_ns)
    for name in ("mass.x", "mass.v", "spring.force", "damper.force", "net.y"):
        assert np.array_equal(nested[f"osc/{name}"], plain[name]), name
    assert np.array_equal(nested["probe.y"], plain["probe.y"])
    assert np.array_equal(nested["osc.mass.x"], nested["osc/mass.x"])  # both spellings
    # and the run is not trivial: the step at 50 ms moves the mass off its free response
    assert np.ptp(plain["net.y"]) > 1.0


def test_two_instances_of_one_file_are_independent(files):
    files.write("osc.yaml", _OSC)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: zero, type: constant, params: {unit: N}}
        subsystems:
          - {id: left, file: osc.yaml, parameters: {k: 100 N/m}}
          - {id: right, file: osc.yaml, parameters: {k: 400 N/m}}
        connections:
          - {from: zero.y, to: [left.force, right.force]}
        simulation: {t_end: 0.3 s, dt: 1 ms}
    """)
    model = rastflow.load(doc.path)
    assert model.resolved_params["left/spring"]["k"] == 100.0
    assert model.resolved_params["right/spring"]["k"] == 400.0
    result = rastflow.simulate(model)
    # free responses from x0 = 0.1 m: omega_n = 10 and 20 rad/s, zeta = c/(2 sqrt(k m));
    # x(t) = x0 e^(-zeta wn t) (cos wd t + zeta wn / wd sin wd t). RK4's global error is
    # about x0 (wn h)^4 (wn t) / 120 = 8e-10 m for wn = 20 rad/s, h = 1 ms, t = 0.3 s
    # (observed 5e-10 m); atol = 1e-8 m is a tenfold margin that still catches a wrong k.
    t = result.t
    for sid, k in (("left", 100.0), ("right", 400.0)):
        wn = np.sqrt(k)
        zeta = 2.0 / (2.0 * np.sqrt(k))
        wd = wn * np.sqrt(1 - zeta ** 2)
        x = 0.1 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
        np.testing.assert_allclose(result[f"{sid}/mass.x"], x, rtol=0, atol=1e-8)


def test_port_fans_out_to_a_list_of_inputs(files):
    files.write("pair.yaml", """
        version: 1
        blocks:
          - {id: a, type: gain, params: {k: 2}}
          - {id: b, type: gain, params: {k: 3}}
          - {id: s, type: sum, params: {signs: "++"}}
        connections:
          - {from: a.y, to: s.in1}
          - {from: b.y, to: s.in2}
        ports:
          inputs: {u: [a.u, b.u]}
          outputs: {y: s.y}
    """)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant, params: {value: 1.5}}
        subsystems:
          - {id: pair, file: pair.yaml}
        connections:
          - {from: c.y, to: pair.u}
        simulation: {t_end: 1 ms, dt: 1 ms}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    assert result["pair/s.y"].tolist() == [7.5, 7.5]   # (2 + 3) * 1.5, exact in binary


def test_nested_subsystem_paths(files):
    files.write("osc.yaml", _OSC)
    files.write("inner/plant.yaml", """
        version: 1
        subsystems:
          - {id: osc, file: ../osc.yaml}
        ports:
          inputs: {force: osc.force}
          outputs: {x: osc.x}
    """)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: zero, type: constant, params: {unit: N}}
        subsystems:
          - {id: plant, file: inner/plant.yaml}
        connections:
          - {from: zero.y, to: plant.force}
    """)
    spec = rastflow.load_diagram(doc.path)
    assert "plant/osc/mass" in {b.path for b in spec.blocks}
    assert ("zero.y", "plant/osc/net.in1") in {(c.src, c.dst) for c in spec.connections}


# -- errors -----------------------------------------------------------------------------


def test_unknown_subsystem_input_with_did_you_mean(files):
    files.write("parts/osc.yaml", _OSC)
    doc = files.write("d.yaml", _PARENT.replace("to: osc.force", "to: osc.forc"))
    with raises_at(DiagramError, doc.at("osc.forc"), "`osc`", "`forc`",
                   "did you mean `force`?"):
        rastflow.load(doc.path)


def test_unknown_subsystem_output_with_did_you_mean(files):
    files.write("parts/osc.yaml", _OSC)
    doc = files.write("d.yaml", _PARENT.replace("from: osc.x", "from: osc.xx"))
    with raises_at(DiagramError, doc.at("osc.xx"), "`osc`", "`xx`", "did you mean `x`?"):
        rastflow.load(doc.path)


def test_unconnected_subsystem_input_names_the_inner_port(files):
    osc = files.write("osc.yaml", _OSC)
    doc = files.write("d.yaml", "version: 1\nsubsystems:\n  - {id: osc, file: osc.yaml}\n")
    with raises_at(PortError, osc.at("{id: net"), "`osc/net.in1`", "not connected"):
        rastflow.load(doc.path)


def test_subsystem_port_naming_an_unknown_block(files):
    sub = files.write("s.yaml", """
        version: 1
        blocks:
          - {id: g, type: gain}
        ports:
          inputs: {u: gg.u}
    """)
    doc = files.write("d.yaml", "version: 1\nsubsystems:\n  - {id: s, file: s.yaml}\n")
    with raises_at(DiagramError, sub.at("gg.u"), "`gg`", "did you mean `g`?"):
        rastflow.load(doc.path)


_BAD_PORT_SUB = """
    version: 1
    blocks:
      - {id: g, type: gain}
    ports:
      inputs: {u: g.uu, w: g.u}
      outputs: {y: g.y}
"""


def test_subsystem_port_naming_an_unknown_block_port(files):
    sub = files.write("s.yaml", _BAD_PORT_SUB)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
        subsystems:
          - {id: s, file: s.yaml}
        connections:
          - {from: c.y, to: s.w}
    """)
    with raises_at(PortError, sub.at("g.uu"), "`uu`"):
        rastflow.load(doc.path)


def test_subsystem_port_error_blames_the_subsystem_file(files):
    sub = files.write("s.yaml", _BAD_PORT_SUB)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
        subsystems:
          - {id: s, file: s.yaml}
        connections:
          - {from: c.y, to: s.u}
    """)
    with raises_at(PortError, sub.at("g.uu"), "`uu`"):
        rastflow.load(doc.path)


def test_unit_error_from_the_parent_blames_the_parent(files):
    files.write("osc.yaml", _OSC)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: zero, type: constant, params: {unit: N}}
        subsystems:
          - {id: osc, file: osc.yaml, parameters: {k: 3 m}}
        connections:
          - {from: zero.y, to: osc.force}
    """)
    with raises_at(DiagramError, doc.at("3 m"), "`osc/spring`", "`k`", "$k"):
        rastflow.load(doc.path)


def test_bad_value_from_the_parent_blames_the_parent(files):
    files.write("osc.yaml", _OSC)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: zero, type: constant, params: {unit: N}}
        subsystems:
          - {id: osc, file: osc.yaml, parameters: {m: -1 kg}}
        connections:
          - {from: zero.y, to: osc.force}
    """)
    with raises_at(DiagramError, doc.at("-1 kg"), "`osc/mass`", "`m`"):
        rastflow.load(doc.path)


def test_unknown_parameter_in_subsystem_entry(files):
    files.write("osc.yaml", _OSC)
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: osc, file: osc.yaml, parameters: {kk: 3}}
    """)
    with raises_at(DiagramError, doc.at("3}"), "`kk`", "`osc`", "did you mean `k`?"):
        rastflow.load(doc.path)


def test_unknown_block_param_in_subsystem_entry(files):
    files.write("osc.yaml", _OSC)
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: osc, file: osc.yaml, params: {mass.mm: 3}}
    """)
    with raises_at(DiagramError, doc.at("3}"), "`osc/mass`", "`mm`", "did you mean `m`?"):
        rastflow.load(doc.path)


def test_unknown_port_key_in_subsystem_file(files):
    sub = files.write("s.yaml", "version: 1\nports: {inputz: {}}\n")
    doc = files.write("d.yaml", "version: 1\nsubsystems:\n  - {id: s, file: s.yaml}\n")
    with raises_at(DiagramError, sub.at("inputz"), "`inputz`", "did you mean `inputs`?"):
        rastflow.load(doc.path)


# -- a subsystem's own parameters as names: params, with_params, batches, sweeps ------------


def test_params_lists_a_subsystems_parameters_with_their_uses(parent):
    from click.testing import CliRunner

    from rastflow.cli import main

    out = CliRunner().invoke(main, ["params", parent.path, "--set", "osc.c=3 N*s/m"])
    assert out.exit_code == 0, out.output
    section = out.output.split("subsystem parameters:")[1].split("block parameters:")[0]
    rows = {line.split()[0]: line for line in section.splitlines()[2:] if line.strip()}
    assert "200 N/m" in rows["osc.k"] and "used by osc.spring.k" in rows["osc.k"]
    assert "overridden at" in rows["osc.k"]                      # the parent's entry
    assert "3 N*s/m" in rows["osc.c"] and "command line" in rows["osc.c"]
    # the parent sets mass.m itself, so nothing reads the subsystem's `m`: not shown
    assert "osc.m" not in rows and "(1 more: " in section


def test_a_parameter_passed_down_is_listed_under_the_one_it_comes_from(files):
    from rastflow.views.params import parameter_rows, parameter_text

    model = rastflow.load(_passing(files).path)
    rows = {r["name"]: r for r in parameter_rows(model)}
    assert rows["a.k"]["from"] == ["stiff"] and rows["stiff"]["used_by"] == ["a.spring.k"]
    assert rows["o.osc.k"]["from"] == ["o.kk"]
    text = parameter_text(model, list(rows.values()))
    assert "a.k " not in text and "o.osc.k " not in text
    assert " more: passed down from another parameter" in text


def test_with_params_and_batches_take_a_subsystems_parameter_as_a_reload_does(parent):
    model = rastflow.load(parent.path)
    reload = rastflow.simulate(rastflow.load(parent.path, overrides=["osc.k=300 N/m"]))
    variant = rastflow.with_params(model, {"osc.k": "300 N/m"})
    assert variant.resolved_params["osc/spring"]["k"] == 300.0
    assert {p.name: p.value.raw for p in variant.spec.subsystem_parameters}["osc.k"] == \
        "300 N/m"
    assert np.array_equal(rastflow.simulate(variant).values, reload.values)
    batch = rastflow.simulate_batch(model, {"osc.k": ["300 N/m", "200 N/m"]})
    assert np.array_equal(batch["osc/mass.x"][0], reload["osc/mass.x"])
    with pytest.raises(rastflow.RastflowError, match="did you mean `osc.k`"):
        rastflow.with_params(model, {"osc.kk": 1})


def _passing(files):
    """osc.yaml inside outer.yaml inside d.yaml, `stiff` passed down as osc's `k`, and
    outer's own `kk` as the inner oscillator's `k`."""
    files.write("parts/osc.yaml", _OSC)
    files.write("parts/outer.yaml", """
        version: 1
        parameters: {kk: 150 N/m}
        subsystems:
          - {id: osc, file: osc.yaml, parameters: {k: $kk}}
        ports:
          inputs: {force: osc.force}
    """)
    return files.write("d.yaml", """
        version: 1
        parameters: {stiff: 300 N/m}
        blocks:
          - {id: push, type: constant, params: {value: 1, unit: N}}
        subsystems:
          - {id: a, file: parts/osc.yaml, parameters: {k: $stiff}}
          - {id: o, file: parts/outer.yaml}
        connections:
          - {from: push.y, to: [a.force, o.force]}
        simulation: {t_end: 0.2 s, dt: 1 ms}
    """)


def test_the_more_specific_name_wins_in_either_order_as_on_a_reload(files):
    doc = _passing(files)
    model = rastflow.load(doc.path)
    reload = rastflow.load(doc.path, overrides=["stiff=111 N/m", "a.k=222 N/m",
                                                "o.osc.k=333 N/m", "o.kk=444 N/m"])
    given = {"a.k": "222 N/m", "stiff": "111 N/m", "o.osc.k": "333 N/m", "o.kk": "444 N/m"}
    for values in (given, dict(reversed(list(given.items())))):
        variant = rastflow.with_params(model, values)
        assert all(np.array_equal(a, b) for a, b in zip(variant.env_template,
                                                        reload.env_template, strict=True))
        assert variant.resolved_params["a/spring"]["k"] == 222.0
        assert variant.resolved_params["o/osc/spring"]["k"] == 333.0
        assert {p.name: p.value.raw for p in variant.spec.subsystem_parameters} == \
            {p.name: p.value.raw for p in reload.spec.subsystem_parameters}
    # block.param beats both; and what a set parameter is passed down to follows it
    v = rastflow.with_params(model, {"a.spring.k": "5 N/m", "a.k": "6 N/m"})
    assert v.resolved_params["a/spring"]["k"] == 5.0
    v = rastflow.with_params(model, {"o.kk": "444 N/m"})
    assert {p.name: p.value.raw for p in v.spec.subsystem_parameters}["o.osc.k"] == "444 N/m"
    batch = rastflow.simulate_batch(model, [{"stiff": "111 N/m", "a.k": "222 N/m"}])
    assert np.array_equal(batch["a/mass.x"][0], rastflow.simulate(reload)["a/mass.x"])


def test_a_parameter_that_nothing_reads_is_said_so(files):
    # the block parameter set itself, the subsystem's `m` reaches nothing (no "did you
    # mean `a.m`?" for `a.m`)
    model = rastflow.load(_passing(files).path, overrides=["a.mass.m=2 kg"])
    with pytest.raises(rastflow.RastflowError) as info:
        rastflow.with_params(model, {"a.m": "3 kg"})
    assert "`a.m` is a parameter that no numeric block parameter or initial state reads" \
        in str(info.value) and "did you mean" not in str(info.value)


def test_params_says_where_every_subsystem_parameter_went(files):
    from rastflow.views.params import parameter_rows, parameter_text

    doc = _passing(files)
    model = rastflow.load(doc.path, overrides=["o.osc.c=4 N*s/m"])
    text = parameter_text(model, parameter_rows(model))
    section = text.split("subsystem parameters:")[1].split("block parameters:")[0]
    assert "o.kk " in section and "used by o.osc.spring.k" in section
    assert "o.osc.c " in section and "command line" in section
    assert "a.k " not in section and " more: passed down from another parameter" in section


def test_a_case_slip_in_a_subsystem_parameter_is_named(files):
    doc = _passing(files)
    model = rastflow.load(doc.path)
    with pytest.raises(rastflow.RastflowError, match="did you mean `a.k`"):
        rastflow.with_params(model, {"a.K": 1.0})
    with pytest.raises(DiagramError, match="did you mean `k`"):
        rastflow.load(doc.path, overrides=["a.K=1"])
    batch = rastflow.simulate_batch(model, {"a.k": ["100 N/m"]})
    with pytest.raises(TypeError, match="indexed by signal name"):
        batch[0]


def test_a_set_parameter_that_no_block_reads_is_noted(files):
    doc = _passing(files)
    spec = rastflow.load_diagram(doc.path, ["a.mass.m=2 kg", "a.m=3 kg", "stiff=200 N/m"])
    unread = [n for n in spec.notes if "no block reads" in n]
    assert unread == ["command line (--set a.m=3 kg): no block reads `a.m` (nothing uses `$m` "
                      "there); the run is as without it"]
    # a parameter that chooses a subsystem's file is read, by the choice
    files.write("parts/osc2.yaml", _OSC)
    picked = files.write("p.yaml", """
        version: 1
        parameters: {which: parts/osc.yaml}
        blocks:
          - {id: push, type: constant, params: {value: 1, unit: N}}
        subsystems:
          - {id: s, file: $which}
        connections:
          - {from: push.y, to: s.force}
    """)
    spec = rastflow.load_diagram(picked.path, ["which=parts/osc2.yaml"])
    assert not [n for n in spec.notes if "no block reads" in n]
