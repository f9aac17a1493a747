"""Parameter variants: with_params and simulate_batch (compiled batch vs sequential)."""

import os

import numpy as np
import pytest

import rastflow
from rastflow.codegen.jit import numba_available

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")


def analytic(t, k, m=1.0, c=2.0, x0=0.1):
    wn = np.sqrt(k / m)
    zeta = c / (2.0 * np.sqrt(k * m))
    wd = wn * np.sqrt(1.0 - zeta**2)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


def test_with_params_changes_every_use_and_reuses_the_code():
    from rastflow.codegen.generate import generate

    model = rastflow.load(MSD, overrides=["simulation.t_end=1"])
    variant = rastflow.with_params(model, {"k": "250 N/m"})
    assert variant.resolved_params["spring"]["k"] == 250.0
    assert generate(variant).key == generate(model).key
    r = rastflow.simulate(variant)
    # RK4 at 1 ms on a 15.8 rad/s mode: global error ~1e-9
    assert np.max(np.abs(r["mass.x"] - analytic(r.t, 250.0))) < 1e-6
    same = rastflow.simulate(rastflow.load(MSD, overrides=["simulation.t_end=1", "k=250"]))
    assert np.array_equal(r.values, same.values)


def test_with_params_runs_the_blocks_own_checks():
    model = rastflow.load(MSD)
    # a reload with --set m=-1 is refused by the mass block; setting it in place is too
    with pytest.raises(rastflow.RastflowError, match=r"block `mass`: `m` must be positive.*`m`"):
        rastflow.with_params(model, {"m": "-1 kg"})


def test_with_params_updates_the_declared_parameter_that_readers_see():
    model = rastflow.load(MSD)
    variant = rastflow.with_params(model, {"k": "250 N/m", "spring.k": 260.0})
    declared = {p.name: p.value.raw for p in variant.spec.parameters}
    assert declared["k"] == "250 N/m" and declared["m"] == "1 kg"
    assert {p.name: p.value.raw for p in model.spec.parameters}["k"] == "100 N/m"


def test_with_params_rejects_unknown_names():
    model = rastflow.load(MSD)
    with pytest.raises(rastflow.RastflowError, match="did you mean `spring.k`"):
        rastflow.with_params(model, {"spring.kk": 3.0})


def test_batch_sequential_matches_single_runs():
    model = rastflow.load(MSD, overrides=["simulation.t_end=1"])
    ks = [80.0, 100.0, 120.0]
    batch = rastflow.simulate_batch(model, {"k": ks}, backend="python",
                                    summarize=lambda r: float(np.max(r["mass.x"])))
    assert batch.mode.startswith("sequential") and len(batch) == 3
    for i, k in enumerate(ks):
        single = rastflow.simulate(rastflow.with_params(model, {"k": k}), backend="python")
        assert np.array_equal(batch["mass.x"][i], single["mass.x"])
        assert batch.summary[i] == pytest.approx(float(np.max(single["mass.x"])))


def test_a_batch_reads_the_diagrams_aliases(files):
    text = open(MSD).read().replace("connections:", "aliases:\n  pos: mass.x\n\nconnections:")
    model = rastflow.load(files.write("a.yaml", text).path, overrides=["simulation.t_end=0.2"])
    batch = rastflow.simulate_batch(model, {"k": [80.0, 120.0]}, backend="python",
                                    summarize=lambda r: float(r["pos"][-1]))
    assert np.array_equal(batch["pos"], batch["mass.x"])
    assert batch.summary == [float(batch["mass.x"][0][-1]), float(batch["mass.x"][1][-1])]
    with pytest.raises(KeyError, match="did you mean `pos`"):
        batch["pso"]


@pytest.mark.skipif(not numba_available(), reason="numba is not installed")
def test_compiled_batch_matches_single_runs():
    model = rastflow.load(MSD, overrides=["simulation.t_end=1"])
    ks = np.linspace(80.0, 120.0, 5)
    batch = rastflow.simulate_batch(model, {"spring.k": ks}, backend="numba")
    assert batch.mode == "compiled batch"
    for i, k in enumerate(ks):
        single = rastflow.simulate(rastflow.with_params(model, {"spring.k": k}),
                                   backend="numba")
        # the same compiled RK4 arithmetic per variant: identical samples
        assert np.array_equal(batch["mass.x"][i], single["mass.x"])
        assert np.max(np.abs(batch["mass.x"][i] - analytic(batch.t, k))) < 1e-6


def test_with_params_sets_an_initial_state_written_as_a_diagram_parameter(files):
    """An initial state given as a top-level parameter, passed down through a subsystem's
    parameters, changes with that parameter in place exactly as a reload changes it (the
    state, and its slot in the parameter table), so a sweep over it need not reload."""
    from rftest_kit import OSC

    from rastflow.runs.plan import same_run

    files.write("osc.yaml", OSC.replace("parameters:\n      k: 100 N/m",
                                        "parameters:\n      k: 100 N/m\n      x_start: 0 m")
                .replace("{id: mass, type: mass, params: {m: 1 kg}}",
                         "{id: mass, type: mass, params: {m: 1 kg}, initial: {x: $x_start}}"))
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          offset: 2 cm
        subsystems:
          - {id: osc, file: osc.yaml, parameters: {x_start: $offset}}
        blocks:
          - {id: push, type: constant, params: {value: 0, unit: N}}
        connections:
          - {from: push.y, to: osc.force}
        simulation: {solver: rk4, dt: 1 ms, t_end: 0.2}
    """)
    model = rastflow.load(doc.path)
    assert model.x0[0] == pytest.approx(0.02) or model.x0[1] == pytest.approx(0.02)
    variant = rastflow.with_params(model, {"offset": "5 cm"})
    reloaded = rastflow.load(doc.path, ["offset=5 cm"])
    assert same_run(variant, reloaded) is None
    a, b = rastflow.simulate(variant), rastflow.simulate(reloaded)
    assert a["osc/mass.x"][0] == 0.05 and np.array_equal(a.values, b.values)
