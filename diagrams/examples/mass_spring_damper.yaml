# A mass on a spring and a damper, released from rest at x0 = 0.1 m.
# m x'' = -k x - c x'  ->  analytic solution checked in tests/test_mass_spring_damper.py
version: 1
name: mass_spring_damper
description: 1 kg mass on a 100 N/m spring and a 2 N s/m damper, released from 0.1 m.

parameters:
  m: {value: "1 kg", chosen: "textbook example"}
  k: {value: "100 N/m", chosen: "textbook example (10 rad/s natural frequency)"}
  c: {value: "2 N*s/m", chosen: "textbook example (damping ratio 0.1)"}
  x0: {value: "0.1 m", chosen: "initial release position"}

blocks:
  - id: mass
    type: mass
    params: {m: $m}
    initial: {x: $x0, v: 0}
  - id: spring
    type: spring
    params: {k: $k}
  - id: damper
    type: damper
    params: {c: $c}
  - id: force
    type: sum
    params: {signs: "--", unit: N}

connections:
  - {from: mass.x, to: spring.x}
  - {from: mass.v, to: damper.v}
  - {from: spring.force, to: force.in1}
  - {from: damper.force, to: force.in2}
  - {from: force.y, to: mass.force}

simulation:
  t_end: 10 s
  solver: rk4
  dt: 1 ms
