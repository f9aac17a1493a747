"""How fast can rastflow log signals to MCAP? Encodings, compression, writers.

Plain script, prints tables::

    python benchmarks/bench_logging.py                 # 10 channels x 5 fields, 100k ticks
    python benchmarks/bench_logging.py --ticks 20000   # quicker

Measured, all with one message per channel per tick and pre-computed encoding work:

1. the ``mcap`` writer (``mcap.writer.Writer``) with JSON (jsonschema; a ``%r`` template per
   channel, built once) vs ``ros1`` (``ros1msg`` schema of float64s; the payload is a byte
   slice of ``row.tobytes()``), each with compression none / lz4 / zstd;
2. chunk size for the binary encoding;
3. ``rastflow.recording.McapRecorder`` end to end (``write_signals`` in blocks of ticks, as
   the engine calls it) and ``read_mcap`` back;
4. the Rust-backed ``foxglove-sdk`` writer (``foxglove.open_mcap``) with pre-encoded bytes,
   if installed, with a per-writer ``foxglove.Context``;
5. for scale: the chunk compressors alone, and what packing the same ros1 message records
   with numpy (one structured array per block, no per-message Python) would cost -- not a
   writer, no indexes, only the floor under any vectorized MCAP writer.

Rates are computed from the process CPU time (user + system, all threads), which other
processes on a busy machine disturb far less than wall time; wall time is printed too.
``--repeat 3`` keeps the best of three runs.

Signals are smooth, like simulation outputs (sines, first-order responses, constants, ramps,
one slightly noisy sensor per channel); one extra row uses white noise, the worst case for
compression. Times include opening and finishing the file, on a temporary directory.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass

import lz4.frame
import numpy as np
import zstandard
from mcap.writer import CompressionType, Writer

from rastflow.recording import ChannelSpec, McapRecorder, RunInfo, RunStatus, read_mcap
from rastflow.recording.mcap_recorder import DEFAULT_CHUNK_SIZE, DEFAULT_COMPRESSION
from rastflow.recording.schemas import ros1msg_definition

BLOCK = 1000  # ticks per write_signals call, as the engine batches them


@dataclass
class Row:
    label: str
    seconds: float  # CPU time
    n_messages: int
    n_samples: int
    n_bytes: int
    wall: float = float("nan")

    @property
    def msg_rate(self) -> float:
        return self.n_messages / self.seconds

    @property
    def sample_rate(self) -> float:
        return self.n_samples / self.seconds


def make_signals(n_ticks: int, n_channels: int, n_fields: int, kind: str = "smooth"):
    t_ns = np.arange(n_ticks, dtype=np.int64) * 1_000_000  # 1 kHz logging
    rng = np.random.default_rng(0)
    if kind == "noise":
        return t_ns, rng.standard_normal((n_ticks, n_channels * n_fields))
    t = t_ns / 1e9
    cols = []
    for c in range(n_channels):
        for f in range(n_fields):
            shape = f % 5
            if shape == 0:
                cols.append(1e4 * np.sin(2 * np.pi * (0.1 + c) * t))
            elif shape == 1:
                cols.append(2e7 * (1 - np.exp(-t / (0.5 + c))))
            elif shape == 2:
                cols.append(np.full_like(t, 1.5 + c))
            elif shape == 3:
                cols.append(np.cos(t) + 1e-3 * rng.standard_normal(t.shape))
            else:
                cols.append(0.01 * t)
    return t_ns, np.ascontiguousarray(np.column_stack(cols))


def field_names(n_fields: int) -> tuple[str, ...]:
    return tuple(f"x{i}" for i in range(n_fields))


REPEAT = 1  # set from --repeat


def best_time(work: Callable[[], object]) -> tuple[float, float]:
    """(CPU s, wall s) of the run with the least CPU time."""
    best = (float("inf"), float("inf"))
    for _ in range(REPEAT):
        cpu, wall = time.process_time(), time.perf_counter()
        work()
        best = min(best, (time.process_time() - cpu, time.perf_counter() - wall))
    return best


def timed(label: str, path: str, n_ticks: int, n_channels: int, n_fields: int,
          work: Callable[[], None]) -> Row:
    cpu, wall = best_time(work)
    return Row(label, cpu, n_ticks * n_channels, n_ticks * n_channels * n_fields,
               os.path.getsize(path), wall)


# -- 1, 2: the mcap writer -----------------------------------------------------------------

def mcap_writer_run(path: str, t_ns, values, n_channels: int, n_fields: int, encoding: str,
                    compression: CompressionType, chunk_size: int) -> None:
    names = field_names(n_fields)
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=compression)
        writer.start()
        if encoding == "ros1":
            sid = writer.register_schema("bench/Block", "ros1msg",
                                         ros1msg_definition(names).encode())
        else:
            schema = ('{"type":"object","properties":{'
                      + ",".join(f'"{n}":{{"type":"number"}}' for n in names) + "}}")
            sid = writer.register_schema("bench.Block", "jsonschema", schema.encode())
        cids = [writer.register_channel(f"/b{c}", encoding, sid) for c in range(n_channels)]
        add = writer.add_message
        if encoding == "ros1":
            width = 8 * n_fields
            for s in range(0, len(t_ns), BLOCK):
                raw = values[s:s + BLOCK].tobytes()
                start = 0
                for t in t_ns[s:s + BLOCK].tolist():
                    for cid in cids:
                        add(cid, t, raw[start:start + width], t)
                        start += width
        else:
            template = "{" + ",".join(f'"{n}":%r' for n in names) + "}"
            for s in range(0, len(t_ns), BLOCK):
                rows = values[s:s + BLOCK].tolist()
                for t, row in zip(t_ns[s:s + BLOCK].tolist(), rows, strict=True):
                    for c, cid in enumerate(cids):
                        text = template % tuple(row[c * n_fields:(c + 1) * n_fields])
                        add(cid, t, text.encode(), t)
        writer.finish()


# -- 3: McapRecorder end to end ------------------------------------------------------------

def recorder_info(n_channels: int, n_fields: int) -> RunInfo:
    names = field_names(n_fields)
    return RunInfo(channels=tuple(ChannelSpec(f"/b{c}", names, ("m",) * n_fields, "Bench")
                                  for c in range(n_channels)))


def recorder_run(path: str, info: RunInfo, t_ns, values, writer: str = "auto") -> None:
    rec = McapRecorder(path, writer=writer)
    rec.open(info)
    for s in range(0, len(t_ns), BLOCK):
        rec.write_signals(t_ns[s:s + BLOCK], values[s:s + BLOCK])
    rec.close(RunStatus("completed", t_stop=float(t_ns[-1]) / 1e9))


# -- 4: foxglove-sdk -----------------------------------------------------------------------

def foxglove_run(foxglove, path: str, t_ns, values, n_channels: int, n_fields: int,
                 compression) -> None:
    from foxglove.mcap import MCAPWriteOptions

    context = foxglove.Context()  # per writer: the default context is process-global
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=context,
                                writer_options=MCAPWriteOptions(compression=compression))
    schema = foxglove.Schema(name="bench/Block", encoding="ros1msg",
                             data=ros1msg_definition(field_names(n_fields)).encode())
    channels = [foxglove.Channel(f"/b{c}", schema=schema, message_encoding="ros1",
                                 context=context) for c in range(n_channels)]
    logs = [ch.log for ch in channels]
    width = 8 * n_fields
    for s in range(0, len(t_ns), BLOCK):
        raw = values[s:s + BLOCK].tobytes()
        start = 0
        for t in t_ns[s:s + BLOCK].tolist():
            for log in logs:
                log(raw[start:start + width], log_time=t)
                start += width
    writer.close()
    for ch in channels:
        ch.close()


def foxglove_global_state_notes(foxglove, tmp: str) -> list[str]:
    """Observe, rather than assume, what is process-global in foxglove-sdk."""
    from foxglove import channel as fox_channel

    notes = []
    paths = [os.path.join(tmp, f"global{k}.mcap") for k in (1, 2)]
    first, second = (foxglove.open_mcap(p, allow_overwrite=True) for p in paths)
    ch = foxglove.Channel("/meant_for_one_file", message_encoding="json")
    ch.log({"a": 1}, log_time=1)
    first.close()
    second.close()
    ch.close()
    from mcap.reader import make_reader

    counts = []
    for p in paths:
        with open(p, "rb") as f:
            counts.append(sum(1 for _ in make_reader(f).iter_messages()))
    notes.append(f"open_mcap() without context= uses the global default Context: a channel "
                 f"created in one place went to both open writers (messages per file: "
                 f"{counts}); with fork-based process pools this state is inherited.")
    notes.append("A per-writer foxglove.Context() exists (open_mcap(context=...), "
                 "Channel(context=...)); the benchmark above uses one.")
    notes.append(f"Even so, foxglove.channel._channels_by_id is a module-global dict that "
                 f"keeps every Channel ever created ({len(fox_channel._channels_by_id)} "
                 f"entries now, closed ones included), and channel ids are process-wide.")
    notes.append("Channel.log() takes log_time only: publish_time is set equal to it.")
    return notes


# -- 5: for scale ---------------------------------------------------------------------------

def compress_only(raw: bytes, compress: Callable[[bytes], bytes], chunk_size: int) -> int:
    """Compress ``raw`` in chunks as the writer does; returns the compressed size."""
    return sum(len(compress(raw[i:i + chunk_size])) for i in range(0, len(raw), chunk_size))


def numpy_records(t_ns, values, n_channels: int, n_fields: int) -> bytes:
    """The ros1 message records of all ticks, tick-major, packed by numpy per block."""
    layout = []
    for c in range(n_channels):
        layout += [(f"op{c}", "u1"), (f"len{c}", "<u8"), (f"cid{c}", "<u2"), (f"seq{c}", "<u4"),
                   (f"log{c}", "<u8"), (f"pub{c}", "<u8"), (f"x{c}", "<f8", (n_fields,))]
    record = np.dtype(layout)
    out = []
    for s in range(0, len(t_ns), BLOCK):
        ticks = t_ns[s:s + BLOCK]
        block = np.empty(len(ticks), record)
        for c in range(n_channels):
            block[f"op{c}"] = 0x05  # Message opcode
            block[f"len{c}"] = 2 + 4 + 8 + 8 + 8 * n_fields
            block[f"cid{c}"] = c + 1
            block[f"seq{c}"] = 0
            block[f"log{c}"] = ticks
            block[f"pub{c}"] = ticks
            block[f"x{c}"] = values[s:s + BLOCK, c * n_fields:(c + 1) * n_fields]
        out.append(block.tobytes())
    return b"".join(out)


# -- output --------------------------------------------------------------------------------

def print_table(title: str, rows: list[Row]) -> None:
    print(f"\n{title}")
    print(f"  {'configuration':<38} {'msg/s':>11} {'samples/s':>12} {'MB':>8} {'B/msg':>7}"
          f" {'CPU s':>7} {'wall s':>7}")
    for r in rows:
        print(f"  {r.label:<38} {r.msg_rate:>11,.0f} {r.sample_rate:>12,.0f} "
              f"{r.n_bytes / 1e6:>8.2f} {r.n_bytes / r.n_messages:>7.1f} {r.seconds:>7.2f}"
              f" {r.wall:>7.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=100_000)
    parser.add_argument("--channels", type=int, default=10)
    parser.add_argument("--fields", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=1, help="keep the best of N runs")
    args = parser.parse_args()
    global REPEAT
    REPEAT = max(1, args.repeat)
    n, n_ch, n_f = args.ticks, args.channels, args.fields
    t_ns, smooth = make_signals(n, n_ch, n_f)
    _, noise = make_signals(n, n_ch, n_f, "noise")
    print(f"{n_ch} channels x {n_f} fields, {n:,} ticks = {n * n_ch:,} messages, "
          f"{n * n_ch * n_f:,} samples; write_signals blocks of {BLOCK} ticks")

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mcap")

        def writer_row(label, encoding, compression, chunk_size=DEFAULT_CHUNK_SIZE,
                       values=smooth):
            return timed(label, path, n, n_ch, n_f, lambda: mcap_writer_run(
                path, t_ns, values, n_ch, n_f, encoding, compression, chunk_size))

        encodings = []
        uncompressed = b""
        for encoding in ("json", "ros1"):
            for compression in (CompressionType.NONE, CompressionType.LZ4, CompressionType.ZSTD):
                label = f"{encoding}, {compression.name.lower()}"
                encodings.append(writer_row(label, encoding, compression))
                if label == "ros1, none":
                    with open(path, "rb") as f:
                        uncompressed = f.read()  # almost all message records
        encodings.append(writer_row("ros1, zstd, white-noise data", "ros1",
                                    CompressionType.ZSTD, values=noise))
        print_table("1. mcap writer (mcap.writer.Writer): encoding x compression, 1 MiB chunks",
                    encodings)

        chunks = [writer_row(f"ros1, zstd, {size // 1024} KiB chunks", "ros1",
                             CompressionType.ZSTD, chunk_size=size)
                  for size in (256 * 1024, 1 << 20, 4 << 20)]
        print_table("2. mcap writer: chunk size (ros1, zstd)", chunks)

        info = recorder_info(n_ch, n_f)
        others = []
        for w in ("mcap", "foxglove"):
            if w == "foxglove":
                try:
                    import foxglove  # noqa: F401
                except ImportError:
                    continue
            others.append(timed(f"McapRecorder writer={w} ({DEFAULT_COMPRESSION})", path, n,
                                n_ch, n_f, lambda w=w: recorder_run(path, info, t_ns, smooth,
                                                                    w)))
        write = timed(f"McapRecorder writer=bulk, the default ({DEFAULT_COMPRESSION})", path,
                      n, n_ch, n_f, lambda: recorder_run(path, info, t_ns, smooth, "bulk"))
        cpu, wall = time.process_time(), time.perf_counter()
        result = read_mcap(path)
        read = Row("read_mcap", time.process_time() - cpu, n * n_ch, n * n_ch * n_f,
                   os.path.getsize(path), time.perf_counter() - wall)
        assert result.values.tobytes() == smooth.tobytes(), "round trip is not bit-exact"
        print_table("3. rastflow.recording end to end (bit-exact round trip checked)",
                    [*others, write, read])
        for o in others:
            print(f"  bulk vs {o.label.split()[1]}: {write.msg_rate / o.msg_rate:.1f}x the "
                  f"messages per second")

        try:
            import foxglove
            from foxglove.mcap import MCAPCompression
        except ImportError:
            foxglove = None
            print("\n4. foxglove-sdk: not installed (pip install foxglove-sdk); skipped")
        fox_rows: list[Row] = []
        if foxglove is not None:
            for label, comp in (("none", None), ("lz4", MCAPCompression.Lz4),
                                ("zstd", MCAPCompression.Zstd)):
                fox_rows.append(timed(f"foxglove-sdk ros1, {label}", path, n, n_ch, n_f,
                                      lambda comp=comp: foxglove_run(
                                          foxglove, path, t_ns, smooth, n_ch, n_f, comp)))
            print_table("4. foxglove-sdk writer (Rust), pre-encoded ros1 bytes, per-writer "
                        "Context", fox_rows)
            print("  notes:")
            for note in foxglove_global_state_notes(foxglove, tmp):
                print(f"  - {note}")

        scale = []
        for name, compress in (("zstd", zstandard.compress), ("lz4", lz4.frame.compress)):
            size = 0

            def work(compress=compress):
                nonlocal size
                size = compress_only(uncompressed, compress, DEFAULT_CHUNK_SIZE)

            cpu, wall = best_time(work)
            scale.append(Row(f"{name} alone on the ros1 chunks", cpu, n * n_ch,
                             n * n_ch * n_f, size, wall))
        records = b""

        def pack():
            nonlocal records
            records = numpy_records(t_ns, smooth, n_ch, n_f)

        cpu, wall = best_time(pack)
        scale.append(Row("numpy-packed ros1 records (no zstd)", cpu, n * n_ch,
                         n * n_ch * n_f, len(records), wall))
        zstd_cpu, zstd_wall = best_time(lambda: compress_only(records, zstandard.compress,
                                                              DEFAULT_CHUNK_SIZE))
        scale.append(Row("numpy-packed ros1 records + zstd", cpu + zstd_cpu, n * n_ch,
                         n * n_ch * n_f, compress_only(records, zstandard.compress,
                                                       DEFAULT_CHUNK_SIZE), wall + zstd_wall))
        print_table("5. for scale: compressors alone; numpy-packed message records "
                    "(not a valid MCAP: no chunks, indexes or summary)", scale)

    choose(encodings, chunks, write, others, scale)


def choose(encodings: list[Row], chunks: list[Row], write: Row, others: list[Row],
           scale: list[Row]) -> None:
    by = {r.label: r for r in encodings}
    json_best = max((r for r in encodings if r.label.startswith("json")), key=lambda r: r.msg_rate)
    base = by["ros1, none"]
    # Compression is chosen on its own cost (section 5, steadier than the whole-writer timings):
    # files are kept and shared, so take the smallest one unless its compressor adds more than
    # a quarter to the uncompressed writer's time.
    cost = {r.label.split()[0]: r.seconds for r in scale if "alone" in r.label}
    cost["none"] = 0.0
    ros1 = [r for r in encodings if r.label.startswith("ros1") and "noise" not in r.label]
    pick = min((r for r in ros1 if cost[r.label.split(", ")[1]] <= 0.25 * base.seconds),
               key=lambda r: r.n_bytes)
    pick_name = pick.label.split(", ")[1]
    speedup = by["ros1, none"].msg_rate / by["json, none"].msg_rate
    shrink = by["json, zstd"].n_bytes / by["ros1, zstd"].n_bytes
    print("\nChoice")
    print(f"- encoding ros1 (ros1msg float64 schema): {speedup:.1f}x the "
          f"messages/s of JSON and {shrink:.1f}x "
          f"smaller under zstd (best JSON: {json_best.msg_rate:,.0f} msg/s); bit-exact with no "
          "float formatting, NaN/inf representable (JSON has neither); Foxglove decodes "
          "ros1 natively.")
    print(f"- compression {pick_name}: the smallest file ({base.n_bytes / pick.n_bytes:.1f}x "
          f"smaller than none) among compressors costing <= 25% of the uncompressed write "
          f"time: {pick_name} takes {cost[pick_name]:.2f} s of the writer's "
          f"{base.seconds:.2f} s ({100 * cost[pick_name] / base.seconds:.0f}%); the per-message "
          "Python work in the mcap writer dominates, not compression."
          + ("" if pick_name == DEFAULT_COMPRESSION else
             f" NOTE: McapRecorder's default is {DEFAULT_COMPRESSION}; revisit."))
    best_chunk = min(chunks, key=lambda r: r.n_bytes)
    print(f"- chunk size {DEFAULT_CHUNK_SIZE // 1024} KiB: chunk size barely moves speed "
          f"({min(r.msg_rate for r in chunks):,.0f}..{max(r.msg_rate for r in chunks):,.0f} "
          f"msg/s); smallest file at {best_chunk.label.split(', ')[2]}; 1 MiB keeps "
          "Foxglove's seek/memory cost per chunk small.")
    best = max(others, key=lambda r: r.msg_rate) if others else None
    if best is not None:
        print(f"- writer bulk (the default): {write.msg_rate:,.0f} msg/s, "
              f"{write.msg_rate / best.msg_rate:.1f}x the fastest library writer "
              f"({best.label.split()[1]}, {best.msg_rate:,.0f} msg/s): neither library takes "
              "more than one message a call, so the per-call cost was the limit.")
    packed = next(r for r in scale if r.label.endswith("+ zstd"))
    print(f"- headroom: numpy-packed records + zstd alone run at {packed.msg_rate:,.0f} msg/s, "
          f"{packed.msg_rate / write.msg_rate:.1f}x McapRecorder end to end (indexes, "
          "summary and the recorder's own work are the difference).")


if __name__ == "__main__":
    main()
