"""The solver's progress records (``/_solver``, about 200 a run) reach the recorder in
batches through the log sink: the same records as one at a time, fewer calls, at most
``_AUX_BUFFER`` held, and a recorder without ``write_aux_many`` still gets each one."""

from __future__ import annotations

import os

import numpy as np

import rastflow
from rastflow.engine import runner
from rastflow.recording.base import MemoryRecorder
from rastflow.recording.mcap_recorder import McapRecorder

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")


class OneByOne(MemoryRecorder):
    """A recorder of the protocol only (no write_aux_many), counting its calls."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def write_aux(self, topic, t_ns, record) -> None:
        self.calls += 1
        super().write_aux(topic, t_ns, record)


class Batched(OneByOne):
    def __init__(self) -> None:
        super().__init__()
        self.batches: list[int] = []

    def write_aux_many(self, records) -> None:
        self.batches.append(len(records))
        for topic, t_ns, record in records:
            super().write_aux(topic, t_ns, record)


def test_progress_records_come_in_batches_and_equal_one_at_a_time(tmp_path):
    model = rastflow.load(MSD)
    base = rastflow.simulate(model, t_end=2.0)
    one, many = OneByOne(), Batched()
    for rec in (one, many):
        rastflow.simulate(model, t_end=2.0, recorder=rec)
    progress = many.aux["/_solver"][:-1]                  # the last: the run's end
    assert len(progress) > 2 * runner._AUX_BUFFER            # about 200 a run
    assert one.aux == many.aux                               # the same records, in order
    assert one.calls == len(one.aux["/_solver"]) + len(one.aux["/_log"])
    # batched: the progress records in a few calls, none holding more than the cap
    assert len(many.batches) < len(progress) / 10
    assert max(many.batches) <= runner._AUX_BUFFER and sum(many.batches) == len(progress)
    # the records' times and counts are the run's own (growing, the last at t_end)
    times = [t for t, _ in many.aux["/_solver"]]
    assert times == sorted(times) and times[-1] == 2_000_000_000
    assert many.aux["/_solver"][-1][1] == base.stats
    # and an MCAP file holds the same records
    out = str(tmp_path / "run.mcap")
    rastflow.simulate(model, t_end=2.0, out=out)
    back = rastflow.read_mcap(out)
    assert back.aux["/_solver"] == many.aux["/_solver"]
    np.testing.assert_array_equal(back["mass.x"], base["mass.x"])


def test_records_are_written_before_the_run_ends_when_few_ticks_are_logged(monkeypatch):
    # a 1 Hz log holds no block of ticks for long; the progress records do not wait for
    # the run's end: at most _AUX_BUFFER are held at any time
    held: list[int] = []
    original = runner._LogSink.aux

    def spy(self, topic, t_ns, record):
        original(self, topic, t_ns, record)
        held.append(len(self._aux))

    monkeypatch.setattr(runner._LogSink, "aux", spy)
    many = Batched()
    rastflow.simulate(rastflow.load(MSD), t_end=2.0, log_rate=1.0, recorder=many)
    assert held and max(held) < runner._AUX_BUFFER
    assert len(many.batches) >= len(held) // runner._AUX_BUFFER


def test_write_aux_many_checks_each_record_before_writing_any(tmp_path):
    from rastflow.recording.base import RunStatus

    seen = MemoryRecorder()
    rastflow.simulate(rastflow.load(MSD), t_end=0.1, recorder=seen)   # a real RunInfo
    rec = McapRecorder(str(tmp_path / "a.mcap"))
    rec.open(seen.info)
    try:
        rec.write_aux_many([("/_solver", 1, {"steps": 1}), ("/_solvr", 2, {})])
    except KeyError as exc:
        assert "did you mean `/_solver`" in str(exc)
    else:  # pragma: no cover
        raise AssertionError("an undeclared topic was accepted")
    rec.write_aux_many([("/_solver", 3, {"steps": 3, "h": float("nan")})])
    rec.close(RunStatus("completed", t_stop=1e-9))
    back = rastflow.read_mcap(rec.path)
    assert back.aux["/_solver"] == [(3, {"steps": 3, "h": None})]   # nothing of the refused


def test_a_run_ended_by_another_base_exception_still_writes_what_it_held(tmp_path):
    # SystemExit from a progress callback: not Ctrl-C, not an error of the run; the records
    # held by the sink are written before the file is closed, as on the other paths
    model = rastflow.load(MSD)
    whole = Batched()
    rastflow.simulate(model, t_end=2.0, recorder=whole)
    calls = []

    def stop_at_half(fraction):
        calls.append(fraction)
        if fraction >= 0.5:
            raise SystemExit(9)

    cut = Batched()
    try:
        rastflow.simulate(model, t_end=2.0, recorder=cut, progress=stop_at_half)
    except SystemExit:
        pass
    progress = cut.aux["/_solver"][:-1]
    assert len(progress) == len(calls)            # every progress record up to the exit
    assert progress == whole.aux["/_solver"][:len(progress)]
