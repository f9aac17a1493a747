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
