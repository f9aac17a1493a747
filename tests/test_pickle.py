"""A CompiledModel pickles, and the unpickled model runs bit-identically (what parallel
sweeps in worker processes rely on)."""

from __future__ import annotations

import os
import pickle

import numpy as np

import rastflow

EXAMPLE = os.path.join(os.path.dirname(__file__), os.pardir, "diagrams", "examples",
                       "mass_spring_damper.yaml")


def _same_run(model):
    copy = pickle.loads(pickle.dumps(model))
    first = rastflow.simulate(model)
    second = rastflow.simulate(copy)
    assert first.names == second.names
    assert np.array_equal(first.t_ns, second.t_ns)
    # bit-identical, not merely close: compare the raw bytes (also NaN-safe)
    assert first.values.tobytes() == second.values.tobytes()
    return copy


def test_example_pickles_and_runs_identically():
    model = rastflow.load(EXAMPLE, overrides=["simulation.t_end=0.5 s"])
    copy = _same_run(model)
    assert copy.diagram_hash == model.diagram_hash
    assert copy.resolved_params == model.resolved_params
    assert copy.spec.overrides == model.spec.overrides


def test_mixed_model_pickles_and_runs_identically(files):
    files.write("profile.csv", "t [s],v [ft/s]\n0,0\n0.05,10\n0.1,0\n")
    files.write("osc.yaml", """
        version: 1
        parameters: {k: 100 N/m}
        blocks:
          - {id: mass, type: mass, initial: {x: 1 cm}}
          - {id: spring, type: spring, params: {k: $k}}
          - {id: net, type: sum, params: {signs: "+-", unit: N}}
        connections:
          - {from: mass.x, to: spring.x}
          - {from: spring.force, to: net.in2}
          - {from: net.y, to: mass.force}
        ports:
          inputs: {force: net.in1}
          outputs: {x: mass.x}
    """)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: noise, type: white_noise, params: {std: 0.5 N, unit: N, period: 2 ms}}
          - {id: profile, type: table, params: {file: profile.csv, column: v, unit: m/s}}
          - {id: gain, type: gain, params: {k: 3, unit: N}}
          - {id: push, type: sum, params: {signs: "++", unit: N}}
          - {id: held, type: zero_order_hold, params: {period: 5 ms}}
          - {id: vec, type: "rftest_kit:VectorSource"}
        subsystems:
          - {id: osc, file: osc.yaml, parameters: {k: 250 N/m}}
        connections:
          - {from: profile.y, to: gain.u}
          - {from: gain.y, to: push.in1}
          - {from: noise.y, to: push.in2}
          - {from: push.y, to: osc.force}
          - {from: osc.x, to: held.u}
        simulation: {t_end: 0.1 s, dt: 1 ms, seed: 11}
    """)
    model = rastflow.load(doc.path)
    copy = _same_run(model)
    assert copy.input_files.keys() == model.input_files.keys()


def test_simulate_does_not_change_the_model():
    model = rastflow.load(EXAMPLE, overrides=["simulation.t_end=0.1 s"])
    before = pickle.dumps(model)
    first = rastflow.simulate(model)
    assert pickle.dumps(model) == before
    assert rastflow.simulate(model).values.tobytes() == first.values.tobytes()
