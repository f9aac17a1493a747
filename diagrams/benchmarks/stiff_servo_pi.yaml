# The stiff reference plant of the multirate benchmark (benchmarks/bench_multirate.py):
# the winch servo of winch_servo.yaml with a fast hydraulic-like lag in the drive torque and
# the `pi` controller block, continuous or discrete by one parameter:
#   servo valve  y'' + 2 zeta w y' + w^2 y = w^2 u      (w = 2 pi 80 rad/s, zeta = 0.7)
#   actuator     x' = 0.05 y
#   motor lag    tau p' = 2000 x - p                   (tau = 0.1 ms: pressure build-up)
#   drum         J om' = p - F R - b om                (J = 2 kg m^2, b = 5, R = 0.25 m)
#   cable        F = k L + c L',  L' = R om - v_d(t),  v_d = 5.5 sin(2 pi 9.5/60 t) m/s
#   PI           u = Kp e + Ki I,  e = 3800 N - F;  I' = e (pi_period = 0) or
#                I[k+1] = I[k] + T e[k] sampled every T = pi_period (zero-order hold)
# Jacobian eigenvalues (controller continuous): -1e4 (the lag), -352 +- 359j (valve),
# -32 +- 72j (drum and cable), -0.039 +- 0.63j (tension loop): spread 1.6e4.
# Run discrete at 2 kHz with `--set "pi_period=0.5 ms"`.
version: 1
name: stiff_servo_pi
parameters:
  k: {value: 2e5, chosen: "benchmark definition (N/m)"}
  c: {value: 2e3, chosen: "benchmark definition (N s/m)"}
  R: {value: 0.25, chosen: "benchmark definition (m)"}
  inv_J: {value: 0.5, chosen: "1/J with J = 2 kg m^2"}
  b: {value: 5, chosen: "benchmark definition (N m s)"}
  tau_p: {value: 0.1 ms, chosen: "fast enough for an eigenvalue spread above 1e4"}
  Kp: {value: 2e-4, chosen: "benchmark definition"}
  Ki: {value: 1e-3, chosen: "benchmark definition"}
  pi_period: {value: 0 s, chosen: "0 = continuous; 0.5 ms = a 2 kHz digital controller"}

blocks:
  - {id: v_d, type: sine, params: {amplitude: 5.5, frequency: "9.5 1/min"}}
  - {id: valve, type: second_order, params: {omega: "2*pi*80 rad/s", zeta: 0.7}}
  - {id: act_gain, type: gain, params: {k: 0.05}}
  - {id: act, type: integrator}
  - {id: drum_x, type: gain, params: {k: 2000}}
  - {id: motor_p, type: first_order_lag, params: {tau: $tau_p}}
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
  - {id: setpoint, type: constant, params: {value: 3800 N, unit: N}}
  - {id: pi, type: pi, params: {Kp: $Kp, Ki: $Ki, period: $pi_period, unit: N}}

connections:
  - {from: pi.u, to: valve.u}
  - {from: valve.y, to: act_gain.u}
  - {from: act_gain.y, to: act.u}
  - {from: act.y, to: drum_x.u}
  - {from: drum_x.y, to: motor_p.u}
  - {from: motor_p.y, to: drum_sum.in1}
  - {from: cable.y, to: [drum_FR.u, pi.meas]}
  - {from: omega.y, to: [drum_b.u, rope_R.u]}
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
  - {from: setpoint.y, to: pi.ref}

aliases:
  tension: cable.y

simulation:
  t_end: 5 s
  solver: rosenbrock
  rtol: 1e-6
  log: {rate: 100 Hz}
