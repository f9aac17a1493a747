"""Errors of the diagram stage (YAML -> DiagramSpec): each names file, line, column and item.

Every test writes a small diagram, loads it and checks that ``str(exc)`` starts with the
``path:line:col:`` of the offending text and names the offending key, id or reference.
"""

from __future__ import annotations

import os

import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.errors import DiagramError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# -- version and top-level keys ---------------------------------------------------------


def test_missing_version(files):
    doc = files.write("d.yaml", "name: x\nblocks: []\n")
    with raises_at(DiagramError, f"{doc.path}:1:1: ", "`version: 1`"):
        rastflow.load_diagram(doc.path)


@pytest.mark.parametrize("version", ["2", '"1"', "0", "1.5"])
def test_wrong_version(files, version):
    doc = files.write("d.yaml", f"version: {version}\nblocks: []\n")
    with raises_at(DiagramError, doc.at(version), "version", "version 1") as info:
        rastflow.load_diagram(doc.path)
    assert info.value.key == "version"


def test_boolean_version_is_refused(files):
    doc = files.write("d.yaml", "version: true\nblocks: []\n")
    with raises_at(DiagramError, doc.at("true"), "version"):
        rastflow.load_diagram(doc.path)


def test_unknown_top_level_key_with_did_you_mean(files):
    doc = files.write("d.yaml", "version: 1\nblokcs: []\n")
    with raises_at(DiagramError, doc.at("blokcs"), "`blokcs`", "did you mean `blocks`?") as info:
        rastflow.load_diagram(doc.path)
    assert info.value.key == "blokcs"


def test_unknown_top_level_key_lists_allowed_keys(files):
    doc = files.write("d.yaml", "version: 1\nzzz: 1\n")
    with raises_at(DiagramError, doc.at("zzz"), "`zzz`", "allowed:", "connections"):
        rastflow.load_diagram(doc.path)


def test_a_sweep_file_given_as_a_diagram_says_so(files):
    doc = files.write("s.yaml", "version: 1\ndiagram: d.yaml\ndesign: grid\n"
                                "parameters:\n  k: {values: [1]}\n")
    with raises_at(DiagramError, doc.at("d.yaml"), "sweep file", "rastflow sweep"):
        rastflow.load_diagram(doc.path)


def test_a_scenario_file_given_as_a_diagram_says_so(files):
    doc = files.write("c.yaml", "version: 1\nname: c\nset:\n  k: 2 N/m\n")
    with raises_at(DiagramError, doc.at("k: 2"), "scenario file", "--scenario"):
        rastflow.load_diagram(doc.path)


# -- block entries ----------------------------------------------------------------------


def test_unknown_key_in_block_entry(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - id: a
            type: constant
            parms: {value: 1}
    """)
    with raises_at(DiagramError, doc.at("parms"), "`parms`", "block entry",
                   "did you mean `params`?"):
        rastflow.load_diagram(doc.path)


def test_block_without_id(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - type: constant
    """)
    with raises_at(DiagramError, doc.at("type"), "`id`"):
        rastflow.load_diagram(doc.path)


@pytest.mark.parametrize("bad_id", ["1abc", "a-b", "a.b", "'a/b'", "3"])
def test_block_id_must_be_a_name(files, bad_id):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n  - {{id: {bad_id}, type: gain}}\n")
    with raises_at(DiagramError, doc.at(bad_id), "id"):
        rastflow.load_diagram(doc.path)


def test_block_without_type(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - id: lonely
    """)
    with raises_at(DiagramError, doc.at("id: lonely"), "`lonely`", "`type`"):
        rastflow.load_diagram(doc.path)


def test_block_entry_must_be_a_mapping(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - foo\n")
    with raises_at(DiagramError, doc.at("foo"), "block entry", "mapping"):
        rastflow.load_diagram(doc.path)


def test_duplicate_block_id_names_both(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - id: twin
            type: constant
          - id: twin
            type: gain
    """)
    with raises_at(DiagramError, doc.at("twin", nth=2), "`twin`",
                   f"line {doc.line_of('twin')}"):
        rastflow.load_diagram(doc.path)


def test_block_and_subsystem_sharing_an_id(files):
    files.write("sub.yaml", "version: 1\n")
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: twin, type: constant}
        subsystems:
          - {id: twin, file: sub.yaml}
    """)
    with raises_at(DiagramError, doc.at("twin", nth=2), "`twin`"):
        rastflow.load_diagram(doc.path)


# -- parameters and references ----------------------------------------------------------


def test_unknown_reference_with_did_you_mean(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          stiffness: 3 N/m
        blocks:
          - {id: s, type: spring, params: {k: $stiffnes}}
    """)
    with raises_at(DiagramError, doc.at("$stiffnes"), "`$stiffnes`",
                   "did you mean `$stiffness`?"):
        rastflow.load_diagram(doc.path)


def test_unknown_reference_between_parameters(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          k_main: 3 N/m
          k_aux: $k_mian
    """)
    with raises_at(DiagramError, doc.at("$k_mian"), "`$k_mian`", "did you mean `$k_main`?"):
        rastflow.load_diagram(doc.path)


def test_reference_inside_a_string_is_refused(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          k: 3
        blocks:
          - {id: g, type: gain, params: {k: 2*$k}}
    """)
    with raises_at(DiagramError, doc.at("2*$k"), "2*$k", "whole value"):
        rastflow.load_diagram(doc.path)


def test_self_reference(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          a: $a
    """)
    with raises_at(DiagramError, doc.at("$a"), "`a`", "itself"):
        rastflow.load_diagram(doc.path)


def test_reference_cycle_is_an_error(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          a: $b
          b: $c
          c: $a
    """)
    with pytest.raises(DiagramError) as info:
        rastflow.load_diagram(doc.path)
    text = str(info.value)
    assert text.startswith(f"{doc.path}:{doc.line_of('c: $a')}:")
    assert "refers to itself" in text


def test_reference_cycle_lists_the_cycle(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          a: $b
          b: $c
          c: $a
    """)
    with raises_at(DiagramError, doc.at("$a"), "a -> b -> c -> a"):
        rastflow.load_diagram(doc.path)


def test_chained_references_resolve(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          base: 250 N/m
          k: $base
        blocks:
          - {id: s, type: spring, params: {k: $k}}
    """)
    spec = rastflow.load_diagram(doc.path)
    value = spec.blocks[0].params["k"]
    assert value.raw == "250 N/m"
    assert (value.loc.line, value.loc.col) == doc.pos("250 N/m")
    assert (value.used_at.line, value.used_at.col) == doc.pos("$k}")


def test_unknown_key_in_parameter_entry(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          k: {value: 1, sorce: datasheet}
    """)
    with raises_at(DiagramError, doc.at("sorce"), "`sorce`", "did you mean `source`?"):
        rastflow.load_diagram(doc.path)


def test_parameter_entry_without_value(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          k: {source: datasheet}
    """)
    with raises_at(DiagramError, doc.at("{source"), "`k`", "`value`"):
        rastflow.load_diagram(doc.path)


def test_mapping_as_a_block_parameter_value(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: g, type: gain, params: {k: {a: 1}}}
    """)
    with raises_at(DiagramError, doc.at("{a: 1}"), "number, string or list"):
        rastflow.load_diagram(doc.path)


# -- params files -----------------------------------------------------------------------


def test_missing_params_file(files):
    doc = files.write("d.yaml", "version: 1\nparams: [nope.yaml]\n")
    looked = os.path.join(os.path.dirname(doc.path), "nope.yaml")
    with raises_at(DiagramError, doc.at("nope.yaml"), "`nope.yaml`", "not found",
                   f"(looked for {looked}, relative to this file)"):
        rastflow.load_diagram(doc.path)


def test_params_file_with_unknown_key(files):
    pdoc = files.write("p.yaml", "version: 1\nparamters: {a: 1}\n")
    doc = files.write("d.yaml", "version: 1\nparams: [p.yaml]\n")
    with raises_at(DiagramError, pdoc.at("paramters"), "`paramters`",
                   "did you mean `parameters`?"):
        rastflow.load_diagram(doc.path)


def test_params_file_without_version(files):
    pdoc = files.write("p.yaml", "parameters: {a: 1}\n")
    doc = files.write("d.yaml", "version: 1\nparams: [p.yaml]\n")
    with raises_at(DiagramError, f"{pdoc.path}:1:1: ", "params file", "`version: 1`"):
        rastflow.load_diagram(doc.path)


def test_params_file_not_a_mapping(files):
    pdoc = files.write("p.yaml", "- 1\n")
    doc = files.write("d.yaml", "version: 1\nparams: [p.yaml]\n")
    with raises_at(DiagramError, f"{pdoc.path}:1:1: ", "params file", "mapping"):
        rastflow.load_diagram(doc.path)


def test_params_file_with_invalid_yaml(files):
    pdoc = files.write("p.yaml", "version: 1\nparameters: {a: 1\n")
    doc = files.write("d.yaml", "version: 1\nparams: [p.yaml]\n")
    with raises_at(DiagramError, f"{pdoc.path}:", "invalid YAML"):
        rastflow.load_diagram(doc.path)


def test_params_file_names_a_non_string(files):
    doc = files.write("d.yaml", "version: 1\nparams: [3]\n")
    with raises_at(DiagramError, doc.at("3]"), "`params`"):
        rastflow.load_diagram(doc.path)


def test_parameter_defined_in_file_and_inline(files):
    pdoc = files.write("p.yaml", "version: 1\nparameters: {k: 1}\n")
    doc = files.write("d.yaml", """
        version: 1
        params: [p.yaml]
        parameters:
          k: 2
    """)
    with raises_at(DiagramError, doc.at("k: 2"), "`k`", "twice", pdoc.path):
        rastflow.load_diagram(doc.path)


def test_params_file_values_and_precedence(files):
    files.write("p.yaml", """
        version: 1
        parameters:
          kk: {value: 5 N/m, source: datasheet}
        blocks:
          s: {x_rest: 3 mm, k: 1 N/m}
    """)
    doc = files.write("d.yaml", """
        version: 1
        params: p.yaml
        blocks:
          - {id: c, type: constant, params: {value: 1, unit: m}}
          - {id: s, type: spring, params: {k: $kk}}
        connections:
          - {from: c.y, to: s.x}
    """)
    model = rastflow.load(doc.path)
    # the block entry beats the params file; the params file fills what the entry omits
    assert model.resolved_params["s"] == {"k": 5.0, "x_rest": pytest.approx(3e-3, rel=1e-12)}
    model = rastflow.load(doc.path, overrides=["s.k=7 N/m"])  # and --set beats both
    assert model.resolved_params["s"]["k"] == 7.0


# -- subsystem files --------------------------------------------------------------------


def test_missing_subsystem_file(files):
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: a, file: nope.yaml}
    """)
    with raises_at(DiagramError, doc.at("nope.yaml"), "`nope.yaml`", "not found"):
        rastflow.load_diagram(doc.path)


def test_subsystem_without_file(files):
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: a}
    """)
    with raises_at(DiagramError, doc.at("{id: a}"), "`a`", "file"):
        rastflow.load_diagram(doc.path)


def test_unknown_key_in_subsystem_entry(files):
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: a, fiel: x.yaml}
    """)
    with raises_at(DiagramError, doc.at("fiel"), "`fiel`", "did you mean `file`?"):
        rastflow.load_diagram(doc.path)


def test_subsystem_including_itself(files):
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: me, file: d.yaml}
    """)
    with raises_at(DiagramError, doc.at("d.yaml}"), "`me`", "includes itself"):
        rastflow.load_diagram(doc.path)


def test_subsystem_including_its_parent(files):
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: child, file: s.yaml}
    """)
    sdoc = files.write("s.yaml", """
        version: 1
        subsystems:
          - {id: back, file: d.yaml}
    """)
    with raises_at(DiagramError, sdoc.at("d.yaml}"), "`back`", "includes itself", "d.yaml",
                   "s.yaml"):
        rastflow.load_diagram(doc.path)


def test_subsystem_file_without_version(files):
    sdoc = files.write("s.yaml", "blocks: []\n")
    doc = files.write("d.yaml", "version: 1\nsubsystems:\n  - {id: a, file: s.yaml}\n")
    with raises_at(DiagramError, f"{sdoc.path}:1:1: ", "subsystem file", "`version: 1`"):
        rastflow.load_diagram(doc.path)


def test_subsystem_params_key_must_be_block_dot_param(files):
    files.write("s.yaml", "version: 1\nparameters: {k: 1}\n")
    doc = files.write("d.yaml", """
        version: 1
        subsystems:
          - {id: a, file: s.yaml, params: {k: 2}}
    """)
    with raises_at(DiagramError, doc.at("k: 2"), "block.param", "`parameters`"):
        rastflow.load_diagram(doc.path)


# -- connections ------------------------------------------------------------------------


def test_unknown_key_in_connection(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
          - {id: g, type: gain}
        connections:
          - {from: c.y, too: g.u}
    """)
    with raises_at(DiagramError, doc.at("too"), "`too`", "did you mean `to`?"):
        rastflow.load_diagram(doc.path)


def test_connection_without_to(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
        connections:
          - {from: c.y}
    """)
    with raises_at(DiagramError, doc.at("{from: c.y}"), "`to`"):
        rastflow.load_diagram(doc.path)


def test_endpoint_without_port(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
          - {id: g, type: gain}
        connections:
          - {from: c, to: g.u}
    """)
    with raises_at(DiagramError, doc.at("c, to"), "`c`", "block.port"):
        rastflow.load_diagram(doc.path)


@pytest.mark.parametrize("target", ["", '""'])
def test_an_empty_endpoint_is_named_empty(files, target):
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: c, type: constant}}
        connections:
          - {{from: c.y, to: {target}}}
    """)
    with pytest.raises(DiagramError) as info:
        rastflow.load_diagram(doc.path)
    assert str(info.value).startswith(f"{doc.path}:5:") and "the endpoint is empty" in \
        str(info.value) and "None" not in str(info.value)


def test_a_run_file_given_as_a_diagram_is_named(tmp_path):
    run = tmp_path / "run.mcap"
    rastflow.simulate(rastflow.load(os.path.join(ROOT, "diagrams", "examples",
                                                 "mass_spring_damper.yaml")),
                      t_end=0.01, out=str(run))
    with raises_at(DiagramError, f"{run}: ", "MCAP run file", "rastflow inspect"):
        rastflow.load_diagram(str(run))


def test_connection_to_unknown_block_with_did_you_mean(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant, params: {unit: m}}
          - {id: spring, type: spring}
        connections:
          - {from: c.y, to: sprign.x}
    """)
    with raises_at(DiagramError, doc.at("sprign.x"), "`sprign`", "did you mean `spring`?"):
        rastflow.load_diagram(doc.path)


def test_list_of_targets_is_located_per_item(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
          - {id: g, type: gain}
        connections:
          - {from: c.y, to: [g.u, h.u]}
    """)
    with raises_at(DiagramError, doc.at("h.u"), "`h`"):
        rastflow.load_diagram(doc.path)


# -- simulation section -----------------------------------------------------------------


def test_unknown_simulation_key(files):
    doc = files.write("d.yaml", "version: 1\nsimulation: {t_ned: 1}\n")
    with raises_at(DiagramError, doc.at("t_ned"), "`t_ned`", "did you mean `t_end`?"):
        rastflow.load_diagram(doc.path)


def test_unknown_log_key(files):
    doc = files.write("d.yaml", "version: 1\nsimulation: {log: {rat: 1}}\n")
    with raises_at(DiagramError, doc.at("rat"), "`rat`", "did you mean `rate`?"):
        rastflow.load_diagram(doc.path)


@pytest.mark.parametrize(("entry", "blamed", "words"), [
    ("t_end: 5 m", "5 m", ("simulation.t_end", "[length]")),
    ("dt: -1 ms", "-1 ms", ("simulation.dt", "positive")),
    ("seed: 1.5", "1.5", ("simulation.seed", "integer")),
    ("seed: -1", "-1", ("simulation.seed", "integer")),
    ("solver: 4", "4", ("simulation.solver", "name")),
    ("log: {rate: 1 rpm}", "1 rpm", ("simulation.log.rate", "rpm")),
])
def test_bad_simulation_value(files, entry, blamed, words):
    doc = files.write("d.yaml", f"version: 1\nsimulation:\n  {entry}\n")
    with raises_at(DiagramError, doc.at(blamed), *words):
        rastflow.load_diagram(doc.path)


def test_simulation_values_are_converted_to_si(files):
    doc = files.write("d.yaml", """
        version: 1
        simulation:
          t_end: 1 min
          dt: 0.5 ms
          seed: 010
          log: {rate: 100 Hz, signals: [a.y, b]}
    """)
    sim = rastflow.load_diagram(doc.path).simulation
    assert sim["t_end"] == 60.0 and sim["dt"] == 5e-4 and sim["seed"] == 10
    assert sim["log_rate"] == 100.0 and sim["log_signals"] == ("a.y", "b")


def test_what_the_format_doc_says_of_params_files_holds(tmp_path):
    """docs/diagram-format.md said a parameter's `unit:` was ignored and an unknown block
    id in a params file silently ignored; both are false (issue 17 item 11)."""
    import rastflow
    from rastflow.errors import RastflowError

    (tmp_path / "p.yaml").write_text("version: 1\nparameters:\n  f: {value: 2, unit: kN}\n"
                                     "blocks:\n  src: {value: 5 N}\n")
    (tmp_path / "d.yaml").write_text(
        "version: 1\nparams: [p.yaml]\nblocks:\n"
        "  - {id: src, type: constant, params: {value: $f, unit: N}}\n"
        "simulation: {t_end: 0.01 s, dt: 1 ms}\n")
    assert rastflow.load(str(tmp_path / "d.yaml")).resolved_params["src"]["value"] == 2000.0
    (tmp_path / "p.yaml").write_text("version: 1\nparameters:\n  f: 2 N\n"
                                     "blocks:\n  nosuch: {k: 3}\n")
    with pytest.raises(RastflowError, match="names block `nosuch`"):
        rastflow.load(str(tmp_path / "d.yaml"))
    import os

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "docs", "diagram-format.md"), encoding="utf-8") as fh:
        doc = fh.read()
    assert "silently ignored" not in doc and "**ignored**" not in doc


@pytest.mark.parametrize("key", ["''", "'..'", "'a b'", "'1x'"])
def test_a_scenario_set_key_that_names_nothing_is_located(tmp_path, key):
    """Found by the fuzz test: an empty `set:` key in a scenario was an IndexError."""
    import rastflow
    from rastflow.errors import DiagramError

    (tmp_path / "d.yaml").write_text(
        "version: 1\nblocks:\n  - {id: src, type: constant, params: {value: 1, unit: N}}\n"
        "simulation: {t_end: 0.01 s, dt: 1 ms}\n")
    (tmp_path / "s.yaml").write_text(f"version: 1\nset:\n  src.value: 2\n  {key}: 3\n")
    with pytest.raises(DiagramError, match="scenario `set` key .* must be NAME") as info:
        rastflow.load(str(tmp_path / "d.yaml"), scenario=str(tmp_path / "s.yaml"))
    assert str(info.value.loc).startswith(f"{tmp_path / 's.yaml'}:4:")
