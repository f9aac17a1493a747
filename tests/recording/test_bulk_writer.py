"""The bulk MCAP writer (rastflow.recording.bulk_mcap, the default): the same messages,
channels, metadata and attachments as the ``mcap`` library's writer, record for record,
with valid chunk and summary CRCs, across chunk boundaries, two-rate phases and auxiliary
messages between blocks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from rastflow.recording import McapRecorder, RunStatus, read_mcap


def _write(path, writer, info, blocks, chunk_size=1 << 20):
    rec = McapRecorder(path, writer=writer, chunk_size=chunk_size)
    rec.open(info)
    for k, (t_ns, values) in enumerate(blocks):
        rec.write_signals(t_ns, values)
        rec.write_aux("/_solver", int(t_ns[-1]), {"step": k, "h": 1e-3, "err": None})
    rec.close(RunStatus("completed", t_stop=1.0))


def _read(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        messages = [(c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
                    for _s, c, m in reader.iter_messages(log_time_order=True)]
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
        attachments = [(a.name, a.media_type, bytes(a.data))
                       for a in reader.iter_attachments()]
    channels = sorted((c.topic, c.message_encoding, tuple(sorted(c.metadata.items())))
                      for c in summary.channels.values())
    schemas = sorted((s.name, s.encoding, bytes(s.data)) for s in summary.schemas.values())
    return messages, metadata, attachments, channels, schemas, summary.statistics


@pytest.mark.parametrize("chunk_size", [1 << 20, 700])     # one chunk; a chunk per few ticks
@pytest.mark.parametrize("every", [1, 3])                   # one rate; a slow channel
def test_bulk_writes_what_the_mcap_library_writes(tmp_path, info, blocks, chunk_size, every):
    channels = list(info.channels)
    channels[1] = dataclasses.replace(channels[1], every=every)
    info = dataclasses.replace(info, channels=tuple(channels))
    _write(tmp_path / "bulk.mcap", "bulk", info, blocks, chunk_size)
    _write(tmp_path / "lib.mcap", "mcap", info, blocks, chunk_size)
    a, b = _read(tmp_path / "bulk.mcap"), _read(tmp_path / "lib.mcap")
    for got, want in zip(a[:5], b[:5], strict=True):
        assert sorted(got, key=repr) == sorted(want, key=repr)
    sa, sb = a[5], b[5]
    assert sa.message_count == sb.message_count == len(a[0])
    assert sa.channel_message_counts == sb.channel_message_counts
    assert (sa.message_start_time, sa.message_end_time) == \
        (sb.message_start_time, sb.message_end_time)
    if chunk_size < 1000:
        assert sa.chunk_count > 10
    # messages in time order, and a linear (unindexed) read sees every record
    times = [m[1] for m in a[0]]
    assert times == sorted(times)
    with open(tmp_path / "bulk.mcap", "rb") as fh:
        kinds = {type(r).__name__ for r in StreamReader(fh, emit_chunks=True,
                                                         validate_crcs=True).records}
    assert {"Header", "Chunk", "MessageIndex", "DataEnd", "Footer"} <= kinds
    with open(tmp_path / "bulk.mcap", "rb") as fh:        # the chunks' insides, decoded
        inner = [r for r in StreamReader(fh, validate_crcs=True).records
                 if type(r).__name__ == "Message"]
    assert len(inner) == len(a[0])
    back = read_mcap(tmp_path / "bulk.mcap")
    lib = read_mcap(tmp_path / "lib.mcap")
    assert back.t_ns.tobytes() == lib.t_ns.tobytes()
    assert back.values.tobytes() == lib.values.tobytes()
    assert np.array_equal(back.t_ns, lib.t_ns)


def test_ticks_without_messages_widen_no_time_range(tmp_path, info, make_blocks):
    """Every channel at every 2nd tick (odd ticks carry no message) and no auxiliary
    message: the statistics and each chunk's time range are those of its messages, as the
    mcap writer has them, and no chunk is empty."""
    info = dataclasses.replace(info, channels=tuple(dataclasses.replace(c, every=2)
                                                    for c in info.channels))
    blocks = make_blocks(info.n_fields, n_ticks=61, block=7)
    for writer in ("bulk", "mcap"):
        rec = McapRecorder(tmp_path / f"{writer}.mcap", writer=writer, chunk_size=700)
        rec.open(info)
        for t_ns, values in blocks:
            rec.write_signals(t_ns, values)
        rec.close(RunStatus("completed", t_stop=1.0))
    a, b = _read(tmp_path / "bulk.mcap"), _read(tmp_path / "mcap.mcap")
    assert (a[5].message_start_time, a[5].message_end_time) == \
        (b[5].message_start_time, b[5].message_end_time) == (0, 60_000_000)
    with open(tmp_path / "bulk.mcap", "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        chunks = reader.get_summary().chunk_indexes
        times = {m.log_time for _s, _c, m in reader.iter_messages()}
        for ci in chunks:
            assert ci.uncompressed_size > 0
            assert ci.message_start_time in times and ci.message_end_time in times


def test_a_killed_run_keeps_every_chunk_compressed_before_it(tmp_path, info, make_blocks):
    """What a killed run's partial file holds: every chunk whose compression finished
    before the last write is in the file (the compression thread holds none back)."""
    import shutil
    import time

    from rastflow.recording.recover import recover

    blocks = make_blocks(info.n_fields, n_ticks=40_000, block=1000)
    rec = McapRecorder(tmp_path / "run.mcap", writer="bulk")       # 1 MiB chunks
    rec.open(info)
    for t_ns, values in blocks:
        rec.write_signals(t_ns, values)
    pending = rec._writer._pending
    deadline = time.monotonic() + 30
    while any(not job.done() for job, *_ in pending) and time.monotonic() < deadline:
        time.sleep(0.01)
    rec.write_aux("/_solver", int(blocks[-1][0][-1]), {"step": 0, "h": 1e-3, "err": None})
    assert not rec._writer._pending
    shutil.copy(rec.partial_path, tmp_path / "killed.mcap.partial")
    report = recover(tmp_path / "killed.mcap.partial", tmp_path / "back.mcap")
    written = rec._writer._size                      # the chunk still being filled
    per_tick = 31 * len(info.channels) + 8 * info.n_fields
    assert report.ticks >= 40_000 - written // per_tick - 1
    rec.close(RunStatus("completed", t_stop=40.0))


def test_a_span_is_cut_into_part_cycles_and_whole_ones():
    """The ticks of a run of phases in a span: a part-cycle at each end, the whole cycles
    between as one piece (first tick, cycles, ticks a cycle)."""
    from rastflow.recording.bulk_mcap import _pieces

    # phases 1..9 of a cycle of 10, in a span whose 37 ticks start at phase 7
    phase = (7 + np.arange(37)) % 10
    ticks = np.flatnonzero((phase >= 1) & (phase <= 9))
    got = _pieces(ticks, 9, False)
    assert got == [(0, 1, 3), (4, 3, 9), (34, 1, 3)]
    covered = sorted(f + 10 * c + j for f, k, m in got for c in range(k) for j in range(m))
    assert covered == ticks.tolist()
    # phase 0 alone: one tick a cycle, every one a whole "run"
    zero = np.flatnonzero(phase == 0)
    assert _pieces(zero, 1, False) == [(int(zero[0]), len(zero), 1)]
    # a run that is the whole cycle: the span's ticks back to back, one piece
    assert _pieces(np.arange(5, 17), 10, True) == [(5, 1, 12)]


def test_a_channel_is_whole_float64_fields_of_the_row():
    import io

    from rastflow.recording.bulk_mcap import BulkWriter

    w = BulkWriter(io.BytesIO(), "none")
    with pytest.raises(ValueError, match="multiples of 8"):
        w.add_ticks(np.array([0], dtype=np.int64), np.array([[1.1, 2.2]]), 0,
                    (((1, 4, 12),),))


def test_files_share_one_compression_thread_and_a_forked_child_starts_its_own(
        tmp_path, info, blocks):
    """The process's writers share one compression thread (a run no longer starts one);
    a child forked after it existed has no such thread and must not wait for it."""
    import multiprocessing
    import threading

    from rastflow.recording import bulk_mcap

    reference = tmp_path / "ref.mcap"
    _write(reference, "bulk", info, blocks, chunk_size=700)
    first = bulk_mcap._compression_thread()
    threads = threading.active_count()
    for k in range(3):
        _write(tmp_path / f"again{k}.mcap", "bulk", info, blocks, chunk_size=700)
        assert _read(tmp_path / f"again{k}.mcap")[0] == _read(reference)[0]
    assert bulk_mcap._compression_thread() is first and threading.active_count() == threads
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")
    child = multiprocessing.get_context("fork").Process(
        target=_write, args=(tmp_path / "child.mcap", "bulk", info, blocks, 700))
    child.start()
    child.join(60)
    if child.is_alive():            # waiting for the parent's thread: a hang
        child.kill()
        child.join()
        pytest.fail("the forked child's write did not finish")
    assert child.exitcode == 0
    assert _read(tmp_path / "child.mcap")[0] == _read(reference)[0]


def test_a_message_larger_than_a_chunk_grows_the_chunk_buffer(tmp_path, info, blocks):
    rec = McapRecorder(tmp_path / "big.mcap", writer="bulk", chunk_size=700)
    rec.open(info)
    rec.write_signals(*blocks[0])
    note = {"text": "x" * 5000}                            # one record, 7 chunks long
    rec.write_aux("/_solver", int(blocks[0][0][-1]), note)
    rec.write_signals(*blocks[1])
    rec.close(RunStatus("completed", t_stop=1.0))
    back = read_mcap(tmp_path / "big.mcap")
    assert back.aux["/_solver"] == [(int(blocks[0][0][-1]), note)]
    t_ns = np.concatenate([blocks[0][0], blocks[1][0]])
    assert np.array_equal(back.t_ns, t_ns)


def test_a_huge_chunk_size_holds_only_what_is_written(tmp_path, info, blocks):
    # the chunk buffer grows with what is written (doubling from 64 KiB), not to the chunk
    # size at once: a 1 TiB chunk size writes a small file
    _write(tmp_path / "huge.mcap", "bulk", info, blocks, chunk_size=1 << 40)
    _write(tmp_path / "ref.mcap", "bulk", info, blocks)
    assert _read(tmp_path / "huge.mcap")[0] == _read(tmp_path / "ref.mcap")[0]


@pytest.mark.parametrize("chunk_size", [1 << 20, 300])     # all in a chunk; overflowing
def test_messages_added_in_one_go_are_the_bytes_of_one_call_each(tmp_path, chunk_size):
    import io

    from rastflow.recording.bulk_mcap import BulkWriter

    def write(many: bool) -> bytes:
        buf = io.BytesIO()
        w = BulkWriter(buf, chunk_size=chunk_size)
        w.start("rastflow", "test")
        sid = w.register_schema("s", "jsonschema", b"{}")
        a, b = (w.register_channel(t, "json", sid) for t in ("/a", "/b"))
        batches = [[(a, 10 * i + k, b'{"k": %d}' % k) for k in range(3)] + [(b, 10 * i, b"{}")]
                   for i in range(12)]
        for batch in batches:
            if many:
                w.add_messages(batch)
            else:
                for cid, t, data in batch:
                    w.add_message(cid, t, data, t)
        w.add_messages([])
        w.finish()
        return buf.getvalue()

    one, bulk = write(False), write(True)
    assert bulk == one
    reader = make_reader(io.BytesIO(bulk), validate_crcs=True)
    assert reader.get_summary().statistics.message_count == 48
    assert (reader.get_summary().statistics.chunk_count > 3) == (chunk_size < 1000)
