"""The recorder protocol: how the engine hands logged signals to storage.

The engine knows nothing about MCAP. At the start of a run it gives the recorder a
:class:`RunInfo` (channels, metadata, attachments); during the run it calls
:meth:`Recorder.write_signals` with *blocks of log ticks* (a vector of integer-nanosecond
times and a 2-D array, one row per tick, one column per logged field, columns in channel
order); auxiliary channels (``/_solver``, ``/_log``) take JSON-able records through
:meth:`Recorder.write_aux`; :meth:`Recorder.close` always runs, also after a failure or an
interrupt, with a :class:`RunStatus` saying why and when the run stopped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class ChannelSpec:
    """One logged channel: a block's outputs.

    ``topic`` is ``/<block path>`` (``/cable``, ``/primary/pump``); ``fields`` are the field
    names inside each message (port names; a vector port ``q`` of shape (2,) becomes
    ``q[0]``, ``q[1]``); ``units`` one SI unit string per field. ``every``: the channel is
    written at every ``every``-th log tick only (ticks counted from the run's first, which
    is always written): the slow channels of a two-rate log (``simulation.log.slow_rate``).
    """

    topic: str
    fields: tuple[str, ...]
    units: tuple[str, ...]
    block_type: str = ""
    every: int = 1


@dataclass(frozen=True)
class AuxChannelSpec:
    """A channel of JSON records that are not sampled signals (solver stats, run log)."""

    topic: str
    schema_name: str
    schema: dict[str, Any]


@dataclass(frozen=True)
class Attachment:
    name: str
    media_type: str
    data: bytes


@dataclass(frozen=True)
class RunInfo:
    """Everything a recorder needs before the first sample."""

    channels: tuple[ChannelSpec, ...]
    metadata: dict[str, str] = field(default_factory=dict)
    attachments: tuple[Attachment, ...] = ()
    aux_channels: tuple[AuxChannelSpec, ...] = ()

    @property
    def n_fields(self) -> int:
        return sum(len(c.fields) for c in self.channels)


@dataclass(frozen=True)
class RunStatus:
    """How a run ended. ``state`` is ``completed``, ``failed`` or ``interrupted``."""

    state: str
    t_stop: float
    reason: str = ""
    stats: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0

    def as_metadata(self) -> dict[str, str]:
        out = {"state": self.state, "t_stop": repr(float(self.t_stop)), "reason": self.reason,
               "wall_s": f"{self.wall_s:.6f}"}
        out.update({k: str(v) for k, v in self.stats.items()})
        return out


@runtime_checkable
class Recorder(Protocol):
    """Where the engine sends what it logs.

    Implementations: ``MemoryRecorder``, ``McapRecorder``. A recorder may also have
    ``write_aux_many(records)``, ``write_aux`` for each ``(topic, t_ns, record)`` in turn:
    the engine then hands it the solver's progress records in batches (``McapRecorder``:
    one signal hold and one pass for about 50 records).
    """

    def open(self, info: RunInfo) -> None: ...

    def write_signals(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        """``t_ns``: int64 (n,); ``values``: float64 (n, info.n_fields), C-contiguous: every
        tick holds every field; a channel with ``every > 1`` keeps only its ticks."""

    def write_aux(self, topic: str, t_ns: int, record: dict[str, Any]) -> None: ...

    def close(self, status: RunStatus) -> None: ...


def write_aux_records(recorder: Recorder, records: list[tuple[str, int, dict[str, Any]]]) -> None:
    """Hand ``(topic, t_ns, record)`` auxiliary records to ``recorder``: in one call where it
    has ``write_aux_many``, else one ``write_aux`` each."""
    many = getattr(recorder, "write_aux_many", None)
    if many is not None:
        many(records)
    else:
        for topic, t_ns, record in records:
            recorder.write_aux(topic, t_ns, record)


class MemoryRecorder:
    """Keeps everything in numpy arrays; what tests and ``simulate(..., out=None)`` use."""

    def __init__(self) -> None:
        self.info: RunInfo | None = None
        # (t_ns, values) blocks, one append each: a signal never leaves half a block
        self._blocks: list[tuple[np.ndarray, np.ndarray]] = []
        self.aux: dict[str, list[tuple[int, dict[str, Any]]]] = {}
        self.status: RunStatus | None = None

    def open(self, info: RunInfo) -> None:
        self.info = info

    def write_signals(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        self._blocks.append((np.array(t_ns, dtype=np.int64, copy=True),
                             np.array(values, dtype=np.float64, copy=True)))

    def write_aux(self, topic: str, t_ns: int, record: dict[str, Any]) -> None:
        self.aux.setdefault(topic, []).append((int(t_ns), dict(record)))

    def close(self, status: RunStatus) -> None:
        self.status = status

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """All ticks so far: (t_ns (n,), values (n, m))."""
        assert self.info is not None
        if not self._blocks:
            return np.zeros(0, np.int64), np.zeros((0, self.info.n_fields))
        return (np.concatenate([t for t, _v in self._blocks]),
                np.concatenate([v for _t, v in self._blocks], axis=0))
