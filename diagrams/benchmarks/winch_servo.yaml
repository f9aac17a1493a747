# The "winch servo" reference model of the solver and compiled-execution benchmarks,
# built from generic blocks so bdsim and PathSim can run the same block structure:
#   servo valve  y'' + 2 zeta w y' + w^2 y = w^2 u      (w = 2 pi 80 rad/s, zeta = 0.7)
#   actuator     x' = 0.05 y
#   drum         J om' = 2000 x - F R - b om           (J = 2 kg m^2, b = 5, R = 0.25 m)
#   cable        F = k L + c L',  L' = R om - v_d(t),  v_d = 5.5 sin(2 pi 9.5/60 t) m/s
#   PI           u = Kp e + Ki int(e),  e = 3800 N - F
# Reference: F(20 s) = 1398.995 N (scipy Radau, rtol 1e-11).
version: 1
name: winch_servo
parameters:
  k: {value: 2e5, chosen: "benchmark definition (N/m)"}
  c: {value: 2e3, chosen: "benchmark definition (N s/m)"}
  R: {value: 0.25, chosen: "benchmark definition (m)"}
  inv_J: {value: 0.5, chosen: "1/J with J = 2 kg m^2"}
  b: {value: 5, chosen: "benchmark definition (N m s)"}
  Kp: {value: 2e-4, chosen: "benchmark definition"}
  Ki: {value: 1e-3, chosen: "benchmark definition"}

blocks:
  - {id: v_d, type: sine, params: {amplitude: 5.5, frequency: "9.5 1/min"}}
  - {id: valve, type: second_order, params: {omega: "2*pi*80 rad/s", zeta: 0.7}}
  - {id: act_gain, type: gain, params: {k: 0.05}}
  - {id: act, type: integrator}
  - {id: drum_x, type: gain, params: {k: 2000}}
  - {id: drum_FR, type: gain, params: {k: $R}}
  - {id: drum_b, type: gain, params: {k: $b}}
  - {id: drum_sum, type: sum, params: {signs: "+--"}}
  - {id: drum_J, type: gain, params: {k: $inv_J}}
  - {id: omega, type: integrator}
  - {id: rope_R, type: gain, params: {k: $R}}
  - {id: stretch_rate, type: sum, params: {signs: "+-"}}
  - {id: stretch, type: integrator}
  - {id: cable_k, type: gain, params: {k: $k}}
  - {id: cable_c, type: gain, params: {k: $c}}
  - {id: cable, type: sum, params: {signs: "++", unit: N}}
  - {id: setpoint, type: constant, params: {value: 3800}}
  - {id: error, type: sum, params: {signs: "+-"}}
  - {id: pi_p, type: gain, params: {k: $Kp}}
  - {id: pi_int, type: integrator}
  - {id: pi_i, type: gain, params: {k: $Ki}}
  - {id: pi_sum, type: sum, params: {signs: "++"}}

connections:
  - {from: pi_sum.y, to: valve.u}
  - {from: valve.y, to: act_gain.u}
  - {from: act_gain.y, to: act.u}
  - {from: act.y, to: drum_x.u}
  - {from: cable.y, to: [drum_FR.u, error.in2]}
  - {from: omega.y, to: [drum_b.u, rope_R.u]}
  - {from: drum_x.y, to: drum_sum.in1}
  - {from: drum_FR.y, to: drum_sum.in2}
  - {from: drum_b.y, to: drum_sum.in3}
  - {from: drum_sum.y, to: drum_J.u}
  - {from: drum_J.y, to: omega.u}
  - {from: rope_R.y, to: stretch_rate.in1}
  - {from: v_d.y, to: stretch_rate.in2}
  - {from: stretch_rate.y, to: [stretch.u, cable_c.u]}
  - {from: stretch.y, to: cable_k.u}
  - {from: cable_k.y, to: cable.in1}
  - {from: cable_c.y, to: cable.in2}
  - {from: setpoint.y, to: error.in1}
  - {from: error.y, to: [pi_p.u, pi_int.u]}
  - {from: pi_p.y, to: pi_sum.in1}
  - {from: pi_int.y, to: pi_i.u}
  - {from: pi_i.y, to: pi_sum.in2}

aliases:
  tension: cable.y

simulation:
  t_end: 20 s
  solver: rk4
  dt: 1e-4
  log: {rate: 100 Hz}
