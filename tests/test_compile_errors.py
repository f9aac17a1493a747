"""Errors of the compile stage (DiagramSpec -> CompiledModel), and the fixed-step check that
runs when a simulation starts. Each error names file, line, column and the offending item.
"""

from __future__ import annotations

import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.errors import (
    AlgebraicLoopError,
    BlockError,
    CompileError,
    DiagramError,
    PortError,
    RastflowError,
    UnitError,
)

# -- block types and parameters ---------------------------------------------------------


@pytest.mark.parametrize("name", ["low_pass_filter", "lowpass"])
def test_an_unknown_block_type_is_searched_in_the_descriptions(files, name):
    """No type is named like `low_pass_filter`; the first-order lag says it is one."""
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: s, type: {name}}}
    """)
    with raises_at(CompileError, doc.at(name), f"`{name}`", "`first_order_lag`",
                   "(by description)", "`rastflow blocks`"):
        rastflow.load(doc.path)


def test_unknown_block_type_with_did_you_mean(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: s, type: sprnig}
    """)
    with raises_at(CompileError, doc.at("sprnig"), "`sprnig`", "did you mean `spring`?",
                   "`s`"):
        rastflow.load(doc.path)


def test_module_class_type_that_is_not_a_block(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: s, type: "rftest_kit:NotABlock"}
    """)
    with raises_at(CompileError, doc.at('"rftest_kit'), "rftest_kit:NotABlock", "Block"):
        rastflow.load(doc.path)


def test_module_class_type_with_missing_module(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: s, type: "no_such_module_rf:Thing"}
    """)
    with raises_at(CompileError, doc.at('"no_such'), "no_such_module_rf"):
        rastflow.load(doc.path)


def test_unknown_parameter_with_did_you_mean(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: s, type: spring, params: {kk: 3}}
    """)
    with raises_at(CompileError, doc.at("3}"), "`s`", "`kk`", "did you mean `k`?"):
        rastflow.load(doc.path)


def test_unknown_parameter_through_reference_blames_the_use(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          stiff: 3 N/m
        blocks:
          - {id: s, type: spring, params: {kk: $stiff}}
    """)
    with raises_at(CompileError, doc.at("$stiff"), "`kk`"):
        rastflow.load(doc.path)


def test_unit_error_in_a_parameter_blames_the_value(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: s, type: spring, params: {k: 3 N}}
    """)
    with raises_at(UnitError, doc.at("3 N"), "`s`", "`k`", "'3 N'", "N/m") as info:
        rastflow.load(doc.path)
    assert info.value.key == "k"


def test_unit_error_through_reference_blames_the_definition_and_names_it(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          k_spring: 3 N
        blocks:
          - {id: s, type: spring, params: {k: $k_spring}}
    """)
    with raises_at(UnitError, doc.at("3 N"), "`s`", "`k`", "$k_spring"):
        rastflow.load(doc.path)


def test_boolean_for_a_number(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: g, type: gain, params: {k: true}}
    """)
    with raises_at(UnitError, doc.at("true"), "`k`", "number"):
        rastflow.load(doc.path)


def test_bad_parameter_value_is_one_located_line(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: body, type: mass, params: {m: -1 kg}}
          - {id: f, type: constant, params: {unit: N}}
        connections:
          - {from: f.y, to: body.force}
    """)
    with raises_at(CompileError, doc.at("-1 kg"), "`body`", "`m`", "positive") as info:
        rastflow.load(doc.path)
    assert info.value.key == "m"


def test_bad_parameter_value_through_reference_blames_the_definition(files):
    doc = files.write("d.yaml", """
        version: 1
        parameters:
          m_body: -2 kg
        blocks:
          - {id: body, type: mass, params: {m: $m_body}}
          - {id: f, type: constant, params: {unit: N}}
        connections:
          - {from: f.y, to: body.force}
    """)
    with raises_at(CompileError, doc.at("-2 kg"), "`body`", "`m`", "$m_body"):
        rastflow.load(doc.path)


def test_bad_choice(files):
    files.write("t.csv", "t,y\n0,0\n1,1\n")
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: tab, type: table, params: {file: t.csv, interpolation: cubic}}
    """)
    with raises_at(CompileError, doc.at("cubic"), "`interpolation`", "linear", "hold"):
        rastflow.load(doc.path)


def test_bad_signs_of_a_sum(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: s, type: sum, params: {signs: "+*"}}
    """)
    with raises_at(CompileError, doc.at('"+*"'), "`s`", "`signs`"):
        rastflow.load(doc.path)


def test_ramp_slope_in_the_wrong_unit(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: r, type: ramp, params: {slope: 5 N, unit: m}}
    """)
    with raises_at(UnitError, doc.at("5 N"), "`slope`"):
        rastflow.load(doc.path)


# -- initial values ---------------------------------------------------------------------


_INTEGRATOR = """
    version: 1
    parameters:
      x_start: 3 N
    blocks:
      - {{id: i, type: integrator, params: {{unit: m}}, initial: {{{init}}}}}
      - {{id: c, type: constant, params: {{unit: m/s}}}}
    connections:
      - {{from: c.y, to: i.u}}
"""


def test_initial_value_for_unknown_state(files):
    doc = files.write("d.yaml", _INTEGRATOR.format(init="xx: 1"))
    with raises_at(CompileError, doc.at("1}"), "`i`", "`xx`", "did you mean `x`?"):
        rastflow.load(doc.path)


def test_initial_value_in_the_wrong_unit(files):
    doc = files.write("d.yaml", _INTEGRATOR.format(init="x: 2 s"))
    with raises_at(UnitError, doc.at("2 s"), "`i`", "`x`", "[length]"):
        rastflow.load(doc.path)


def test_initial_value_with_unit_is_converted(files):
    doc = files.write("d.yaml", _INTEGRATOR.format(init="x: 10 cm"))
    model = rastflow.load(doc.path)
    assert model.x0.tolist() == [pytest.approx(0.1, rel=1e-12)]


def test_initial_value_through_reference_names_it(files):
    doc = files.write("d.yaml", _INTEGRATOR.format(init="x: $x_start"))
    with raises_at(UnitError, doc.at("3 N"), "`x`", "$x_start"):
        rastflow.load(doc.path)


# -- ports ------------------------------------------------------------------------------


_TWO = """
    version: 1
    blocks:
      - {{id: src, type: constant, params: {{value: 1, unit: m}}}}
      - {{id: spring, type: spring}}
    connections:
      - {{from: {src}, to: {dst}}}
"""


def test_unknown_input_port_with_did_you_mean(files):
    doc = files.write("d.yaml", _TWO.format(src="src.y", dst="spring.xx"))
    with raises_at(PortError, doc.at("spring.xx"), "`spring`", "`xx`", "did you mean `x`?"):
        rastflow.load(doc.path)


def test_unknown_output_port_with_did_you_mean(files):
    doc = files.write("d.yaml", _TWO.format(src="src.yy", dst="spring.x"))
    prefix = f"{doc.path}:{doc.line_of('src.yy')}:"
    with raises_at(PortError, prefix, "`src`", "`yy`", "did you mean `y`?"):
        rastflow.load(doc.path)


def test_unknown_output_port_blames_the_from_endpoint(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: src, type: constant, params: {value: 1, unit: m}}
          - {id: spring, type: spring}
        connections:
          - from: src.yy
            to: spring.x
    """)
    with raises_at(PortError, doc.at("src.yy"), "`yy`"):
        rastflow.load(doc.path)


def test_wiring_to_an_output(files):
    doc = files.write("d.yaml", _TWO.format(src="src.y", dst="spring.force"))
    with raises_at(PortError, doc.at("spring.force"), "no input `force`", "it has x"):
        rastflow.load(doc.path)


def test_unconnected_input(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: spring, type: spring}
    """)
    with raises_at(PortError, doc.at("{id: spring"), "`spring.x`", "not connected") as info:
        rastflow.load(doc.path)
    assert info.value.key == "spring.x"


def test_two_drivers_on_one_input_names_both(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c1, type: constant, params: {value: 1, unit: m}}
          - {id: c2, type: constant, params: {value: 2, unit: m}}
          - {id: spring, type: spring}
        connections:
          - {from: c1.y, to: spring.x}
          - {from: c2.y, to: spring.x}
    """)
    first = doc.line_of("from: c1.y")
    with raises_at(PortError, doc.at("spring.x", nth=2), "`spring.x`", "`c1.y`", "`c2.y`",
                   f"line {first}"):
        rastflow.load(doc.path)


def test_shape_mismatch_vector_into_scalar(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: vec, type: "rftest_kit:VectorSource"}
          - {id: spring, type: spring}
        connections:
          - {from: vec.y, to: spring.x}
    """)
    with raises_at(PortError, doc.at("spring.x"), "shape mismatch", "`vec.y`", "`spring.x`",
                   "(2,)", "scalar"):
        rastflow.load(doc.path)


def test_shape_mismatch_between_vectors(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: vec, type: "rftest_kit:VectorSource"}
          - {id: sink, type: "rftest_kit:VectorSink"}
        connections:
          - {from: vec.y, to: sink.u}
    """)
    with raises_at(PortError, doc.at("sink.u"), "`vec.y`", "`sink.u`", "(2,)", "(3,)"):
        rastflow.load(doc.path)


def test_vector_ports_simulate(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: vec, type: "rftest_kit:VectorSource"}
        simulation: {t_end: 3 ms, dt: 1 ms}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    assert result["vec.y[1]"].tolist() == pytest.approx([0.0, 0.002, 0.004, 0.006], abs=1e-15)


def test_unit_mismatch_between_wired_ports(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: mass, type: mass}
          - {id: damper, type: damper}
          - {id: push, type: constant, params: {unit: N}}
        connections:
          - {from: mass.x, to: damper.v}
          - {from: push.y, to: mass.force}
    """)
    with raises_at(UnitError, doc.at("damper.v"), "unit mismatch", "`mass.x`", "`damper.v`",
                   "m/s"):
        rastflow.load(doc.path)


def test_unit_scale_mismatch_between_wired_ports(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant, params: {value: 1, unit: mm}}
          - {id: spring, type: spring}
        connections:
          - {from: c.y, to: spring.x}
    """)
    with raises_at(UnitError, doc.at("spring.x"), "`c.y`", "mm", "`spring.x`", "SI"):
        rastflow.load(doc.path)


# -- algebraic loops --------------------------------------------------------------------


def test_algebraic_loop_of_two_gains(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: g1, type: gain, params: {k: 2}}
          - {id: g2, type: gain, params: {k: 3}}
        connections:
          - {from: g1.y, to: g2.u}
          - {from: g2.y, to: g1.u}
    """)
    with pytest.raises(AlgebraicLoopError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert text.startswith(f"{doc.path}:{doc.line_of('from: g1.y')}:") or \
        text.startswith(f"{doc.path}:{doc.line_of('from: g2.y')}:")
    for name in ("`g1`", "`g2`", "g1.y -> g2.u", "g2.y -> g1.u", "feedthrough", "(u -> y)"):
        assert name in text
    assert "\n" not in text
    assert sorted(info.value.cycle) == ["g1.u", "g1.y", "g2.u", "g2.y"]


def test_algebraic_loop_lists_only_the_cycle(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: ref, type: constant, params: {value: 1}}
          - {id: err, type: sum, params: {signs: "+-"}}
          - {id: ctrl, type: gain, params: {k: 3}}
        connections:
          - {from: ref.y, to: err.in1}
          - {from: err.y, to: ctrl.u}
          - {from: ctrl.y, to: err.in2}
    """)
    with pytest.raises(AlgebraicLoopError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert text.startswith(f"{doc.path}:")
    assert "`err` (in2 -> y)" in text and "`ctrl` (u -> y)" in text
    assert "ref" not in text
    assert sorted(info.value.cycle) == ["ctrl.u", "ctrl.y", "err.in2", "err.y"]


def test_loop_through_an_integrator_is_not_algebraic(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: i, type: integrator, initial: {x: 1}}
          - {id: g, type: gain, params: {k: -1}}
        connections:
          - {from: i.y, to: g.u}
          - {from: g.y, to: i.u}
    """)
    rastflow.load(doc.path)


def test_loop_through_a_unit_delay_is_not_algebraic(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: d, type: unit_delay}
          - {id: g, type: gain, params: {k: 0.5}}
        connections:
          - {from: d.y, to: g.u}
          - {from: g.y, to: d.u}
    """)
    rastflow.load(doc.path)


# -- simulation settings checked against the model --------------------------------------


def test_bad_log_signal_name(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
        simulation:
          log: {signals: [c.yy]}
    """)
    with raises_at(CompileError, doc.at("[c.yy]"), "`c.yy`", "did you mean `c.y`?"):
        rastflow.load(doc.path)


def test_log_signal_may_name_a_block(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: mass, type: mass}
          - {id: f, type: constant, params: {unit: N}}
        connections:
          - {from: f.y, to: mass.force}
        simulation: {t_end: 2 ms, log: {signals: [mass]}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    assert sorted(result.names) == ["mass.v", "mass.x"]


def test_sample_period_not_a_multiple_of_dt_fails_at_simulate(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant, params: {value: 1}}
          - {id: late, type: unit_delay, params: {period: 0.25 ms}}
        connections:
          - {from: c.y, to: late.u}
        simulation: {t_end: 1 ms, dt: 0.1 ms, solver: rk4}
    """)
    model = rastflow.load(doc.path)  # fine until a fixed-step run is asked for
    with raises_at(CompileError, doc.at("{id: late"), "`late`", "0.25 ms", "0.1 ms"):
        rastflow.simulate(model)
    result = rastflow.simulate(model, dt=5e-5)  # 0.05 ms divides 0.25 ms
    assert result.status.state == "completed"


def test_log_period_not_a_multiple_of_dt(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
        simulation: {t_end: 10 ms, dt: 1 ms, log: {rate: 300 Hz}}
    """)
    model = rastflow.load(doc.path)   # a --solver dopri5 would run it: checked at the run
    with raises_at(CompileError, doc.at("300 Hz"), "log period", "dt"):
        rastflow.simulate(model)


def test_unknown_solver_is_located(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
        simulation: {t_end: 1 ms, solver: rk5}
    """)
    # rk45 (scipy's) and rk4 are both one edit away; either suggestion helps
    with raises_at(RastflowError, doc.at("rk5"), "`rk5`", "did you mean `rk4"):
        rastflow.simulate(rastflow.load(doc.path))


def test_infinite_t_end_is_a_diagram_error(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: c, type: constant}
        simulation: {t_end: .inf}
    """)
    with raises_at(DiagramError, doc.at(".inf"), "t_end"):
        rastflow.load(doc.path)


# -- runtime errors ---------------------------------------------------------------------


def test_kernel_error_carries_block_time_and_cause(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: boom, type: "rftest_kit:Exploding", params: {t_zero: 5 ms}}
        simulation: {t_end: 10 ms, dt: 1 ms}
    """)
    with pytest.raises(BlockError) as info:
        rastflow.simulate(rastflow.load(doc.path))
    err = info.value
    assert err.block == "boom" and err.kernel == "output"
    assert err.t == pytest.approx(5e-3, abs=1e-12)
    assert isinstance(err.__cause__, ZeroDivisionError)
    assert "`boom`" in str(err) and "\n" not in str(err)


def test_the_call_order_is_networkx_lexicographic_topological_sort():
    # the compile's own sort (graphlib and a heap) gives the order networkx's would, on
    # random DAGs with random unique ranks; and it refuses a cycle
    import graphlib
    import random

    import networkx as nx

    from rastflow.model.compile import lexicographic_order

    rnd = random.Random(7)
    for _ in range(200):
        n = rnd.randint(1, 30)
        perm = list(range(n))
        rnd.shuffle(perm)              # a hidden order the edges follow: acyclic
        edges = {(perm[i], perm[j]) for i in range(n) for j in range(i + 1, n)
                 if rnd.random() < 0.15}
        rank = dict(zip(range(n), rnd.sample(range(1000), n), strict=True))
        g = nx.DiGraph()
        g.add_nodes_from(range(n))
        g.add_edges_from(edges)
        preds = {v: {u for u, w in edges if w == v} for v in range(n)}
        assert lexicographic_order(preds, rank) == \
            list(nx.lexicographical_topological_sort(g, key=rank.__getitem__))
    with pytest.raises(graphlib.CycleError):
        lexicographic_order({0: {1}, 1: {0}}, {0: 0, 1: 1})


def test_the_model_graph_is_a_networkx_graph_of_its_ports(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: ref, type: constant, params: {value: 1}}
          - {id: g, type: gain, params: {k: 2}}
        connections:
          - {from: ref.y, to: g.u}
    """)
    import pickle

    import networkx as nx

    model = rastflow.load(doc.path)
    graph = model.graph
    assert isinstance(graph, nx.DiGraph) and model.graph is graph      # built once
    assert graph.edges[("out", "ref", "y"), ("in", "g", "u")]["kind"] == "wire"
    assert graph.edges[("in", "g", "u"), ("out", "g", "y")]["kind"] == "feedthrough"
    assert graph.nodes[("block", "g")]["type"] == "gain"
    assert model.ports.successors(("out", "ref", "y")) == (("in", "g", "u"),)
    again = pickle.loads(pickle.dumps(model))
    assert "_graph" not in again.__dict__                # not shipped; rebuilt the same
    assert sorted(again.graph.edges(data="kind")) == sorted(graph.edges(data="kind"))
