"""``McapRecorder``: the :class:`~rastflow.recording.base.Recorder` that writes an MCAP file.

File layout (what Foxglove and :func:`~rastflow.recording.read_mcap` see):

- one channel per block, topic ``/<block path>``, schema ``ros1msg`` (see
  :mod:`rastflow.recording.schemas`), message encoding ``ros1``; one message per log tick with
  all the block's logged outputs; ``log_time == publish_time ==`` simulated time in integer ns.
  Channel metadata: ``fields`` (JSON list of the exact field names), ``units`` (JSON object
  field -> unit) and ``block_type``. Foxglove plots ``/cable.tension``.
- auxiliary channels (``/_solver``, ``/_log``): message encoding ``json``, schema encoding
  ``jsonschema`` with the schema the engine gives.
- ``RunInfo.attachments`` as MCAP attachments (``log_time = create_time = 0``);
  ``RunInfo.metadata`` as the metadata record ``rastflow.run``; on :meth:`McapRecorder.close`
  the metadata record ``rastflow.status`` (``RunStatus.as_metadata()``), then the summary.

Never a half-file: everything is written to ``<path>.partial``; :meth:`McapRecorder.close`
finishes the MCAP (summary, indexes, footer), fsyncs it and renames it to ``path`` with
:func:`os.replace`, which is atomic on one filesystem. ``path`` therefore either does not exist
(or still holds the previous run) or is a complete, readable MCAP. A process killed without
running ``close`` (SIGKILL, power loss) leaves only the ``.partial`` file. The engine calls
``close`` in a ``finally``, so a failed or interrupted run still produces ``path`` holding every
tick written before the failure plus its ``rastflow.status`` record. ``close`` is idempotent.

Never a torn record: Ctrl-C raises ``KeyboardInterrupt`` between any two Python bytecodes,
also half-way through a message the ``mcap`` writer is appending to its chunk, which would
corrupt the chunk that ``close`` then finishes. So ``write_signals``, ``write_aux`` and
``close`` hold SIGINT (main thread only) and re-raise it with :func:`signal.raise_signal` as
soon as the block is written: an interrupt is delayed by at most one block, never dropped.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import os
import signal
import threading
from typing import Any

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from rastflow.files import check_folder
from rastflow.recording.base import RunInfo, RunStatus
from rastflow.recording.schemas import (
    RUN_METADATA_NAME,
    STATUS_METADATA_NAME,
    ros1msg_definition,
)

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}

DEFAULT_COMPRESSION = "zstd"
"""Chosen with ``benchmarks/bench_logging.py`` (10 blocks x 5 fields, 100k ticks): zstd adds
about 6 % CPU to the write (0.44 s to compress 87 MB; the ``mcap`` writer's per-message Python
takes ~7 s) for files 2.2x smaller than uncompressed and 1.25x smaller than lz4. Foxglove
reads zstd and lz4 chunks alike. The default bulk writer compresses at level 1 (see
``rastflow.recording.bulk_mcap.ZSTD_LEVEL``: with its bulk packing, compression became
most of logging's cost)."""

DEFAULT_CHUNK_SIZE = 1 << 20
"""Uncompressed chunk size in bytes (the ``mcap`` default; see the benchmark)."""


CHANNELS_METADATA_NAME = "rastflow.channels"

#: the MCAP header's profile: ros1msg signal channels (one per block) and JSON auxiliary
#: channels (``/_log`` as foxglove.Log, ``/_solver``), with the ``rastflow.*`` metadata
PROFILE = "rastflow"


class _GuardedFile:
    """The ``.partial`` file, for either writer: remembers the first ``OSError`` of a write
    (the Rust writer reports a failed write only on stderr, once per later message, and goes
    on) so that the recorder stops the run at the first failure."""

    def __init__(self, path: str):
        self._f = open(path, "wb")  # noqa: SIM115 - closed by the recorder
        self.error: OSError | None = None

    def _do(self, op, *args):
        if self.error is not None:
            raise self.error
        try:
            return op(*args)
        except OSError as exc:      # (seek and tell flush the buffer first)
            self.error = exc
            raise

    def write(self, data) -> int:
        return self._do(self._f.write, data)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._do(self._f.seek, offset, whence)

    def tell(self) -> int:
        return self._do(self._f.tell)

    def flush(self) -> None:
        self._do(self._f.flush)

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        try:
            self._f.close()
        except OSError as exc:          # the buffered tail could not be written
            self.error = self.error or exc


_SDK_LOGGER = "foxglove.log_sink_set"


class _DropAfterFailure(logging.Filter):
    def __init__(self, stream: _GuardedFile):
        super().__init__()
        self.stream = stream

    def filter(self, record: logging.LogRecord) -> bool:
        return self.stream.error is None or "McapError" not in record.getMessage()


class _FoxgloveWriter:
    """The subset of ``mcap.writer.Writer`` the recorder uses, on foxglove-sdk's Rust MCAP
    writer (3-6x the messages per second of the pure-Python writer; see
    benchmarks/bench_logging.py). A per-writer ``foxglove.Context`` keeps runs in one
    process apart; channels are closed with the writer."""

    def __init__(self, stream: _GuardedFile, compression: str, chunk_size: int):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self._fg = foxglove
        comp = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}
        self._context = foxglove.Context()
        self._writer = foxglove.open_mcap(
            stream, context=self._context,
            writer_options=MCAPWriteOptions(compression=comp[compression],
                                            chunk_size=chunk_size, profile=PROFILE))
        self._schemas: list = []
        self._channels: list = []
        # a failed write is reported once, by the recorder: the SDK's warning for each later
        # message (logger foxglove.log_sink_set) is dropped once this file has failed
        self._quiet = _DropAfterFailure(stream)
        logging.getLogger(_SDK_LOGGER).addFilter(self._quiet)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.write_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        self._writer.attach(log_time=log_time, create_time=create_time, name=name,
                            media_type=media_type, data=data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._schemas.append(self._fg.Schema(name=name, encoding=encoding, data=data))
        return len(self._schemas) - 1

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        self._channels.append(self._fg.Channel(
            topic, schema=self._schemas[schema_id], message_encoding=message_encoding,
            context=self._context, metadata=dict(metadata or {})))
        return len(self._channels) - 1

    def add_message(self, channel_id: int, log_time: int, data: bytes,
                    publish_time: int) -> None:
        self._channels[channel_id].log(data, log_time=log_time)

    def loggers(self) -> list:
        """A ``log(data: bytes, log_time: int)`` per channel: the SDK's native channel
        method where present (it skips the Python wrapper's type dispatch, about half the
        cost per message), else the public ``Channel.log``."""
        out = []
        for ch in self._channels:
            base = getattr(ch, "base", None)
            native = getattr(base, "log", None)
            out.append(native if callable(native) else
                       (lambda data, t, _log=ch.log: _log(data, log_time=t)))
        return out

    def finish(self) -> None:
        try:
            self._writer.close()
        finally:
            for ch in self._channels:
                ch.close()
            logging.getLogger(_SDK_LOGGER).removeFilter(self._quiet)

    def abandon(self) -> None:
        """Close after a failed write, quietly: the file is removed by the caller; closing
        here (not at interpreter exit) keeps the Rust writer from touching a finished
        interpreter."""
        try:
            self.finish()
        except (OSError, RuntimeError):
            pass


def _refuse_non_regular(path: str) -> None:
    """The MCAP goes to a regular file, created or replaced by a rename: a device, a FIFO,
    a folder or a symbolic link at ``path`` is refused, never renamed over or written
    through (``-o /dev/null`` would otherwise replace the device with a file)."""
    from rastflow.files import OutputRefused

    if os.path.islink(path):
        raise OutputRefused(f"{path}: is a symbolic link; rastflow writes run files only as "
                            f"regular files (name the file itself)")
    if os.path.exists(path) and not os.path.isfile(path):
        kind = "a folder" if os.path.isdir(path) else "not a regular file (a device, FIFO " \
            "or socket)"
        raise OutputRefused(f"{path}: exists and is {kind}; rastflow writes run files only "
                            f"as regular files, and never over anything else")


class McapRecorder:
    """Records a run into the MCAP file ``path`` (written as ``path + ".partial"`` until
    :meth:`close`).

    Parameters
    ----------
    path
        Destination ``.mcap`` file. An existing file is replaced only when the run closes.
    compression
        Chunk compression: ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
    chunk_size
        Uncompressed chunk size in bytes.
    writer
        ``"auto"`` (default: ``"bulk"``), ``"bulk"`` (:mod:`rastflow.recording.bulk_mcap`:
        each block of ticks encoded with numpy, every other record by the ``mcap``
        library's record classes), ``"mcap"`` (the ``mcap`` library's writer, a Python call
        per message) or ``"foxglove"`` (foxglove-sdk's Rust writer, a call per message).
        All write the same records; ``read_mcap`` reads them all.

    All per-run encoding work (schemas, column byte ranges of each channel) is done in
    :meth:`open`; :meth:`write_signals` then hands the block to the bulk writer whole (or,
    with a library writer, one byte slice per message).
    """

    @staticmethod
    def check_target(path: str) -> None:
        """:class:`~rastflow.files.OutputRefused` (exit code 2) unless a run file can be
        written at ``path``: no link, folder or device there or at its ``.partial``, in a
        folder that exists."""
        for target in (path, path + ".partial"):
            _refuse_non_regular(target)
        check_folder(path)

    def __init__(self, path: str | os.PathLike[str], *, compression: str = DEFAULT_COMPRESSION,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, writer: str = "auto") -> None:
        if writer not in ("auto", "bulk", "mcap", "foxglove"):
            raise ValueError(f"unknown MCAP writer `{writer}` (auto, bulk, mcap or foxglove)")
        if writer == "auto":
            writer = "bulk"
        self.writer = writer
        if compression not in COMPRESSIONS:
            near = difflib.get_close_matches(compression, COMPRESSIONS, n=1)
            hint = f"; did you mean `{near[0]}`?" if near else ""
            raise ValueError(f"unknown MCAP compression `{compression}`{hint} "
                             f"(choose one of {', '.join(COMPRESSIONS)})")
        if chunk_size <= 0:
            raise ValueError(f"MCAP chunk_size must be positive, got {chunk_size}")
        self.path = os.fspath(path)
        self.partial_path = self.path + ".partial"
        self.check_target(self.path)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.info: RunInfo | None = None
        self.status: RunStatus | None = None
        self._file: Any = None
        self._writer: Writer | None = None
        self._closed = False
        # (channel id, first byte, end byte) of each signal channel within one row of values
        self._plan: tuple[tuple[int, int, int], ...] = ()
        self._phases: tuple[tuple[tuple[int, int, int], ...], ...] = ((),)
        self._tick = 0
        self._row_bytes = 0
        self._n_fields = 0
        self._aux_ids: dict[str, int] = {}
        self.failed = False      # a write failed: the partial file was removed
        self.finished = False    # the file is at ``path``

    # -- Recorder protocol -------------------------------------------------------------------

    def open(self, info: RunInfo) -> None:
        """Create ``<path>.partial`` and write channels, attachments and run metadata."""
        if self._writer is not None or self._closed:
            raise RuntimeError(f"McapRecorder for `{self.path}` was already opened (or closed); "
                               "use one recorder per run")
        _check_info(info)
        self.info = info
        try:
            stream = _GuardedFile(self.partial_path)
        except OSError as exc:       # nothing of ours to remove (it may be another run's)
            self.failed = True
            raise self._failure(exc, None, abandon=False) from None
        self._file = stream      # from here on, a failed write removes the partial file
        try:
            if self.writer == "foxglove":
                writer = _FoxgloveWriter(stream, self.compression, self.chunk_size)
            elif self.writer == "bulk":
                from rastflow.recording.bulk_mcap import BulkWriter

                writer = BulkWriter(stream, self.compression, self.chunk_size)
                writer.start(profile=PROFILE, library=f"rastflow; {LIBRARY_IDENTIFIER}")
            else:
                writer = Writer(stream, chunk_size=self.chunk_size,
                                compression=COMPRESSIONS[self.compression])
                writer.start(profile=PROFILE, library=f"rastflow; {LIBRARY_IDENTIFIER}")
            self._writer = writer    # from here on, close() finishes the file
            self._write_header(info, writer)
        except (OSError, RuntimeError) as exc:
            raise self._failure(stream.error or exc, None) from None
        except BaseException:
            if self._writer is None:
                self._abandon()
            raise      # (an interrupt while the header is written: close() finishes it)
        if stream.error is not None:
            raise self._failure(stream.error, None)

    def _write_header(self, info: RunInfo, writer) -> None:
        writer.add_metadata(RUN_METADATA_NAME, dict(info.metadata))
        # the channel list as data too: a writer may leave out channels that got no message
        # (foxglove-sdk registers channels on first use), and a run that failed before its
        # first tick must still read back with its channels
        writer.add_metadata(CHANNELS_METADATA_NAME, {"channels": json.dumps(
            [[c.topic, list(c.fields), list(c.units), c.block_type, c.every]
             for c in info.channels])})
        for att in info.attachments:
            writer.add_attachment(create_time=0, log_time=0, name=att.name,
                                  media_type=att.media_type, data=bytes(att.data))

        schema_ids: dict[tuple[str, str], int] = {}
        plan: list[tuple[int, int, int]] = []
        everys: list[int] = []
        col = 0
        for ch in info.channels:
            name = _schema_name(ch.block_type)
            text = ros1msg_definition(ch.fields)
            sid = schema_ids.get((name, text))
            if sid is None:
                sid = writer.register_schema(name=name, encoding="ros1msg",
                                             data=text.encode())
                schema_ids[(name, text)] = sid
            metadata = {"fields": json.dumps(list(ch.fields)),
                        "units": json.dumps(dict(zip(ch.fields, ch.units, strict=True))),
                        "block_type": ch.block_type}
            if ch.every != 1:
                metadata["every"] = str(ch.every)
            cid = writer.register_channel(topic=ch.topic, message_encoding="ros1",
                                          schema_id=sid, metadata=metadata)
            plan.append((cid, 8 * col, 8 * (col + len(ch.fields))))
            everys.append(max(int(ch.every), 1))
            col += len(ch.fields)
        # the channels written at each phase of the tick count: all at phase 0, the fast
        # ones (every 1) at every tick
        cycle = math.lcm(*everys) if everys else 1
        self._phases = tuple(tuple(p for p, e in zip(plan, everys, strict=True) if n % e == 0)
                             for n in range(cycle))
        self._tick = 0
        self._plan = tuple(plan)
        self._n_fields = col
        self._row_bytes = 8 * col

        for aux in info.aux_channels:
            sid = writer.register_schema(name=aux.schema_name, encoding="jsonschema",
                                         data=json.dumps(aux.schema).encode())
            self._aux_ids[aux.topic] = writer.register_channel(
                topic=aux.topic, message_encoding="json", schema_id=sid)

    def write_signals(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        """Write a block of ticks: ``t_ns`` int64 (n,), ``values`` float64 (n, n_fields).

        A failed write (a full disk) removes the partial file and raises
        :class:`~rastflow.files.OutputError` naming the simulated time; later writes are
        ignored, so the run's own error handling stops quietly."""
        if self.failed:
            return
        writer = self._require_open()
        rows = np.ascontiguousarray(values, dtype="<f8")
        ticks = np.asarray(t_ns, dtype=np.int64)
        if rows.ndim != 2 or rows.shape[1] != self._n_fields or ticks.shape != rows.shape[:1]:
            raise ValueError(f"write_signals expects t_ns (n,) and values (n, {self._n_fields}); "
                             f"got {ticks.shape} and {rows.shape}")
        if ticks.size == 0:
            return
        if ticks.min() < 0:
            raise ValueError("MCAP log times are unsigned; simulated time must be >= 0, "
                             f"got t_ns = {int(ticks.min())}")
        phases = self._phases
        cycle = len(phases)
        n = self._tick
        row_bytes = self._row_bytes
        start = 0
        stream = self._file
        t = int(ticks[0])
        with _HoldSigint():
            # the tick count moves with the ticks taken, so an interrupt between two ticks
            # leaves it where the file is
            try:
                if self.writer == "bulk":
                    writer.add_ticks(ticks, rows, n, phases)
                    self._tick = n + ticks.shape[0]
                    t = int(ticks[-1])
                elif isinstance(writer, _FoxgloveWriter):
                    raw = rows.tobytes()
                    logs = writer.loggers()
                    for t in ticks.tolist():
                        for cid, first, end in phases[n % cycle]:
                            logs[cid](raw[start + first:start + end], t)
                        if stream.error is not None:   # the Rust writer does not raise
                            break
                        start += row_bytes
                        n += 1
                        self._tick = n
                else:
                    raw = rows.tobytes()
                    add = writer.add_message
                    for t in ticks.tolist():
                        for cid, first, end in phases[n % cycle]:
                            add(cid, t, raw[start + first:start + end], t)
                        start += row_bytes
                        n += 1
                        self._tick = n
            except OSError as exc:
                raise self._failure(stream.error or exc, t) from None
        if stream.error is not None:
            raise self._failure(stream.error, t)

    def write_aux(self, topic: str, t_ns: int, record: dict[str, Any]) -> None:
        """Write one JSON record on an auxiliary channel declared in ``RunInfo.aux_channels``.

        Non-finite floats are written as ``null`` (JSON has no NaN); numpy scalars and arrays
        are written as numbers and lists.
        """
        self.write_aux_many([(topic, t_ns, record)])

    def write_aux_many(self, records: list[tuple[str, int, dict[str, Any]]]) -> None:
        """:meth:`write_aux` for each ``(topic, t_ns, record)`` in turn, in one go (the
        engine's progress records, about 200 a run)."""
        if self.failed:
            return
        writer = self._require_open()
        messages = []
        for topic, t_ns, record in records:
            cid = self._aux_ids.get(topic)
            if cid is None:
                near = difflib.get_close_matches(topic, self._aux_ids, n=1)
                hint = f"; did you mean `{near[0]}`?" if near else ""
                raise KeyError(f"no auxiliary channel `{topic}` was declared in RunInfo{hint}")
            t = int(t_ns)
            if t < 0:
                raise ValueError("MCAP log times are unsigned; simulated time must be >= 0, "
                                 f"got {t}")
            messages.append((cid, t, _json_bytes(record)))
        t = messages[-1][1] if messages else None
        with _HoldSigint():
            try:
                many = getattr(writer, "add_messages", None)
                if many is not None:
                    many(messages)
                else:
                    for cid, t, data in messages:
                        writer.add_message(cid, t, data, t)
            except OSError as exc:
                raise self._failure(self._file.error or exc, t) from None
        if self._file.error is not None:
            raise self._failure(self._file.error, t)

    def close(self, status: RunStatus) -> None:
        """Write the ``rastflow.status`` record, finish the MCAP and rename it to ``path``.

        Idempotent; a recorder that was never opened writes nothing.
        """
        if self._closed:
            return
        self._closed = True
        self.status = status
        writer, stream = self._writer, self._file
        if writer is None or self.failed:
            return
        t = round(status.t_stop * 1e9)
        with _HoldSigint():
            try:
                writer.add_metadata(STATUS_METADATA_NAME, status.as_metadata())
                writer.finish()
                stream.flush()
                os.fsync(stream.fileno())
                stream.close()
            except (OSError, RuntimeError) as exc:   # the foxglove writer says RuntimeError
                raise self._failure(stream.error or exc, t) from None
            if stream.error is not None:
                raise self._failure(stream.error, t)
            self._writer = self._file = None
            os.replace(self.partial_path, self.path)
            self.finished = True

    # -- failures ----------------------------------------------------------------------------

    def _failure(self, exc: BaseException, t_ns: int | None, abandon: bool = True):
        """Abandon the file after a failed write: the error to raise, one line."""
        from rastflow.files import OutputError

        if abandon:
            self._abandon()
        if isinstance(exc, OSError):
            what = (exc.strerror or str(exc) or type(exc).__name__).rstrip(".")
        else:                        # the Rust writer's own error, no OSError behind it
            what = f"the MCAP writer failed ({str(exc).splitlines()[0][:200]})"
        what = what[:1].lower() + what[1:]
        when = " when the file was opened" if t_ns is None else \
            f" after {t_ns / 1e9:.6g} s simulated"
        kept = (f"; {self.path} is as it was" if os.path.lexists(self.path)
                else "; no file was left")
        return OutputError(f"{self.path}: {what}{when}{kept}")

    def _abandon(self) -> None:
        """Drop the writer and remove the partial file (a failed or refused run)."""
        writer, stream = self._writer, self._file
        self._writer = self._file = None
        self.failed = True
        if hasattr(writer, "abandon"):          # the foxglove and bulk writers
            writer.abandon()
        if stream is not None:
            stream.close()
        try:
            os.remove(self.partial_path)
        except OSError:              # best effort: the error being reported is the write's
            pass

    # -- helpers -----------------------------------------------------------------------------

    def _require_open(self) -> Writer:
        if self._writer is None:
            state = "closed" if self._closed else "not opened"
            raise RuntimeError(f"McapRecorder for `{self.path}` is {state}")
        return self._writer

    def __repr__(self) -> str:
        return f"McapRecorder({self.path!r}, compression={self.compression!r})"


_TERMINATING = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, n))


try:     # the C module: signal's wrappers turn every handler they pass into an enum (a
    import _signal as _sig  # hold took 11 us with them, 1.4 us without; ~200 holds a run)
except ImportError:  # pragma: no cover - another Python
    _sig = signal


class _HoldSigint:
    """Delay SIGINT (and SIGTERM and SIGHUP where Python handles them) to the end of the
    ``with`` block, then deliver it to whatever handler is installed, so a record is never
    torn. A no-op outside the main thread, where Python never runs signal handlers."""

    __slots__ = ("_previous", "_pending")

    def __enter__(self) -> None:
        self._pending: int | None = None
        self._previous: dict = {}
        if threading.current_thread() is threading.main_thread():
            for s in _TERMINATING:
                previous = _sig.getsignal(s)
                # None: a handler set outside Python; SIG_DFL/SIG_IGN: not Python's to hold
                if callable(previous):
                    _sig.signal(s, self._hold)
                    self._previous[s] = previous

    def _hold(self, signum: int, frame: Any) -> None:
        if self._pending is None:
            self._pending = signum

    def __exit__(self, *exc: object) -> None:
        for s, previous in self._previous.items():
            _sig.signal(s, previous)
        if self._pending is not None:
            signal.raise_signal(self._pending)


def _check_info(info: RunInfo) -> None:
    topics: set[str] = set()
    for ch in info.channels:
        if len(ch.units) != len(ch.fields):
            raise ValueError(f"channel `{ch.topic}` has {len(ch.fields)} fields but "
                             f"{len(ch.units)} units")
        if len(set(ch.fields)) != len(ch.fields):
            raise ValueError(f"channel `{ch.topic}` has duplicate field names {ch.fields}")
    for topic in [c.topic for c in info.channels] + [a.topic for a in info.aux_channels]:
        if not topic.startswith("/"):
            raise ValueError(f"topic `{topic}` must start with `/` (e.g. `/{topic}`)")
        if topic in topics:
            raise ValueError(f"topic `{topic}` is declared twice")
        topics.add(topic)
    for key, value in info.metadata.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"RunInfo.metadata must map str to str; `{key}` maps to "
                            f"{type(value).__name__}")


def _schema_name(block_type: str) -> str:
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in block_type.rsplit(".", 1)[-1])
    return f"rastflow/{name or 'Signals'}"


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    raise TypeError(f"auxiliary record value of type {type(obj).__name__} is not JSON-able")


#: what ``json.dumps(record, allow_nan=False, default=_json_default)`` makes each call
_ENCODER = json.JSONEncoder(allow_nan=False, default=_json_default)


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.ndarray | np.generic):
        return _finite(obj.tolist())
    return obj


def _json_bytes(record: dict[str, Any]) -> bytes:
    try:
        text = _ENCODER.encode(record)
    except ValueError:  # a NaN or inf somewhere: the slow path, only for such records
        text = _ENCODER.encode(_finite(record))
    return text.encode()
