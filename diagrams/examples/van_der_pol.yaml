# Van der Pol's oscillator, x'' = mu (1 - x^2) x' - x, written with an `expr` block: at
# mu = 1000 the classic stiff test problem (Hairer & Wanner, Solving ODE II, sec. IV.1),
# relaxation oscillations of period about (3 - 2 ln 2) mu = 1614 s. Time is the problem's
# own, counted in seconds: x is dimensionless, v = x' is in 1/s, so mu is in 1/s and the
# restoring term carries w = 1 1/s, i.e. 1 rad/s (x'' = mu (1 - x^2) x' - w^2 x, units checked at load).
# tests/test_expressions.py solves it with rosenbrock and dopri5 against scipy's Radau.
#   rastflow run diagrams/examples/van_der_pol.yaml -o vdp.mcap
version: 1
name: van_der_pol
description: Van der Pol oscillator, mu = 1000, from x = 2 at rest, to t = 3000.

parameters:
  mu: {value: "1000 1/s", source: "Hairer & Wanner, Solving ODE II, sec. IV.1 (the stiff case)"}

blocks:
  - id: accel
    type: expr
    params: {expr: "mu*(1 - x**2)*v - w**2*x", inputs: "x [1], v [1/s]", mu: $mu, w: 1 1/s}
  - {id: vel, type: integrator, initial: {x: 0}}
  - {id: pos, type: integrator, initial: {x: 2}}

connections:
  - {from: accel.y, to: vel.u}
  - {from: vel.y, to: pos.u}
  - {from: pos.y, to: accel.x}
  - {from: vel.y, to: accel.v}

simulation:
  solver: rosenbrock
  t_end: 3000
  rtol: 1e-8
  log: {rate: 10 Hz}
