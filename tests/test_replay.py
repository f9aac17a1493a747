"""``rastflow replay`` / :func:`rastflow.views.replay.replay`: a run file re-runs bit for bit from
the inputs, overrides and settings it embeds; tampering with them is detected."""

from __future__ import annotations

import json
import os
import shutil
import textwrap

import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from mcap.writer import Writer
from rftest_kit import OSC

import rastflow
from rastflow.cli import main
from rastflow.recording import McapRecorder, RunInfo, RunStatus, read_metadata
from rastflow.views.replay import ReplayError, replay

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")

# NOISY uses OSC as a subsystem in a subfolder, so the replay must rebuild the relative
# layout
NOISY = """
    version: 1
    name: noisy
    blocks:
      - {id: noise, type: white_noise, params: {std: 0.5, unit: N, period: 5 ms}}
    subsystems:
      - {id: osc, file: parts/osc.yaml, parameters: {k: 200 N/m}}
    connections:
      - {from: noise.y, to: osc.force}
    simulation: {t_end: 0.2 s, dt: 1 ms, seed: 3}
"""

SCENARIO = """
    version: 1
    set: {osc.k: 250 N/m}
    simulation: {t_end: 0.15 s}
"""

RUNAWAY = """
    version: 1
    name: runaway
    blocks:
      - {id: x, type: integrator, initial: {x: 1.0}}
      - {id: g, type: gain, params: {k: 2000}}
    connections:
      - {from: x.y, to: g.u}
      - {from: g.y, to: x.u}
    simulation: {t_end: 2, dt: 1e-3, solver: rk4}
"""


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def write(folder, name, text):
    path = os.path.join(folder, name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(textwrap.dedent(text).lstrip())
    return path


def rewrite(src, dst, attachments=None, metadata=None, added=None):
    """Copy the MCAP ``src`` to ``dst`` with some attachments / run metadata replaced and
    the ``added`` attachments appended."""
    with open(src, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        messages = [(ch.id, m.log_time, m.data, m.publish_time)
                    for _, ch, m in reader.iter_messages(log_time_order=False)]
        atts = list(reader.iter_attachments())
        metas = list(reader.iter_metadata())
    with open(dst, "wb") as fh:
        writer = Writer(fh)
        writer.start()
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data)
                      for sid, s in sorted(summary.schemas.items())}
        channel_ids = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                    schema_ids[c.schema_id], c.metadata)
                       for cid, c in sorted(summary.channels.items())}
        for rec in metas:
            values = dict(rec.metadata)
            if rec.name == "rastflow.run":
                values.update(metadata or {})
            writer.add_metadata(rec.name, values)
        for att in atts:
            data = (attachments or {}).get(att.name, att.data)
            writer.add_attachment(att.create_time, att.log_time, att.name, att.media_type, data)
        for name, data in (added or {}).items():
            writer.add_attachment(0, 0, name, "application/octet-stream", data)
        for cid, log_time, data, publish_time in messages:
            writer.add_message(channel_ids[cid], log_time, data, publish_time)
        writer.finish()


@pytest.fixture(scope="module")
def msd_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "msd.mcap"
    res = invoke("run", MSD, "-o", out, "--set", "k=120", "--t-end", "0.3 s", "-q")
    assert res.exit_code == 0, res.output
    return str(out)


@pytest.fixture(scope="module")
def noisy_run(tmp_path_factory):
    """White noise into a subsystem from a subfolder, seed from the command line."""
    folder = str(tmp_path_factory.mktemp("noisy"))
    write(folder, "parts/osc.yaml", OSC)
    diagram = write(folder, "noisy.yaml", NOISY)
    out = os.path.join(folder, "noisy.mcap")
    res = invoke("run", diagram, "-o", out, "--seed", "11", "-q")
    assert res.exit_code == 0, res.output
    return out


def test_msd_with_override_replays_bit_for_bit(msd_run, tmp_path):
    out = tmp_path / "again.mcap"
    res = invoke("replay", msd_run, "-o", out)
    assert res.exit_code == 0, res.output
    assert res.output.startswith(f"replayed {msd_run} -> {out}: identical, bit for bit "
                                 f"(5 signals, 301 ticks recorded, 301 replayed)")
    again = rastflow.read_mcap(out)
    assert again.metadata["overrides"] == '["k=120"]'  # the override was applied again
    assert again.metadata["replay_of"] == os.path.abspath(msd_run)
    assert again.metadata["diagram"] == read_metadata(msd_run)["rastflow.run"]["diagram"]


def test_a_replay_without_output_leaves_no_file(msd_run, tmp_path, monkeypatch):
    """`rastflow replay RUN.mcap` compares through a temporary file and removes it: a
    newcomer's replay of the main job had left 31 MB in /tmp."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    res = invoke("replay", msd_run)
    assert res.exit_code == 0, res.output
    assert res.output.startswith(f"replayed {msd_run} -> a temporary file (removed; -o FILE "
                                 f"keeps it): identical, bit for bit")
    assert os.listdir(tmp_path) == []
    res = invoke("replay", msd_run, "--json")
    assert res.exit_code == 0 and json.loads(res.output)["output"] == ""
    assert os.listdir(tmp_path) == []


def test_white_noise_with_seed_and_subsystem_replays_identical(noisy_run, tmp_path):
    report = replay(noisy_run)  # default output: a new temporary folder
    assert os.path.basename(report.output) == "noisy.replay.mcap"
    shutil.move(os.path.dirname(report.output), tmp_path / "default")
    report = replay(noisy_run, tmp_path / "r.mcap")
    assert report.identical and report.hash_matches and report.ticks == (201, 201)
    assert {s.name for s in report.signals} >= {"noise.y", "osc/mass.x"}
    assert report.environment == {} and report.notes == ()
    # the replay used the seed given on the command line (11), not the diagram's (3)
    assert rastflow.read_mcap(report.output).metadata["sim.seed"] == "11"
    # a replay is itself a replayable run file
    assert replay(report.output, tmp_path / "again.mcap").identical


def test_scenario_is_found_and_applied(tmp_path, monkeypatch):
    folder = str(tmp_path)
    write(folder, "parts/osc.yaml", OSC)
    write(folder, "noisy.yaml", NOISY)
    write(folder, "scenarios/stiff.yaml", SCENARIO)
    monkeypatch.chdir(tmp_path)  # paths as a user types them: relative to the current folder
    assert invoke("run", "noisy.yaml", "--scenario", "scenarios/stiff.yaml", "-o",
                  "s.mcap", "-q").exit_code == 0
    monkeypatch.chdir(os.path.dirname(folder))  # replaying from elsewhere works too
    report = replay(tmp_path / "s.mcap", tmp_path / "r.mcap")
    assert report.identical and report.hash_matches and report.ticks == (151, 151)


def test_inputs_outside_the_diagram_folder_are_laid_out_again(tmp_path, monkeypatch):
    folder = str(tmp_path)
    write(folder, "shared/osc.yaml", OSC)
    diagram = write(folder, "main/noisy.yaml",
                    NOISY.replace("file: parts/osc.yaml", "file: ../shared/osc.yaml"))
    out = tmp_path / "outside.mcap"
    assert invoke("run", diagram, "-o", out, "-q").exit_code == 0  # absolute diagram path
    report = replay(out, tmp_path / "r.mcap")
    assert report.identical and report.hash_matches and report.notes == ()
    # a relative diagram path: the run records the diagram's folder, so the replay lays the
    # files out alike from any folder
    monkeypatch.chdir(tmp_path)
    assert invoke("run", "main/noisy.yaml", "-o", "rel.mcap", "-q").exit_code == 0
    monkeypatch.chdir(tmp_path / "shared")
    report = replay(tmp_path / "rel.mcap", tmp_path / "rel.replay.mcap")
    assert report.identical and report.notes == ()
    # a file from before the folder was recorded: relative to the current folder, noted
    old = tmp_path / "old.mcap"
    rewrite(tmp_path / "rel.mcap", old, metadata={"diagram_folder": ""})
    monkeypatch.chdir(tmp_path)
    report = replay(old, tmp_path / "old.replay.mcap")
    assert report.identical and "current folder" in report.notes[0]


def test_tampered_attachment_differs_exit_4(noisy_run, tmp_path):
    with open(os.path.join(os.path.dirname(noisy_run), "noisy.yaml"), "rb") as fh:
        text = fh.read()
    tampered = tmp_path / "tampered.mcap"
    rewrite(noisy_run, tampered,
            attachments={"input/noisy.yaml": text.replace(b"std: 0.5", b"std: 0.6")})
    res = invoke("replay", tampered, "-o", tmp_path / "r.mcap")
    assert res.exit_code == 4, res.output
    assert "DIFFERENT" in res.output and "noise.y" in res.output
    assert "do not hash to the recorded diagram_hash" in res.output
    report = json.loads(invoke("replay", tampered, "--json", "-o", tmp_path / "j.mcap").output)
    assert report["identical"] is False and report["hash_matches"] is False
    noise = next(s for s in report["signals"] if s["name"] == "noise.y")
    # every noise sample is scaled by 0.6/0.5: the relative difference is 1/6 everywhere
    assert noise["max_rel"] == pytest.approx(1 / 6, rel=1e-12)


def test_tampered_override_differs_exit_4(msd_run, tmp_path):
    tampered = tmp_path / "tampered.mcap"
    rewrite(msd_run, tampered, metadata={"overrides": '["k=130"]'})
    res = invoke("replay", tampered, "--json", "-o", tmp_path / "r.mcap")
    assert res.exit_code == 4
    report = json.loads(res.output)
    assert "mass.x" in report["differing"] and report["ticks_equal"] is True
    assert any("disagree" in n for n in report["notes"])  # overrides.json still says 120
    assert invoke("replay", tampered, "-q", "-o", tmp_path / "q.mcap").output == ""


def test_tampered_settings_change_ticks(msd_run, tmp_path):
    tampered = tmp_path / "short.mcap"
    rewrite(msd_run, tampered, metadata={"sim.t_end": "0.2"})
    report = replay(tampered, tmp_path / "r.mcap")
    assert not report.identical and not report.ticks_equal and report.ticks == (301, 201)
    assert all(s.identical is False for s in report.signals)
    assert all(s.max_abs == 0.0 for s in report.signals)  # the common ticks still agree


def test_failed_run_replays_to_the_same_failure(tmp_path):
    diagram = write(str(tmp_path), "runaway.yaml", RUNAWAY)
    out = tmp_path / "runaway.mcap"
    assert invoke("run", diagram, "-o", out).exit_code == 1
    report = replay(out, tmp_path / "r.mcap")
    assert report.identical and report.status["recorded"]["state"] == "failed"
    assert report.status["same"] and any("the replay failed" in n for n in report.notes)


def test_file_without_inputs_cannot_be_replayed_exit_1(tmp_path):
    bare = tmp_path / "bare.mcap"
    rec = McapRecorder(bare)
    rec.open(RunInfo(channels=()))
    rec.close(RunStatus("completed", 0.0))
    with pytest.raises(ReplayError, match="embeds no input files"):
        replay(bare)
    res = CliRunner().invoke(main, ["replay", str(bare)])
    assert res.exit_code == 1 and len(res.output.strip().splitlines()) == 1
    assert res.output.startswith(f"error: {bare}: the file embeds no input files")


def test_broken_embedded_diagram_is_exit_1_located_in_the_attachment(msd_run, tmp_path):
    tampered = tmp_path / "broken.mcap"
    with open(MSD, "rb") as fh:
        text = fh.read()
    rewrite(msd_run, tampered,
            attachments={"input/mass_spring_damper.yaml": text.replace(b"type: spring",
                                                                       b"type: sprnig")})
    res = CliRunner().invoke(main, ["replay", str(tampered)])
    assert res.exit_code == 1, res.output
    assert f"{tampered}[input/mass_spring_damper.yaml]:" in res.output
    assert "did you mean `spring`" in res.output and "rastflow-replay-" not in res.output


# -- a run file is data (issue 16 item 5): the crafted-file set --------------------------------

PROBE = """
import os
open(os.environ["RF_PROBE_MARKER"], "w").close()      # the import itself is the harm
from rastflow.registry import lookup
Mass = lookup("mass")
"""

TABLE = """
    version: 1
    name: tabled
    blocks:
      - {id: drive, type: table, params: {file: data.csv, column: f, unit: N}}
      - {id: mass, type: mass, params: {m: 1 kg}}
    connections:
      - {from: drive.y, to: mass.force}
    simulation: {t_end: 0.1 s, dt: 1 ms}
"""


@pytest.fixture
def table_run(tmp_path):
    write(str(tmp_path), "data.csv", "t,f\n0,0\n1,1\n")
    diagram = write(str(tmp_path), "tabled.yaml", TABLE)
    out = tmp_path / "tabled.mcap"
    assert invoke("run", diagram, "-o", out, "-q").exit_code == 0
    return str(out), diagram


def _crafted(src, dst, key, old: bytes, new: bytes):
    data = {a.name: a.data for a in make_reader(open(src, "rb")).iter_attachments()}[key]
    assert old in data
    rewrite(src, dst, attachments={key: data.replace(old, new)})
    return str(dst)


def test_a_module_named_by_a_block_type_is_not_imported_without_trust(msd_run, tmp_path,
                                                                      monkeypatch):
    (tmp_path / "rf_probe_mod.py").write_text(PROBE)
    marker = tmp_path / "imported"
    monkeypatch.setenv("RF_PROBE_MARKER", str(marker))
    monkeypatch.syspath_prepend(str(tmp_path))
    crafted = _crafted(msd_run, tmp_path / "c.mcap", "input/mass_spring_damper.yaml",
                       b"type: mass", b'type: "rf_probe_mod:Mass"')
    res = CliRunner().invoke(main, ["replay", crafted, "-o", str(tmp_path / "r.mcap")])
    assert res.exit_code == 1, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "would import Python code" in lines[0]
    assert "--trust" in lines[0] and "[input/mass_spring_damper.yaml]:" in lines[0]
    assert not marker.exists() and "rf_probe_mod" not in __import__("sys").modules
    assert not (tmp_path / "r.mcap").exists()
    # the user who wrote the file says so: the module is imported, the run replays
    report = replay(crafted, tmp_path / "t.mcap", trust=True)
    assert marker.exists() and not report.hash_matches


def test_the_hint_of_an_unknown_set_name_imports_nothing_in_an_untrusted_load(tmp_path,
                                                                            monkeypatch):
    """The did-you-mean of an unknown --set name reads the meanings of the block
    parameters a diagram parameter sets; in an untrusted load it must not look up (import)
    a `module:Class` type to do so (a crafted run file's overrides reached it)."""
    (tmp_path / "rf_probe_hint_mod.py").write_text(PROBE)
    marker = tmp_path / "imported"
    monkeypatch.setenv("RF_PROBE_MARKER", str(marker))
    monkeypatch.syspath_prepend(str(tmp_path))
    folder = tmp_path / "inputs"
    diagram = write(str(folder), "d.yaml", """
        version: 1
        parameters:
          m: 1 kg
        blocks:
          - {id: mass, type: "rf_probe_hint_mod:Mass", params: {m: $m}}
        simulation: {t_end: 0.1 s, dt: 1 ms}
    """)
    with pytest.raises(rastflow.RastflowError, match="unknown diagram parameter"):
        rastflow.load(diagram, ["zebra_quux=1"], confine_to=str(folder))
    assert not marker.exists() and "rf_probe_hint_mod" not in __import__("sys").modules


@pytest.mark.parametrize("where", ["absolute", "up"])
def test_a_table_outside_the_embedded_inputs_is_not_read(table_run, tmp_path, where):
    run_file, _diagram = table_run
    secret = tmp_path / "secret" / "host.csv"
    secret.parent.mkdir()
    secret.write_text("t,f\n0,5\n1,5\n")
    path = str(secret) if where == "absolute" else "../" * 12 + str(secret).lstrip("/")
    crafted = _crafted(run_file, tmp_path / "c.mcap", "input/tabled.yaml",
                       b"file: data.csv", f"file: {path}".encode())
    res = CliRunner().invoke(main, ["replay", crafted, "-o", str(tmp_path / "r.mcap")])
    assert res.exit_code == 1, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "outside the files the run file carries" in lines[0]
    assert ":" in lines[0].split("error: ", 1)[1]           # located in the attachment
    report = replay(crafted, tmp_path / "t.mcap", trust=True)   # told to: it reads it
    assert not report.identical


def test_the_embedded_table_itself_still_replays(table_run, tmp_path):
    run_file, _ = table_run
    assert replay(run_file, tmp_path / "r.mcap").identical


def test_params_scenario_and_variant_files_outside_the_inputs_are_refused(tmp_path):
    """Every kind of file a diagram names is confined, not only tables and subsystems."""
    folder = str(tmp_path / "d")
    write(folder, "p.yaml", "version: 1\nparameters:\n  f: 1 N\n")
    write(folder, "parts/osc.yaml", OSC)
    write(folder, "base.yaml", NOISY.replace("subsystems:", "params: [p.yaml]\n    subsystems:"))
    write(folder, "main.yaml", "version: 1\nvariant_of: base.yaml\nset: {osc.k: 210 N/m}\n")
    write(folder, "s.yaml", SCENARIO)
    out = tmp_path / "m.mcap"
    res = invoke("run", os.path.join(folder, "main.yaml"), "--scenario",
                 os.path.join(folder, "s.yaml"), "-o", out, "-q")
    assert res.exit_code == 0, res.output
    assert replay(out, tmp_path / "ok.mcap").identical        # as carried: it replays
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for name in ("p.yaml", "base.yaml"):
        (elsewhere / name).write_bytes(open(os.path.join(folder, name), "rb").read())
    for key, old, new, what in [
            ("input/base.yaml", b"params: [p.yaml]", f"params: [{elsewhere}/p.yaml]".encode(),
             "params file"),
            ("input/main.yaml", b"variant_of: base.yaml", f"variant_of: {elsewhere}/base.yaml"
             .encode(), "`variant_of` diagram")]:
        crafted = _crafted(out, tmp_path / "c.mcap", key, old, new)
        with pytest.raises(ReplayError, match=f"{what} .* outside the files the run file"):
            replay(crafted, tmp_path / "r.mcap")
        assert not (tmp_path / "r.mcap").exists()


def test_a_subsystem_outside_the_embedded_inputs_is_refused(noisy_run, tmp_path):
    other = tmp_path / "elsewhere.yaml"
    other.write_text(textwrap.dedent(OSC))
    crafted = _crafted(noisy_run, tmp_path / "c.mcap", "input/noisy.yaml",
                       b"file: parts/osc.yaml", f"file: {other}".encode())
    with pytest.raises(ReplayError, match="subsystem file .* outside the files the run file"):
        replay(crafted, tmp_path / "r.mcap")


@pytest.mark.parametrize("attachments,metadata,says", [
    ({"input/../../escape.yaml": b"version: 1\n"}, None, "points outside its folder"),
    # an added input by absolute path is laid out inside the replay's folder, not at /etc
    ({"input//etc/x.yaml": b"version: 1\n"}, None, "do not hash to the recorded"),
    (None, {"overrides": "not json"}, "not a JSON list"),
    (None, {"overrides": '{"k": 1}'}, "not a list of strings"),
    (None, {"overrides": '["k=9**9**9 N/m"]'}, "power of a power"),
    (None, {"diagram": ""}, "names no diagram"),
    (None, {"diagram": "../../../etc/passwd"}, "is not among the embedded inputs"),
    (None, {"sim.t_end": "-1"}, "t_end must be a finite time above 0 s"),
    (None, {"sim.dt": "{}"}, "dt must be a finite step"),
    (None, {"sim.solver": "__import__('os')"}, "unknown solver"),
])
def test_crafted_run_files_are_one_line_errors_or_differences(msd_run, tmp_path, attachments,
                                                             metadata, says):
    """Swapped or added attachments and metadata of the wrong type: exit 1 with one line
    naming the file, or a replay that reports the difference (exit 4); no traceback, no
    file outside the output."""
    import tempfile

    crafted = tmp_path / "c.mcap"
    rewrite(msd_run, crafted, metadata=metadata, added=attachments)
    before = set(os.listdir(tmp_path))
    # where `input/../../escape.yaml` would land from the replay's temporary folder
    escape = os.path.join(tempfile.gettempdir(), "escape.yaml")
    assert not os.path.exists(escape)
    res = CliRunner().invoke(main, ["replay", str(crafted), "-o", str(tmp_path / "r.mcap")])
    assert res.exit_code in (0, 1, 4), res.output
    assert "Traceback" not in res.output
    if res.exit_code == 1:
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and str(crafted) in lines[0]
        assert says in lines[0]
    else:
        assert says in res.output
    assert set(os.listdir(tmp_path)) - before <= {"r.mcap"}
    assert not os.path.exists(escape)
    assert not os.path.exists("/etc/x.yaml")


def test_an_interrupted_recording_is_replayed_only_up_to_where_it_stopped(tmp_path):
    from rastflow.api import load
    from rastflow.engine.runner import RunOptions
    from rastflow.engine.runner import run as run_engine

    model = load(MSD, ["simulation.t_end=20 s"])
    out = tmp_path / "cut.mcap"

    def stop_early(fraction):
        if fraction >= 0.25:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_engine(model, McapRecorder(out), RunOptions.from_model(model),
                   progress=stop_early)
    recorded = rastflow.read_mcap(out)
    assert recorded.status.state == "interrupted"
    report = replay(out, tmp_path / "r.mcap")
    assert report.identical
    replayed = rastflow.read_mcap(report.output)
    assert replayed.status.state == "interrupted"
    assert "end of the recorded run" in replayed.status.reason
    # it stopped near where the recording did, not at t_end = 20 s
    assert recorded.t[-1] <= replayed.t[-1] <= recorded.t[-1] + 1.0
