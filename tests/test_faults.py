"""The standing fault suite (issue 16), growing: what rastflow does when the user, the disk
or the operating system works against a run. Each case checks the exit code, a one-line
error and that nothing the user did not name was written or replaced."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")


def _run(*args: str) -> subprocess.CompletedProcess:
    code = "import sys; from rastflow.cli import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                          text=True, timeout=120, check=False, cwd=ROOT)


def _one_line_error(proc, *words: str) -> None:
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") or ": error: " in lines[0]   # located or not
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in lines[0], lines[0]


def _special_targets(tmp_path):
    fifo = tmp_path / "run.mcap"
    os.mkfifo(fifo)
    yield "fifo", fifo, stat.S_ISFIFO
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        dev = tmp_path / "null.mcap"
        os.mknod(dev, 0o666 | stat.S_IFCHR, os.makedev(1, 3))    # a /dev/null of our own
        yield "device", dev, stat.S_ISCHR


def test_output_onto_a_special_file_is_refused_and_left_as_it_was(tmp_path):
    seen = []
    for kind, target, is_kind in _special_targets(tmp_path):
        proc = _run("run", MSD, "-o", str(target))
        _one_line_error(proc, str(target), "not a regular file")
        assert is_kind(os.lstat(target).st_mode), kind          # still the FIFO / device
        assert not os.path.lexists(str(target) + ".partial")
        seen.append(kind)
    assert "fifo" in seen


def test_output_through_a_symbolic_link_is_refused(tmp_path):
    real = tmp_path / "real.mcap"
    real.write_bytes(b"earlier file")
    link = tmp_path / "link.mcap"
    link.symlink_to(real)
    proc = _run("run", MSD, "-o", str(link))
    _one_line_error(proc, "symbolic link")
    assert os.path.islink(link) and real.read_bytes() == b"earlier file"


def test_a_partial_path_that_is_special_is_refused(tmp_path):
    target = tmp_path / "run.mcap"
    os.mkfifo(str(target) + ".partial")
    proc = _run("run", MSD, "-o", str(target))
    _one_line_error(proc, ".partial", "not a regular file")
    assert not target.exists()
    assert stat.S_ISFIFO(os.lstat(str(target) + ".partial").st_mode)


@pytest.mark.parametrize("name", ["fresh.mcap"])
def test_a_regular_target_is_still_written(tmp_path, name):
    proc = _run("run", MSD, "-o", str(tmp_path / name), "-q")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / name).is_file()


def _read_status(path):
    from rastflow.recording.mcap_reader import read_mcap

    result = read_mcap(str(path))          # the mcap reader checks the CRCs
    return result.status, result


@pytest.mark.parametrize("sig,code", [("SIGTERM", 143), ("SIGHUP", 129), ("SIGINT", 130)])
@pytest.mark.parametrize("backend", ["python", "numba"])
def test_a_termination_signal_leaves_a_valid_file_naming_it(tmp_path, sig, code, backend):
    import random
    import signal
    import time

    if backend == "numba":
        pytest.importorskip("numba")
    rng = random.Random(f"{sig}-{backend}")          # a seeded point in the run
    out = tmp_path / "run.mcap"
    code_text = "import sys; from rastflow.cli import main; sys.exit(main())"
    proc = subprocess.Popen([sys.executable, "-c", code_text, "run", MSD, "--t-end", "3000",
                             "--backend", backend, "-o", str(out), "-q"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    partial = str(out) + ".partial"
    while not os.path.exists(partial) and time.monotonic() < deadline:   # the run started
        time.sleep(0.05)
    time.sleep(rng.uniform(0.3, 1.5))
    proc.send_signal(getattr(signal, sig))
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    status, result = _read_status(out)
    assert status.state == "interrupted"
    assert (sig in status.reason) if sig != "SIGINT" else ("Ctrl-C" in status.reason)
    # (on numba the signal may come while the model loads: interrupted at t = 0)
    assert 0 <= status.t_stop < 3000
    assert result.t.size == 0 or result.t[-1] <= status.t_stop + 1e-9
    assert not os.path.exists(partial)



# (diagram, t_end, settings) per loop: a run of a minute or more (adaptive runs end at 1e7
# steps without a return; dopri5 on the undamped spring would take 4 s, on the RA winch
# 90 s) in compiled calls of a few ms to 0.2 s, so a signal lands inside one
_SECONDARY = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
_LONG_LOOPS = {
    "rk4": (MSD, "1e6", ["simulation.log.rate=0.01 Hz", "damper.c=0"]),
    "dopri5": (_SECONDARY, "1000", ["simulation.log.rate=1 Hz",
                                    "simulation.log.slow_rate=1 Hz"]),
    "rosenbrock": (MSD, "1e5", ["simulation.log.rate=0.1 Hz", "damper.c=0"]),
}


# every loop with SIGINT; SIGTERM and SIGHUP on one loop each (all nine with RASTFLOW_LONG=1)
_LOOP_SIGNALS = [(loop, "SIGINT") for loop in sorted(_LONG_LOOPS)] + [
    ("rk4", "SIGTERM"), ("rosenbrock", "SIGHUP")] + [
    pytest.param(loop, sig, marks=pytest.mark.long) for loop, sig in (
        ("dopri5", "SIGTERM"), ("dopri5", "SIGHUP"), ("rk4", "SIGHUP"), ("rosenbrock", "SIGTERM"))]


@pytest.mark.parametrize("solver,sig", _LOOP_SIGNALS)
def test_a_signal_inside_a_compiled_loop_is_an_interruption(tmp_path, solver, sig):
    """A signal that lands while a numba loop runs is held until the loop returns (raised
    inside numba's result boxing, it was a SystemError or a segmentation fault); the run
    ends as ``interrupted`` naming it, 130, 143 or 129."""
    import random
    import signal
    import time

    pytest.importorskip("numba")
    diagram, t_end, sets = _LONG_LOOPS[solver]
    code_text = "import sys; from rastflow.cli import main; sys.exit(main())"
    base = [sys.executable, "-c", code_text, "run", diagram, "--backend", "numba",
            "--solver", solver, "-q"]
    for item in sets:
        base += ["--set", item]
    warm = subprocess.run([*base, "--t-end", "1", "-o", str(tmp_path / "warm.mcap")],
                          capture_output=True, text=True, timeout=300, check=False, cwd=ROOT)
    assert warm.returncode == 0, warm.stderr              # the loop is compiled and cached
    out = tmp_path / "run.mcap"
    partial = tmp_path / "run.mcap.partial"
    proc = subprocess.Popen([*base, "--t-end", t_end, "-o", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not partial.exists() and time.monotonic() < deadline:   # the run has begun;
        time.sleep(0.01)      # past the loop's set-up (its compiled parts load in ~1 s)
    time.sleep(random.Random(solver + sig).uniform(2.5, 3.0))
    proc.send_signal(getattr(signal, sig))
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == {"SIGINT": 130, "SIGTERM": 143, "SIGHUP": 129}[sig], stderr
    assert "Traceback" not in stderr and "SystemError" not in stderr
    status, _result = _read_status(out)
    assert status.state == "interrupted", status.reason
    assert ("Ctrl-C" if sig == "SIGINT" else sig) in status.reason
    assert 0 < status.t_stop < float(t_end)         # past the first segment: in the loop

@pytest.mark.parametrize("value,says", [
    ("9**9**9 kg", "power of a power"), ("2**2**2**2**2 kg", "power of a power"),
    ("10**400 kg", "beyond"), ("2**x kg", "plain number"),
    ("99999999999**64 kg", "too large"), ("1e300**2 kg", "cannot read"),
    ("1" * 300 + " kg", "characters long")])
def test_hostile_quantities_are_bounded_one_line_errors(value, says):
    import time

    from rastflow.errors import UnitError
    from rastflow.units import to_si

    t0 = time.perf_counter()
    with pytest.raises(UnitError, match=says):
        to_si(value, "kg", what="m")
    assert time.perf_counter() - t0 < 2.0       # refused before pint evaluates it


@pytest.mark.parametrize("value,si", [("3 m^2", 3.0), ("5 s**-1", 5.0), ("9**64 kg", 9.0**64),
                                      ("110 lbf / (18 ft/s)", 89.18496239403892),
                                      ("2 m^(1/2)", 2.0)])
def test_ordinary_powers_still_read(value, si):
    from rastflow.units import to_si

    assert to_si(value, "?") == pytest.approx(si)


def test_a_hostile_set_is_a_located_one_line_error(tmp_path):
    proc = _run("run", MSD, "--set", "m=9**9**9 kg", "-o", str(tmp_path / "never.mcap"))
    assert proc.returncode == 3
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "--set m=9**9**9 kg" in lines[0] and "power of a power" in \
        lines[0]
    assert not (tmp_path / "never.mcap").exists()


@pytest.mark.parametrize("args,says", [
    (["--t-end", "-1"], "t_end must be a finite time above 0"),
    (["--t-end", "0"], "t_end must be a finite time above 0"),
    (["--t-end", "1e300"], "beyond the longest run"),
    (["--seed", "-1"], "seed must be an integer"),
    (["--solver", "bogus"], "unknown solver `bogus`"),
    (["--dt", "1e-12"], "at least 1 ns"),
    (["--dt", "1e300"], "beyond the longest run"),          # found by the fuzz test
    (["--t-end", "1e9"], "1e+12 ticks, beyond 1e+08")])
def test_bad_run_settings_on_the_command_line_exit_2_before_any_file(tmp_path, args, says):
    out = tmp_path / "run.mcap"
    proc = _run("run", MSD, *args, "-o", str(out))
    assert proc.returncode == 2, proc.stderr
    _one_line_error(proc, says)
    assert not out.exists() and not os.path.exists(str(out) + ".partial")


@pytest.mark.parametrize("setting,says", [
    ("simulation.t_end=1e300 s", "beyond the longest run"),
    ("simulation.log.rate=1e-300 Hz", "log rate must be from"),   # not an overflow
    ("simulation.log.rate=1e12 Hz", "to 1 GHz"),
    ("simulation.rtol=2", "below 1"),
    ("simulation.atol=1e-320", "below the smallest normal float"),   # not an "overflow"
    # 1e12 ticks at the default 1 kHz: the run had started, for hours, found by a newcomer
    ("simulation.t_end=1e9", "at the default log rate (1000 Hz) is 1e+12 ticks"),
    ("simulation.dt=1e300 s", "beyond the longest run")])      # an overflow, found by fuzzing
def test_bad_run_settings_in_the_diagram_exit_3_located(tmp_path, setting, says):
    out = tmp_path / "run.mcap"
    proc = _run("run", MSD, "--set", setting, "-o", str(out))
    assert proc.returncode == 3, proc.stderr
    _one_line_error(proc)
    assert says in proc.stderr and f"--set {setting}" in proc.stderr
    assert not out.exists() and not os.path.exists(str(out) + ".partial")


def test_the_api_refuses_bad_settings_before_opening_the_recorder():
    import rastflow
    from rastflow.errors import RastflowError

    model = rastflow.load(MSD)
    with pytest.raises(RastflowError, match="t_end must be a finite time above 0"):
        rastflow.simulate(model, t_end=-1.0)
    with pytest.raises(RastflowError, match="to 1 GHz"):
        rastflow.simulate(model, solver="dopri5", log_rate=1e12)


@pytest.mark.parametrize("name", ["../evil", "/tmp/evil", ".hidden", "a/b", "x\\n"])
def test_a_diagram_name_that_is_a_path_is_refused(tmp_path, name):
    doc = tmp_path / "d.yaml"
    doc.write_text(f"version: 1\nname: {name!r}\nblocks:\n  - {{id: c, type: constant}}\n")
    proc = _run("run", str(doc))
    assert proc.returncode == 3, proc.stderr
    _one_line_error(proc, "`name` must be a plain name")


@pytest.mark.parametrize("content,says", [
    (b"version: 1\nname: caf\xe9\nblocks: []\n", "not UTF-8 text: byte 0xe9"),
    ("version: 1\nblocks: []\n".encode("utf-16"), "UTF-16 or binary"),
    (b"version: 1\x07\nblocks: []\n", "control character 0x0007"),
    (b"version: 1\nblocks: " + b"[" * 300 + b"]" * 300 + b"\n", "nested too deeply"),
    (b'version: 1\nblocks:\n  - {id: c, type: ":"}\n', "neither a registered name"),
    (b'version: 1\nblocks:\n  - {id: c, type: ".foo:X"}\n', "neither a registered name"),
    (b'version: 1\nblocks:\n  - {id: "c\\n", type: constant}\n', "must be a name")])
def test_malformed_diagram_files_are_one_line_errors(tmp_path, content, says):
    doc = tmp_path / "d.yaml"
    doc.write_bytes(content)
    proc = _run("check", str(doc))
    assert proc.returncode == 3, proc.stderr
    _one_line_error(proc, says)
    assert proc.stderr.startswith(str(doc))


def test_a_device_as_a_diagram_is_refused_without_reading_it_all():
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    proc = _run("check", "/dev/zero")
    assert proc.returncode == 3
    _one_line_error(proc, "larger than 1 MB")


def test_a_large_yaml_file_is_refused_before_it_is_parsed(tmp_path):
    """Item 10: PyYAML builds about 50,000 nodes a second here, so a 4 MB file took 40 s;
    the limit (1 MB, about 4 s of parsing at worst) is enforced before parsing."""
    from rastflow.diagram.yamlio import MAX_YAML_BYTES

    with open(MSD, encoding="utf-8") as fh:
        base = fh.read()
    big = tmp_path / "big.yaml"
    rows = "".join(f"  - {{a: {i}, b: [1, 2, 3]}}\n" for i in range(MAX_YAML_BYTES // 20))
    big.write_text(base.replace("simulation:", "junk:\n" + rows + "simulation:"))
    assert big.stat().st_size > MAX_YAML_BYTES
    proc = _run("check", str(big))
    assert proc.returncode == 3
    _one_line_error(proc, "larger than 1 MB", str(big))


def test_foreign_files_given_as_run_files_are_named_one_line_errors(tmp_path):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(os.urandom(1000))
    for args, says in ((["export", str(garbage), "-o", str(tmp_path / "g.csv")],
                        "not an MCAP file"),
                       (["inspect", str(garbage)], "not an MCAP file"),
                       (["inspect", MSD], "a diagram?")):
        proc = _run(*args)
        assert proc.returncode == 1, proc.stderr
        _one_line_error(proc, says)
    assert not (tmp_path / "g.csv").exists()


def test_an_output_in_a_missing_folder_names_the_folder(tmp_path):
    """A usage error (exit 2, found before any work), as a folder given for a file is: it
    was exit 1, "simulation failure", which a newcomer did not expect."""
    out = tmp_path / "nowhere" / "run.mcap"
    proc = _run("run", MSD, "-o", str(out))
    assert proc.returncode == 2
    _one_line_error(proc, "does not exist", str(tmp_path / "nowhere"))
    assert "None" not in proc.stderr
    run_file = tmp_path / "run.mcap"
    assert _run("run", MSD, "-q", "-o", str(run_file)).returncode == 0
    for args in (["replay", str(run_file), "-o", str(out)],
                 ["graph", MSD, "-o", str(tmp_path / "nowhere" / "g.dot")],
                 ["run", MSD, "-o", os.devnull]):
        proc = _run(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        _one_line_error(proc)
    assert sorted(os.listdir(tmp_path)) == ["run.mcap"]


@pytest.mark.parametrize("command,name", [("plot", "x.png"), ("export", "x.csv")])
def test_a_view_into_a_missing_folder_names_the_folder(tmp_path, command, name):
    # plot named its temporary file ("x.png.10441.tmp: No such file or directory") and
    # export said only "No such file or directory"
    run_file = tmp_path / "run.mcap"
    assert _run("run", MSD, "-q", "-o", str(run_file)).returncode == 0
    args = [command, str(run_file)] + (["mass.x"] if command == "plot" else [])
    proc = _run(*args, "-o", str(tmp_path / "nowhere" / name))
    assert proc.returncode == 2
    _one_line_error(proc, "does not exist", str(tmp_path / "nowhere"))
    assert ".tmp" not in proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["run.mcap"]


def test_files_written_whole_get_the_umasks_mode(tmp_path):
    # atomic_write's temporary file is renamed into place: made by mkstemp it was 0o600,
    # a plot or export its owner alone could read
    from rastflow.files import atomic_write

    old = os.umask(0o022)
    try:
        atomic_write(str(tmp_path / "a.txt"), lambda tmp: open(tmp, "w").write("x"))
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "a.txt").st_mode) == 0o644
    assert os.listdir(tmp_path) == ["a.txt"]


def test_an_interrupted_export_leaves_no_partial_file(tmp_path, monkeypatch):
    import csv

    from rastflow.recording import csv_export

    run_file = tmp_path / "run.mcap"
    assert _run("run", MSD, "-q", "-o", str(run_file)).returncode == 0
    target = tmp_path / "x.csv"
    target.write_text("an earlier export\n")

    real = csv.writer

    class Failing:
        def __init__(self, out, **kw):
            self.inner = real(out, **kw)

        def writerow(self, row):
            self.inner.writerow(row)

        def writerows(self, rows):
            raise KeyboardInterrupt

    monkeypatch.setattr(csv_export.csv, "writer", Failing)
    with pytest.raises(KeyboardInterrupt):
        csv_export.export_csv(str(run_file), str(target))
    assert target.read_text() == "an earlier export\n"     # untouched, no half file
    assert sorted(os.listdir(tmp_path)) == ["run.mcap", "x.csv"]


@pytest.mark.parametrize("given", ["bounse", "diagrams/scenarios/bounse.yaml"])
def test_a_mistyped_scenario_says_which_file_was_meant(given):
    proc = _run("run", os.path.join(ROOT, "diagrams", "secondary_control.yaml"),
                "--scenario", given, "-o", os.devnull)
    assert proc.returncode == 2
    _one_line_error(proc, "did you mean", "bounce.yaml")
    assert "scenarios/diagrams" not in proc.stderr           # the path was doubled


# -- item 2: a full disk -----------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A 300 kB tmpfs where the tests may mount one (root on Linux), else None."""
    where = tmp_path / "disk"
    where.mkdir()
    if not (sys.platform.startswith("linux") and os.geteuid() == 0):
        yield None
        return
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(where)],
                          capture_output=True, check=False)
    if done.returncode:
        yield None
        return
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=False)


def _mcap_bytes(path) -> bytes:
    with open(path, "rb") as f:
        return f.read()


def test_a_full_disk_stops_the_run_at_once_and_leaves_the_earlier_file(small_disk):
    if small_disk is None:
        pytest.skip("no tmpfs here (needs root on Linux); the fake-failure tests cover it")
    out = small_disk / "run.mcap"
    assert _run("run", MSD, "--t-end", "1", "-o", str(out), "-q").returncode == 0
    before = _mcap_bytes(out)
    proc = _run("run", MSD, "--t-end", "300", "-o", str(out))     # 10 MB into 300 kB
    assert proc.returncode == 1
    _one_line_error(proc, str(out), "no space left on device after", "s simulated",
                    "is as it was")
    assert _mcap_bytes(out) == before
    assert sorted(os.listdir(small_disk)) == ["run.mcap"]          # no .partial left


def test_a_disk_full_at_open_is_one_line_and_leaves_nothing(small_disk):
    if small_disk is None:
        pytest.skip("no tmpfs here (needs root on Linux); the fake-failure tests cover it")
    with open(small_disk / "fill", "wb") as f:           # fill it up
        try:
            f.write(b"\0" * 400_000)
        except OSError:
            pass
    out = small_disk / "run.mcap"
    proc = _run("run", MSD, "--t-end", "300", "-o", str(out))
    assert proc.returncode == 1
    _one_line_error(proc, str(out), "no space left on device when the file was opened",
                    "no file was left")
    assert sorted(os.listdir(small_disk)) == ["fill"]


class _Budget:
    """A file whose writes fail (ENOSPC) once ``left`` bytes are used up."""

    def __init__(self, f, left: int):
        self.f, self.left = f, left

    def write(self, data):
        import errno

        self.left -= len(data)
        if self.left < 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.f.write(data)

    def __getattr__(self, name):
        return getattr(self.f, name)


def _failing_file(base, budget: int):
    """The recorder's partial-file class on a disk that fills after ``budget`` bytes: a full
    disk where no small one can be mounted."""

    class Failing(base):
        def __init__(self, path):
            super().__init__(path)
            self._f = _Budget(self._f, budget)

    return Failing


@pytest.mark.parametrize("writer", ["bulk", "mcap", "foxglove"])
@pytest.mark.parametrize("budget", [50, 200_000])        # at open; during the run
def test_a_failed_write_is_one_error_and_no_partial_file(tmp_path, monkeypatch, capfd,
                                                         writer, budget):
    from rastflow.api import load, simulate
    from rastflow.errors import RastflowError
    from rastflow.recording import mcap_recorder

    if writer == "foxglove":
        pytest.importorskip("foxglove")
    monkeypatch.setattr(mcap_recorder, "_GuardedFile",
                        _failing_file(mcap_recorder._GuardedFile, budget))
    out = tmp_path / "run.mcap"
    out.write_bytes(b"the earlier file")
    model = load(MSD)
    rec = mcap_recorder.McapRecorder(out, writer=writer)
    with pytest.raises(RastflowError) as info:
        simulate(model, t_end=300.0, recorder=rec)
    text = str(info.value)
    assert "\n" not in text and "no space left on device" in text.lower()
    assert ("when the file was opened" in text) == (budget == 50)
    assert rec.failed and not rec.finished
    assert out.read_bytes() == b"the earlier file"
    assert sorted(os.listdir(tmp_path)) == ["run.mcap"]
    assert capfd.readouterr().err.count("McapError") == 0   # the SDK's warnings are dropped


# -- item 9: salvage of a killed run -----------------------------------------------------------

def _messages(path) -> dict:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return {(ch.topic, m.log_time): m.data
                for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)}


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_a_killed_run_is_recovered_message_for_message(tmp_path, backend):
    import math
    import random
    import signal
    import time

    if backend == "numba":
        pytest.importorskip("numba")
    rng = random.Random(f"kill-{backend}")
    out = tmp_path / "run.mcap"
    code_text = "import sys; from rastflow.cli import main; sys.exit(main())"
    proc = subprocess.Popen([sys.executable, "-c", code_text, "run", MSD, "--t-end", "3000",
                             "--backend", backend, "-o", str(out), "-q"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    partial = tmp_path / "run.mcap.partial"
    deadline = time.monotonic() + 120
    while (not partial.exists() or partial.stat().st_size < 2_000_000) \
            and time.monotonic() < deadline and proc.poll() is None:   # chunks are written
        time.sleep(0.02)
    time.sleep(rng.uniform(0.0, 0.5))
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert partial.exists() and not out.exists()
    recovered = tmp_path / "recovered.mcap"
    done = _run("recover", str(partial), "-o", str(recovered), "--json")
    assert done.returncode == 0, done.stderr
    import json

    report = json.loads(done.stdout)
    assert report["ticks"] > 0 and report["lost_bytes"] >= 0
    status, result = _read_status(recovered)             # CRCs checked, status read back
    assert status.state == "interrupted" and "recovered by `rastflow recover`" in status.reason
    assert result.t[-1] == pytest.approx(report["t_stop"])
    # the same run, not interrupted, a little past where the killed one got to
    t_end = math.ceil(report["t_stop"] * 100 + 1) / 100
    whole = tmp_path / "whole.mcap"
    assert _run("run", MSD, "--t-end", str(t_end), "--backend", backend, "-o", str(whole),
                "-q").returncode == 0
    got, want = _messages(recovered), _messages(whole)
    signals = {k: v for k, v in got.items() if not k[0].startswith("/_")}
    assert len(signals) == report["ticks"] * 4           # msd: 4 block channels a tick
    for key, data in signals.items():
        assert want[key] == data, key
    # and it replays, up to where it stopped
    replayed = _run("replay", str(recovered), "-o", str(tmp_path / "replay.mcap"))
    assert replayed.returncode == 0, replayed.stdout + replayed.stderr


def test_recover_says_where_a_cut_file_ends(tmp_path):
    import rastflow
    from rastflow.recording.recover import recover

    whole = tmp_path / "run.mcap"
    rastflow.simulate(rastflow.load(MSD), t_end=2.0, out=str(whole))
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap.partial"
    cut.write_bytes(data[: len(data) * 2 // 3])          # inside a chunk record
    report = recover(str(cut), str(tmp_path / "cut.mcap"))
    # mcap's EndOfFile (no message) or struct's "unpack requires ..." read as what they mean
    assert report.stopped_because == "the file ends inside a record"
    assert report.lost_bytes > 0 and report.ticks > 0


def test_recover_refuses_what_it_cannot_use(tmp_path):
    foreign = tmp_path / "x.mcap.partial"
    foreign.write_bytes(b"not an mcap at all")
    proc = _run("recover", str(foreign), "-o", str(tmp_path / "x.mcap"))
    _one_line_error(proc, "not an MCAP file")
    assert proc.returncode == 1 and not (tmp_path / "x.mcap").exists()
    header_only = tmp_path / "h.mcap.partial"
    header_only.write_bytes(b"\x89MCAP0\r\n")
    proc = _run("recover", str(header_only))
    _one_line_error(proc, "nothing to recover")
    existing = tmp_path / "h.mcap"
    existing.write_text("keep")
    proc = _run("recover", str(header_only))
    assert proc.returncode == 2 and existing.read_text() == "keep"


def test_a_signal_while_a_tick_is_logged_writes_only_whole_ticks():
    """CI caught a SIGHUP landing inside ``_LogSink.__call__``: a time was buffered without
    its row and the error path's flush failed to reshape. A tick is now one append of its
    time and row together, so an interrupt while its row is taken leaves no part of it."""
    from rastflow.engine.runner import _LogSink

    class Plan:
        scalar = False
        calls = 0

        def row(self, env):
            Plan.calls += 1
            if Plan.calls == 3:
                raise KeyboardInterrupt
            return [float(env[0]), 2.0 * env[0]]

    written = []

    class Recorder:
        def write_signals(self, t_ns, values):
            written.append((t_ns.copy(), values.copy()))

    sink = _LogSink(Plan(), Recorder())
    sink(0, [1.0])
    sink(10, [2.0])
    with pytest.raises(KeyboardInterrupt):
        sink(20, [3.0])
    sink.flush()                        # the error path's flush
    (t_ns, values), = written
    assert t_ns.tolist() == [0, 10]
    assert values.tolist() == [[1.0, 2.0], [2.0, 4.0]]
    sink.flush()                        # nothing is written twice
    assert len(written) == 1


VDP = os.path.join(ROOT, "diagrams", "examples", "van_der_pol.yaml")
SERVO = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")


def _failed_run(proc, *words: str) -> None:
    """A run that failed: exit 1, the error on the first line, no traceback (the second
    line, if any, names the partial file)."""
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    first = proc.stderr.strip().splitlines()[0]
    assert first.startswith("error: "), proc.stderr
    for word in words:
        assert word in first, first


@pytest.mark.parametrize("backend", ["python", "numba"])
@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_a_derivative_that_is_nan_at_the_start_fails_at_once(tmp_path, backend, solver):
    # mu (1 - x^2) overflows to -inf at mu = 1e308, times v = 0 is NaN: the compiled
    # drivers took a NaN first step from it and retried it for ever (over 10 minutes)
    proc = _run("run", VDP, "--set", "mu=1e308 1/s", "--set", "simulation.t_end=1",
                "--solver", solver, "--backend", backend, "-o", str(tmp_path / "v.mcap"))
    _failed_run(proc, "is not finite")


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_a_derivative_that_overflows_the_error_scale_fails_at_once(tmp_path, backend):
    # v = 1 at the start: f0 = -3e300 is finite but its weighted norm overflows, and the
    # starting-step formula divided by the zero step it gave (a bare ZeroDivisionError)
    diagram = tmp_path / "vdp.yaml"
    with open(VDP, encoding="utf-8") as f:
        text = f.read()
    diagram.write_text(text.replace("{id: vel, type: integrator, initial: {x: 0}}",
                                    "{id: vel, type: integrator, initial: {x: 1}}"))
    proc = _run("run", str(diagram), "--set", "mu=1e300 1/s", "--set", "simulation.t_end=1",
                "--backend", backend, "-o", str(tmp_path / "v.mcap"))
    _failed_run(proc, "overflows the error scale")


@pytest.mark.parametrize("backend,solver", [("python", "dopri5"), ("numba", "dopri5"),
                                            ("numba", "rosenbrock")])
def test_a_nan_step_size_ends_the_run_instead_of_retrying_for_ever(backend, solver):
    # whatever gives a NaN step (here a patched starting step), the loops' step-size floor
    # must catch it: `h < h_floor` is false for NaN, and the loops retried without end
    code = f"""
import rastflow
from rastflow.engine import compiled_variable
from rastflow.errors import SolverError
from rastflow.solvers import control
control.initial_step = compiled_variable.initial_step = lambda *a, **k: float("nan")
model = rastflow.load({SERVO!r}, overrides=["simulation.t_end=0.1"])
try:
    rastflow.simulate(model, solver={solver!r}, backend={backend!r})
except SolverError as exc:
    print("failed:", exc)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, check=False, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("failed: "), proc.stdout
    assert "stopped at t = 0 s" in proc.stdout or "non-finite" in proc.stdout, proc.stdout


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_a_max_step_below_the_float_spacing_ends_the_run(tmp_path, backend):
    # accepted steps of 1e-300 s: past t = 4.5e-285 t + h == t, and the python driver
    # (which counts no steps) accepted them for ever
    proc = _run("run", VDP, "--set", "simulation.max_step=1e-300", "--set",
                "simulation.t_end=1", "--backend", backend, "-o", str(tmp_path / "v.mcap"))
    _failed_run(proc, "stopped at t = ")
