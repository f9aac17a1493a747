"""``rastflow plot`` / :func:`rastflow.views.plot.plot_runs`, and the Foxglove layout file."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from click.testing import CliRunner

import rastflow
from rastflow.cli import main
from rastflow.errors import UnitError
from rastflow.views.plot import Limit, parse_limit, parse_unit, plot_runs, resolve_signal

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAYOUT = os.path.join(ROOT, "diagrams", "foxglove", "ra_cable_layout.json")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

ALIASED = """
    version: 1
    name: aliased_msd
    blocks:
      - {id: mass, type: mass, params: {m: 1 kg}, initial: {x: 0.1 m}}
      - {id: spring, type: spring, params: {k: 100 N/m}}
      - {id: net, type: sum, params: {signs: "-", unit: N}}
    connections:
      - {from: mass.x, to: spring.x}
      - {from: spring.force, to: net.in1}
      - {from: net.y, to: mass.force}
    aliases:
      position: mass.x
      tension: spring.force
    simulation: {t_end: 0.1 s, dt: 1 ms}
"""


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two runs of one small diagram with aliases, k = 100 and k = 150 N/m."""
    folder = tmp_path_factory.mktemp("plot")
    diagram = folder / "aliased.yaml"
    diagram.write_text(ALIASED.replace("\n    ", "\n").lstrip())
    paths = []
    for k in (100, 150):
        out = folder / f"k{k}.mcap"
        res = invoke("run", diagram, "-o", out, "--set", f"spring.k={k}", "-q")
        assert res.exit_code == 0, res.output
        paths.append(str(out))
    return paths


def _svg_text(path) -> str:
    with open(path, encoding="utf-8") as fh:
        return fh.read()


@pytest.fixture
def svg_text_as_text():
    """Keep text as <text> in SVG output so the tests can read labels."""
    import matplotlib

    with matplotlib.rc_context({"svg.fonttype": "none"}):
        yield


def test_plot_runs_writes_png(runs, tmp_path):
    out = plot_runs(runs, ["mass.x", "spring.force"], tmp_path / "fig.png")
    assert out == str(tmp_path / "fig.png")
    with open(out, "rb") as fh:
        assert fh.read(8) == PNG_MAGIC


def test_stacked_axes_units_legend_and_band(runs, tmp_path, svg_text_as_text):
    out = plot_runs(runs, ["position", "tension"], tmp_path / "fig.svg",
                    limits={"tension": ("-5 lbf", "5 lbf")}, units={"N": "lbf"})
    text = _svg_text(out)
    # one axis per signal, titled with the alias and what it resolves to
    assert "position (mass.x)" in text and "tension (spring.force)" in text
    assert "[m]" in text and "[lbf]" in text and "t [s]" in text
    assert ">k100<" in text and ">k150<" in text  # legend: run file stems
    assert "limits -5 to 5 lbf" in text  # the band, shown in the display unit


def test_display_unit_per_signal_and_one_sided_limit(runs, tmp_path, svg_text_as_text):
    out = plot_runs(runs[:1], ["spring.force"], tmp_path / "one.svg",
                    limits=[Limit("spring.force", None, 8.0)],
                    units={"spring.force": "kN"})
    text = _svg_text(out)
    assert "[kN]" in text and "limit \u2264 0.008 kN" in text


def test_resolve_signal_aliases_topics_and_did_you_mean(runs):
    result = rastflow.read_mcap(runs[0])
    assert resolve_signal(result, "tension") == "spring.force"
    assert resolve_signal(result, "/mass.x") == "mass.x"  # Foxglove-style path
    with pytest.raises(KeyError, match="did you mean `tension`"):
        resolve_signal(result, "tensoin")


def test_parse_limit_and_unit_specs():
    assert parse_limit("cable.tension=3558:4448") == Limit("cable.tension", "3558", "4448")
    assert parse_limit("tension=800 lbf:1000 lbf") == Limit("tension", "800 lbf", "1000 lbf")
    assert parse_limit("x=:4") == Limit("x", None, "4")
    for bad in ("cable.tension", "x=1", "x=:", "=1:2"):
        with pytest.raises(ValueError):
            parse_limit(bad)
    assert parse_unit("N:lbf") == ("N", "lbf")
    with pytest.raises(ValueError):
        parse_unit("lbf")


def test_bad_limits_are_errors(runs, tmp_path):
    with pytest.raises(UnitError, match="dimension"):
        plot_runs(runs, ["mass.x"], tmp_path / "a.png", limits={"mass.x": ("1 lbf", None)})
    with pytest.raises(ValueError, match="not plotted"):
        plot_runs(runs, ["mass.x"], tmp_path / "a.png", limits={"tension": (0, 1)})
    with pytest.raises(ValueError, match="above"):
        plot_runs(runs, ["mass.x"], tmp_path / "a.png", limits={"mass.x": (1, 0)})


def test_cli_plot_splits_runs_and_signals(runs, tmp_path):
    out = tmp_path / "cli.png"
    res = invoke("plot", runs[0], "tension", runs[1], "mass.x", "-o", out,
                 "--limits", "tension=-5 lbf:5 lbf", "--unit", "N:lbf")
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"wrote {out}"
    assert out.read_bytes()[:8] == PNG_MAGIC
    res = invoke("plot", runs[0], "tension", "-o", tmp_path / "q.png", "--json")
    assert json.loads(res.output)["signals"] == ["tension"]
    assert invoke("plot", runs[0], "mass.x", "-o", tmp_path / "q.png", "-q").output == ""


@pytest.mark.parametrize("args, message", [
    (["{run}", "mass.xx"], "did you mean `mass.x`"),
    (["{run}"], "give at least one signal"),
    (["mass.x"], "give at least one run file"),
    (["{run}", "mass.x", "--limits", "mass.x=1 lbf:2 lbf"], "expected [length]"),
    (["{run}", "mass.x", "--limits", "mass.x"], "SIGNAL=LO:HI"),
    (["missing.mcap", "mass.x"], "no such run file"),
])
def test_cli_plot_usage_errors_exit_2(runs, tmp_path, args, message):
    args = [a.replace("{run}", runs[0]) for a in args]
    res = CliRunner().invoke(main, ["plot", *args, "-o", str(tmp_path / "x.png")])
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output


def test_plotting_module_imports_matplotlib_lazily():
    code = ("import sys, rastflow.views.plot, rastflow.cli; "
            "print('matplotlib' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "False", proc.stdout + proc.stderr


def test_foxglove_layout_is_valid_and_names_the_ra_topics():
    with open(LAYOUT, encoding="utf-8") as fh:
        layout = json.load(fh)
    assert set(layout) >= {"configById", "globalVariables", "userNodes", "playbackConfig",
                           "layout"}
    panels = layout["configById"]

    def leaves(node):
        if isinstance(node, str):
            if node.startswith("Tab!"):
                return [node] + [leaf for tab in panels[node]["tabs"]
                                 for leaf in leaves(tab["layout"])]
            return [node]
        assert node["direction"] in ("row", "column")
        return leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)  # every panel placed once
    tabs = {tab["title"]: [p for p in leaves(tab["layout"]) if p.startswith("Plot!")]
            for tab in panels["Tab!main"]["tabs"]}
    assert set(tabs) == {"RA cable winch", "Landing"}

    def paths_of(ids):
        return [p["value"] for pid in ids for p in panels[pid]["paths"]]

    paths = paths_of(tabs["RA cable winch"])
    assert paths == ["/cable.tension", "/cable_end.y", "/secondary/drum.theta_dot",
                     "/primary/pump.q_p", "/secondary/motor.q_m", "/primary/supply.p_s"]
    # every path is a field of a channel a run of the diagram writes (topic /<block>,
    # field <port>): the layout shows what is there
    ra = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
    run = rastflow.simulate(rastflow.load(ra), t_end=0.002)
    written = {f"/{name}" for name in run.names}
    assert [p for p in paths if p not in written] == []
    landing = os.path.join(ROOT, "diagrams", "landing", "landing.yaml")
    run = rastflow.simulate(rastflow.load(landing), t_end=0.05)
    written = {f"/{name}" for name in run.names}
    assert [p for p in paths_of(tabs["Landing"]) if p not in written] == []
    for pid, cfg in panels.items():   # Lichtblick reads its own title key
        if "foxglovePanelTitle" in cfg:
            assert cfg["lichtblickPanelTitle"] == cfg["foxglovePanelTitle"], pid
        if pid.startswith("Plot!"):
            assert all("[" in p["label"] for p in cfg["paths"])   # units in the labels
    assert all(p["timestampMethod"] == "receiveTime"  # log time = simulated time
               for cfg in panels.values() for p in cfg.get("paths", []))
    logs = [cfg for pid, cfg in panels.items() if pid.startswith("RosOut!")]
    assert [cfg["topicToRender"] for cfg in logs] == ["/_log", "/_log"]   # one per tab


def test_the_drawing_envelope_keeps_every_spike_and_the_ends():
    import numpy as np

    from rastflow.views.plot import envelope

    t = np.linspace(0.0, 38.0, 76_001)
    y = np.sin(t)
    y[40_000], y[123] = 5.0, -7.0  # one-sample spikes
    z = np.cos(t)
    tt, yy, zz = envelope(t, y, z)
    assert len(tt) < 10_000 and np.all(np.diff(tt) > 0)
    assert yy.max() == 5.0 and yy.min() == -7.0 and zz.min() == z.min()
    assert tt[0] == 0.0 and tt[-1] == 38.0
    short = np.arange(10.0)
    assert envelope(short, short)[0] is short  # short series are drawn as they are
