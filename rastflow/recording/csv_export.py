"""``export_csv``: a time-indexed CSV of logged signals, read back from an MCAP file."""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable

import numpy as np

from rastflow.recording.mcap_reader import read_mcap


def export_csv(mcap_path: str | os.PathLike[str], csv_path: str | os.PathLike[str],
               signals: Iterable[str] | None = None) -> None:
    """Write the signals of ``mcap_path`` as CSV to ``csv_path``.

    The first column is ``t`` (simulated time in s), then one column per signal, headed
    ``block.port [unit]`` (``cable.tension [N]``; no bracket when the unit is empty).
    ``signals`` selects and orders the columns (``cable.tension``, ``/primary/pump.q``, ...);
    ``None`` means all, in channel order. Values are written with ``repr``, the shortest string
    that reads back as the same float64, so the CSV loses no precision.

    Raises ``KeyError`` (with a did-you-mean) for an unknown signal, before ``csv_path`` is
    created.
    """
    from rastflow.recording.result import normalize_signal_name

    result = read_mcap(mcap_path)
    names = list(result.names) if signals is None else [str(s) for s in signals]
    columns = [result[name] for name in names]  # KeyError with did-you-mean
    header = ["t"]
    for name in names:
        unit = result.unit(name)
        key = normalize_signal_name(name)
        header.append(f"{key} [{unit}]" if unit else key)
    # a two-rate log: a slow signal's column is empty at the ticks it was not written
    held = []
    for i, name in enumerate(names):
        ticks = result.t_ns_of(name)
        full = np.full(len(result.t_ns), np.nan)
        full[np.searchsorted(result.t_ns, ticks)] = columns[i]
        held.append(np.isin(result.t_ns, ticks))
        columns[i] = full
    table = np.column_stack([result.t, *columns]) if len(result.t_ns) else np.zeros((0, 1))
    mask = np.column_stack([np.ones(len(result.t_ns), dtype=bool), *held]) \
        if len(result.t_ns) else np.ones((0, 1), dtype=bool)
    def write(tmp: str) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as out:
            writer = csv.writer(out, lineterminator="\n")
            writer.writerow(header)
            # csv formats a float with repr(): shortest round-trip representation.
            if mask.all():
                writer.writerows(table.tolist())
            else:
                for row, keep in zip(table.tolist(), mask.tolist(), strict=True):
                    writer.writerow([v if k else "" for v, k in zip(row, keep, strict=True)])

    from rastflow.files import atomic_write

    atomic_write(os.fspath(csv_path), write)   # whole or not at all, in a folder that exists
