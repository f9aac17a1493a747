"""Round trip: McapRecorder -> file -> mcap's own reader and read_mcap, bit for bit."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from rastflow.recording import (
    McapRecorder,
    Recorder,
    RunStatus,
    read_attachments,
    read_mcap,
    read_metadata,
)

DONE = RunStatus("completed", t_stop=0.249, reason="", stats={"steps": 250, "rejected": 3},
                 wall_s=0.5)


def record(path, info, blocks, status=DONE, **kwargs):
    rec = McapRecorder(path, **kwargs)
    rec.open(info)
    for t_ns, values in blocks:
        rec.write_signals(t_ns, values)
    rec.close(status)
    return rec


def stacked(blocks):
    return (np.concatenate([t for t, _ in blocks]),
            np.concatenate([v for _, v in blocks], axis=0))


def test_is_a_recorder(tmp_path):
    assert isinstance(McapRecorder(tmp_path / "x.mcap"), Recorder)


def test_mcap_reader_sees_one_ros1_channel_per_block(tmp_path, info, blocks):
    path = tmp_path / "run.mcap"
    record(path, info, blocks)
    t_ns, values = stacked(blocks)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        by_topic = {c.topic: c for c in summary.channels.values()}
        # every signal channel; aux channels that got no message may be left out by the
        # foxglove-sdk writer (it registers channels on first use)
        assert {"/cable", "/primary/pump", "/drum"} <= set(by_topic)
        assert set(by_topic) <= {"/cable", "/primary/pump", "/drum", "/_solver", "/_log"}
        cable = by_topic["/cable"]
        assert cable.message_encoding == "ros1"
        schema = summary.schemas[cable.schema_id]
        assert (schema.encoding, schema.data) == ("ros1msg", b"float64 tension\nfloat64 speed")
        assert json.loads(cable.metadata["units"]) == {"tension": "N", "speed": "m/s"}
        pump_schema = summary.schemas[by_topic["/primary/pump"].schema_id]
        assert pump_schema.data == b"float64[2] q\nfloat64 p_s"
        assert summary.statistics.message_count == len(t_ns) * len(info.channels)

        # Column slices per channel, in channel order: cable 0:2, pump 2:5, drum 5:6.
        columns = {"/cable": slice(0, 2), "/primary/pump": slice(2, 5), "/drum": slice(5, 6)}
        seen = {topic: 0 for topic in columns}
        for _, channel, message in reader.iter_messages(log_time_order=True):
            i = seen[channel.topic]
            assert message.log_time == message.publish_time == t_ns[i]
            row = np.frombuffer(message.data, dtype="<f8")
            assert row.tobytes() == values[i, columns[channel.topic]].tobytes()
            seen[channel.topic] += 1
        assert seen == {topic: len(t_ns) for topic in columns}


def test_read_mcap_returns_values_bit_for_bit(tmp_path, info, blocks):
    path = tmp_path / "run.mcap"
    record(path, info, blocks)
    t_ns, values = stacked(blocks)
    res = read_mcap(path)
    assert res.t_ns.dtype == np.int64 and np.array_equal(res.t_ns, t_ns)
    assert res.values.dtype == np.float64 and res.values.shape == values.shape
    assert res.values.tobytes() == values.tobytes()  # NaN payloads, -0.0 and subnormals too
    assert res.channels == info.channels
    assert res.names == ["cable.tension", "cable.speed", "primary/pump.q[0]",
                         "primary/pump.q[1]", "primary/pump.p_s", "drum.omega"]
    assert res.unit("primary.pump.q[1]") == "m^3/s"
    assert res["/cable.speed"].tobytes() == values[:, 1].tobytes()
    assert res.path == str(path)


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
def test_every_compression_and_many_small_chunks_read_back(tmp_path, info, make_blocks,
                                                           compression):
    blocks = make_blocks(info.n_fields, n_ticks=3000, block=500)
    path = tmp_path / f"{compression}.mcap"
    record(path, info, blocks, compression=compression, chunk_size=4096)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert len(summary.chunk_indexes) > 10  # the data really spans many chunks
        expected = "" if compression == "none" else compression
        assert {c.compression for c in summary.chunk_indexes} == {expected}
    assert read_mcap(path).values.tobytes() == stacked(blocks)[1].tobytes()


def test_attachments_and_metadata_records(tmp_path, info, blocks):
    path = tmp_path / "run.mcap"
    record(path, info, blocks)
    assert read_attachments(path) == {a.name: a.data for a in info.attachments}
    with open(path, "rb") as f:
        media = {a.name: a.media_type for a in make_reader(f).iter_attachments()}
    assert media == {a.name: a.media_type for a in info.attachments}
    meta = read_metadata(path)
    assert meta["rastflow.run"] == info.metadata
    assert meta["rastflow.status"] == DONE.as_metadata()
    res = read_mcap(path)
    assert res.metadata == info.metadata
    assert res.status == DONE  # wall_s 0.5 survives the 6-decimal formatting exactly
    assert res.stats == {"steps": 250, "rejected": 3}


def test_an_empty_run_keeps_its_channels(tmp_path, info):
    path = tmp_path / "empty.mcap"
    record(path, info, [])
    res = read_mcap(path)
    assert res.t_ns.shape == (0,) and res.values.shape == (0, info.n_fields)
    assert res.channels == info.channels
    assert res.aux == {}


def test_field_names_a_schema_cannot_spell_survive(tmp_path, make_blocks):
    from rastflow.recording import ChannelSpec, RunInfo

    fields = ("x-y", "2nd", "q[1]", "q[0]", "ok")
    info = RunInfo(channels=(ChannelSpec("/odd", fields, ("m",) * 5),))
    blocks = make_blocks(5, n_ticks=10, block=10)
    path = tmp_path / "odd.mcap"
    record(path, info, blocks)
    res = read_mcap(path)
    assert res.channels == info.channels
    assert res["odd.q[0]"].tobytes() == blocks[0][1][:, 3].tobytes()


def _foreign(path, second: list[tuple[int, float]]) -> None:
    """A file another tool wrote: channel `/a` at ticks 0, 1, 2; `/b` at ``second``."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        sid = writer.register_schema("x/X", "ros1msg", b"float64 a")
        first = writer.register_channel("/a", "ros1", sid)
        other = writer.register_channel("/b", "ros1", sid)
        for t in range(3):
            writer.add_message(first, t, np.float64(t).tobytes(), t)
        for t, value in second:
            writer.add_message(other, t, np.float64(value).tobytes(), t)
        writer.finish()


def test_a_foreign_file_with_unequal_ticks_reads_each_channel_at_its_own(tmp_path):
    _foreign(tmp_path / "foreign.mcap", [(0, 0.0), (2, 20.0)])
    res = read_mcap(tmp_path / "foreign.mcap")
    assert res.t_ns.tolist() == [0, 1, 2]
    assert res["a.a"].tolist() == [0.0, 1.0, 2.0]
    assert res["b.a"].tolist() == [0.0, 20.0]
    assert res.t_ns_of("b.a").tolist() == [0, 2]


def test_a_foreign_file_whose_ticks_go_back_is_refused(tmp_path):
    _foreign(tmp_path / "foreign.mcap", [(2, 0.0), (1, 0.0)])
    with pytest.raises(ValueError, match="`/b` is logged at other ticks than the others"):
        read_mcap(tmp_path / "foreign.mcap")



@pytest.mark.parametrize("writer", ["bulk", "mcap", "foxglove"])
def test_both_writers_give_the_same_result(tmp_path, info, blocks, writer):
    if writer == "foxglove":
        pytest.importorskip("foxglove")
    path = tmp_path / f"{writer}.mcap"
    rec = McapRecorder(path, writer=writer)
    rec.open(info)
    for t_ns, values in blocks:
        rec.write_signals(t_ns, values)
    rec.write_aux("/_solver", 0, {"steps": 1})
    rec.close(RunStatus("completed", t_stop=1.0))
    result = read_mcap(path)
    t_ns, values = stacked(blocks)
    # bit for bit, NaN and signed zeros included
    assert np.array_equal(result.t_ns, t_ns) and result.values.tobytes() == values.tobytes()
    assert [c.topic for c in result.channels] == [c.topic for c in info.channels]
    assert result.status.state == "completed"
    assert set(read_attachments(path)) == {a.name for a in info.attachments}
