"""The landing study's metrics as sweep columns (the paper's Figure 4, rastflow report
landing): ``moment: {metric: cable_moment_pct}``, ``dev: {metric: descent_tension_deviation}``.

Importing this module registers them with :func:`rastflow.runs.metrics.register_metric`;
the sweep stage imports it through the ``rastflow.metrics`` entry point ``landing``
(pyproject.toml). Both are measured over the descent, from the collective step (the diagram
parameter ``t_step``) to the run's end (the touchdown, a terminal event, or ``t_end``), on
the logged samples:

=============================  ====  ==================================================
metric                         unit  what
=============================  ====  ==================================================
``cable_moment_pct``           1     peak over the descent of the cable's roll and pitch
                                     moment about the CG, each over the cyclic moment at
                                     full authority on its axis (the rotor moment per
                                     radian ``M_e`` times the SCAS's ``e_max_lat`` /
                                     ``e_max_lon``), in percent; the larger axis
``descent_tension_deviation``  N     max |F - F_set| over the descent (``tension``,
                                     diagram parameter ``tension_set``)
``tension_moment_pct``         1     as ``cable_moment_pct`` for the moment of the
                                     tension's departure from its set value alone,
                                     ``M_c (F - F_set) / F`` (the same geometry, the
                                     moment being linear in the tension): what the paper
                                     bounds ("the fluctuation in the cable tension must be
                                     limited such that the pilot control authority is
                                     not reduced beyond the allowed 10 %")
=============================  ====  ==================================================

Why two moments: over the last centimetres a short cable lies horizontal, and the total
moment of any landing off the trap tends to ``h_p F`` (1.5 m x 13.3 kN = 20 kN m, 56 % of
the pitch authority) whatever the drive: a property of the geometry, not of the winch.
The set tension's steady moment is also trimmed out in the hover before the step.

Options: ``scas``, ``heli``, ``load``, ``deck`` name the blocks (defaults ``scas``,
``heli``, ``load``, ``deck``); ``above`` (``cable_moment_pct``, e.g. ``"1 m"``) keeps only
the samples with the probe at least that high over the deck (``deck.h``), for both
metrics: the last part of a descent, where a short cable lies nearly horizontal and its
pay-out rate swings as the probe passes the trap, then drops out.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rastflow.errors import Location
from rastflow.ra.cases import read_param
from rastflow.runs.metrics import MetricError, common_time, register_metric, signal_values


def _t_step(model, metric: str) -> float:
    return read_param(model, "t_step", "s", Location(model.path),
                      reader=f"the sweep metric `{metric}`")


def _names(options: dict[str, Any]) -> tuple[str, str, str]:
    return (str(options.get("scas", "scas")), str(options.get("heli", "heli")),
            str(options.get("load", "load")))


def _above(options: dict[str, Any]) -> float | None:
    if options.get("above") is None:
        return None
    from rastflow.units import to_si

    try:
        return float(to_si(str(options["above"]), "m", what="option `above`"))
    except Exception as exc:  # noqa: BLE001 - a unit error, as the row's metric error
        raise MetricError(str(exc)) from None


def _descent(result, model, options: dict[str, Any], names, metric: str):
    """(log times, mask of the descent's samples): from ``t_step`` on, and with ``above``
    only while the probe is that high over the deck."""
    t = common_time(result, names, model)
    window = t >= _t_step(model, metric)
    above = _above(options)
    if above is not None:
        window &= signal_values(result, f"{options.get('deck', 'deck')}.h", model) >= above
    if not window.any():
        raise MetricError("no sample of the descent (after `t_step`"
                          + (f", probe {above:g} m or more above the deck" if above else "")
                          + ")")
    return t, window


def _moment_signals(_model, options):
    _scas, heli, load = _names(options)
    extra = (f"{options.get('deck', 'deck')}.h",) if _above(options) is not None else ()
    return (f"{load}.M_cx", f"{load}.M_cy", f"{heli}.M_e", *extra)


@register_metric("cable_moment_pct", "1", _moment_signals,
                 options=("scas", "heli", "load", "deck", "above"))
def cable_moment_pct(result, model, options: dict[str, Any]) -> float:
    """Peak cable roll/pitch moment over the descent, % of the cyclic authority."""
    _t, window = _descent(result, model, options, _moment_signals(model, options),
                          "cable_moment_pct")
    return _pct_of_authority(result, model, options, window, 1.0)


def _pct_of_authority(result, model, options: dict[str, Any], window, share) -> float:
    """100 x the larger over the roll and pitch axes of the peak of ``share`` x |cable
    moment| over the samples in ``window``, each over the cyclic moment at full authority
    on its axis (``M_e`` times the SCAS's ``e_max_lat`` / ``e_max_lon``)."""
    scas, heli, load = _names(options)
    params = model.resolved_params.get(scas)
    if params is None or "e_max_lat" not in params:
        raise MetricError(f"block `{scas}` is not an attitude SCAS (no `e_max_lat`); name "
                          f"it with the option `scas`")
    m_e = signal_values(result, f"{heli}.M_e", model)[window]
    roll = np.abs(signal_values(result, f"{load}.M_cx", model)[window]) * share / \
        (m_e * float(params["e_max_lat"]))
    pitch = np.abs(signal_values(result, f"{load}.M_cy", model)[window]) * share / \
        (m_e * float(params["e_max_lon"]))
    return 100.0 * max(float(np.max(roll)), float(np.max(pitch)))


def _fluctuation_signals(model, options):
    return (*_moment_signals(model, options), "tension")


@register_metric("tension_moment_pct", "1", _fluctuation_signals,
                 options=("scas", "heli", "load", "deck", "above"))
def tension_moment_pct(result, model, options: dict[str, Any]) -> float:
    """Peak moment of the tension's departure from its set value, % of the authority."""
    _t, window = _descent(result, model, options, _fluctuation_signals(model, options),
                          "tension_moment_pct")
    f_set = read_param(model, "tension_set", "N", Location(model.path),
                       reader="the sweep metric `tension_moment_pct`")
    force = signal_values(result, "tension", model)[window]
    if f_set > 0.0 and np.any(force <= 0.0):
        raise MetricError("the cable went slack during the descent: the moment per newton "
                          "of tension is not known there")
    # no cable (F_set = 0, F = 0): no moment, and none of it is a departure
    share = np.divide(np.abs(force - f_set), force, out=np.zeros_like(force),
                      where=force > 0.0)
    return _pct_of_authority(result, model, options, window, share)


def _tension_signals(_model, options):
    extra = (f"{options.get('deck', 'deck')}.h",) if _above(options) is not None else ()
    return ("tension", *extra)


@register_metric("descent_tension_deviation", "N", _tension_signals, options=("deck", "above"))
def descent_tension_deviation(result, model, options: dict[str, Any]) -> float:
    """max |F - F_set| over the descent (step to touchdown)."""
    _t, window = _descent(result, model, options, _tension_signals(model, options),
                          "descent_tension_deviation")
    f_set = read_param(model, "tension_set", "N", Location(model.path),
                       reader="the sweep metric `descent_tension_deviation`")
    return float(np.max(np.abs(signal_values(result, "tension", model)[window] - f_set)))
