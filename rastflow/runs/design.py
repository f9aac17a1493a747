"""Sweep designs -> rows: each run's index, seed and parameter values as ``--set`` strings.

* ``grid``: the cartesian product of the axes' values, the last axis varying fastest (as
  :func:`itertools.product`);
* ``list``: the axes' values zipped (the loader checks they have the same length);
* ``random``: ``samples`` independent points, ``lhs``: a Latin hypercube of ``samples``
  points (:class:`scipy.stats.qmc.LatinHypercube`). Both first draw probabilities
  ``u`` in [0, 1) per row and axis from one stream of the sweep seed, apart from the run
  seeds, and map each axis through its inverse CDF (uniform, normal, log-normal) or pick
  option ``floor(u k)`` of ``k`` (choice). Random probabilities fill the ``(samples, axes)``
  array row by row, so a sweep drawn with more samples starts with the rows of one drawn
  with fewer (adding an axis or changing the design changes every row).

A drawn number ``x`` in the axis' written unit is written ``f"{x!r} {unit}"``: ``repr``
reads back to the same float, so ``rastflow run DIAGRAM --seed S --set name=<written>``
reproduces the row exactly. Run ``i`` gets :func:`run_seed` ``(sweep seed, i)``, which does
not depend on the number of rows or on where the run executes.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from rastflow.runs.sweep_axes import format_quantity, quantity_parts
from rastflow.runs.sweep_spec import Axis, SweepSpec
from rastflow.units import WILDCARD, to_si

#: the spawn key of the sampling stream (run seeds use ``(index,)``, index < 2**32 - 1).
SAMPLE_STREAM = 2**32 - 1

# Probabilities fed to an inverse normal CDF are kept inside (0, 1): u = 0 (possible, with
# probability 2**-53 per draw) would map to -inf.
_U_LOW = np.finfo(float).tiny
_U_HIGH = np.nextafter(1.0, 0.0)


@dataclass(frozen=True)
class Row:
    """One run of a sweep: its index, seed and ``(axis name, --set value)`` in axis order."""

    index: int
    seed: int
    written: tuple[tuple[str, str], ...]

    def overrides(self) -> tuple[str, ...]:
        """The ``--set`` strings of this row: ``("tension_set=850 lbf", ...)``."""
        return tuple(f"{name}={value}" for name, value in self.written)


def run_seed(sweep_seed: int, index: int) -> int:
    """The seed of run ``index`` of a sweep seeded ``sweep_seed`` (a 32-bit integer)."""
    sequence = np.random.SeedSequence(sweep_seed, spawn_key=(index,))
    return int(sequence.generate_state(1, np.uint32)[0])


def design_rows(spec: SweepSpec) -> list[Row]:
    """The rows of ``spec``'s design, in run order (index 0 .. N-1)."""
    if spec.design == "grid":
        table = list(itertools.product(*(axis.values for axis in spec.axes)))
    elif spec.design == "list":
        table = list(zip(*(axis.values for axis in spec.axes), strict=True))
    elif spec.design in ("random", "lhs"):
        u = _probabilities(spec)
        columns = [_draw(axis, u[:, j]) for j, axis in enumerate(spec.axes)]
        # no axes: a Monte Carlo over seeds alone, `samples` rows of no swept value
        table = list(zip(*columns, strict=True)) if columns else [()] * spec.samples
    else:
        raise ValueError(f"unknown design {spec.design!r}")
    names = [axis.name for axis in spec.axes]
    return [Row(i, run_seed(spec.seed, i), tuple(zip(names, values, strict=True)))
            for i, values in enumerate(table)]


def si_value(written: str) -> float | str:
    """The SI value of a written value (``"850 lbf"`` -> 3781.0...), or the string itself
    when it is not a quantity (``"karnopp"``). A number without unit is taken as SI."""
    if quantity_parts(written) is None:
        return written
    return to_si(written, WILDCARD, what=f"value {written!r}")


def _probabilities(spec: SweepSpec) -> np.ndarray:
    """``(samples, axes)`` probabilities in [0, 1) from the sweep's sampling stream."""
    rng = np.random.default_rng(np.random.SeedSequence(spec.seed,
                                                       spawn_key=(SAMPLE_STREAM,)))
    if spec.design == "lhs":
        from scipy.stats import qmc

        return qmc.LatinHypercube(len(spec.axes), seed=rng).random(spec.samples)
    return rng.random((spec.samples, len(spec.axes)))


def _draw(axis: Axis, u: np.ndarray) -> list[str]:
    """Map probabilities ``u`` through ``axis``'s distribution; the values as written."""
    if axis.distribution == "choice":
        picks = np.minimum((u * len(axis.args)).astype(int), len(axis.args) - 1)
        return [axis.args[k] for k in picks]
    if axis.distribution == "uniform":
        low, high = axis.args
        x = low + u * (high - low)
    elif axis.distribution in ("normal", "lognormal"):
        from scipy.stats import norm

        z = norm.ppf(np.clip(u, _U_LOW, _U_HIGH))
        center, spread = axis.args
        x = center + spread * z if axis.distribution == "normal" else \
            center * np.exp(spread * z)
    else:
        raise ValueError(f"axis `{axis.name}` has no distribution to draw from")
    return [format_quantity(float(v), axis.unit) for v in x]
