"""Shared run descriptions and signal blocks for the recording tests."""

from __future__ import annotations

import numpy as np
import pytest

from rastflow.recording import (
    FOXGLOVE_LOG_SCHEMA,
    FOXGLOVE_LOG_SCHEMA_NAME,
    Attachment,
    AuxChannelSpec,
    ChannelSpec,
    RunInfo,
)

SOLVER_SCHEMA = {
    "type": "object",
    "properties": {"step": {"type": "integer"}, "h": {"type": "number"},
                   "err": {"type": ["number", "null"]}},
}


@pytest.fixture
def info() -> RunInfo:
    """Three blocks (one with a vector port and a nested path) and both aux channels."""
    return RunInfo(
        channels=(
            ChannelSpec("/cable", ("tension", "speed"), ("N", "m/s"), "Cable"),
            ChannelSpec("/primary/pump", ("q[0]", "q[1]", "p_s"), ("m^3/s", "m^3/s", "Pa"),
                        "PressureCompensatedPump"),
            ChannelSpec("/drum", ("omega",), ("rad/s",), "WinchDrum"),
        ),
        metadata={"diagram": "winch.yaml", "solver": "Dopri5", "rastflow": "0.1.0"},
        attachments=(
            Attachment("winch.yaml", "application/yaml", b"blocks:\n  cable: {}\n"),
            Attachment("blob.bin", "application/octet-stream", bytes(range(256))),
        ),
        aux_channels=(
            AuxChannelSpec("/_solver", "rastflow.SolverStep", SOLVER_SCHEMA),
            AuxChannelSpec("/_log", FOXGLOVE_LOG_SCHEMA_NAME, FOXGLOVE_LOG_SCHEMA),
        ),
    )


def _signal_blocks(n_fields: int, n_ticks: int = 250, block: int = 64,
                   dt_ns: int = 1_000_000, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Blocks of (t_ns, values) as the engine sends them, with awkward float values mixed in
    (NaN, infinities, -0.0, subnormals, extremes) so bit-exactness is really tested."""
    rng = np.random.default_rng(seed)
    t_ns = np.arange(n_ticks, dtype=np.int64) * dt_ns
    values = rng.standard_normal((n_ticks, n_fields)) * 10.0 ** rng.integers(-300, 300,
                                                                              (n_ticks, n_fields))
    payload_nan = np.array([0x7FF4_0000_0000_0123], dtype=np.uint64).view(np.float64)[0]
    specials = [np.nan, np.inf, -np.inf, -0.0, 5e-324, np.finfo(float).max, 1 / 3, payload_nan]
    values.flat[: len(specials)] = specials
    return [(t_ns[i:i + block], values[i:i + block]) for i in range(0, n_ticks, block)]


@pytest.fixture
def blocks(info: RunInfo) -> list[tuple[np.ndarray, np.ndarray]]:
    """250 ticks of 1 ms in blocks of 64 (the last one short), for ``info``'s 6 fields."""
    return _signal_blocks(info.n_fields)


@pytest.fixture
def make_blocks():
    """``make_blocks(n_fields, n_ticks=250, block=64, dt_ns=1_000_000, seed=0)``."""
    return _signal_blocks
