"""Issue-6 acceptance on shortened runs: the legacy drive without its rope accumulator fails
the MIL-R-85111A limits, with the sized accumulator (fixed gains, fixed precharge) it passes
all six Table 1 cases, and secondary control passes all six with none. Then the Kalman
tension estimator against the raw load cell.

Shortened: one settled heave cycle [T, 2T] after the 3 s ramp instead of three settled and
two measured (the full runs: README, `rastflow compare`). lsoda on the python backend, as
the suite's other RA tests; the full runs use rosenbrock on numba (same figures to 0.1 lbf).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import rastflow

HERE = os.path.dirname(os.path.abspath(__file__))
DIAGRAMS = os.path.join(os.path.dirname(HERE), "diagrams")
LBF = 4.4482216152605
T = 60.0 / 9.5  # heave period, MIL-R-85111A: 9.5 cycles per minute
#: Table 1: nominal lbf -> limit +-lbf
TABLE1 = {850: 225, 1500: 225, 2000: 300, 3000: 400, 3500: 400, 4000: 400}


def deviation(diagram: str, nominal: int, **kw) -> float:
    model = rastflow.load(os.path.join(DIAGRAMS, diagram),
                          scenario=os.path.join(DIAGRAMS, "scenarios",
                                                f"table1_{nominal}.yaml"))
    res = rastflow.simulate(model, t_end=2 * T + 0.01, solver="lsoda",
                            log_signals=["tension"], **kw)
    assert res.status.state == "completed"
    window = (res.t >= T) & (res.t <= 2 * T)
    return float(np.max(np.abs(res["tension"][window] - nominal * LBF))) / LBF


@pytest.mark.parametrize("nominal", [850, 2000], ids=lambda n: f"{n}lbf_18ftps")
def test_legacy_without_accumulator_fails_the_high_speed_cases(nominal):
    # physics.md section 7: the slow regulator cannot follow an 18 ft/s heave on the bare
    # cable; measured 12927 and 6084 lbf (the cable goes slack)
    assert deviation("legacy_no_accumulator.yaml", nominal) > 2 * TABLE1[nominal]


@pytest.mark.parametrize("nominal", sorted(TABLE1), ids=lambda n: f"{n}lbf")
def test_legacy_with_the_sized_accumulator_passes_every_case(nominal):
    # one unit for all six: fixed precharge and fixed gains (params/legacy.yaml); measured
    # 134, 148, 140, 121, 126, 137 lbf here (full runs 134, 147, 142, 109, 113, 117)
    assert deviation("legacy_pump_control.yaml", nominal) < TABLE1[nominal]


@pytest.mark.parametrize("nominal", sorted(TABLE1), ids=lambda n: f"{n}lbf")
def test_secondary_control_passes_every_case_without_an_accumulator(nominal):
    assert deviation("secondary_control.yaml", nominal) < 0.6 * TABLE1[nominal]


def test_kalman_estimate_beats_the_raw_load_cell_and_keeps_the_limit():
    # 850 lbf case after the 3 s ramp-in, through the first two speed reversals (the full
    # runs: rastflow compare, README): the load cell reads with 100 N white noise at 1 kHz
    # through a 200 Hz bandwidth; the estimate is what the controller sees
    model = rastflow.load(os.path.join(DIAGRAMS, "secondary_kalman.yaml"),
                          scenario=os.path.join(DIAGRAMS, "scenarios", "table1_850.yaml"))
    res = rastflow.simulate(model, t_end=0.75 * T + 3.0, solver="lsoda",
                            log_signals=["tension", "sensing/tension_measured",
                                         "sensing/tension_estimate"])
    window = res.t >= 3.0
    true = res["tension"][window]

    def rmse(name):
        return float(np.sqrt(np.mean((res[name][window] - true) ** 2)))

    raw, est = rmse("sensing/tension_measured"), rmse("sensing/tension_estimate")
    assert raw == pytest.approx(100.0, rel=0.1)  # the load cell's noise dominates its error
    assert est < 0.5 * raw  # measured 34 N against 100 N on the full run
    assert np.max(np.abs(true - 850 * LBF)) / LBF < TABLE1[850]


def test_the_estimator_is_one_parameter_away_in_the_ra_diagram():
    ra = os.path.join(DIAGRAMS, "secondary_control.yaml")
    plain = rastflow.load(ra)
    kalman = rastflow.load(ra, ["tension_sensing=subsystems/sensing_kalman.yaml"])
    types = {b.path: b.type_name for b in kalman.blocks}
    assert types["sensing/estimator"] == "kalman_tension_estimator"
    assert types["sensing/load_cell"] == "load_cell"
    assert "sensing/estimator" not in {b.path for b in plain.blocks}
