"""An MCAP writer whose signal messages are encoded in bulk: a block of log ticks becomes
chunk bytes in a few numpy operations instead of one Python (or Rust) call per message.

Why: a run logs one message per channel per tick; the README's main job writes 714,000 of
them, and at about 1.3 us a message in foxglove-sdk's Rust writer (the per-call cost of its
``log``, 3-6x the pure-Python ``mcap`` writer's) writing was 40 % of the job. Neither
library takes many messages at once, so this module builds the Message and MessageIndex
records of a block with numpy and hands every other record to the ``mcap`` library's own
record classes (``mcap.records``): the file is the same MCAP, record for record, that
``mcap.writer.Writer`` writes (chunks of about ``chunk_size`` uncompressed bytes, zstd or lz4,
message indexes after each chunk, schemas, channels, statistics and chunk, attachment and
metadata indexes in the summary, CRCs of each chunk and of the summary).

Two records are written here byte by byte, as the MCAP specification lays them out:

- Message: opcode 0x05, length u64, channel id u16, sequence u32 (0), log time u64, publish
  time u64, data;
- MessageIndex: opcode 0x07, length u64, channel id u16, records length u32, then
  (log time u64, offset u64) pairs, the offset within the chunk's uncompressed records.

Schemas and channels are written in the data section before the first chunk (as
``Writer(use_chunking=False)`` does) and repeated in the summary.
"""

from __future__ import annotations

import os
import struct
import threading
import zlib
from collections import OrderedDict, defaultdict

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = struct.pack("<8B", 137, 77, 67, 65, 80, 48, 13, 10)
_MESSAGE_HEADER = 31          # opcode 1 + length 8 + channel 2 + sequence 4 + two times 16


def _pieces(ticks: np.ndarray, run: int, whole_cycle: bool) -> list[tuple[int, int, int]]:
    """The ticks of a run of ``run`` phases in a span (ascending), as ``(first tick,
    cycles, ticks a cycle)`` pieces: a part-cycle at either end, the whole cycles between.
    A run that is the whole cycle is one piece (its cycles lie back to back)."""
    if whole_cycle:
        return [(int(ticks[0]), 1, int(ticks.size))]
    starts = np.concatenate(([0], np.flatnonzero(np.diff(ticks) != 1) + 1))
    lengths = np.diff(np.concatenate((starts, [ticks.size])))
    segments = [(int(ticks[i]), int(m)) for i, m in zip(starts, lengths, strict=True)]
    pieces = []
    if segments[0][1] < run:                    # the span starts inside this run
        pieces.append((segments[0][0], 1, segments[0][1]))
        segments = segments[1:]
    tail = None
    if segments and segments[-1][1] < run:      # and ends inside it
        tail = segments.pop()
    if segments:
        pieces.append((segments[0][0], len(segments), run))
    if tail is not None:
        pieces.append((tail[0], 1, tail[1]))
    return pieces


_EMPTY = np.empty(0, np.uint8)
#: the process's chunk compression thread (a ThreadPoolExecutor), shared by its writers;
#: a forked child has no such thread and starts its own
_THREAD = None
_THREAD_LOCK = threading.Lock()


def _after_fork_in_child() -> None:
    global _THREAD, _THREAD_LOCK
    _THREAD_LOCK = threading.Lock()    # it may have been held by a thread the child lacks
    _THREAD = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _compression_thread():
    """The thread that compresses chunks (and computes their CRCs), started with the
    process's first chunk: a file's run no longer waits for a thread of its own to start."""
    global _THREAD
    with _THREAD_LOCK:
        if _THREAD is None:
            from concurrent.futures import ThreadPoolExecutor

            _THREAD = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-chunk")
        return _THREAD


#: zstd's level for the chunks. Chosen: 1, not zstd's default 3. With the messages packed
#: in bulk, compression is most of what logging costs (the README main job: 0.31 s of CPU
#: on the writer's thread against 0.15 s of simulation); level 1 compressed a chunk of the
#: winch servo's log in 1.52 ms/MiB against 2.02 (ratio 4.08 against 4.35), and the main
#: job's file is 30.7 MB against 30.6 MB, its run 283 ms against 314 ms (best of 6
#: alternating pairs, 2-core development VM, load 0.5-0.6, 2026-12-25)
ZSTD_LEVEL = 1


def _compressor(compression: str):
    if compression == "zstd":
        import zstandard

        return "zstd", zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress
    if compression == "lz4":
        import lz4.frame

        return "lz4", lz4.frame.compress
    return "", None


class BulkWriter:
    """The subset of ``mcap.writer.Writer`` the recorder uses, plus :meth:`add_ticks`."""

    def __init__(self, stream, compression: str = "zstd", chunk_size: int = 1 << 20):
        self._stream = stream
        self._compression, self._compress = _compressor(compression)
        self._chunk_size = int(chunk_size)
        self._schemas: OrderedDict[int, Schema] = OrderedDict()
        self._channels: OrderedDict[int, Channel] = OrderedDict()
        self._counts: defaultdict[int, int] = defaultdict(int)
        self._stats = dict(message_count=0, schema_count=0, channel_count=0,
                           attachment_count=0, metadata_count=0, chunk_count=0,
                           message_start_time=0, message_end_time=0)
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        # the chunk being filled: its record bytes (``_buf[:_size]``, written in place, a
        # new buffer for each chunk: the compression thread reads the last one), and per
        # channel (times, offsets) arrays
        self._buf = _EMPTY
        self._size = 0
        self._capacity = 1 << 16  # a new chunk's buffer: the size the last one reached
        self._index: defaultdict[int, list[tuple[np.ndarray, np.ndarray]]] = defaultdict(list)
        # and of single messages: per channel (times, offsets) lists
        self._singles: dict[int, tuple[list[int], list[int]]] = {}
        self._t0: int | None = None
        self._t1 = 0
        self._offset = 0          # bytes written to the stream
        self._layout_cache: dict = {}
        self._pending: list = []  # chunks compressing: (job, size, times, index offsets, index)

    # -- plain records -----------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)

    def _record(self, record) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    def start(self, profile: str, library: str) -> None:
        self._write(MAGIC + self._record(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._schemas[sid] = schema
        self._stats["schema_count"] += 1
        self._flush_chunks()
        self._write(self._record(schema))
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels[cid] = channel
        self._stats["channel_count"] += 1
        self._flush_chunks()
        self._write(self._record(channel))
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._flush_chunks()
        offset = self._offset
        raw = self._record(Metadata(name=name, metadata=dict(data)))
        self._write(raw)
        self._stats["metadata_count"] += 1
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(raw), name=name))

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        self._flush_chunks()
        offset = self._offset
        raw = self._record(Attachment(create_time=create_time, log_time=log_time, name=name,
                                      media_type=media_type, data=data))
        self._write(raw)
        self._stats["attachment_count"] += 1
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=len(raw), create_time=create_time, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))

    # -- messages ----------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, data: bytes,
                    publish_time: int) -> None:
        """One message (the auxiliary JSON channels; its index entry is kept as Python
        numbers until the chunk closes: 200 progress records a run)."""
        record = struct.pack("<BQHIQQ", Opcode.MESSAGE, 22 + len(data), channel_id, 0,
                             log_time, publish_time) + data
        times, offsets = self._singles.setdefault(channel_id, ([], []))
        times.append(log_time)
        offsets.append(self._size)
        size = len(record)
        self._room(size)[self._size:self._size + size] = np.frombuffer(record, np.uint8)
        self._size += size
        self._counts[channel_id] += 1
        self._note_times(log_time, log_time, 1)
        if self._size >= self._chunk_size:
            self._finish_chunk()
        self._drain(keep=len(self._pending))

    def add_messages(self, messages: list[tuple[int, int, bytes]]) -> None:
        """:meth:`add_message` for each ``(channel id, log time, data)`` in turn (publish
        time = log time), their records copied into the chunk in one go where they all fit
        in the chunk in progress; the same bytes as one call each."""
        records = [struct.pack("<BQHIQQ", Opcode.MESSAGE, 22 + len(data), cid, 0, t, t) + data
                   for cid, t, data in messages]
        total = sum(len(r) for r in records)
        if not records or self._size + total >= self._chunk_size:
            for cid, t, data in messages:
                self.add_message(cid, t, data, t)
            return
        at = self._size
        for (cid, t, _data), record in zip(messages, records, strict=True):
            times, offsets = self._singles.setdefault(cid, ([], []))
            times.append(t)
            offsets.append(at)
            at += len(record)
            self._counts[cid] += 1
        self._room(total)[self._size:at] = np.frombuffer(b"".join(records), np.uint8)
        self._size = at
        times = [t for _cid, t, _data in messages]
        self._note_times(min(times), max(times), len(messages))
        self._drain(keep=len(self._pending))

    def add_ticks(self, ticks: np.ndarray, rows: np.ndarray, first_tick: int,
                  phases: tuple[tuple[tuple[int, int, int], ...], ...]) -> None:
        """Log ticks ``ticks`` (int64 ns, ascending) with values ``rows`` (float64, one row
        per tick): at tick number ``first_tick + i`` the channels of
        ``phases[(first_tick + i) % len(phases)]``, each ``(channel id, first byte, end
        byte)`` of the row's bytes (whole float64 fields: multiples of 8), get one message
        each, in that order."""
        n = ticks.shape[0]
        if n == 0:
            return
        cycle = len(phases)
        values = np.ascontiguousarray(rows, dtype="<f8").reshape(n, -1)
        times = ticks.astype(np.uint64)
        phase_of = (first_tick + np.arange(n)) % cycle
        sizes = np.array([layout[0] for layout in self._layouts(phases)],
                         dtype=np.int64)
        tick_size = sizes[phase_of]
        ends = np.cumsum(tick_size)
        # cut the block where the chunk in progress fills up
        start = 0
        while start < n:
            room = max(self._chunk_size - self._size, 1)
            base = ends[start - 1] if start else 0
            stop = int(np.searchsorted(ends, base + room, side="right"))
            stop = min(max(stop, start + 1), n)
            self._add_span(times[start:stop], values[start:stop], phase_of[start:stop],
                           phases, tick_size[start:stop])
            start = stop
            if self._size >= self._chunk_size:
                self._finish_chunk()
        self._drain(keep=len(self._pending))   # what is compressed goes to the file now

    def _layouts(self, phases) -> list:
        """Per phase ``(width, template, fields, where)``: the bytes of one tick's messages
        (``width``), those bytes with every header in place and the times and values left
        zero (``template``), a structured dtype over a tick's bytes naming each message's
        log time ``l<k>``, publish time ``p<k>`` and values ``v<k>`` with the row's columns
        they come from (``fields``: the dtype and ``(k, first column, end column)``), and
        each channel's ``(id, offset of its message within the tick)`` (``where``). Built
        once per phase table."""
        cached = self._layout_cache.get(phases)
        if cached is not None:
            return cached
        layouts = []
        for channels in phases:
            template, where, within = [], [], 0
            names, formats, offsets, columns = [], [], [], []
            for k, (cid, first, end) in enumerate(channels):
                size = end - first
                if first % 8 or size % 8 or size < 0:
                    raise ValueError(f"channel {cid}: bytes {first}..{end} of a row are not "
                                     f"whole float64 fields (multiples of 8)")
                template.append(struct.pack("<BQHI", Opcode.MESSAGE, 22 + size, cid, 0)
                                + bytes(16 + size))
                names += [f"l{k}", f"p{k}"]
                formats += ["<u8", "<u8"]
                offsets += [within + 15, within + 23]
                if size:
                    names.append(f"v{k}")
                    formats.append(("<f8", (size // 8,)))
                    offsets.append(within + 31)
                    columns.append((k, first // 8, end // 8))
                where.append((cid, within))
                within += _MESSAGE_HEADER + size
            dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                              "itemsize": within}) if within else None
            layouts.append((within, np.frombuffer(b"".join(template), dtype=np.uint8),
                            (dtype, tuple(columns)), where))
        self._layout_cache[phases] = layouts
        return layouts

    def _groups(self, phases) -> list[tuple[int, int]]:
        """The runs ``(a, b)`` of consecutive phases ``a..b`` of the cycle that write the
        same channels (a two-rate log: phase 0 alone, then every other phase), so their
        ticks lie back to back in the same layout."""
        key = ("groups", phases)
        cached = self._layout_cache.get(key)
        if cached is None:
            cached, a = [], 0
            for p in range(1, len(phases) + 1):
                if p == len(phases) or phases[p] != phases[a]:
                    cached.append((a, p - 1))
                    a = p
            self._layout_cache[key] = cached
        return cached

    def _add_span(self, times, values, phase_of, phases, tick_size) -> None:
        """The messages of ticks ``times`` (with rows ``values``, phases ``phase_of``) as
        one piece of chunk records. Each run of same-layout phases (:meth:`_groups`) is
        written through views of the piece: a run's ticks in one cycle are back to back,
        and the cycles' runs one cycle of bytes apart, so the whole cycles of a run are one
        (cycles, ticks, bytes) view, the part-cycles at the span's ends one (ticks, bytes)
        view each; a few numpy assignments a view, whatever the number of ticks."""
        carrying = np.flatnonzero(tick_size > 0)       # a tick may have no channel at all
        if carrying.size == 0:
            return
        offsets = np.concatenate(([0], np.cumsum(tick_size)[:-1])).astype(np.int64)
        total = int(tick_size.sum())
        out = self._room(total)[self._size:self._size + total]
        cycle = len(phases)
        layouts = self._layouts(phases)
        cycle_bytes = int(sum(layout[0] for layout in layouts))
        index: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        for a, b in self._groups(phases):
            width, template, (dtype, columns), where = layouts[a]
            if not where:
                continue
            ticks = np.flatnonzero((phase_of >= a) & (phase_of <= b))
            if ticks.size == 0:
                continue
            pieces = _pieces(ticks, b - a + 1, (a, b) == (0, cycle - 1))
            for first, k_cycles, m in pieces:
                view = np.lib.stride_tricks.as_strided(
                    out[int(offsets[first]):], shape=(k_cycles, m, width),
                    strides=(cycle_bytes, width, 1), writeable=True)
                sel = first + cycle * np.arange(k_cycles)[:, None] + np.arange(m)[None, :]
                t_sel = times[sel]
                view[:] = template
                fields = view.view(dtype)[..., 0]
                for k in range(len(where)):
                    fields[f"l{k}"] = t_sel
                    fields[f"p{k}"] = t_sel
                vals = values[sel]
                for k, c0, c1 in columns:
                    fields[f"v{k}"] = vals[..., c0:c1]
                t_flat = t_sel.reshape(-1)
                at = (offsets[sel].reshape(-1) + self._size).astype(np.uint64)
                for cid, within in where:
                    index.setdefault(cid, []).append((t_flat, at + np.uint64(within)))
        merged = {cid: (np.concatenate([a for a, _ in parts]),
                        np.concatenate([b for _, b in parts])) if len(parts) > 1 else parts[0]
                  for cid, parts in index.items()}
        self._append(total, merged, int(times[carrying[0]]), int(times[carrying[-1]]))

    def _room(self, n: int) -> np.ndarray:
        """The chunk buffer, with room for ``n`` more bytes after ``_size``."""
        need = self._size + n
        if need > self._buf.shape[0]:
            # doubling from 64 KiB up to a chunk and an eighth (a span may pass the chunk
            # size by one tick), so a small file or a huge chunk size holds only what it
            # writes; the next chunk starts at the size this one reached
            grown = np.empty(max(need, min(self._chunk_size + (self._chunk_size >> 3),
                                           max(self._capacity, 2 * self._buf.shape[0]))),
                             np.uint8)
            self._capacity = grown.shape[0]
            grown[:self._size] = self._buf[:self._size]
            self._buf = grown
        return self._buf

    def _append(self, nbytes: int, index, t_first: int, t_last: int) -> None:
        """``nbytes`` of messages written at ``_size``, with their index entries."""
        self._size += nbytes
        count = 0
        for cid, (t, at) in index.items():
            self._index[cid].append((t, at))
            self._counts[cid] += t.size
            count += t.size
        self._note_times(t_first, t_last, count)

    def _note_times(self, t_first: int, t_last: int, count: int) -> None:
        """``count`` messages from ``t_first`` to ``t_last`` went into the chunk in
        progress: its time span and the file's statistics."""
        self._t0 = t_first if self._t0 is None else min(self._t0, t_first)
        self._t1 = max(self._t1, t_last)
        stats = self._stats
        if stats["message_count"] == 0:
            stats["message_start_time"] = t_first
        else:
            stats["message_start_time"] = min(stats["message_start_time"], t_first)
        stats["message_end_time"] = max(stats["message_end_time"], t_last)
        stats["message_count"] += count

    def _finish_chunk(self) -> None:
        """Close the chunk in progress: its compression (and CRC) goes to a worker thread,
        which zstd and lz4 run without the GIL, so it overlaps the simulation; chunks are
        written in order as soon as they are ready (each call writing what is done, at most
        one waiting), so a killed run's partial file lacks at most the chunks being
        compressed."""
        if not self._size:
            return
        records = self._buf[:self._size]
        self._buf, self._size = _EMPTY, 0
        for cid, (times, offsets) in self._singles.items():
            self._index[cid].append((np.array(times, dtype=np.uint64),
                                     np.array(offsets, dtype=np.uint64)))
        self._singles = {}
        pieces = []
        rel: dict[int, int] = {}
        at = 0
        for cid in sorted(self._index):
            parts = self._index[cid]
            t = np.concatenate([p[0] for p in parts])
            off = np.concatenate([p[1] for p in parts])
            order = np.argsort(t, kind="stable")
            pairs = np.empty((t.size, 2), dtype="<u8")
            pairs[:, 0] = t[order]
            pairs[:, 1] = off[order]
            body = pairs.tobytes()
            piece = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid,
                                len(body)) + body
            rel[cid] = at
            at += len(piece)
            pieces.append(piece)
        times = (self._t0 or 0, self._t1)
        self._index = defaultdict(list)
        self._t0, self._t1 = None, 0
        job = _compression_thread().submit(self._pack, records)
        self._pending.append((job, records.shape[0], times, rel, b"".join(pieces)))
        self._drain(keep=1)

    def _pack(self, records: np.ndarray) -> tuple[bytes, int]:
        data = self._compress(records) if self._compress is not None else records.tobytes()
        return data, zlib.crc32(records)

    def _drain(self, keep: int = 0) -> None:
        """Write the chunks whose compression is done, in order, and wait for the oldest
        until at most ``keep`` are left."""
        while self._pending and (len(self._pending) > keep or self._pending[0][0].done()):
            job, size, (t0, t1), rel, index_bytes = self._pending.pop(0)
            data, crc = job.result()
            chunk = Chunk(compression=self._compression, data=data, message_start_time=t0,
                          message_end_time=t1, uncompressed_crc=crc, uncompressed_size=size)
            start = self._offset
            raw = self._record(chunk)
            self._write(raw)
            base = self._offset
            self._write(index_bytes)
            self._chunk_indexes.append(ChunkIndex(
                message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
                chunk_length=len(raw),
                message_index_offsets={cid: base + r for cid, r in rel.items()},
                message_index_length=len(index_bytes), compression=self._compression,
                compressed_size=len(data), uncompressed_size=size))
            self._stats["chunk_count"] += 1

    def _flush_chunks(self) -> None:
        """Everything buffered into the file, before a record written outside chunks."""
        self._finish_chunk()
        self._drain()

    def abandon(self) -> None:
        """Drop the chunks not yet written (after a failed write): those not compressing yet
        are cancelled, the compressing one is waited for (its result dropped)."""
        pending, self._pending = self._pending, []
        for job, *_rest in pending:
            job.cancel()
        for job, *_rest in pending:
            if not job.cancelled():
                job.exception()           # wait; a failed compression is the write's news

    # -- the end -------------------------------------------------------------------------
    def finish(self) -> None:
        """The last chunk, DataEnd, the summary (as ``mcap.writer.Writer.finish`` lays it
        out), the footer and the closing magic."""
        self._flush_chunks()
        self._write(self._record(DataEnd(data_section_crc=0)))
        summary_start = self._offset
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode, records) -> None:
            first = builder.count
            for r in records:
                r.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode,
                                         group_start=summary_start + first,
                                         group_length=builder.count - first))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        stats = Statistics(channel_message_counts=dict(self._counts), **self._stats)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4,
                                     summary_start if summary else 0, summary_offset_start),
                         crc)
        self._write(summary)
        self._write(self._record(Footer(summary_start=summary_start if summary else 0,
                                        summary_offset_start=summary_offset_start,
                                        summary_crc=crc)))
        self._write(MAGIC)
