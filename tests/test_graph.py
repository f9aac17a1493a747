"""``rastflow graph`` / :mod:`rastflow.views.graph`: DOT text always, SVG/PNG through Graphviz."""

from __future__ import annotations

import json
import os
import shutil

import networkx as nx
import pytest
from click.testing import CliRunner
from rftest_kit import OSC

import rastflow
from rastflow.cli import main
from rastflow.views.graph import diagram_dot, wires

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
WINCH = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")

PARENT = """
    version: 1
    name: pushed
    blocks:
      - {id: push, type: constant, params: {value: 1, unit: N}}
      - {id: noise, type: white_noise, params: {std: 0.1, unit: N, period: 10 ms}}
      - {id: total, type: sum, params: {signs: "++", unit: N}}
    subsystems:
      - {id: osc, file: osc.yaml, parameters: {k: 200 N/m}}
    connections:
      - {from: push.y, to: total.in1}
      - {from: noise.y, to: total.in2}
      - {from: total.y, to: osc.force}
    simulation: {t_end: 10 ms, dt: 1 ms}
"""


def invoke(*args, **kwargs):
    return CliRunner().invoke(main, [str(a) for a in args], **kwargs)


@pytest.fixture
def pushed(files):
    files.write("osc.yaml", OSC)
    return files.write("pushed.yaml", PARENT).path


def test_dot_has_blocks_wires_clusters_and_feedback(pushed):
    text = diagram_dot(rastflow.load(pushed))
    assert text.startswith("// block diagram of `pushed`") and "digraph \"pushed\" {" in text
    assert '"push" [label="push\\nconstant"];' in text
    assert '"noise" [label="noise\\nwhite_noise\\nevery 10 ms"' in text  # discrete: its rate
    assert 'subgraph "cluster_osc" {' in text and 'label="osc";' in text
    cluster = text[text.index("cluster_osc"):]
    cluster = cluster[:cluster.index("}")]
    assert '"osc/mass" [label="mass\\nmass"];' in cluster  # subsystem blocks inside it
    assert '"push" -> "total" [label="y -> in1"];' in text
    feedback = [line for line in text.splitlines() if "constraint=false" in line]
    assert feedback == ['  "osc/net" -> "osc/mass" [label="y -> force", style=dashed, '
                        'color="#c0392b", fontcolor="#c0392b", constraint=false];']


def test_feedback_wires_break_every_cycle():
    model = rastflow.load(WINCH)
    all_wires = wires(model)
    forward = nx.MultiDiGraph((w.src, w.dst) for w in all_wires if not w.feedback)
    assert nx.is_directed_acyclic_graph(forward)
    full = nx.DiGraph((w.src, w.dst) for w in all_wires)
    assert not nx.is_directed_acyclic_graph(full)
    # each feedback wire closes a loop: its target reaches back to its source
    for w in all_wires:
        if w.feedback:
            assert nx.has_path(full, w.dst, w.src), w
    assert {(w.src, w.dst) for w in all_wires if w.feedback} == {("drum_J", "omega"),
                                                                ("pi_sum", "valve")}


def test_dot_output_needs_no_graphviz(pushed, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no `dot` anywhere
    out = tmp_path / "d.dot"
    res = invoke("graph", pushed, "-o", out)
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"wrote {out} (6 blocks, 6 wires, 1 feedback)"
    assert out.read_text().startswith("// block diagram of `pushed`")
    res = invoke("graph", MSD)  # without -o: DOT on stdout
    assert res.exit_code == 0 and '"force" -> "mass"' in res.output


def test_a_graph_into_a_missing_folder_names_it_and_a_failed_render_keeps_the_old_file(
        pushed, tmp_path, monkeypatch):
    res = invoke("graph", pushed, "-o", tmp_path / "nodir" / "d.dot")
    assert res.exit_code == 2                     # a usage error, found before any work
    assert res.output.strip() == (f"error: {tmp_path / 'nodir' / 'd.dot'}: the folder "
                                  f"{tmp_path / 'nodir'} does not exist; create it or name a "
                                  f"file in an existing folder")
    old = tmp_path / "d.svg"
    old.write_text("the earlier drawing")
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "dot").write_text("#!/bin/sh\necho 'syntax error in line 1' >&2\nexit 1\n")
    (fake / "dot").chmod(0o755)
    monkeypatch.setenv("PATH", str(fake))
    res = invoke("graph", pushed, "-o", old)
    assert res.exit_code == 1 and "failed on " + str(old) + ": syntax error" in res.output
    assert old.read_text() == "the earlier drawing"
    assert not [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]    # none left


def test_svg_without_graphviz_exits_1_with_how_to_get_it(pushed, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    assert shutil.which("dot") is None
    res = invoke("graph", pushed, "-o", tmp_path / "d.svg")
    assert res.exit_code == 1
    line = res.output.strip()
    assert len(line.splitlines()) == 1 and line.startswith("error: Graphviz `dot` is not on")
    assert "apt-get install graphviz" in line and f"-o {tmp_path / 'd'}.dot" in line
    assert not (tmp_path / "d.svg").exists()


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz `dot` is not installed")
@pytest.mark.parametrize("suffix, magic", [(".svg", b"<?xml"), (".png", b"\x89PNG")])
def test_graphviz_renders_svg_and_png(pushed, tmp_path, suffix, magic):
    out = tmp_path / f"d{suffix}"
    res = invoke("graph", pushed, "-o", out, "--set", "osc.k=300 N/m")
    assert res.exit_code == 0, res.output
    data = out.read_bytes()
    assert data.startswith(magic)
    if suffix == ".svg":
        assert b"cluster_osc" in data and b"y &#45;&gt; force" in data  # Graphviz escapes -


def test_graph_json_and_bad_suffix(pushed, tmp_path):
    res = invoke("graph", pushed, "-o", tmp_path / "d.dot", "--json")
    summary = json.loads(res.output)
    assert summary["subsystems"] == ["osc"] and summary["format"] == "dot"
    assert summary["feedback"] == [{"from": "osc/net.y", "to": "osc/mass.force",
                                    "feedback": True}]
    res = invoke("graph", pushed, "-o", tmp_path / "d.jpg")
    assert res.exit_code == 2 and "cannot tell the format" in res.output
    assert invoke("graph", pushed, "-o", tmp_path / "q.dot", "-q").output == ""
