"""Reading rastflow MCAP files back: :func:`read_mcap`, :func:`read_attachments`,
:func:`read_metadata`.

Signals come back bit for bit: each channel's message payloads are joined and viewed as one
float64 array (``np.frombuffer``), never decoded one float at a time.

Where the file has a summary with chunk indexes and each chunk its message indexes (what
every MCAP writer rastflow uses writes), the messages are found through those indexes and
gathered with numpy, a chunk at a time (:func:`_indexed_messages`): the README's main job,
714,500 messages, reads in a fraction of a second where mcap's reader, one message at a
time in Python, takes seconds. Each chunk's indexed messages and its other records must
tile it exactly (every message listed once, no record overlapping another): a file laid
out otherwise (no summary, messages outside chunks or missing from an index, a record that
does not match its index) is read by mcap's reader, as before.
"""

from __future__ import annotations

import json
import os
import struct
import warnings
import zlib
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.reader import McapReader, make_reader
from mcap.records import Channel, Schema

from rastflow.recording.base import ChannelSpec, RunStatus
from rastflow.recording.schemas import RUN_METADATA_NAME, STATUS_METADATA_NAME, ros1msg_fields

if TYPE_CHECKING:
    from rastflow.recording.result import Result

_STATUS_KEYS = ("state", "t_stop", "reason", "wall_s")


def read_mcap(path: str | os.PathLike[str]) -> Result:
    """Read a run written by :class:`~rastflow.recording.McapRecorder` into a ``Result``.

    ``ros1``-encoded channels of float64 fields are signals; channels logged at different
    ticks (a two-rate log) share ``Result.t``, the union of their ticks, and each signal reads
    back at its own (``Result.t_of``); ``json`` channels go to ``Result.aux[topic]`` as
    ``[(t_ns, record), ...]`` in file order. ``Result.metadata`` is the ``rastflow.run``
    record and ``Result.status`` the ``rastflow.status`` record (``None`` if absent).
    """
    # Imported here: rastflow.recording.result imports rastflow.recording, so a module-level import
    # would be circular.
    from rastflow.recording.result import Result

    path = os.fspath(path)
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        channels = dict(summary.channels) if summary else {}
        schemas = dict(summary.schemas) if summary else {}
        found = _indexed_messages(stream, summary)
        if found is not None:
            joined, times = found
        else:
            payloads: dict[int, list[bytes]] = {}
            logged: dict[int, list[int]] = {}
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                cid = channel.id
                if cid not in channels:  # only for files without a summary
                    channels[cid] = channel
                    if schema is not None:
                        schemas[schema.id] = schema
                buf = payloads.get(cid)
                if buf is None:
                    buf = payloads[cid] = []
                    logged[cid] = []
                buf.append(message.data)
                logged[cid].append(message.log_time)
            joined = {cid: (b"".join(data), np.array([len(d) for d in data], dtype=np.int64))
                      for cid, data in payloads.items()}
            times = {cid: np.array(t, dtype=np.int64) for cid, t in logged.items()}
        metadata = _metadata(reader)

    specs: list[ChannelSpec] = []
    blocks: list[np.ndarray] = []
    block_ticks: list[np.ndarray] = []
    aux: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for cid in sorted(channels):
        channel = channels[cid]
        ticks = times.get(cid, np.zeros(0, np.int64))
        raw, sizes = joined.get(cid, (b"", np.zeros(0, np.int64)))
        if channel.message_encoding == "json":
            ends = np.cumsum(sizes).tolist()
            aux[channel.topic] = [(t, json.loads(raw[end - size:end]))
                                  for t, size, end in zip(ticks.tolist(), sizes.tolist(),
                                                          ends, strict=True)]
            continue
        if channel.message_encoding != "ros1":
            warnings.warn(f"{path}: skipping channel `{channel.topic}` with message encoding "
                          f"`{channel.message_encoding}`", stacklevel=2)
            continue
        spec = _channel_spec(channel, schemas.get(channel.schema_id), path)
        if len(raw) != 8 * len(spec.fields) * len(ticks):
            raise ValueError(f"{path}: channel `{channel.topic}` messages are not "
                             f"{len(spec.fields)} float64 each")
        specs.append(spec)
        blocks.append(np.frombuffer(raw, dtype="<f8").reshape(len(ticks), len(spec.fields)))
        block_ticks.append(ticks)

    listed = metadata.get("rastflow.channels", {}).get("channels")
    if listed and not specs:
        # no signal message at all (a run that stopped before its first tick): the channels
        # come from the recorder's list
        specs = [ChannelSpec(entry[0], tuple(entry[1]), tuple(entry[2]), entry[3],
                             int(entry[4]) if len(entry) > 4 else 1)
                 for entry in json.loads(listed)]
        blocks = [np.zeros((0, len(s.fields))) for s in specs]
        block_ticks = [np.zeros(0, np.int64) for _ in specs]
    rows: dict[str, np.ndarray] | None = None
    if not block_ticks:
        t_ns = np.zeros(0, np.int64)
    elif all(np.array_equal(ticks, block_ticks[0]) for ticks in block_ticks):
        t_ns = block_ticks[0]
    else:
        # a two-rate log: one time vector, the union; each channel's samples at its rows
        t_ns = np.unique(np.concatenate(block_ticks))
        rows = {}
        full = []
        for spec, block, ticks in zip(specs, blocks, block_ticks, strict=True):
            if np.any(np.diff(ticks) <= 0):
                raise ValueError(f"{path}: channel `{spec.topic}` is logged at other ticks "
                                 f"than the others and its log times do not increase")
            at = np.searchsorted(t_ns, ticks)
            filled = np.full((len(t_ns), block.shape[1]), np.nan)
            filled[at] = block
            full.append(filled)
            if len(at) != len(t_ns):
                rows[spec.topic] = at
        blocks = full
    values = (np.concatenate(blocks, axis=1).astype(np.float64, copy=False) if blocks
              else np.zeros((len(t_ns), 0)))
    status = metadata.get(STATUS_METADATA_NAME)
    return Result(t_ns=t_ns, values=values, channels=tuple(specs), rows=rows,
                  metadata=dict(metadata.get(RUN_METADATA_NAME, {})),
                  status=_status(status) if status is not None else None,
                  aux={k: v for k, v in aux.items() if v}, path=path)


#: a Message record: opcode, record length, channel id, sequence, log and publish time
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8
_OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x05, 0x06, 0x07


def _gather(buf: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """``buf[start:start + width]`` for every start, as an (n, width) uint8 array."""
    return buf[starts[:, None] + np.arange(width, dtype=np.int64)]


def _indexed_messages(stream, summary):
    """Every message through the summary's chunk indexes and the chunks' message indexes:
    ``({channel id: (payloads joined, payload sizes)}, {channel id: log times})`` (numpy
    arrays) in the order mcap's reader gives them (chunk by chunk, file order within one),
    or None where the file is not laid out for that (the caller then reads it message by
    message)."""
    if summary is None or not summary.chunk_indexes or summary.statistics is None:
        return None
    parts: dict[int, list[np.ndarray]] = {}
    sizes: dict[int, list[np.ndarray]] = {}
    ticks: dict[int, list[np.ndarray]] = {}
    count = 0
    for ci in summary.chunk_indexes:
        if ci.compression not in ("", "zstd", "lz4") or (
                ci.message_index_length and not ci.message_index_offsets):
            return None
        stream.seek(ci.chunk_start_offset)
        chunk = stream.read(ci.chunk_length)
        if len(chunk) != ci.chunk_length or chunk[0] != _OP_CHUNK:
            return None
        _t0, _t1, size, crc, n = struct.unpack_from("<QQQII", chunk, 9)
        at = 9 + 32 + n
        compression = chunk[9 + 32:at].decode("utf-8", "replace")
        (length,) = struct.unpack_from("<Q", chunk, at)
        data = chunk[at + 8:at + 8 + length]
        if compression != ci.compression or len(data) != length:
            return None
        try:
            if compression == "zstd":
                import zstandard

                records = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
            elif compression == "lz4":
                import lz4.frame

                records = lz4.frame.decompress(data)
            else:
                records = data
        except Exception:  # noqa: BLE001 - a damaged chunk: mcap's reader reports it
            return None
        if len(records) != size or (crc and zlib.crc32(records) != crc):
            return None
        buf = np.frombuffer(records, dtype=np.uint8)
        found = _chunk_messages(stream, ci, buf, summary.channels)
        if found is None:
            return None
        for cid, offsets, head, payload in found:
            if np.all(payload == payload[0]):
                body = _gather(buf, offsets + _MESSAGE_HEAD, int(payload[0])).ravel()
            else:
                body = np.concatenate([buf[o + _MESSAGE_HEAD:o + _MESSAGE_HEAD + p]
                                       for o, p in zip(offsets.tolist(), payload.tolist(),
                                                       strict=True)])
            parts.setdefault(cid, []).append(body)
            sizes.setdefault(cid, []).append(payload)
            ticks.setdefault(cid, []).append(head[:, 15:23].copy().view("<u8").ravel())
            count += offsets.size
    if count != summary.statistics.message_count:
        return None        # messages outside chunks, or not in the indexes
    joined = {cid: (np.concatenate(p).tobytes(), np.concatenate(sizes[cid]))
              for cid, p in parts.items()}
    times = {cid: np.concatenate(t).astype(np.int64) for cid, t in ticks.items()}
    return joined, times


def _chunk_messages(stream, ci, buf: np.ndarray, channels) -> list | None:
    """``[(channel id, offsets, record heads, payload sizes)]`` of one decompressed chunk
    ``buf`` from its message indexes, in file order per channel; None unless the indexed
    messages and the chunk's other records (schemas, channels: no message) tile the chunk
    exactly, so that every message is read once and none is missed."""
    found = []
    if ci.message_index_offsets:
        stream.seek(min(ci.message_index_offsets.values()))
        index = stream.read(ci.message_index_length)
        pos = 0
        while pos < len(index):
            if index[pos] != _OP_MESSAGE_INDEX or pos + 15 > len(index):
                return None
            rec_len, cid, n_bytes = struct.unpack_from("<QHI", index, pos + 1)
            if (n_bytes % 16 or n_bytes > rec_len - 6 or pos + 9 + rec_len > len(index)
                    or cid not in channels):
                return None
            pairs = np.frombuffer(index, dtype="<u8", count=n_bytes // 8,
                                  offset=pos + 15).reshape(-1, 2)
            pos += 9 + rec_len
            if not pairs.size:
                continue
            offsets = np.sort(pairs[:, 1]).astype(np.int64)      # file order
            if offsets[-1] + _MESSAGE_HEAD > buf.size:
                return None
            head = _gather(buf, offsets, _MESSAGE_HEAD)
            lengths = head[:, 1:9].copy().view("<u8").ravel()
            if (np.any(head[:, 0] != _OP_MESSAGE)
                    or np.any(head[:, 9:11].copy().view("<u2").ravel() != cid)
                    or np.any(lengths < _MESSAGE_HEAD - 9)):
                return None
            payload = (lengths - (_MESSAGE_HEAD - 9)).astype(np.int64)
            found.append((cid, offsets, head, payload))
    # the tiling: records sorted by offset, each ending where the next begins; a gap must
    # hold only records that are not messages (walked one by one: a few at most)
    if found:
        starts = np.concatenate([f[1] for f in found])
        ends = starts + _MESSAGE_HEAD + np.concatenate([f[3] for f in found])
        order = np.argsort(starts, kind="stable")
        starts, ends = starts[order], ends[order]
        if ends[-1] > buf.size or np.any(starts[1:] < ends[:-1]):
            return None                       # overlapping, repeated or beyond the chunk
        gaps = [(0, int(starts[0]))] + [(int(a), int(b)) for a, b in zip(
            ends[:-1][starts[1:] > ends[:-1]], starts[1:][starts[1:] > ends[:-1]],
            strict=True)] + [(int(ends[-1]), buf.size)]
    else:
        gaps = [(0, buf.size)]
    for at, stop in gaps:
        while at < stop:
            if at + 9 > stop or buf[at] == _OP_MESSAGE:
                return None                   # a message no index lists
            (length,) = struct.unpack_from("<Q", buf, at + 1)
            at += 9 + length
        if at != stop:
            return None
    return found


def read_attachments(path: str | os.PathLike[str]) -> dict[str, bytes]:
    """All attachments of an MCAP file, by name."""
    with open(os.fspath(path), "rb") as stream:
        return {att.name: att.data for att in make_reader(stream).iter_attachments()}


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """All metadata records of an MCAP file, by name (``rastflow.run``, ``rastflow.status``)."""
    with open(os.fspath(path), "rb") as stream:
        return _metadata(make_reader(stream))


def _metadata(reader: McapReader) -> dict[str, dict[str, str]]:
    return {record.name: dict(record.metadata) for record in reader.iter_metadata()}


def _channel_spec(channel: Channel, schema: Schema | None, path: str) -> ChannelSpec:
    if schema is None or schema.encoding != "ros1msg":
        raise ValueError(f"{path}: channel `{channel.topic}` has no ros1msg schema")
    try:
        fields = ros1msg_fields(schema.data.decode())
    except ValueError as err:
        raise ValueError(f"{path}: channel `{channel.topic}`: {err}") from None
    meta = channel.metadata
    if "fields" in meta:  # the exact names, where the schema had to rewrite some
        named = tuple(json.loads(meta["fields"]))
        if len(named) != len(fields):
            raise ValueError(f"{path}: channel `{channel.topic}` metadata names {len(named)} "
                             f"fields but its schema has {len(fields)}")
        fields = named
    units = json.loads(meta.get("units", "{}"))
    try:
        every = max(int(meta.get("every", "1")), 1)
    except ValueError:
        every = 1
    return ChannelSpec(topic=channel.topic, fields=fields,
                       units=tuple(str(units.get(f, "")) for f in fields),
                       block_type=meta.get("block_type", ""), every=every)


def _number(text: str) -> int | float | str:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _status(meta: dict[str, str]) -> RunStatus:
    stats: dict[str, Any] = {}
    for key, text in meta.items():
        if key not in _STATUS_KEYS:
            stats[key] = _number(text)
    return RunStatus(state=meta.get("state", ""), t_stop=float(meta.get("t_stop", "nan")),
                     reason=meta.get("reason", ""), stats=stats,
                     wall_s=float(meta.get("wall_s", "0")))
