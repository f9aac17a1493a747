"""``--set``-style overrides through ``rastflow.load(path, overrides=[...])``.

Targets: ``NAME`` (a diagram parameter: every use changes), ``block.param``,
``sub.block.param``, ``sub.NAME`` (a subsystem's diagram parameter), ``simulation.key`` and
``simulation.log.key``. Unknown targets are errors with a did-you-mean, located at the
override (``command line (--set TEXT)``).
"""

from __future__ import annotations

import os

import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.errors import CompileError, DiagramError

EXAMPLE = os.path.join(os.path.dirname(__file__), os.pardir, "diagrams", "examples",
                       "mass_spring_damper.yaml")

_SPRINGS = """
    version: 1
    parameters:
      k: 100 N/m
      m: 2 kg
    blocks:
      - {id: mass, type: mass, params: {m: $m}, initial: {x: 0.1 m}}
      - {id: spring, type: spring, params: {k: $k}}
      - {id: spring2, type: spring, params: {k: $k}}
      - {id: net, type: sum, params: {signs: "--", unit: N}}
    connections:
      - {from: mass.x, to: [spring.x, spring2.x]}
      - {from: spring.force, to: net.in1}
      - {from: spring2.force, to: net.in2}
      - {from: net.y, to: mass.force}
    simulation: {t_end: 10 ms, dt: 1 ms}
"""

_OSC = """
    version: 1
    parameters:
      k: 100 N/m
      m: 1 kg
    blocks:
      - {id: mass, type: mass, params: {m: $m}}
      - {id: spring, type: spring, params: {k: $k}}
      - {id: net, type: sum, params: {signs: "+-", unit: N}}
    connections:
      - {from: mass.x, to: spring.x}
      - {from: spring.force, to: net.in2}
      - {from: net.y, to: mass.force}
    ports:
      inputs: {force: net.in1}
      outputs: {x: mass.x}
"""

_PARENT = """
    version: 1
    blocks:
      - {id: push, type: constant, params: {value: 1, unit: N}}
    subsystems:
      - {id: osc, file: osc.yaml, parameters: {k: 200 N/m}}
    connections:
      - {from: push.y, to: osc.force}
    simulation: {t_end: 10 ms, dt: 1 ms}
"""


@pytest.fixture
def springs(files):
    return files.write("d.yaml", _SPRINGS)


@pytest.fixture
def parent(files):
    files.write("osc.yaml", _OSC)
    return files.write("d.yaml", _PARENT)


def test_no_override(springs):
    params = rastflow.load(springs.path).resolved_params
    assert params["spring"]["k"] == params["spring2"]["k"] == 100.0


def test_parameter_override_changes_every_use(springs):
    model = rastflow.load(springs.path, overrides=["k=250 N/m"])
    assert model.resolved_params["spring"]["k"] == 250.0
    assert model.resolved_params["spring2"]["k"] == 250.0
    assert {p.name: p.value.raw for p in model.spec.parameters}["k"] == "250 N/m"


def test_parameter_override_is_converted_against_the_field_unit(springs):
    model = rastflow.load(springs.path, overrides=["k=1 lbf/in"])
    # 1 lbf/in = 4.4482216152605 N / 0.0254 m; rel 1e-12 allows round-off only
    assert model.resolved_params["spring2"]["k"] == pytest.approx(4.4482216152605 / 0.0254,
                                                                  rel=1e-12)


def test_parameter_override_in_the_wrong_unit_blames_the_override(springs):
    with raises_at(CompileError, "command line (--set k=3 kg): ", "`k`", "[mass]"):
        rastflow.load(springs.path, overrides=["k=3 kg"])


def test_parameter_override_may_reference_another_parameter(files):
    doc = files.write("d.yaml", _SPRINGS.replace("m: 2 kg", "m: 2 kg\n      k_soft: 40 N/m"))
    model = rastflow.load(doc.path, overrides=["k=$k_soft"])
    assert model.resolved_params["spring"]["k"] == 40.0
    assert model.resolved_params["spring2"]["k"] == 40.0


def test_override_value_is_a_yaml_scalar(springs):
    model = rastflow.load(springs.path, overrides=["m=1e-3"])  # a float, not "1e-3"
    assert model.resolved_params["mass"]["m"] == 1e-3
    assert {p.name: p.value.raw for p in model.spec.parameters}["m"] == 1e-3


def test_block_parameter_override(springs):
    model = rastflow.load(springs.path, overrides=["spring.k=7 N/m"])
    assert model.resolved_params["spring"]["k"] == 7.0
    assert model.resolved_params["spring2"]["k"] == 100.0  # the other use keeps $k


def test_block_parameter_override_with_slash(springs):
    model = rastflow.load(springs.path, overrides=["spring/x_rest=5 mm"])
    assert model.resolved_params["spring"]["x_rest"] == pytest.approx(5e-3, rel=1e-12)


def test_later_override_wins(springs):
    model = rastflow.load(springs.path, overrides=["k=1", "k=2"])
    assert model.resolved_params["spring"]["k"] == 2.0


def test_simulation_overrides(springs):
    model = rastflow.load(springs.path, overrides=[
        "simulation.t_end=2 ms", "simulation.dt=0.5 ms", "simulation.log.rate=500 Hz",
        "simulation.log.signals=mass.x,net.y", "simulation.seed=7"])
    sim = model.simulation
    assert (sim["t_end"], sim["dt"], sim["log_rate"], sim["seed"]) == (2e-3, 5e-4, 500.0, 7)
    assert sim["log_signals"] == ("mass.x", "net.y")
    result = rastflow.simulate(model)
    assert result.t.tolist() == pytest.approx([0.0, 0.002], abs=1e-15)
    assert sorted(result.names) == ["mass.x", "net.y"]


def test_override_of_the_shipped_example():
    model = rastflow.load(EXAMPLE, overrides=["k=400 N/m", "simulation.t_end=1 ms"])
    assert model.resolved_params["spring"]["k"] == 400.0
    assert model.simulation["t_end"] == 1e-3
    assert model.spec.overrides == ("k=400 N/m", "simulation.t_end=1 ms")


def test_overrides_change_the_diagram_hash():
    plain = rastflow.load(EXAMPLE)
    assert rastflow.load(EXAMPLE).diagram_hash == plain.diagram_hash
    assert rastflow.load(EXAMPLE, overrides=["k=400 N/m"]).diagram_hash != plain.diagram_hash


# -- subsystems -------------------------------------------------------------------------


def test_subsystem_entry_parameters_reach_the_subsystem(parent):
    model = rastflow.load(parent.path)
    assert model.resolved_params["osc/spring"]["k"] == 200.0
    assert model.resolved_params["osc/mass"]["m"] == 1.0


def test_subsystem_parameter_override(parent):
    model = rastflow.load(parent.path, overrides=["osc.m=3 kg"])
    assert model.resolved_params["osc/mass"]["m"] == 3.0


def test_command_line_beats_the_subsystem_entry(parent):
    model = rastflow.load(parent.path, overrides=["osc.k=300 N/m"])
    assert model.resolved_params["osc/spring"]["k"] == 300.0


def test_subsystem_block_parameter_override(parent):
    model = rastflow.load(parent.path, overrides=["osc.spring.k=9 N/m", "osc/mass/m=4 kg"])
    assert model.resolved_params["osc/spring"]["k"] == 9.0
    assert model.resolved_params["osc/mass"]["m"] == 4.0


def test_nested_subsystem_overrides(files):
    files.write("osc.yaml", _OSC)
    files.write("plant.yaml", """
        version: 1
        subsystems:
          - {id: osc, file: osc.yaml}
        ports:
          inputs: {force: osc.force}
          outputs: {x: osc.x}
    """)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: push, type: constant, params: {value: 1, unit: N}}
        subsystems:
          - {id: plant, file: plant.yaml}
        connections:
          - {from: push.y, to: plant.force}
    """)
    model = rastflow.load(doc.path, overrides=["plant.osc.k=50 N/m", "plant.osc.mass.m=5 kg"])
    assert model.resolved_params["plant/osc/spring"]["k"] == 50.0
    assert model.resolved_params["plant/osc/mass"]["m"] == 5.0


# -- unknown targets --------------------------------------------------------------------


@pytest.mark.parametrize(("override", "words"), [
    ("kk=3", ("`kk`", "did you mean `k`?")),
    ("sprng.k=3", ("`sprng`", "did you mean `spring`?")),
    ("simulation.t_ned=3", ("`t_ned`", "t_end")),
    ("simulation.log.rat=3", ("`log.rat`", "log.rate")),
])
def test_unknown_target(springs, override, words):
    with raises_at(DiagramError, f"command line (--set {override}): ", *words):
        rastflow.load(springs.path, overrides=[override])


def test_unknown_block_parameter_target(springs):
    with raises_at(CompileError, "command line (--set spring.kk=3): ", "`spring`", "`kk`",
                   "did you mean `k`?"):
        rastflow.load(springs.path, overrides=["spring.kk=3"])


def test_unknown_subsystem_parameter_target(parent):
    with raises_at(DiagramError, "command line (--set osc.kk=1): ", "`kk`", "`osc`",
                   "did you mean `k`?"):
        rastflow.load(parent.path, overrides=["osc.kk=1"])


def test_unknown_block_in_subsystem_target(parent):
    with raises_at(DiagramError, "command line (--set osc.sprign.k=1): ", "`sprign`",
                   "did you mean `spring`?"):
        rastflow.load(parent.path, overrides=["osc.sprign.k=1"])


def test_too_long_block_target_is_explained(springs):
    with pytest.raises(DiagramError) as info:
        rastflow.load(springs.path, overrides=["spring.k.z=3"])
    assert "did you mean `spring`" not in str(info.value)


@pytest.mark.parametrize("override", ["k3", "=3", "a b=1", "3x=1", "a..b=1"])
def test_malformed_override(springs, override):
    with raises_at(DiagramError, f"command line (--set {override}): "):
        rastflow.load(springs.path, overrides=[override])


def test_override_with_invalid_yaml_value(springs):
    with raises_at(DiagramError, "command line (--set k=[1):", "invalid YAML"):
        rastflow.load(springs.path, overrides=["k=[1"])


def test_an_unknown_set_name_is_searched_in_the_meanings_of_what_parameters_set():
    """`cable_stiffness` is no parameter and near no name, but `k_f` sets the cable's
    `k_f`, "cable stiffness (EA / length)": the error names it."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    diagram = os.path.join(root, "diagrams", "secondary_control.yaml")
    with raises_at(DiagramError, "command line (--set cable_stiffness=1)",
                   "unknown diagram parameter `cable_stiffness`",
                   "did you mean `k_f` (by description)?", "rastflow params"):
        rastflow.load(diagram, ["cable_stiffness=1"])


# -- a bare number over a value written in another unit than SI ----------------------------

_IMPERIAL = """
    version: 1
    parameters:
      k: 0.5 lbf/in
      m: 2 kg
    blocks:
      - {id: mass, type: mass, params: {m: $m}, initial: {x: 0.1 m}}
      - {id: spring, type: spring, params: {k: $k, x_rest: 3 mm}}
      - {id: net, type: sum, params: {signs: "-", unit: N}}
    connections:
      - {from: mass.x, to: spring.x}
      - {from: spring.force, to: net.in1}
      - {from: net.y, to: mass.force}
    simulation: {t_end: 10 ms, dt: 1 ms}
"""


def test_a_bare_number_over_a_value_in_lbf_is_noted_and_read_in_si(files):
    doc = files.write("d.yaml", _IMPERIAL)
    model = rastflow.load(doc.path, overrides=["k=80", "spring.x_rest=0.004"])
    assert model.resolved_params["spring"]["k"] == 80.0           # SI, as documented
    assert model.resolved_params["spring"]["x_rest"] == 0.004
    assert model.spec.notes == (
        'command line (--set k=80): a number without a unit is read in SI units (here 80 = '
        '0.4568 lbf/in; not in lbf/in, as the diagram writes `k`); write "k=80 lbf/in" if '
        'lbf/in was meant',
        'command line (--set spring.x_rest=0.004): a number without a unit is read in SI '
        'units (here 0.004 = 4 mm; not in mm, as the diagram writes `spring.x_rest`); write '
        '"spring.x_rest=0.004 mm" if mm was meant')


def test_the_note_is_for_the_last_override_and_against_the_diagrams_value(files):
    doc = files.write("d.yaml", _IMPERIAL)
    # a later override with a unit wins: no note for the bare 80 it replaced
    assert rastflow.load(doc.path, overrides=["k=80", "k=1 lbf/in"]).spec.notes == ()
    assert rastflow.load(doc.path, overrides=["spring.x_rest=0.004",
                                              "spring.x_rest=4 mm"]).spec.notes == ()
    # the user's own earlier `3 lb` is not what the diagram writes (kg, SI)
    assert rastflow.load(doc.path, overrides=["m=3 lb", "m=3"]).spec.notes == ()
    notes = rastflow.load(doc.path, overrides=["k=1 N/m", "k=80"]).spec.notes
    assert len(notes) == 1 and "--set k=80" in notes[0] and "lbf/in" in notes[0]


def test_the_note_follows_a_parameter_reference(files):
    doc = files.write("d.yaml", _IMPERIAL.replace("k: 0.5 lbf/in", "k: $k_nom\n      "
                                                  "k_nom: 0.5 lbf/in"))
    notes = rastflow.load(doc.path, overrides=["k=80"]).spec.notes
    assert len(notes) == 1 and "not in lbf/in, as the diagram writes `k`" in notes[0]


def test_a_bare_number_over_a_simulation_setting_in_ms_is_noted(files):
    doc = files.write("d.yaml", _IMPERIAL)
    model = rastflow.load(doc.path, overrides=["simulation.dt=0.0005", "simulation.t_end=20 ms",
                                              "simulation.seed=3"])
    assert model.simulation["dt"] == 0.0005
    assert model.spec.notes == (
        'command line (--set simulation.dt=0.0005): a number without a unit is read in SI '
        'units (here 0.0005 = 0.5 ms; not in ms, as the diagram writes `simulation.dt`); write '
        '"simulation.dt=0.0005 ms" if ms was meant',)


@pytest.mark.parametrize("override", ["k=3 lbf/in", "m=3", "k=$k2", "spring.k=2 N/m"])
def test_no_note_for_a_unit_an_si_value_or_a_reference(files, override):
    doc = files.write("d.yaml", _IMPERIAL.replace("m: 2 kg", "m: 2 kg\n      k2: 7 N/m"))
    assert rastflow.load(doc.path, overrides=[override]).spec.notes == ()
    assert rastflow.load(doc.path).spec.notes == ()


def test_the_note_is_for_what_was_typed_not_what_reaches_a_subsystem(files):
    """``k=300`` over the parent's ``k`` (written in SI) reaches the subsystem's ``k``,
    which its own file writes in lbf/in: no note, the user's value replaced an SI one."""
    files.write("osc.yaml", _OSC.replace("k: 100 N/m", "k: 0.5 lbf/in"))
    doc = files.write("d.yaml", _PARENT.replace("blocks:", "parameters:\n      k: 200 N/m\n"
                                                "    blocks:", 1)
                      .replace("parameters: {k: 200 N/m}", "parameters: {k: $k}"))
    assert rastflow.load(doc.path, overrides=["k=300"]).spec.notes == ()
    notes = rastflow.load(doc.path, overrides=["osc.k=300"]).spec.notes
    assert notes == ()          # the entry's $k (N/m) is what the override replaces
    files.write("osc.yaml", _OSC.replace("k: 100 N/m", "k: 0.5 lbf/in"))
    doc2 = files.write("d2.yaml", _PARENT.replace("parameters: {k: 200 N/m}", ""))
    notes = rastflow.load(doc2.path, overrides=["osc.k=300"]).spec.notes
    assert len(notes) == 1 and "lbf/in, as the diagram writes `osc.k`" in notes[0]
