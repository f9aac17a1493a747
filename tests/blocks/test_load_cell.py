"""The load cell: zero-order-hold bandwidth, seeded white noise, reproducibility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.load_cell  # noqa: F401 - registers the block
from rastflow.blocks.load_cell import LoadCell
from rastflow.errors import CompileError

LBF = 4.4482216152605
F0 = 850 * LBF


def _diagram(files, cells, t_end, log_rate, initial="0 N", source="constant"):
    """A constant (or stepped) 850 lbf tension read by the load cells ``cells``
    (id -> params text)."""
    src = ("{id: tension, type: constant, params: {value: 850 lbf, unit: N}}"
           if source == "constant" else
           "{id: tension, type: step, params: {time: 5 ms, before: 0, after: 850 lbf, "
           "unit: N}}")
    blocks = "\n".join(f"  - {{id: {cid}, type: load_cell, params: {{{params}}}, "
                       f"initial: {{F_lag: {initial}}}}}" for cid, params in cells.items())
    wires = "\n".join(f"  - {{from: tension.y, to: {cid}.tension}}" for cid in cells)
    return files.write("d.yaml", f"version: 1\nblocks:\n  - {src}\n{blocks}\n"
                                 f"connections:\n{wires}\n"
                                 f"simulation: {{t_end: {t_end}, solver: rk4, dt: 0.25 ms, "
                                 f"log: {{rate: {log_rate}}}}}\n")


def test_update_kernel_by_hand():
    # 100 Hz at 1 kHz: a = exp(-0.2 pi) = 0.533488; one sample from rest reads 46.65 %
    a = LoadCell(LoadCell.Params(bandwidth=100.0, period=1e-3)).derived()["a_hold"]
    assert a == pytest.approx(0.5334881, abs=1e-7)
    assert LoadCell.update(0.0, 1000.0, a) == pytest.approx(466.5119, abs=1e-4)
    assert LoadCell.output(1000.0, 20.0, -0.5) == 990.0


def test_step_response_is_the_closed_form_at_the_samples(files):
    # The ZOH equivalent is exact for a held input: at t_k = k T the reading is the
    # continuous lag's F0 (1 - exp(-t_k / tau)), tau = 1 / (2 pi f_c), to rounding; the
    # reading is held between samples (logged at 4x the sample rate)
    doc = _diagram(files, {"lc": "bandwidth: 100 Hz, noise_std: 0 N, period: 1 ms"},
                   "20 ms", "4 kHz")
    result = rastflow.simulate(rastflow.load(doc.path))
    t_hit = (np.arange(len(result.t)) // 4) * 1e-3
    tau = 1.0 / (2 * math.pi * 100.0)
    np.testing.assert_allclose(result["lc.F_meas"], F0 * (1 - np.exp(-t_hit / tau)),
                               rtol=1e-12, atol=1e-9)
    assert result["lc.F_meas"][4] == pytest.approx(0.4665119 * F0, rel=1e-6)  # by hand
    assert result.unit("lc.F_meas") == "N"


def test_a_tension_step_reaches_the_reading_one_sample_later(files):
    # no feedthrough: the reading at the hit of the step (t = 5 ms) is still the old
    # value, the lag starts from the next hit: F0 (1 - a^(k - 5)) for k >= 5
    doc = _diagram(files, {"lc": "bandwidth: 50 Hz, noise_std: 0 N, period: 1 ms"},
                   "12 ms", "1 kHz", source="step")
    result = rastflow.simulate(rastflow.load(doc.path))
    k = np.rint(result.t / 1e-3).astype(int)
    a = math.exp(-2 * math.pi * 50.0 * 1e-3)
    np.testing.assert_allclose(result["lc.F_meas"],
                               np.where(k <= 5, 0.0, F0 * (1 - a ** np.maximum(k - 5, 0))),
                               rtol=1e-12, atol=1e-9)


def test_noise_is_white_with_the_given_std(files):
    # 20001 samples of a settled reading of a constant tension: the sample std of N
    # normal draws has relative standard error 1/sqrt(2N) = 0.5 %, so 3 % is 6 sigma; the
    # mean's standard error is 20 N / sqrt(N) = 0.14 N (bound: 4 sigma); a lag-1
    # autocorrelation of white noise is within 4/sqrt(N) = 0.028
    doc = _diagram(files, {"lc": "bandwidth: 200 Hz, noise_std: 20 N, period: 1 ms"},
                   "20 s", "1 kHz", initial="850 lbf")
    error = rastflow.simulate(rastflow.load(doc.path))["lc.F_meas"] - F0
    n = len(error)
    assert n == 20001
    assert np.std(error) == pytest.approx(20.0, rel=0.03)
    assert abs(np.mean(error)) < 4 * 20.0 / math.sqrt(n)
    assert abs(np.corrcoef(error[:-1], error[1:])[0, 1]) < 4 / math.sqrt(n)


def test_noise_is_reproducible_per_seed_and_independent_per_block(files):
    doc = _diagram(files, {"a": "noise_std: 20 N", "b": "noise_std: 20 N"}, "2 s", "1 kHz",
                   initial="850 lbf")
    model = rastflow.load(doc.path)
    first = rastflow.simulate(model, seed=7)
    again = rastflow.simulate(model, seed=7)
    other = rastflow.simulate(model, seed=8)
    # same seed: bit-identical; another seed: another stream
    assert first["a.F_meas"].tobytes() == again["a.F_meas"].tobytes()
    assert not np.array_equal(first["a.F_meas"], other["a.F_meas"])
    # two load cells on one tension: independent streams (correlation within 4/sqrt(N))
    n = len(first.t)
    assert abs(np.corrcoef(first["a.F_meas"], first["b.F_meas"])[0, 1]) < 4 / math.sqrt(n)
    # the stream follows the block's path, not the order of draws: a diagram with `a`
    # alone reads exactly what `a` read next to `b`
    alone = _diagram(files, {"a": "noise_std: 20 N"}, "2 s", "1 kHz", initial="850 lbf")
    single = rastflow.simulate(rastflow.load(alone.path), seed=7)
    assert single["a.F_meas"].tobytes() == first["a.F_meas"].tobytes()


@pytest.mark.parametrize(("text", "name", "word"), [("noise_std: -5 N", "`noise_std`",
                                                     "negative"),
                                                    ("bandwidth: 0 Hz", "`bandwidth`",
                                                     "positive")])
def test_bad_parameter_is_one_located_line(files, text, name, word):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                f"  - {{id: lc, type: load_cell, params: {{{text}}}}}\n")
    value = text.split(": ")[1]
    with raises_at(CompileError, doc.at(value), "`lc`", name, word):
        rastflow.load(doc.path)
