# Robertson's chemical kinetics (1966), the classic stiff test: A -> B at k1 = 0.04,
# B + C -> A + C at k2 = 1e4, 2B -> B + C at k3 = 3e7 (rates in 1/s, concentrations
# nondimensional), from [A, B, C] = [1, 0, 0] to t = 1e5 s; A + B + C stays 1. Written with
# `expr` and `product` blocks; tests/test_expressions.py checks it against scipy's Radau.
#   rastflow run diagrams/examples/robertson.yaml -o robertson.mcap
version: 1
name: robertson
description: Robertson's kinetics, the stiff test problem, to t = 1e5 s.

parameters:
  k1: {value: "0.04 1/s", source: "Robertson (1966); Hairer & Wanner, Solving ODE II, sec. IV.1"}
  k2: {value: "1e4 1/s", source: "the same"}
  k3: {value: "3e7 1/s", source: "the same"}

blocks:
  - {id: r1, type: expr, params: {expr: "k1*a", inputs: "a [1]", k1: $k1}}
  - {id: k2, type: constant, params: {value: $k2, unit: 1/s}}
  - {id: r2, type: product, params: {ops: "***", unit: 1/s}}
  - {id: r3, type: expr, params: {expr: "k3*b**2", inputs: "b [1]", k3: $k3}}
  - {id: da, type: expr, params: {expr: "q - p", inputs: "p [1/s], q [1/s]"}}
  - {id: db, type: expr, params: {expr: "p - q - s", inputs: "p [1/s], q [1/s], s [1/s]"}}
  # B falls to 1e-8 by the end: absolute tolerances far below it (chosen: 1e-14)
  - {id: a, type: integrator, params: {atol: 1e-14}, initial: {x: 1}}
  - {id: b, type: integrator, params: {atol: 1e-14}}
  - {id: c, type: integrator, params: {atol: 1e-14}}

connections:
  - {from: a.y, to: r1.a}
  - {from: k2.y, to: r2.in1}
  - {from: b.y, to: r2.in2}
  - {from: c.y, to: r2.in3}
  - {from: b.y, to: r3.b}
  - {from: r1.y, to: da.p}
  - {from: r2.y, to: da.q}
  - {from: r1.y, to: db.p}
  - {from: r2.y, to: db.q}
  - {from: r3.y, to: db.s}
  - {from: da.y, to: a.u}
  - {from: db.y, to: b.u}
  - {from: r3.y, to: c.u}

simulation:
  solver: rosenbrock
  t_end: 1e5
  rtol: 1e-8
  log: {rate: 0.01 Hz}
