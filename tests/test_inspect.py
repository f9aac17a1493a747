"""``rastflow inspect`` / :func:`rastflow.views.inspect.describe_run`: what a run file holds."""

from __future__ import annotations

import json
import os
import textwrap

import numpy as np
import pytest
from click.testing import CliRunner

import rastflow
from rastflow.cli import main
from rastflow.views.inspect import decode_setting, describe_run

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")

RUNAWAY = textwrap.dedent("""\
    version: 1
    name: runaway
    blocks:
      - {id: x, type: integrator, initial: {x: 1.0}}
      - {id: g, type: gain, params: {k: 2000}}
    connections:
      - {from: x.y, to: g.u}
      - {from: g.y, to: x.u}
    simulation: {t_end: 2, dt: 1e-3, solver: rk4}
    """)


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def msd_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("inspect") / "msd.mcap"
    res = invoke("run", MSD, "-o", out, "--t-end", "0.2 s", "--set", "k=120", "--seed", "5",
                 "-q")
    assert res.exit_code == 0, res.output
    return str(out)


def test_describe_run_channels_units_counts_and_statistics(msd_run):
    info = describe_run(msd_run)
    result = rastflow.read_mcap(msd_run)
    topics = [c["topic"] for c in info["channels"]]
    assert topics == ["/mass", "/spring", "/damper", "/force"]
    fields = {f["signal"]: f for c in info["channels"] for f in c["fields"]}
    assert fields["mass.x"]["unit"] == "m" and fields["mass.v"]["unit"] == "m/s"
    assert fields["spring.force"]["unit"] == "N"
    x = result["mass.x"]
    assert fields["mass.x"]["samples"] == x.size == 201  # 0.2 s logged every 1 ms step
    # the statistics are computed from the very samples read back: exact equality is fair
    assert fields["mass.x"]["min"] == x.min() and fields["mass.x"]["max"] == x.max()
    assert fields["mass.x"]["mean"] == x.mean()
    # rel 1e-12: the RMS is computed scaled by max |x| (overflow-safe), which may differ from
    # numpy's direct formula by a few ulps
    assert fields["mass.x"]["rms"] == pytest.approx(np.sqrt(np.mean(x ** 2)), rel=1e-12)
    assert fields["mass.x"]["max"] == 0.1  # released from x0 = 0.1 m
    assert info["time"] == {"t_start": 0.0, "t_end": pytest.approx(0.2), "ticks": 201,
                            "log_period": pytest.approx(1e-3)}


def test_describe_run_metadata_parameters_status_solver_log(msd_run):
    info = describe_run(msd_run)
    run = info["run"]
    assert run["diagram_name"] == "mass_spring_damper"
    assert len(run["diagram_hash"]) == 64 and run["overrides"] == ["k=120"]
    assert run["seed"] == 5 and run["solver"] == "rk4"
    assert run["settings"]["dt"] == 1e-3 and run["settings"]["t_end"] == pytest.approx(0.2)
    assert run["versions"]["rastflow"] == rastflow.__version__
    assert info["parameters"]["spring"]["k"] == 120.0  # the override, in SI
    assert info["parameter_units"]["spring"]["k"] == "N/m"
    assert info["status"]["state"] == "completed"
    assert info["status"]["t_stop"] == pytest.approx(0.2)
    # the statistics through the run (issue 17 item 14), the last the final ones
    assert info["solver"]["stats"]["steps"] == 200 and info["solver"]["records"] > 100
    assert info["log"]["events"] == 0      # the run's start and end records are not events
    log = rastflow.read_mcap(msd_run).aux["/_log"]
    assert [r["message"].split(":")[0] for _t, r in log] == ["run started", "run completed at "
                                                             "t = 0.2 s"]
    assert "input/mass_spring_damper.yaml" in info["attachments"]
    json.dumps(info)  # JSON-able as a whole


def test_failed_run_status_reason_and_log_events(tmp_path):
    diagram = tmp_path / "runaway.yaml"
    diagram.write_text(RUNAWAY)
    out = tmp_path / "runaway.mcap"
    assert invoke("run", diagram, "-o", out).exit_code == 1
    info = describe_run(out)
    assert info["status"]["state"] == "failed"
    assert "non-finite" in info["status"]["reason"]
    assert 0 < info["status"]["t_stop"] < 2
    assert info["log"]["events"] >= 1 and info["log"]["by_level"].get("ERROR", 0) >= 1
    assert info["log"]["notable"][0]["level"] == "ERROR"
    res = invoke("inspect", out)
    assert res.exit_code == 0
    first = res.output.splitlines()[0]
    assert "`runaway` failed at t = " in first and "non-finite" in first
    assert "ERROR: run failed" in res.output


def test_cli_inspect_text_json_and_quiet(msd_run):
    res = invoke("inspect", msd_run)
    assert res.exit_code == 0, res.output
    out = res.output
    assert out.splitlines()[0] == f"{msd_run}: `mass_spring_damper` completed at t = 0.2 s"
    for needle in ("overrides  k=120", "rk4, dt = 0.001 s", "spring.k = 120.0 N/m",
                   "log        0 events", "steps 200", "signals (5 in 4 channels)"):
        assert needle in out, needle
    row = next(line for line in out.splitlines() if line.strip().startswith("mass.x"))
    assert row.split()[:3] == ["mass.x", "m", "201"]

    res = invoke("inspect", msd_run, "--json")
    assert res.exit_code == 0 and json.loads(res.output)["signals"] == 5

    res = invoke("inspect", msd_run, "-q")
    assert res.exit_code == 0 and len(res.output.splitlines()) == 1


def test_cli_inspect_lists_the_aliases_other_commands_take(tmp_path):
    # the signal table names block paths only; a newcomer could not find `tension`
    out = tmp_path / "servo.mcap"
    servo = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")
    assert invoke("run", servo, "-o", out, "--t-end", "0.05 s", "-q").exit_code == 0
    lines = invoke("inspect", out).output.splitlines()
    at = lines.index("aliases (plot, export and sweep metrics take these names too):")
    assert lines[at + 1].split() == ["tension", "=", "cable.y"]
    res = invoke("export", out, "--signals", "tension", "-o", tmp_path / "t.csv")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == "t,tension [N]"
    assert "aliases" not in invoke("inspect", out, "-q").output


def test_cli_inspect_unreadable_file_is_one_line_exit_1(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    res = CliRunner().invoke(main, ["inspect", str(bad)])
    assert res.exit_code == 1
    assert res.output.strip().startswith(f"{bad}: error: not an MCAP file")
    assert len(res.output.strip().splitlines()) == 1 and "Traceback" not in res.output
    # an MCAP cut short (valid magic, broken after) is unreadable, not foreign
    good = tmp_path / "good.mcap"
    import rastflow

    rastflow.simulate(rastflow.load(os.path.join(ROOT, "diagrams", "examples",
                                                 "mass_spring_damper.yaml")),
                      out=str(good), t_end=0.05)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[:200])
    res = CliRunner().invoke(main, ["inspect", str(cut)])
    assert res.exit_code == 1
    assert res.output.strip().startswith(f"{cut}: error: not a readable rastflow run file")


def test_decode_setting_reads_back_repr():
    assert decode_setting("0.001") == 1e-3 and decode_setting("None") is None
    assert decode_setting("('a.x', 'b.y')") == ("a.x", "b.y")
    assert decode_setting("rk4") == "rk4"


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_inspect_events_lists_each_event_with_its_state_change(tmp_path, backend):
    """`inspect --events`: every event's time, block, event and the states and modes its
    reset changed, alike from the Python driver and from inside the compiled loop."""
    if backend == "numba":
        pytest.importorskip("numba")
    out = str(tmp_path / "ball.mcap")
    ball = os.path.join(ROOT, "diagrams", "examples", "bouncing_ball.yaml")
    result = rastflow.simulate(rastflow.load(ball), out=out, backend=backend)
    res = CliRunner().invoke(main, ["inspect", out, "--events", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)["events"]
    assert len(rows) == result.status.stats["events"] > 2
    for row in rows:
        assert row["block"] == "ball" and row["event"] == "lower_stop"
        # "ball.x a -> b; ball.v c -> d": name -> (before, after)
        change = {words[0]: (float(words[1]), float(words[3]))
                  for words in (part.split(" ") for part in row["change"].split("; "))}
        before, after = change["ball.v"]
        assert before < 0 < after               # the bounce: downward before, upward after
    text = CliRunner().invoke(main, ["inspect", out, "--events"]).output
    assert text.splitlines()[0].endswith(f"{len(rows)} events")
    assert "ball.v" in text.splitlines()[2]


def test_inspect_events_shows_the_modes_a_reset_sets(files, tmp_path):
    doc = files.write("fall.yaml", """
        version: 1
        blocks:
          - {id: body, type: "rftest_kit:TerminalFall"}
        simulation: {solver: dopri5, t_end: 5 s}
    """)
    out = str(tmp_path / "fall.mcap")
    rastflow.simulate(rastflow.load(doc.path), out=out, backend="python")
    rows = describe_run(out)["events"]
    assert len(rows) == 1 and rows[0]["event"] == "floor"
    assert "body.t_hit 0 -> 1.42" in rows[0]["change"]


VECTOR_MODE_BLOCK = '''
import numpy as np
import rastflow
from rastflow.block import ZeroCrossing


class VMode(rastflow.Block):
    """q' = 1, reset to 0 at 0.4; a vector mode records the time and a count."""

    type_name = "rftest_vector_mode"
    outputs = (rastflow.Port("y", "1"), rastflow.Port("m", "1", shape=(2,)))
    states = (rastflow.State("q", "1", doc="q"),)
    modes = (rastflow.State("last", "1", shape=(2,), doc="vector mode"),)
    zero_crossings = (ZeroCrossing("top", +1, "q at 0.4"),)

    @staticmethod
    def output(q, last):
        return q, last

    @staticmethod
    def derivative():
        return 1.0

    @staticmethod
    def crossings(q):
        return q - 0.4

    @staticmethod
    def reset(event, t, q, last):
        return 0.0, np.array([t, last[1] + 1.0])
'''


def test_inspect_events_shows_a_vector_mode(files, tmp_path):
    """A reset that sets a shaped mode: its change is listed as lists (it was a traceback
    of the Python driver when the change was first recorded)."""
    (tmp_path / "vm.py").write_text(VECTOR_MODE_BLOCK)
    doc = files.write("vm.yaml", """
        version: 1
        blocks:
          - {id: s, type: "vm.py:VMode"}
        simulation: {solver: dopri5, t_end: 1 s}
    """)
    assert os.path.dirname(doc.path) == str(tmp_path)
    out = str(tmp_path / "vm.mcap")
    rastflow.simulate(rastflow.load(doc.path), out=out, backend="python")
    rows = describe_run(out)["events"]
    assert [r["change"] for r in rows] == [
        "s.q 0.4 -> 0; s.last [0, 0] -> [0.4, 1]",
        "s.q 0.4 -> 0; s.last [0.4, 1] -> [0.8, 2]"]


def test_a_variable_step_run_shows_its_tolerances_not_a_dt(tmp_path):
    out = str(tmp_path / "ros.mcap")
    rastflow.simulate(rastflow.load(MSD), solver="rosenbrock", t_end=0.2, out=out)
    res = invoke("inspect", out)
    line = next(x for x in res.output.splitlines() if x.strip().startswith("solver"))
    assert "rosenbrock, rtol = " in line and "dt =" not in line
    check = invoke("check", MSD, "--set", "simulation.solver=rosenbrock")
    sim = next(x for x in check.output.splitlines() if x.startswith("simulation:"))
    assert "t_end = 10 s" in sim and "dt = 0.001 s (fixed-step solvers only)" in sim
    fixed = invoke("check", MSD)
    sim = next(x for x in fixed.output.splitlines() if x.startswith("simulation:"))
    assert "dt = 0.001 s," in sim and "fixed-step solvers only" not in sim
