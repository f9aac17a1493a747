"""Timing shared by the controller blocks: continuous at ``period: 0``, discrete above.

A controller block declares ``period`` and ``offset`` parameters and puts its memory in
``states`` (continuous) or ``discrete_states`` (discrete) accordingly; :func:`sample_time_of`
is its ``sample_time()``. A discrete controller's outputs are computed at the sample hits
``offset + k * period`` and held in between (zero-order hold), as a digital controller's DAC
does.
"""

from __future__ import annotations

from rastflow.block import SampleTime, param


def period_param():
    return param("s", "sample period; 0 runs the controller continuous", 0.0,
                 nonnegative=True)


def offset_param():
    return param("s", "sample offset (discrete only)", 0.0, nonnegative=True)


def sample_time_of(params) -> SampleTime | None:
    """``SampleTime(period, offset)`` for a discrete controller, None for a continuous one."""
    if params.period > 0:
        return SampleTime(params.period, params.offset)
    return None
