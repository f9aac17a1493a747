"""Salvage of a run file whose writer never finished: :func:`recover`.

A run killed without warning (SIGKILL, a power loss, an out-of-memory kill) leaves
``RUN.mcap.partial``: a header, the run metadata and attachments, the chunks written so far
and, at the end, an unfinished chunk (the Rust writer writes a chunk's length when it closes
the chunk) or a torn record; no summary and no footer, so no reader opens it. The records
are read in order with ``mcap``'s ``StreamReader`` (chunk CRCs checked) until the first one
that is incomplete or does not check; everything before it is kept.

The recovered file holds:

- every metadata record and attachment of the partial file (the run's inputs: it replays);
- the signal messages up to the last log tick that every per-tick channel reached, so that
  each kept tick is whole (a chunk may end inside a tick); the auxiliary channels (``/_log``,
  ``/_solver``) up to the same time;
- a ``rastflow.status`` record: state ``interrupted``, ``t_stop`` the last kept tick, and a
  reason saying it was recovered, from what, and what was lost.
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass

from rastflow.errors import RastflowError


class RecoverError(RastflowError):
    """The file holds nothing recoverable, or the output cannot be written."""


@dataclass(frozen=True)
class RecoverReport:
    source: str
    output: str
    ticks: int                # whole ticks kept
    t_stop: float             # the last kept tick, s
    messages: int             # messages written
    dropped_messages: int     # read, but after the last whole tick
    lost_bytes: int           # the unreadable tail of the file
    stopped_because: str      # why reading stopped

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _records(fh, size: int):
    """``(record, end offset)`` of each record up to the first incomplete or corrupt one,
    then ``(None, why)``."""
    from mcap.stream_reader import StreamReader

    reader = StreamReader(fh, validate_crcs=True, record_size_limit=size)
    try:
        for rec in reader.records:
            yield rec, fh.tell()
    except Exception as exc:  # noqa: BLE001 - any unreadable record ends the readable part
        text = str(exc)
        if "18446744073709551615" in text:
            why = "an unfinished chunk"
        elif type(exc).__name__ == "EndOfFile" or isinstance(exc, struct.error) \
                or not text.strip():
            # mcap's EndOfFile says nothing more; struct's "unpack requires a buffer of 8
            # bytes" is the same cut, met inside a record's fields
            why = "the file ends inside a record"
        else:
            why = f"{type(exc).__name__}: {text}".splitlines()[0][:200]
        yield None, why
        return
    yield None, "the end of the file"


def _scan(source: str):
    """First pass: schemas, channels, metadata, attachments and each channel's last log
    time (message data is not kept: a long run's file may be larger than memory)."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema

    schemas, channels, metas, atts, last = {}, {}, [], [], {}
    count = 0
    size = os.path.getsize(source)
    good, why = 0, "the end of the file"
    with open(source, "rb") as fh:
        for rec, end in _records(fh, size):
            if rec is None:
                why = end
                break
            good = end
            if isinstance(rec, Message):
                last[rec.channel_id] = rec.log_time
                count += 1
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Metadata):
                metas.append(rec)
            elif isinstance(rec, Attachment):
                atts.append(rec)
    return schemas, channels, metas, atts, last, count, size - good, why


def _cut_time(channels: dict, last: dict) -> int | None:
    """The last log tick that every per-tick signal channel reached (ns)."""
    per_tick = [cid for cid, ch in channels.items()
                if not ch.topic.startswith("/_") and ch.metadata.get("every", "1") == "1"]
    signal = [cid for cid, ch in channels.items() if not ch.topic.startswith("/_")]
    chosen = per_tick or signal
    if not chosen or any(cid not in last for cid in chosen):
        return None
    return min(last[cid] for cid in chosen)


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def recover(source: str | os.PathLike[str], out: str | os.PathLike[str]) -> RecoverReport:
    """Write what ``source`` (an unfinished run file) still holds to ``out`` (module
    docstring). ``out`` must be absent or a regular file, and not ``source``; it is written
    as a temporary file beside it and renamed. ``source`` is only read."""
    from mcap.records import Message
    from mcap.writer import CompressionType, Writer

    from rastflow.files import check_folder, temp_beside
    from rastflow.recording.mcap_recorder import _refuse_non_regular
    from rastflow.recording.schemas import RUN_METADATA_NAME, STATUS_METADATA_NAME

    source, out = os.fspath(source), os.fspath(out)
    if _same_file(source, out):
        raise RecoverError(f"{out}: the recovered file would replace the one it is read "
                           f"from; choose another -o file")
    _refuse_non_regular(out)
    check_folder(out)
    with open(source, "rb") as fh:
        if fh.read(8) != b"\x89MCAP0\r\n":
            raise RecoverError(f"{source}: not an MCAP file (no MCAP magic at the start)")
    schemas, channels, metas, atts, last, count, lost, why = _scan(source)
    if not any(m.name == RUN_METADATA_NAME for m in metas):
        raise RecoverError(f"{source}: no rastflow run metadata was written before the file "
                           f"ended ({why}); nothing to recover")
    cut = _cut_time(channels, last)
    signal_ids = {cid for cid, ch in channels.items() if not ch.topic.startswith("/_")}

    fd, temp = temp_beside(os.path.abspath(out), ".recovering")   # the mode open() gives
    kept = ticks = 0
    try:
        with os.fdopen(fd, "wb") as fh:
            writer = Writer(fh, compression=CompressionType.ZSTD)
            writer.start(profile="", library="rastflow recover")
            sids = {sid: writer.register_schema(s.name, s.encoding, s.data)
                    for sid, s in sorted(schemas.items())}
            cids = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                 sids.get(c.schema_id, 0), dict(c.metadata))
                    for cid, c in sorted(channels.items())}
            for rec in metas:
                if rec.name != STATUS_METADATA_NAME:
                    writer.add_metadata(rec.name, dict(rec.metadata))
            for att in atts:
                writer.add_attachment(att.create_time, att.log_time, att.name,
                                      att.media_type, att.data)
            tick = None
            if cut is not None:      # second pass: the kept messages, streamed
                with open(source, "rb") as src:
                    for rec, _end in _records(src, os.path.getsize(source)):
                        if rec is None:
                            break
                        if isinstance(rec, Message) and rec.log_time <= cut:
                            writer.add_message(cids[rec.channel_id], rec.log_time, rec.data,
                                               rec.publish_time)
                            kept += 1
                            if rec.channel_id in signal_ids and rec.log_time != tick:
                                tick = rec.log_time
                                ticks += 1
            t_stop = (cut or 0) / 1e9
            dropped = count - kept
            what_lost = (f"the last {lost} bytes of the file were unreadable ({why})" if lost
                         else "the file ended after whole records")
            reason = (f"recovered by `rastflow recover` from {os.path.basename(source)}: the "
                      f"run ended without finishing its file; kept {ticks} whole log ticks "
                      f"up to t = {t_stop:.9g} s; {what_lost}"
                      + (f"; {dropped} messages of an incomplete tick were dropped"
                         if dropped else ""))
            writer.add_metadata(STATUS_METADATA_NAME, {
                "state": "interrupted", "t_stop": repr(t_stop), "reason": reason,
                "wall_s": "0.000000"})
            writer.finish()
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as exc:
        try:
            os.remove(temp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise RecoverError(f"{out}: {exc.strerror or exc}; nothing was written, "
                               f"{source} is as it was") from None
        raise
    os.replace(temp, out)
    return RecoverReport(source, out, ticks, t_stop, kept, dropped, lost, why)


def report_text(report: RecoverReport) -> str:
    lost = (f"lost: the last {report.lost_bytes} bytes ({report.stopped_because})"
            if report.lost_bytes else "lost: nothing unreadable")
    dropped = (f", {report.dropped_messages} messages of an incomplete tick"
               if report.dropped_messages else "")
    return (f"recovered {report.source} -> {report.output}: {report.ticks} log ticks up to "
            f"t = {report.t_stop:.9g} s, {report.messages} messages; {lost}{dropped}")


def report_json(report: RecoverReport) -> str:
    return json.dumps(report.as_dict(), indent=2)
