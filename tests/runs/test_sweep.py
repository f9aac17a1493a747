"""Sweeps end to end: rows equal single runs, failures stay rows, limits, resume, outputs.

The sweeps here run the mass-spring-damper example for a short time (the python backend the
suite pins), so each run takes milliseconds; the executors' equality, Dask included, is in
test_sweep_executors.py.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import rastflow
from rastflow.cli import main
from rastflow.runs.design import design_rows
from rastflow.runs.sweep import run_sweep
from rastflow.runs.sweep_file import load_sweep
from rastflow.runs.table import TIMING_COLUMNS, read_table

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")


def _sweep(tmp_path, body: str, name: str = "s.yaml", diagram: str = MSD) -> str:
    path = tmp_path / name
    path.write_text(f"version: 1\ndiagram: {diagram}\n" + body)
    return str(path)


GRID = """
design: grid
seed: 3
set: ["simulation.t_end=0.5 s"]
parameters:
  k: {values: ["80 N/m", "100 N/m", "120 N/m"]}
  c: {values: ["1 N*s/m", "3 N*s/m"]}
metrics:
  x_max: {max: mass.x, from: 0.1 s, unit: mm}
  x_final: {final: mass.x}
  v_rms: {rms: mass.v}
"""


def _single(spec, row, metric_signal="mass.x"):
    model = rastflow.load(spec.diagram, list(spec.sets) + list(row.overrides()), spec.scenario)
    return rastflow.simulate(model, seed=row.seed)


def test_grid_rows_are_the_single_runs_bit_for_bit(tmp_path):
    path = _sweep(tmp_path, GRID)
    out = run_sweep(path, jobs=1)
    df, spec = out.table, load_sweep(path)
    assert len(df) == 6 and list(df["run"]) == list(range(6))
    assert out.how.startswith("parameters set in place")
    assert (df["status"] == "ok").all()
    # the last axis varies fastest; SI values beside the text as written
    assert list(df["c [written]"][:2]) == ["1 N*s/m", "3 N*s/m"]
    assert df["k"][0] == 80.0 and df.attrs["units"]["k"] == "N/m"
    for row in design_rows(spec):
        single = _single(spec, row)
        t, x = single.t, single["mass.x"]
        assert df["x_max"][row.index] == np.max(x[t >= 0.1 - 1e-12])
        assert df["x_final"][row.index] == x[-1]
        assert df["seed"][row.index] == row.seed


def test_a_simulation_axis_reloads_every_run_and_still_matches(tmp_path):
    path = _sweep(tmp_path, """
design: list
parameters:
  simulation.dt: {values: ["1 ms", "0.5 ms"]}
  k: {values: ["90 N/m", "110 N/m"]}
set: ["simulation.t_end=0.3 s"]
metrics:
  x_final: {final: mass.x}
""")
    out = run_sweep(path, jobs=1)
    assert "reloads" in out.how
    spec = load_sweep(path)
    for row in design_rows(spec):
        assert out.table["x_final"][row.index] == _single(spec, row)["mass.x"][-1]


def test_a_failing_run_is_a_row_and_the_sweep_goes_on(tmp_path):
    path = _sweep(tmp_path, """
design: grid
set: ["simulation.t_end=0.2 s"]
parameters:
  m: {values: ["1 kg", "-1 kg", "2 kg"]}
metrics:
  x_max: {max: mass.x}
""")
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "out"), "--jobs",
                                       "1", "-q"])
    assert result.exit_code == 1, result.output
    df = read_table(str(tmp_path / "out"))
    assert list(df["status"]) == ["ok", "failed", "ok"]
    assert "must be positive" in df["error"][1] and np.isnan(df["x_max"][1])
    assert df["error"][0] == "" and np.isfinite(df["x_max"][2])
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "## Failed runs (1)" in summary and "must be positive" in summary


LIMITED = """
design: grid
set: ["simulation.t_end=0.5 s"]
parameters:
  c: {values: ["0.5 N*s/m", "20 N*s/m"]}
metrics:
  x_min: {min: mass.x, unit: mm}
  x_max: {max: mass.x, unit: mm}
limits:
  x_min: {min: "-50 mm"}
"""


def test_limits_mark_runs_and_set_exit_code_4(tmp_path):
    path = _sweep(tmp_path, LIMITED)
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "out"), "--jobs",
                                       "1", "--json"])
    assert result.exit_code == 4, result.output
    report = json.loads(result.output)
    assert report["outside_limits"] == 1 and report["failed"] == 0
    df = read_table(str(tmp_path / "out"))
    # light damping swings below -50 mm, heavy damping does not
    assert list(df["status"]) == ["outside limits", "ok"]
    assert list(df["outside"]) == ["x_min", ""]
    assert os.path.isfile(tmp_path / "out" / "x_min.png")




def _figure_key_of(path: str) -> str:
    from PIL import Image

    from rastflow.runs.outputs import FIGURE_KEY

    with Image.open(path) as im:
        return im.info[FIGURE_KEY]


def test_a_rerun_keeps_the_figures_it_would_draw_the_same(tmp_path, monkeypatch):
    from rastflow.runs import outputs

    path = _sweep(tmp_path, LIMITED)
    out = str(tmp_path / "out")
    run_sweep(path, out=out, jobs=1)
    figure, other = os.path.join(out, "x_min.png"), os.path.join(out, "x_max.png")
    before, key_before = os.stat(figure), _figure_key_of(figure)

    def no_drawing():
        raise AssertionError("a figure was drawn again")

    # the same table: both figures kept as they are, matplotlib never needed
    monkeypatch.setattr(outputs, "_pyplot", no_drawing)
    again = run_sweep(path, out=out, jobs=1)
    assert again.resumed == 2 and again.files["figure:x_min"] == figure
    after = os.stat(figure)
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    assert "![x_min](x_min.png)" in (tmp_path / "out" / "summary.md").read_text()
    monkeypatch.undo()

    # another limit: that metric's figure is drawn again, the other one kept
    kept = os.stat(other)
    (tmp_path / "s.yaml").write_text(open(path).read().replace('"-50 mm"', '"-40 mm"'))
    run_sweep(path, out=out, jobs=1)
    # a new file (written beside, renamed over: another inode) under another key
    assert os.stat(figure).st_ino != before.st_ino
    assert _figure_key_of(figure) != key_before
    assert (os.stat(other).st_ino, os.stat(other).st_mtime_ns) == (kept.st_ino,
                                                                    kept.st_mtime_ns)

    # a figure cut short, or one the user put there: drawn again, whole
    whole = open(figure, "rb").read()
    open(figure, "wb").write(whole[: len(whole) // 2])
    open(other, "wb").write(b"\x89PNG\r\n\x1a\n not a figure")
    run_sweep(path, out=out, jobs=1)
    from PIL import Image

    for name in (figure, other):
        with Image.open(name) as im:
            assert im.info.get(outputs.FIGURE_KEY)
            im.verify()


def test_table_files_agree_and_carry_units(tmp_path):
    path = _sweep(tmp_path, GRID)
    run_sweep(path, out=str(tmp_path / "out"), jobs=1)
    df = read_table(str(tmp_path / "out"))
    csv = pd.read_csv(tmp_path / "out" / "results.csv", keep_default_na=False,
                      na_values=[""])
    assert list(csv.columns) == list(df.columns)
    assert np.array_equal(csv["x_max"].to_numpy(), df["x_max"].to_numpy())
    assert df.attrs["units"]["x_max"] == "m" and df.attrs["units"]["wall_s"] == "s"


def test_dry_run_prints_the_design_and_runs_nothing(tmp_path):
    path = _sweep(tmp_path, GRID)
    result = CliRunner().invoke(main, ["sweep", path, "--dry-run"])
    assert result.exit_code == 0, result.output
    assert "grid design, 6 runs" in result.output and "k=80 N/m  c=1 N*s/m" in result.output
    assert "checked as a run would" in result.output and "set in place" in result.output
    assert not os.path.exists(os.path.splitext(path)[0] + ".out")


def test_an_invalid_sweep_file_is_a_located_error_exit_3(tmp_path):
    path = _sweep(tmp_path, "design: grd\nparameters:\n  k: {values: [1]}\n")
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "o")])
    assert result.exit_code == 3
    assert result.output.startswith(f"{path}:3:") and "grid" in result.output
    assert "Traceback" not in result.output


def test_jobs_and_dask_together_is_a_usage_error(tmp_path):
    path = _sweep(tmp_path, GRID)
    result = CliRunner().invoke(main, ["sweep", path, "--jobs", "2", "--dask", "local:2"])
    assert result.exit_code == 2 and "not both" in result.output


def test_the_output_folder_is_never_written_through_a_link_or_over_a_folder(tmp_path):
    path = _sweep(tmp_path, GRID)
    target = tmp_path / "elsewhere.csv"
    target.write_text("keep me\n")
    (tmp_path / "out").mkdir()
    os.symlink(target, tmp_path / "out" / "results.csv")
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "out"), "-q"])
    # found before any run: a usage error, as for every command's output
    assert result.exit_code == 2 and "symbolic link" in result.output
    assert target.read_text() == "keep me\n"
    (tmp_path / "file").write_text("x")
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "file"), "-q"])
    assert result.exit_code == 2 and "not a folder" in result.output


def test_save_failed_keeps_the_failing_runs_mcap(tmp_path):
    path = _sweep(tmp_path, """
design: list
set: ["simulation.t_end=0.2 s"]
parameters:
  m: {values: ["1 kg", "-1 kg"]}
metrics:
  x_max: {max: mass.x}
save: {mcap: failed}
""")
    out = run_sweep(path, out=str(tmp_path / "out"), jobs=1)
    df = out.table
    assert df["mcap"][0] == ""
    # the bad mass fails at load, before a run file exists: nothing to keep, and said so
    assert df["status"][1] == "failed" and df["mcap"][1] == ""


def test_save_all_writes_run_files_that_replay_bit_for_bit(tmp_path):
    path = _sweep(tmp_path, """
design: list
set: ["simulation.t_end=0.2 s"]
parameters:
  k: {values: ["50 N/m", "150 N/m"]}
metrics:
  x_max: {max: mass.x}
save: {mcap: all}
""")
    df = run_sweep(path, out=str(tmp_path / "out"), jobs=1).table
    assert all(os.path.isfile(p) for p in df["mcap"])
    assert os.path.dirname(df["mcap"][0]) == str(tmp_path / "out" / "mcap")
    result = CliRunner().invoke(main, ["replay", df["mcap"][1], "-q"])
    assert result.exit_code == 0, result.output
    back = rastflow.read_mcap(df["mcap"][1])
    assert float(np.max(back["mass.x"])) == df["x_max"][1]


SLOW = """
design: grid
set: ["simulation.t_end=1 s"]
parameters:
  k: {start: "60 N/m", stop: "140 N/m", num: 12}
metrics:
  x_max: {max: mass.x}
  v_rms: {rms: mass.v}
"""


def _cli(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, RASTFLOW_BACKEND="python")
    return subprocess.Popen([sys.executable, "-m", "rastflow.cli.main", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _lines(path: str) -> int:
    if not os.path.exists(path):
        return 0
    with open(path, encoding="utf-8") as fh:
        return sum(1 for _ in fh)


def _stable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=list(TIMING_COLUMNS))


@pytest.mark.parametrize("how", ["interrupt", "kill"])
def test_an_interrupted_sweep_resumes_to_the_same_table(tmp_path, how):
    path = _sweep(tmp_path, SLOW)
    clean = run_sweep(path, out=str(tmp_path / "clean"), jobs=1).table
    out = str(tmp_path / "out")
    proc = _cli("sweep", path, "-o", out, "--jobs", "1", "-q")
    runs = os.path.join(out, "runs.jsonl")
    deadline = time.monotonic() + 60
    while _lines(runs) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the sweep finished before the test could stop it"
    proc.send_signal(signal.SIGINT if how == "interrupt" else signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    if how == "interrupt":
        assert proc.returncode == 130 and "resumes" in err
        partial = read_table(out)               # a valid table of the runs done so far
        assert 3 <= len(partial) < 12
    else:
        assert proc.returncode == -signal.SIGKILL
    done_before = _lines(runs)
    again = _cli("sweep", path, "-o", out, "--jobs", "1", "--json")
    stdout, err = again.communicate(timeout=120)
    assert again.returncode == 0, err
    report = json.loads(stdout)
    assert report["resumed"] >= min(3, done_before - 1) and report["ran"] == 12 - report[
        "resumed"]
    pd.testing.assert_frame_equal(_stable(read_table(out)), _stable(clean))


def test_an_edited_input_file_reruns_everything(tmp_path):
    diagram = tmp_path / "msd.yaml"
    shutil.copy(MSD, diagram)
    path = _sweep(tmp_path, GRID, diagram=str(diagram))
    out = str(tmp_path / "out")
    first = run_sweep(path, out=out, jobs=1)
    assert first.resumed == 0 and first.ran == 6
    assert run_sweep(path, out=out, jobs=1).resumed == 6
    diagram.write_text(diagram.read_text().replace('x0: {value: "0.1 m"', 'x0: {value: "0.2 m"'))
    third = run_sweep(path, out=out, jobs=1)
    assert third.resumed == 0
    assert third.table["x_final"][0] == pytest.approx(2 * first.table["x_final"][0], rel=1e-9)


@pytest.mark.parametrize("body,where,message", [
    ("design: grid\nparameters:\n  kk: {values: [\"1 N/m\"]}\n", "s.yaml:5:", "does not load"),
    ("design: grid\nparameters:\n  k: {values: [\"1 N/m\"]}\n"
     "metrics:\n  x: {max: mass.xx}\n", "s.yaml:7:", "did you mean `mass.x`"),
    ("design: grid\nparameters:\n  k: {values: [\"1 N/m\"]}\n"
     "metrics:\n  status: {max: mass.x}\n", "s.yaml:7:", "column of the results table"),
    ("design: grid\nparameters:\n  k: {values: [\"1 N/m\"]}\n"
     "save: {signals: [mass.nosuch]}\n", "s.yaml", "save.signals"),
    # a display unit of another dimension would label a length as a force
    ("design: grid\nparameters:\n  k: {values: [\"1 N/m\"]}\n"
     "metrics:\n  x: {max: mass.x, unit: lbf}\n", "s.yaml:7:", "does not measure what `mass.x`"),
    # a window after the runs' end (the mass-spring-damper's 10 s) would fail every run
    ("design: grid\nparameters:\n  k: {values: [\"1 N/m\"]}\n"
     "metrics:\n  x: {max: mass.x, from: 12 s}\n", "s.yaml:7:", "after the runs end"),
])
@pytest.mark.parametrize("how", ["run", "dry run"])
def test_mistakes_found_when_planning_are_invalid_sweeps_exit_3(tmp_path, body, where, message,
                                                                how):
    # a dry run checks what a run checks before its first run; a refused sweep leaves no
    # output folder of its own behind
    path = _sweep(tmp_path, body)
    args = ["-o", str(tmp_path / "o"), "-q"] if how == "run" else ["--dry-run"]
    result = CliRunner().invoke(main, ["sweep", path, *args])
    assert result.exit_code == 3, result.output
    assert where in result.output.splitlines()[0] and message in result.output
    assert "Traceback" not in result.output
    assert not os.path.exists(tmp_path / "o") and not os.path.exists(tmp_path / "s.out")


@pytest.mark.parametrize("axis", ["simulation.t_end", "simulation/t_end"])
def test_a_late_window_is_fine_where_the_sweep_sets_t_end(tmp_path, axis):
    path = _sweep(tmp_path, f"design: grid\nparameters:\n  {axis}: {{values: [12 s, 13 s]}}\n"
                            f"metrics:\n  x: {{max: mass.x, from: 11 s}}\n")
    result = CliRunner().invoke(main, ["sweep", path, "--dry-run"])
    assert result.exit_code == 0, result.output


def test_a_refused_sweep_removes_only_the_folders_it_made(tmp_path, monkeypatch):
    path = _sweep(tmp_path, "design: grid\nparameters:\n  kk: {values: [\"1 N/m\"]}\n")
    deep = tmp_path / "a" / "b" / "c"
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(deep), "-q"])
    assert result.exit_code == 3 and not os.path.exists(tmp_path / "a")
    # the current folder as the output (written as ""): the user's own empty mcap/ stays
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mcap").mkdir()
    result = CliRunner().invoke(main, ["sweep", path, "-o", "", "-q"])
    assert result.exit_code == 3 and os.path.isdir(tmp_path / "mcap")


def test_a_dry_run_plans_for_the_backend_given(tmp_path):
    shipped = os.path.join(ROOT, "diagrams", "sweeps", "winch_servo_k.yaml")
    numba = CliRunner().invoke(main, ["sweep", shipped, "--dry-run", "--backend", "numba"])
    python = CliRunner().invoke(main, ["sweep", shipped, "--dry-run", "--backend", "python"])
    assert numba.exit_code == python.exit_code == 0, numba.output + python.output
    assert "compiled batch loop" in numba.output and "compiled batch loop" not in python.output


def test_a_refused_sweep_keeps_an_output_folder_it_did_not_make(tmp_path):
    path = _sweep(tmp_path, "design: grid\nparameters:\n  kk: {values: [\"1 N/m\"]}\n")
    (tmp_path / "o").mkdir()
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "o"), "-q"])
    assert result.exit_code == 3 and os.path.isdir(tmp_path / "o")


def test_a_limit_table_that_is_not_a_regular_file_is_refused(tmp_path):
    os.mkfifo(tmp_path / "limits.csv")
    path = _sweep(tmp_path, GRID + "limits:\n  x_max: {max: {table: limits.csv, x: k, "
                                   "column: lim}}\n")
    result = CliRunner().invoke(main, ["sweep", path, "--dry-run"])
    assert result.exit_code == 3 and "not a regular file" in result.output


def test_a_trailing_slash_does_not_lead_through_a_linked_output_folder(tmp_path):
    path = _sweep(tmp_path, GRID)
    (tmp_path / "real").mkdir()
    os.symlink(tmp_path / "real", tmp_path / "link")
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "link") + "/",
                                       "-q"])
    # found before any run: a usage error, as for every command's output
    assert result.exit_code == 2 and "symbolic link" in result.output
    assert os.listdir(tmp_path / "real") == []


def test_the_same_sweep_named_another_way_resumes(tmp_path, monkeypatch):
    shutil.copy(os.path.join(ROOT, "diagrams", "sweeps", "mil_r_85111a.csv"), tmp_path)
    path = _sweep(tmp_path, GRID.replace("x_max: {max: mass.x, from: 0.1 s, unit: mm}",
                                         "x_max: {max: mass.x, from: 0.1 s}")
                  + "limits:\n  x_max: {max: \"1 m\"}\n")
    out = str(tmp_path / "out")
    monkeypatch.chdir(tmp_path)
    first = run_sweep("s.yaml", out="out", jobs=1)
    monkeypatch.chdir("/")
    again = run_sweep(path, out=out, jobs=1)
    assert first.ran == 6 and again.resumed == 6 and again.ran == 0


def test_a_bad_dask_address_is_a_usage_error(tmp_path):
    path = _sweep(tmp_path, GRID)
    result = CliRunner().invoke(main, ["sweep", path, "--dask", "local", "-o", str(tmp_path)])
    assert result.exit_code == 2 and "local:N" in result.output


def test_resuming_a_finished_sweep_skips_the_check_and_runs_nothing(tmp_path):
    path = _sweep(tmp_path, GRID)
    out = str(tmp_path / "out")
    first = run_sweep(path, out=out, jobs=1)
    again = run_sweep(path, out=out, jobs=1)
    assert again.ran == 0 and again.how == "every run was already done"
    pd.testing.assert_frame_equal(_stable(again.table), _stable(first.table))


@pytest.mark.parametrize("total,workers", [(1, 1), (5, 1), (50, 2), (64, 2), (600, 8), (7, 4)])
def test_tasks_are_guided_large_first_and_single_runs_last(total, workers):
    from rastflow.runs.sweep import MAX_BATCH, batch_sizes

    sizes = batch_sizes(total, workers)
    assert sum(sizes) == total
    assert all(1 <= n <= MAX_BATCH for n in sizes)
    assert sizes == sorted(sizes, reverse=True)
    # the last tasks are single runs, one per worker at least, so the tail is one run long
    assert sizes[-min(workers, total):] == [1] * min(workers, total)
    assert batch_sizes(10, 2, size=4) == [4, 4, 2]


def test_a_resumed_sweep_cuts_its_rows_as_an_uninterrupted_one():
    from types import SimpleNamespace

    from rastflow.runs.sweep import _batches

    rows = [SimpleNamespace(index=i) for i in range(50)]
    whole = [[r.index for r in b] for b in _batches(rows, rows, 2, None)]
    pending = [r for r in rows if r.index % 3]
    resumed = [[r.index for r in b] for b in _batches(rows, pending, 2, None)]
    assert resumed == [[i for i in b if i % 3] for b in whole if any(i % 3 for i in b)]


def test_the_summary_reproduce_line_runs_from_any_folder(tmp_path, monkeypatch):
    """The sweep file names its diagram relative to itself and the sweep runs from another
    folder; the summary's `rastflow run` line, pasted in a third folder, gives the row's
    numbers bit for bit (absolute paths, words quoted for the shell)."""
    import shlex

    (tmp_path / "models").mkdir()
    shutil.copy(MSD, tmp_path / "models" / "msd spring.yaml")
    (tmp_path / "sweeps").mkdir()
    _sweep(tmp_path / "sweeps", GRID, diagram="'../models/msd spring.yaml'")
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(main, ["sweep", "sweeps/s.yaml", "-o", "out", "-q", "--jobs", "1"])
    assert res.exit_code == 0, res.output
    summary = (tmp_path / "out" / "summary.md").read_text()
    line = summary.split("## Reproduce a run")[1].split("```")[1].strip()
    words = shlex.split(line)
    # `rastflow` where that finds this installation, else its command's absolute path
    assert os.path.basename(words[0]) == "rastflow" and words[1] == "run"
    assert words[0] == "rastflow" or os.access(words[0], os.X_OK)
    assert os.path.isabs(words[2])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    res = CliRunner().invoke(main, words[1:] + ["-o", "rep.mcap", "-q"])
    assert res.exit_code == 0, res.output
    df = read_table(str(tmp_path / "out"))
    assert rastflow.read_mcap("rep.mcap")["mass.x"][-1] == df["x_final"][0]


def test_a_sweep_on_a_terminal_says_when_numba_compiles_its_plan(tmp_path, monkeypatch):
    """The sweep plans with the compiled model, in this process: on a new diagram structure
    numba compiles it there first, and on a terminal the sweep says so (once)."""
    pytest.importorskip("numba")
    from rastflow.cli import common
    from rastflow.codegen import jit

    monkeypatch.setattr(common, "on_terminal", lambda: True)
    monkeypatch.setenv("RASTFLOW_CACHE", str(tmp_path / "cache"))     # nothing cached yet
    monkeypatch.setattr(jit, "_LOADED", {})
    path = _sweep(tmp_path, GRID)
    res = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "out"), "--jobs", "1",
                                    "--backend", "numba"])
    assert res.exit_code == 0, res.output
    notes = [line for line in res.stderr.splitlines() if line.startswith("note: ")]
    assert notes == [f"note: {common.COMPILE_NOTICES['model']}"], res.stderr


def test_a_pool_sweep_on_a_terminal_says_when_its_workers_compile(tmp_path, monkeypatch):
    """A pool's workers compile silently: where numba's cache lacks the diagram's
    functions, the sweep says so before it hands out the runs; once they are cached, not."""
    pytest.importorskip("numba")
    from rastflow.cli import common
    from rastflow.codegen import jit

    monkeypatch.setattr(common, "on_terminal", lambda: True)
    monkeypatch.setenv("RASTFLOW_CACHE", str(tmp_path / "cache"))     # nothing cached yet
    monkeypatch.setattr(jit, "_LOADED", {})
    path = _sweep(tmp_path, GRID)
    said = []
    for attempt in ("cold", "warm"):
        res = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / attempt),
                                        "--jobs", "2", "--backend", "numba"])
        assert res.exit_code == 0, res.output
        said.append([line for line in res.stderr.splitlines()
                     if line == f"note: {common.COMPILE_NOTICES['workers']}"])
    assert said == [[f"note: {common.COMPILE_NOTICES['workers']}"], []], res.stderr
    model = rastflow.load(MSD)
    assert jit.machine_code_cached(model, ("outputs", "batch_run"))


def test_a_compile_note_goes_above_a_progress_bar(monkeypatch):
    """With tqdm loaded (a bar may show), a note is written through ``tqdm.write``, which
    clears the bar's line and draws it again below the note."""
    tqdm = pytest.importorskip("tqdm")
    from rastflow.cli import common
    from rastflow.codegen.jit import notify_compiling

    monkeypatch.setattr(common, "on_terminal", lambda: True)
    written = []
    monkeypatch.setattr(tqdm.tqdm, "write", classmethod(
        lambda cls, text, file=None, **kw: written.append(text)))
    with common.compile_notices(silent=False):
        notify_compiling("workers")
        notify_compiling("workers")                 # once per part
    assert written == [f"note: {common.COMPILE_NOTICES['workers']}"]


def test_the_reproduce_line_names_the_command_a_shell_finds(monkeypatch):
    """`rastflow` where that name finds this installation, else the command's path: the
    README's setup does not activate the venv, so `rastflow` alone is not found there."""
    from rastflow.runs import outputs

    here = os.path.join(os.path.dirname(sys.executable), "rastflow")
    if not os.path.isfile(here):
        pytest.skip("no rastflow command beside this interpreter")
    monkeypatch.setattr(shutil, "which", lambda name: here)
    assert outputs._rastflow_command() == "rastflow"
    monkeypatch.setattr(shutil, "which", lambda name: None)            # not on PATH
    assert outputs._rastflow_command() == here
    monkeypatch.setattr(shutil, "which", lambda name: "/elsewhere/bin/rastflow")
    assert outputs._rastflow_command() == here                        # another one first


def test_a_sweep_resumes_on_the_backend_its_runs_took_and_its_line_names_one_asked_for(
        tmp_path, monkeypatch):
    # the backends agree to rounding, not bit for bit: a row made on one is not the other's
    path = _sweep(tmp_path, GRID)
    out = str(tmp_path / "out")
    first = run_sweep(path, out=out, jobs=1, backend="python")
    assert first.ran == 6
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "backend `python`" in summary
    line = next(s for s in summary.splitlines() if " run " in s and "--seed" in s)
    assert "--backend python" in line
    # none asked, resolved to the same (the suite pins auto to python): the same rows
    again = run_sweep(path, out=out, jobs=1)
    assert again.resumed == 6
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "--backend" not in summary and "backend `" not in summary
    # none asked, but auto now resolves to another backend: the rows run again
    monkeypatch.setenv("RASTFLOW_BACKEND", "interpreted")
    other = run_sweep(path, out=out, jobs=1)
    assert other.resumed == 0 and other.ran == 6


@pytest.mark.parametrize("entry,message", [("sprng.k=3", "did you mean `spring`"),
                                           ("simulation.dt=1 kHz", "expected [time]")])
def test_a_bad_set_entry_is_located_in_the_sweep_file(tmp_path, entry, message):
    path = _sweep(tmp_path, f'design: grid\nset:\n  - "simulation.t_end=0.2 s"\n'
                            f'  - "{entry}"\nparameters:\n  c: {{values: ["1 N*s/m"]}}\n')
    result = CliRunner().invoke(main, ["sweep", path, "--dry-run"])
    assert result.exit_code == 3, result.output
    first = result.output.splitlines()[0]
    assert first.startswith(f"{path}:6:") and message in first
    assert "command line" not in result.output


def test_heatmap_cells_read_as_whole_numbers_from_a_thousand():
    from rastflow.runs.outputs import _cell_text

    assert [_cell_text(v) for v in (94.93, 958.2, 999.7, 1410.4, -2935.5, 0.01234, 2.5e6)] \
        == ["94.9", "958", "1000", "1410", "-2936", "0.0123", "2.5e+06"]


def test_new_limits_mark_a_finished_sweep_again_without_running_it(tmp_path):
    path = _sweep(tmp_path, LIMITED)
    out = str(tmp_path / "out")
    first = run_sweep(path, out=out, jobs=1)
    assert list(first.table["status"]) == ["outside limits", "ok"]
    text = (tmp_path / "s.yaml").read_text()
    # limits (and a comment) changed: the same runs, marked against the new limit
    (tmp_path / "s.yaml").write_text("# looser\n" + text.replace('"-50 mm"', '"-101 mm"'))
    looser = run_sweep(path, out=out, jobs=1)
    assert looser.resumed == 2 and looser.ran == 0
    assert list(looser.table["status"]) == ["ok", "ok"]
    pd.testing.assert_frame_equal(looser.table.drop(columns=["status", "outside"]),
                                  first.table.drop(columns=["status", "outside"]))
    # a metric changed: its values come from the runs, which run again
    (tmp_path / "s.yaml").write_text(text.replace("unit: mm}\n  x_max", "unit: cm}\n  x_max"))
    assert run_sweep(path, out=out, jobs=1).ran == 2


def test_the_summary_reproduces_a_run_outside_its_limits_and_json_counts_the_ok(tmp_path):
    path = _sweep(tmp_path, LIMITED.replace('["0.5 N*s/m", "20 N*s/m"]',
                                            '["20 N*s/m", "0.5 N*s/m"]'))
    result = CliRunner().invoke(main, ["sweep", path, "-o", str(tmp_path / "out"), "--jobs",
                                       "1", "--json"])
    assert result.exit_code == 4, result.output
    report = json.loads(result.output)
    assert (report["ok"], report["outside_limits"], report["failed"]) == (1, 1, 0)
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "Run 1 alone" in summary and "--set 'c=0.5 N*s/m'" in summary
    quiet = CliRunner().invoke(main, ["sweep", path, "--dry-run", "-q"])
    assert quiet.exit_code == 0 and quiet.output == ""


def test_bare_numbers_over_values_the_diagram_writes_in_other_units_are_noted(tmp_path):
    diagram = tmp_path / "msd.yaml"
    diagram.write_text(open(MSD).read().replace('x0: {value: "0.1 m"', 'x0: {value: "100 mm"')
                       .replace('m: {value: "1 kg"', 'm: {value: "1000 g"'))
    path = _sweep(tmp_path, 'design: list\nset: ["m=1"]\nparameters:\n'
                            '  c: {values: ["1 N*s/m", "2 N*s/m"]}\n  x0: {values: [0.1, 0.2]}\n'
                            'metrics:\n  x: {max: mass.x}\n', diagram=str(diagram))
    result = CliRunner().invoke(main, ["sweep", path, "--dry-run"])
    assert result.exit_code == 0, result.output
    notes = [line for line in result.stderr.splitlines() if line.startswith("note:")]
    assert len(notes) == 2, result.stderr
    assert notes[0].startswith(f"note: {path}:4:") and "not in g" in notes[0]
    assert notes[1].startswith(f"note: {path}:7:") and "parameter `x0`" in notes[1] \
        and 'write "0.1 mm"' in notes[1]


def test_the_resume_key_reads_the_sweep_file_as_rastflow_does_in_its_order(tmp_path):
    body = ('design: grid\nset: ["simulation.t_end=0.2 s"]\nparameters:\n'
            '  k: {values: [010, 100]}\n  c: {values: ["1 N*s/m", "3 N*s/m"]}\n'
            'metrics:\n  x: {final: mass.x}\n')
    path = _sweep(tmp_path, body)
    out = str(tmp_path / "out")
    first = run_sweep(path, out=out, jobs=1)
    assert first.ran == 4 and first.table["k"][0] == 10.0       # YAML 1.2: 010 is ten
    # 8 is what YAML 1.1 would read 010 as: another sweep to rastflow, run again
    (tmp_path / "s.yaml").write_text(open(path).read().replace("[010, 100]", "[8, 100]"))
    assert run_sweep(path, out=out, jobs=1).ran == 4
    # the axes swapped: each run index is another pair of values, so every row runs again
    swapped = body.replace("[010, 100]", "[8, 100]").split("\n")
    swapped[3], swapped[4] = swapped[4], swapped[3]
    (tmp_path / "s.yaml").write_text(f"version: 1\ndiagram: {MSD}\n" + "\n".join(swapped))
    again = run_sweep(path, out=out, jobs=1)
    assert again.ran == 4 and list(again.table["c [written]"][:2]) == ["1 N*s/m"] * 2
