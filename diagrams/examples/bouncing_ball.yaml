# A ball dropped from 10 m bouncing with restitution 0.8: impacts located as events.
version: 1
name: bouncing_ball
parameters:
  m: {value: "1 kg", chosen: "unit mass"}
  g: {value: "9.81 m/s^2", source: "standard gravity (rounded)"}
blocks:
  - {id: weight, type: constant, params: {value: -9.81, unit: N}}
  - id: ball
    type: stop_mass
    params: {m: $m, x_min: 0, e: 0.8, v_rest: "1 mm/s"}
    initial: {x: "10 m", v: 0}
connections:
  - {from: weight.y, to: ball.force}
simulation: {t_end: 10 s, solver: dopri5, rtol: 1e-9, atol: 1e-12, log: {rate: 1 kHz}}
