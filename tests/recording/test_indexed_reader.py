"""``read_mcap`` through the chunk and message indexes (numpy, a chunk at a time) gives
the same ``Result`` as mcap's reader, message by message; a file laid out otherwise falls
back to mcap's reader."""

from __future__ import annotations

import io
import os

import numpy as np
import pytest

import rastflow.recording.mcap_reader as reader
from rastflow.recording import McapRecorder, RunStatus, read_mcap


def _slow(path):
    """The same file through mcap's reader only."""
    saved = reader._indexed_messages
    reader._indexed_messages = lambda *args: None
    try:
        return read_mcap(path)
    finally:
        reader._indexed_messages = saved


def _same(a, b) -> None:
    assert a.t_ns.tobytes() == b.t_ns.tobytes()
    assert a.values.tobytes() == b.values.tobytes()        # NaN payloads, -0.0 too
    assert a.channels == b.channels and a.metadata == b.metadata and a.status == b.status
    assert a.aux == b.aux
    assert (a.rows is None) == (b.rows is None)
    if a.rows is not None:
        assert a.rows.keys() == b.rows.keys()
        assert all(np.array_equal(a.rows[k], b.rows[k]) for k in a.rows)


def _indexed(path) -> bool:
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        return reader._indexed_messages(stream, make_reader(stream).get_summary()) is not None


@pytest.mark.parametrize("writer", ["bulk", "mcap", "foxglove"])
@pytest.mark.parametrize("chunk_size", [700, 1 << 20])
def test_the_indexed_read_equals_mcaps_reader(tmp_path, info, blocks, writer, chunk_size):
    if writer == "foxglove":
        pytest.importorskip("foxglove")
    path = tmp_path / f"{writer}.mcap"
    rec = McapRecorder(path, writer=writer, chunk_size=chunk_size)
    rec.open(info)
    for i, (t_ns, values) in enumerate(blocks):
        rec.write_signals(t_ns, values)
        rec.write_aux("/_solver", int(t_ns[0]), {"step": i, "h": 1e-3, "err": None})
    rec.close(RunStatus("completed", t_stop=1.0))
    assert _indexed(path)
    fast = read_mcap(path)
    _same(fast, _slow(path))
    assert len(fast.aux["/_solver"]) == len(blocks) and fast.values.shape[0] == 250


def test_a_two_rate_run_reads_the_same(tmp_path):
    """Channels at different ticks (the main job's 2 kHz aliases and 200 Hz rest)."""
    import rastflow

    servo = os.path.join(os.path.dirname(__file__), os.pardir, os.pardir, "diagrams",
                         "benchmarks", "winch_servo.yaml")
    model = rastflow.load(servo, overrides=[
        "simulation.t_end=0.5", "simulation.log.rate=1 kHz",
        "simulation.log.slow_rate=100 Hz", "simulation.log.fast=cable.y"])
    out = tmp_path / "two.mcap"
    rastflow.simulate(model, out=str(out))
    fast = read_mcap(out)
    assert fast.rows                                    # two rates
    assert _indexed(out)
    _same(fast, _slow(out))


def _unchunked(path) -> None:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f, use_chunking=False)
        writer.start()
        sid = writer.register_schema("x/X", "ros1msg", b"float64 a")
        cid = writer.register_channel("/a", "ros1", sid)
        for t in range(5):
            writer.add_message(cid, t, np.float64(t / 3).tobytes(), t)
        writer.finish()


def test_a_file_without_chunks_is_read_by_mcaps_reader(tmp_path):
    path = tmp_path / "flat.mcap"
    _unchunked(path)
    assert not _indexed(path)
    assert read_mcap(path)["a.a"].tolist() == [t / 3 for t in range(5)]


def test_a_message_index_that_does_not_match_its_chunk_falls_back(tmp_path, info, blocks):
    """A message index pointing into the middle of a record (a damaged or foreign file):
    the indexed read declines, and mcap's reader reads what the chunks hold."""
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, writer="bulk", chunk_size=700)
    rec.open(info)
    for t_ns, values in blocks:
        rec.write_signals(t_ns, values)
    rec.close(RunStatus("completed", t_stop=1.0))
    data = bytearray(path.read_bytes())
    with open(path, "rb") as stream:
        ci = make_reader(stream).get_summary().chunk_indexes[0]
    at = min(ci.message_index_offsets.values())
    # the first entry's offset (after opcode, length, channel id, array length, time)
    offset_at = at + 1 + 8 + 2 + 4 + 8
    value = int.from_bytes(data[offset_at:offset_at + 8], "little")
    data[offset_at:offset_at + 8] = (value + 3).to_bytes(8, "little")
    with open(path, "wb") as f:
        f.write(bytes(data))
    with open(path, "rb") as stream:
        assert reader._indexed_messages(stream, make_reader(stream).get_summary()) is None
    _same(read_mcap(path), _slow(path))


def test_the_gather_is_the_slices():
    buf = np.frombuffer(io.BytesIO(bytes(range(40))).getvalue(), dtype=np.uint8)
    got = reader._gather(buf, np.array([3, 10, 30]), 4)
    assert got.tolist() == [list(range(3, 7)), list(range(10, 14)), list(range(30, 34))]


def _small(path, compression="NONE", n=5, repeat_channels=True, chunk_size=1 << 20):
    """A file of ``n`` one-float messages on `/a`, by mcap's own writer."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        writer = Writer(f, compression=getattr(CompressionType, compression),
                        repeat_channels=repeat_channels, chunk_size=chunk_size)
        writer.start()
        sid = writer.register_schema("x/X", "ros1msg", b"float64 a")
        cid = writer.register_channel("/a", "ros1", sid)
        for t in range(n):
            writer.add_message(cid, t, np.float64(t / 7).tobytes(), t)
        writer.finish()


@pytest.mark.parametrize("compression", ["NONE", "LZ4", "ZSTD"])
def test_each_compression_reads_the_same(tmp_path, compression):
    path = tmp_path / "a.mcap"
    _small(path, compression, n=300, chunk_size=1000)
    assert _indexed(path)
    _same(read_mcap(path), _slow(path))


def _first_index(path):
    """(file bytes, offset of the first chunk's first MessageIndex record)."""
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        ci = make_reader(stream).get_summary().chunk_indexes[0]
    return bytearray(path.read_bytes()), min(ci.message_index_offsets.values())


@pytest.mark.parametrize("damage", ["duplicate", "short array", "odd array", "long array"])
def test_an_index_that_does_not_account_for_every_message_falls_back(tmp_path, damage):
    """A message index whose entries repeat one message or leave one out, or whose array
    length disagrees with its record, keeping the file's message count (the review's
    cases: the indexed read had returned a message twice)."""
    import struct

    path = tmp_path / "a.mcap"
    _small(path)
    data, at = _first_index(path)
    entries = at + 1 + 8 + 2 + 4                    # (time, offset) pairs from here
    if damage == "duplicate":
        data[entries + 2 * 16 + 8:entries + 2 * 16 + 16] = data[entries + 8:entries + 16]
    else:
        (n_bytes,) = struct.unpack_from("<I", data, at + 11)
        struct.pack_into("<I", data, at + 11, {"short array": n_bytes - 16, "odd array": 8,
                                               "long array": n_bytes + 16}[damage])
    path.write_bytes(bytes(data))
    assert not _indexed(path)
    result = read_mcap(path)
    assert result.t_ns.tolist() == [0, 1, 2, 3, 4]
    _same(result, _slow(path))


def test_a_summary_without_channels_falls_back(tmp_path):
    path = tmp_path / "a.mcap"
    _small(path, repeat_channels=False)
    assert not _indexed(path)
