"""Simulation results: logged signals as numpy arrays by name.

A :class:`Result` is built either from an in-memory recorder or read back from an MCAP file
(:func:`rastflow.recording.read_mcap`); both give the same object, so analysis code never
cares where the run was stored.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rastflow.recording.base import ChannelSpec, MemoryRecorder, RunStatus


def normalize_signal_name(name: str) -> str:
    """``/primary/pump.q``, ``primary/pump.q`` and ``primary.pump.q`` -> ``primary/pump.q``."""
    name = name.lstrip("/")
    if "." not in name:
        return name
    path, port = name.rsplit(".", 1)
    return path.replace(".", "/") + "." + port


@dataclass(eq=False)
class Result:
    """Logged signals of one run.

    ``t`` is simulated time in seconds (float64, from the integer-nanosecond log times);
    ``result["cable.tension"]`` is that signal's samples at ``t``; a diagram's signal
    aliases work too (``result["tension"]``).

    A two-rate log (``simulation.log.slow_rate``) writes some channels at every tick and the
    others at every k-th: ``t`` is then the fast ticks, ``rows[topic]`` the rows of ``t`` a
    slow channel holds, ``result[name]`` that signal's own samples and ``result.t_of(name)``
    their times (``values`` is NaN at the rows a channel does not hold).
    """

    t_ns: np.ndarray
    values: np.ndarray
    channels: tuple[ChannelSpec, ...]
    metadata: dict[str, str] = field(default_factory=dict)
    status: RunStatus | None = None
    aux: dict[str, list[tuple[int, dict[str, Any]]]] = field(default_factory=dict)
    path: str | None = None
    rows: dict[str, np.ndarray] | None = None

    def __post_init__(self) -> None:
        import json

        try:
            self.aliases: dict[str, str] = dict(json.loads(self.metadata.get("aliases", "{}")))
        except (TypeError, ValueError):
            self.aliases = {}
        self._index: dict[str, int] = {}
        self._units: dict[str, str] = {}
        self._topic: dict[str, str] = {}
        col = 0
        for ch in self.channels:
            block = ch.topic.lstrip("/")
            for fld, unit in zip(ch.fields, ch.units, strict=True):
                self._index[f"{block}.{fld}"] = col
                self._units[f"{block}.{fld}"] = unit
                self._topic[f"{block}.{fld}"] = ch.topic
                col += 1

    @classmethod
    def from_recorder(cls, rec: MemoryRecorder, path: str | None = None) -> Result:
        assert rec.info is not None
        t_ns, values = rec.arrays()
        rows = None
        if any(ch.every != 1 for ch in rec.info.channels):
            # what the MCAP holds: a slow channel only at every `every`-th tick; the time
            # vector is the union of the ticks kept, as read_mcap builds it
            kept = [np.arange(0, len(t_ns), ch.every) for ch in rec.info.channels]
            mask = np.zeros(len(t_ns), dtype=bool)
            for every in {ch.every for ch in rec.info.channels}:
                mask[::max(int(every), 1)] = True
            union = np.flatnonzero(mask)
            full = np.full((len(union), values.shape[1]), np.nan)
            rows, col = {}, 0
            for ch, keep in zip(rec.info.channels, kept, strict=True):
                width = len(ch.fields)
                at = np.searchsorted(union, keep)
                full[at, col:col + width] = values[keep, col:col + width]
                if len(at) != len(union):
                    rows[ch.topic] = at
                col += width
            t_ns, values = t_ns[union], full
        return cls(t_ns=t_ns, values=values, channels=rec.info.channels,
                   metadata=dict(rec.info.metadata), status=rec.status, aux=rec.aux, path=path,
                   rows=rows)

    @property
    def t(self) -> np.ndarray:
        return self.t_ns / 1e9

    @property
    def names(self) -> list[str]:
        return list(self._index)

    @property
    def events(self) -> list[tuple[int, dict[str, Any]]]:
        """The ``/_log`` records of what happened in the run (events, notes, failures), as
        ``(t_ns, record)``; the run's own start and end records (name ``rastflow.run``)
        are left out."""
        return [(t, rec) for t, rec in self.aux.get("/_log", [])
                if rec.get("name") != "rastflow.run"]

    def __contains__(self, name: str) -> bool:
        return normalize_signal_name(self.aliases.get(name, name)) in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def _column(self, name: str) -> int:
        key = normalize_signal_name(self.aliases.get(name, name))
        try:
            return self._index[key]
        except KeyError:
            import difflib

            near = difflib.get_close_matches(key, self._index, n=1)
            hint = f"; did you mean `{near[0]}`?" if near else ""
            raise KeyError(f"no logged signal `{name}`{hint}") from None

    def _rows(self, name: str) -> np.ndarray | None:
        if not self.rows:
            return None
        return self.rows.get(self._topic[normalize_signal_name(self.aliases.get(name, name))])

    def __getitem__(self, name: str) -> np.ndarray:
        col = self._column(name)
        rows = self._rows(name)
        return self.values[:, col] if rows is None else self.values[rows, col]

    def t_ns_of(self, name: str) -> np.ndarray:
        """The log times [ns] of signal ``name`` (``t_ns`` unless its channel is slow)."""
        self._column(name)
        rows = self._rows(name)
        return self.t_ns if rows is None else self.t_ns[rows]

    def t_of(self, name: str) -> np.ndarray:
        """The log times [s] of signal ``name``'s samples (``t`` unless its channel is slow)."""
        return self.t_ns_of(name) / 1e9

    def unit(self, name: str) -> str:
        self._column(name)
        return self._units[normalize_signal_name(self.aliases.get(name, name))]

    @property
    def stats(self) -> dict[str, int]:
        return dict(self.status.stats) if self.status else {}

    def at(self, name: str, t: float) -> float:
        """The sample of ``name`` logged at simulated time ``t`` (nearest tick)."""
        i = int(np.argmin(np.abs(self.t_ns_of(name) - round(t * 1e9))))
        return float(self[name][i])
