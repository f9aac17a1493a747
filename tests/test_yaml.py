"""YAML reading: YAML 1.2 core scalars (no YAML 1.1 traps), duplicate keys, located errors.

Read through the public ``rastflow.load_diagram``; diagram parameters are a convenient place
to see how a scalar was resolved (``spec.parameters`` keeps the raw value and its location).
"""

from __future__ import annotations

import math

import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.errors import DiagramError


def _params(files, body: str) -> dict:
    doc = files.write("d.yaml", "version: 1\nparameters:\n" + body)
    spec = rastflow.load_diagram(doc.path)
    return {p.name: p.value.raw for p in spec.parameters}


@pytest.mark.parametrize(("text", "expected"), [
    ("1e-3", 1e-3),         # PyYAML's 1.1 rules would make this the string "1e-3"
    ("-2E+2", -200.0),
    ("1.", 1.0),
    (".5", 0.5),
    ("010", 10),            # decimal, not octal 8
    ("0o17", 15),
    ("0x10", 16),
    ("true", True),
    ("false", False),
    ("~", None),
])
def test_core_schema_scalars(files, text, expected):
    value = _params(files, f"  a: {text}\n")["a"]
    assert value == expected and type(value) is type(expected)


@pytest.mark.parametrize("text", ["on", "off", "no", "yes", "y", "n", "Yes", "NO", "1:30",
                                  "2024-01-01", "1_000"])
def test_yaml11_traps_stay_strings(files, text):
    assert _params(files, f"  a: {text}\n")["a"] == text


def test_special_floats(files):
    values = _params(files, "  a: .inf\n  b: -.inf\n  c: .nan\n")
    assert values["a"] == math.inf and values["b"] == -math.inf and math.isnan(values["c"])


def test_quoted_number_stays_a_string(files):
    assert _params(files, '  a: "1e-3"\n')["a"] == "1e-3"


def test_values_remember_their_location(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          first: 1
          second: {value: 2 m, source: "drawing 17"}
    """)
    spec = rastflow.load_diagram(doc.path)
    by_name = {p.name: p for p in spec.parameters}
    loc = by_name["second"].value.loc
    assert (loc.file, loc.line, loc.col) == (doc.path, *doc.pos("2 m"))
    assert "drawing 17" in by_name["second"].doc


def test_duplicate_top_level_key_names_both_lines(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks: []
        blocks: []
    """)
    first = doc.line_of("blocks")
    with raises_at(DiagramError, doc.at("blocks", nth=2), "`blocks`", f"line {first}"):
        rastflow.load_diagram(doc.path)


def test_duplicate_nested_key_names_both_lines(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - id: g
            type: gain
            params:
              k: 2
              k: 3
    """)
    with raises_at(DiagramError, doc.at("k: 3"), "`k`", f"line {doc.line_of('k: 2')}"):
        rastflow.load_diagram(doc.path)


def test_duplicate_parameter_key(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          k: 1
          m: 2
          k: 3
    """)
    with raises_at(DiagramError, doc.at("k: 3"), "`k`", "line 3"):
        rastflow.load_diagram(doc.path)


def test_unclosed_flow_sequence_is_located(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks: [
          - id: x
    """)
    with raises_at(DiagramError, doc.at("- id"), "invalid YAML"):
        rastflow.load_diagram(doc.path)


def test_bad_indentation_is_located(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - id: a
           type: b
    """)
    line, _col = doc.pos("type: b")
    with pytest.raises(DiagramError) as info:
        rastflow.load_diagram(doc.path)
    assert str(info.value).startswith(f"{doc.path}:{line}:")
    assert "invalid YAML" in str(info.value)


def test_tab_indentation_is_located(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n\t- id: a\n")
    with raises_at(DiagramError, f"{doc.path}:3:", "invalid YAML"):
        rastflow.load_diagram(doc.path)


def test_unhashable_key_is_an_error(files):
    doc = files.write("d.yaml", "version: 1\n? [a, b]\n: 1\n")
    with raises_at(DiagramError, f"{doc.path}:2:", "mapping key"):
        rastflow.load_diagram(doc.path)


def test_missing_file_is_a_diagram_error(tmp_path):
    path = str(tmp_path / "nope.yaml")
    with raises_at(DiagramError, path + ": ", "cannot read"):
        rastflow.load_diagram(path)


def test_not_a_mapping(files):
    doc = files.write("d.yaml", "- 1\n- 2\n")
    with raises_at(DiagramError, f"{doc.path}:1:1: ", "mapping"):
        rastflow.load_diagram(doc.path)


def test_a_tab_is_read_alike_on_every_pyyaml_build():
    # libyaml accepts `a:<TAB>1`, PyYAML's own scanner refuses it: text with a tab is
    # always read by the pure-Python parser, so a diagram loads (or not) on every build
    from rastflow.diagram.yamlio import load_yaml_text
    from rastflow.errors import DiagramError

    with pytest.raises(DiagramError, match="cannot start any token"):
        load_yaml_text("a:\t1\n", "t.yaml")


def test_a_text_parsed_again_is_copied_not_shared():
    """The per-process parse cache hands out copies: what one load changes in its tree is
    not what the next load of the same text reads, and locations come back alike."""
    from rastflow.diagram.yamlio import LocDict, LocList, load_yaml_text

    text = "a: {b: [1, 2.5, x]}\nc: 3\n"
    first = load_yaml_text(text, "f.yaml")
    first["a"]["b"].append("changed")
    first["a"]["new"] = 1
    first["c"] = 4
    second = load_yaml_text(text, "f.yaml")
    assert second == {"a": {"b": [1, 2.5, "x"]}, "c": 3}
    assert isinstance(second["a"], LocDict) and isinstance(second["a"]["b"], LocList)
    assert second.loc_of("c").line == 2 and second["a"]["b"].loc_of(2).col == 17
    # the same text under another name is located in that file
    assert str(load_yaml_text(text, "g.yaml").loc_of("c")).startswith("g.yaml:2")


def test_nested_aliases_stay_small_when_a_parsed_text_is_copied(files):
    """Ten levels of aliases, each node ten times the one below: the parse shares them,
    and so must the copy the parse cache hands out (it expanded them into a tree of 10**10
    nodes and ran out of memory); the diagram is then refused for its key, at once."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, "
              f"*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}]" for i in range(1, 10)]
    doc = files.write("bomb.yaml", "version: 1\n" + "\n".join(lines) + "\n")
    for _ in range(2):                      # the second load is the cache's copy
        with raises_at(DiagramError, f"{doc.path}:2:1:", "unknown key `a0`"):
            rastflow.load_diagram(doc.path)
