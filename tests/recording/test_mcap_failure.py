"""A failed or interrupted run still leaves a finished MCAP; `.partial` until close."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader

from rastflow.recording import McapRecorder, RunStatus, read_mcap, read_metadata


def engine_like_run(rec, info, blocks, fail_after: int, exc: BaseException):
    """What the engine does: open, write blocks, raise part way, close in a finally."""
    status = RunStatus("completed", t_stop=1.0)
    rec.open(info)
    try:
        for i, (t_ns, values) in enumerate(blocks):
            if i == fail_after:
                raise exc
            rec.write_signals(t_ns, values)
    except BaseException as err:
        state = "interrupted" if isinstance(err, KeyboardInterrupt) else "failed"
        status = RunStatus(state, t_stop=float(t_ns[0]) / 1e9, reason=str(err),
                           stats={"steps": i})
        raise
    finally:
        rec.close(status)


@pytest.mark.parametrize("exc", [RuntimeError("solver step too small"), KeyboardInterrupt()])
def test_a_failed_run_leaves_a_readable_file_with_its_status(tmp_path, info, blocks, exc):
    path = tmp_path / "run.mcap"
    with pytest.raises(type(exc)):
        engine_like_run(McapRecorder(path), info, blocks, fail_after=2, exc=exc)
    assert path.exists() and not (tmp_path / "run.mcap.partial").exists()
    with open(path, "rb") as f:  # a finished file: summary, indexes and footer are there
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary() is not None
        assert sum(1 for _ in reader.iter_messages()) == 2 * 64 * len(info.channels)
    res = read_mcap(path)
    written = np.concatenate([v for _, v in blocks[:2]], axis=0)
    assert res.values.tobytes() == written.tobytes()
    assert res.status.state == ("interrupted" if isinstance(exc, KeyboardInterrupt) else "failed")
    assert res.status.reason == str(exc)
    assert res.status.t_stop == blocks[2][0][0] / 1e9
    assert read_metadata(path)["rastflow.status"]["steps"] == "2"


def test_writes_go_to_partial_and_close_renames(tmp_path, info, blocks):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"previous run")
    rec = McapRecorder(path)
    rec.open(info)
    rec.write_signals(*blocks[0])
    assert (tmp_path / "run.mcap.partial").exists()
    assert path.read_bytes() == b"previous run"  # untouched until the new file is complete
    rec.close(RunStatus("completed", t_stop=0.063))
    assert not (tmp_path / "run.mcap.partial").exists()
    assert read_mcap(path).values.shape == (64, info.n_fields)


def test_close_is_idempotent(tmp_path, info, blocks):
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.open(info)
    rec.write_signals(*blocks[0])
    rec.close(RunStatus("failed", t_stop=0.01, reason="first"))
    content = path.read_bytes()
    rec.close(RunStatus("completed", t_stop=9.0))  # e.g. a second finally
    assert path.read_bytes() == content
    assert read_mcap(path).status.reason == "first"


def test_close_without_open_writes_nothing(tmp_path):
    rec = McapRecorder(tmp_path / "run.mcap")
    rec.close(RunStatus("failed", t_stop=0.0, reason="compile error"))
    assert list(tmp_path.iterdir()) == []


def test_write_after_close_and_double_open_raise(tmp_path, info, blocks):
    rec = McapRecorder(tmp_path / "run.mcap")
    with pytest.raises(RuntimeError, match="not opened"):
        rec.write_signals(*blocks[0])
    rec.open(info)
    with pytest.raises(RuntimeError, match="already opened"):
        rec.open(info)
    rec.close(RunStatus("completed", t_stop=0.0))
    with pytest.raises(RuntimeError, match="closed"):
        rec.write_signals(*blocks[0])
    with pytest.raises(RuntimeError, match="closed"):
        rec.write_aux("/_log", 0, {})


def test_bad_input_is_refused_with_a_clear_message(tmp_path, info):
    with pytest.raises(ValueError, match="did you mean `zstd`"):
        McapRecorder(tmp_path / "x.mcap", compression="zstt")
    rec = McapRecorder(tmp_path / "x.mcap")
    rec.open(info)
    with pytest.raises(ValueError, match=r"values \(n, 6\)"):
        rec.write_signals(np.zeros(3, np.int64), np.zeros((3, 5)))
    with pytest.raises(ValueError, match=">= 0"):
        rec.write_signals(np.array([-1]), np.zeros((1, 6)))
    rec.close(RunStatus("failed", t_stop=0.0))
    assert read_mcap(tmp_path / "x.mcap").values.shape == (0, 6)


def test_ctrl_c_during_writes_never_tears_a_message(tmp_path, info, make_blocks):
    """SIGINT arrives while the writer is busy; the file must still hold whole ticks only."""
    import os
    import signal
    import threading

    t_ns, values = make_blocks(info.n_fields, n_ticks=2000, block=2000)[0]
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.open(info)
    timer = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
    written = 0
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            for _ in range(10_000):  # seconds of writing; the interrupt comes after 50 ms
                rec.write_signals(t_ns + written * 1_000_000, values)
                written += len(t_ns)
    finally:
        timer.cancel()
        rec.close(RunStatus("interrupted", t_stop=written / 1e3, reason="KeyboardInterrupt"))
    res = read_mcap(path)  # raises if a record were torn or channels disagreed
    # The block being written when Ctrl-C came was finished first (KeyboardInterrupt is raised
    # as write_signals returns, before the loop counts it): whole blocks only.
    assert len(res.t_ns) in (written, written + len(t_ns)) and len(res.t_ns) > 0
    assert res.values[:len(t_ns)].tobytes() == values.tobytes()
    assert res.status.state == "interrupted"
