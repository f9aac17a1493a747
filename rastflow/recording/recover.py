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


def _scan(source: str):
    """The records of ``source`` up to the first incomplete or corrupt one."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    schemas, channels, metas, atts, messages = {}, {}, [], [], []
    size = os.path.getsize(source)
    with open(source, "rb") as fh:
        reader = StreamReader(fh, validate_crcs=True, record_size_limit=size)
        good = 0
        why = "the end of the file"
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append(rec)
                elif isinstance(rec, Metadata):
                    metas.append(rec)
                elif isinstance(rec, Attachment):
                    atts.append(rec)
                good = fh.tell()
        except Exception as exc:  # noqa: BLE001 - any unreadable record ends the readable part
            text = str(exc)
            why = ("an unfinished chunk" if "18446744073709551615" in text else
                   f"{type(exc).__name__}: {text}".splitlines()[0][:200])
    return schemas, channels, metas, atts, messages, size - good, why


def _cut_time(channels: dict, messages: list) -> int | None:
    """The last log tick that every per-tick signal channel reached (ns)."""
    last: dict[int, int] = {}
    for m in messages:
        last[m.channel_id] = m.log_time
    per_tick = [cid for cid, ch in channels.items()
                if not ch.topic.startswith("/_") and ch.metadata.get("every", "1") == "1"]
    signal = [cid for cid, ch in channels.items() if not ch.topic.startswith("/_")]
    chosen = per_tick or signal
    if not chosen:
        return None
    if any(cid not in last for cid in chosen):
        return None
    return min(last[cid] for cid in chosen)


def recover(source: str | os.PathLike[str], out: str | os.PathLike[str]) -> RecoverReport:
    """Write what ``source`` (an unfinished run file) still holds to ``out`` (module
    docstring). ``out`` must not exist or be a regular file; it is written as
    ``out.partial`` and renamed."""
    from mcap.writer import CompressionType, Writer

    from rastflow.recording.mcap_recorder import _check_folder, _refuse_non_regular
    from rastflow.recording.schemas import RUN_METADATA_NAME, STATUS_METADATA_NAME

    source, out = os.fspath(source), os.fspath(out)
    if os.path.abspath(source) == os.path.abspath(out):
        raise RecoverError(f"{out}: the recovered file would replace the one it is read "
                           f"from; choose another -o file")
    for target in (out, out + ".partial"):
        _refuse_non_regular(target)
    _check_folder(out)
    with open(source, "rb") as fh:
        if fh.read(8) != b"\x89MCAP0\r\n":
            raise RecoverError(f"{source}: not an MCAP file (no MCAP magic at the start)")
    schemas, channels, metas, atts, messages, lost, why = _scan(source)
    if not any(m.name == RUN_METADATA_NAME for m in metas):
        raise RecoverError(f"{source}: no rastflow run metadata was written before the file "
                           f"ended ({why}); nothing to recover")
    cut = _cut_time(channels, messages)
    kept = [m for m in messages if cut is not None and m.log_time <= cut]
    signal_ids = {cid for cid, ch in channels.items() if not ch.topic.startswith("/_")}
    ticks = len({m.log_time for m in kept if m.channel_id in signal_ids})
    t_stop = (cut or 0) / 1e9
    dropped = len(messages) - len(kept)
    what_lost = (f"the last {lost} bytes of the file were unreadable ({why})" if lost
                 else "the file ended after whole records")
    reason = (f"recovered by `rastflow recover` from {os.path.basename(source)}: the run "
              f"ended without finishing its file; kept {ticks} whole log ticks up to "
              f"t = {t_stop:.9g} s; {what_lost}"
              + (f"; {dropped} messages of an incomplete tick were dropped" if dropped else ""))
    status = {"state": "interrupted", "t_stop": repr(t_stop), "reason": reason,
              "wall_s": "0.000000"}

    partial = out + ".partial"
    try:
        with open(partial, "wb") as fh:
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
            for m in kept:
                writer.add_message(cids[m.channel_id], m.log_time, m.data, m.publish_time)
            writer.add_metadata(STATUS_METADATA_NAME, status)
            writer.finish()
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        try:
            os.remove(partial)
        except FileNotFoundError:
            pass
        raise RecoverError(f"{out}: {exc.strerror or exc}; nothing was written") from None
    except BaseException:
        try:
            os.remove(partial)
        except FileNotFoundError:
            pass
        raise
    os.replace(partial, out)
    return RecoverReport(source, out, ticks, t_stop, len(kept), dropped, lost, why)


def report_text(report: RecoverReport) -> str:
    lost = (f"lost: the last {report.lost_bytes} bytes ({report.stopped_because})"
            if report.lost_bytes else "lost: nothing unreadable")
    dropped = (f", {report.dropped_messages} messages of an incomplete tick"
               if report.dropped_messages else "")
    return (f"recovered {report.source} -> {report.output}: {report.ticks} log ticks up to "
            f"t = {report.t_stop:.9g} s, {report.messages} messages; {lost}{dropped}")


def report_json(report: RecoverReport) -> str:
    return json.dumps(report.as_dict(), indent=2)
