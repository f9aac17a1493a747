# The legacy RA cable drive (physics.md section 7): a closed-loop hydrostatic transmission
# with a hydromechanical stroke regulator and a rope accumulator, the baseline the paper's
# secondary control replaces.
#
#   reg   legacy_regulator: u = K_v eps_v + K_Fr (F_set - F_m) / F_n -> Pade delay -> stroke
#         servo; the pump stroke eps
#   loop  hst_loop: variable pump (280 cc/rev at 1780 rpm) in a closed loop, lines A/B,
#         charge check valves and cross-port reliefs
#   motor fixed_motor: the secondary drive's 250 cc/rev unit at full stroke
#   gear, drum, cable: the same block types and values as diagrams/secondary_control.yaml
#   acc   rope_accumulator between drum and cable: the cable's stretch rate is
#         v_e + v_reel - v_s (the sum `reel_net` of drum.v_reel and acc.v_s)
#
# Values: params/ra_cable.yaml (fluid, motor mechanics, gearbox, drum, cable: shared with
# the secondary diagram) plus params/legacy.yaml (the legacy-only values, physics.md
# section 7's table). Nothing is calibrated on this diagram.
#
# The accumulator switch: the format has no conditional blocks, so `rope_accumulator`
# (1 in, 0 out) is the gain of `acc_switch` on the accumulator's cable release rate v_s.
# With 0 the piston still moves under the tension but releases no cable: the drum drives
# the bare cable, as without the unit (its stops and friction then act on nothing). Without
# the accumulator, physics.md's K_Fr = 2 limit-cycles on the bare cable; set a lower K_Fr
# (physics.md's no-accumulator grid: 0.01-1):
#   rastflow run diagrams/legacy_pump_control.yaml --scenario diagrams/scenarios/table1_850.yaml
#   rastflow run diagrams/legacy_no_accumulator.yaml --scenario diagrams/scenarios/table1_850.yaml
#
# Regulator: fixed gains K_Fr, K_v for every case; by default also a fixed normalisation
# (`gain_schedule: none`: the tension gain is K_Fr / F_ref per newton at every set point,
# a fielded regulator). `gain_schedule: tension_set` is physics.md's best case (K_Fr / F_set).
# Accumulator precharge: `accumulator_precharge: fixed` (default: one fielded unit, p_pre
# for every set point, so the piston's rest moves with the set point: sized in
# params/legacy.yaml for all six Table 1 cases) or `tension_set` (physics.md's assumption
# p_pre A_p = n F_set, the piston centred at every set point). The variants are files:
#   diagrams/legacy_no_accumulator.yaml  the bare-cable drive (accumulator cut, K_Fr 0.1)
#   diagrams/legacy_scheduled.yaml       the labelled extra: precharge and gain scheduled
#                                        with the set point, physics.md's 20 L unit
#
# Start: `initial: steady` (below), as the secondary diagram: every state at rest under the
# case's set point with the cable end still, solved at load time (rastflow.steady_state) for
# the parameters that run; the heave then ramps in. The regulator is proportional, so the
# rest tension sits below the set point by the error that strokes the pump for the loop's
# leakage (0.6 % at 850 lbf with the accumulator, 11 % on the bare cable at K_Fr 0.1), and
# the fixed-precharge piston rests where its gas balances that tension.
#
# Signal aliases, the same names as every RA diagram:
#   tension [N]; cable_speed [m/s], > 0 paying out; reel_speed [m/s], the drum's reel-in
#   speed; supply_pressure [Pa], the high loop pressure p_A (the reel-in drive side);
#   q_pump [m^3/s], the pump delivery into line A; q_motor [m^3/s], the motor flow A -> B
#   (< 0 when paying out, the motor pumping back); motor_power [W], (p_A - p_B) q_motor;
#   pump_stroke [1]; tension_command [N]; accumulator_stroke [m], cable released by the
#   accumulator; loop_pressure_B [Pa].
version: 1
name: legacy_pump_control
description: RA cable winch, legacy closed-loop HST with hydromechanical regulator and rope accumulator (physics.md section 7).
params: [params/ra_cable.yaml, params/legacy.yaml]

parameters:
  # ---- the case: set by the scenario files (the same names as secondary_control.yaml) -----
  tension_set: {value: "850 lbf", source: "paper Table 1 row 1 and Figure 8 (MIL-R-85111A)"}
  v_peak: {value: "18 ft/s", source: "paper Table 1 row 1; the bounce's approach speed (12 ft/s) in profile bounce"}
  heave_rate: {value: "9.5 1/min", source: "paper section 3.1 (MIL-R-85111A: 9.5 cycles per minute)"}
  profile: {value: sine, chosen: "sine for Table 1, bounce for the landing bounce of Figure 9"}
  stop_time: {value: "6 s", chosen: "bounce: the stop begins 3 s after the ramp-in ends, as on secondary_control.yaml"}
  stop_duration: {value: "0.2 s", source: "paper section 3.2 (12 ft/s to 0 within 0.2 s)"}
  ramp_time: {value: "3 s", chosen: "raised-cosine ramp-in of the heave from rest, as on secondary_control.yaml"}
  # ---- the legacy switches ------------------------------------------------------------------
  rope_accumulator: {value: 1, chosen: "1: accumulator in (physics.md section 7's design); 0: its cable release is cut (the bare-cable legacy drive)"}
  gain_schedule: {value: none, chosen: "none: fixed gains and a fixed normalisation F_ref (a fielded hydromechanical regulator); tension_set for physics.md's scheduled best case"}
  accumulator_precharge: {value: fixed, chosen: "one fielded unit: the precharge p_pre for every set point (the piston rests where the gas balances n F_set); tension_set is physics.md section 7's scheduled precharge p_pre A_p = n F_set (diagrams/legacy_scheduled.yaml)"}
  setpoint_omega: {value: "6 rad/s", chosen: "as secondary_control.yaml: set-point filter, critically damped, 99 % of a set-point step within 1.1 s (the runs start settled at tension_set, so it acts only on set-point changes)"}

blocks:
  - id: tension_setpoint
    type: constant
    params: {value: $tension_set, unit: N}
  - id: tension_command
    type: second_order
    params: {omega: $setpoint_omega, zeta: 1, unit: N}
  - id: heave
    type: cable_end_velocity
    # as secondary_control.yaml: the bounce approaches the winch at v_peak through the sign
    # flip of cable_end; for the sine the flip only shifts the phase by half a cycle
    params: {profile: $profile, V_pk: $v_peak, frequency: $heave_rate, ramp_time: $ramp_time,
             v_bounce: $v_peak, stop_time: $stop_time, stop_duration: $stop_duration}
  - id: cable_end
    type: gain
    params: {k: -1, unit: m/s}

  # ---- regulator and closed loop ----------------------------------------------------------
  - id: reg
    type: legacy_regulator
    params: {K_Fr: $K_Fr, K_v: $K_v, schedule: $gain_schedule, F_ref: $F_ref, tau_F: $tau_lc,
             T_d: $T_d, tau: $tau_servo, t_stroke: $t_stroke, D_m: $V_phi, D_p: $D_p,
             omega_p: $n_pump, i: $i_gear}
  - id: loop
    type: hst_loop
    params: {D_p: $D_p, omega_p: $n_pump, V_l: $V_l, E: $E, k_lp: $k_lp, k_ext: $k_ext,
             p0: $p_case, p_ch: $p_ch, K_ck: $K_ck, p_rel: $p_rel, K_rel: $K_rel}
  - id: motor
    type: fixed_motor
    params: {D_m: $V_phi, eta_hm: $eta_hm, k_lm: $k_lm, I_m: $I_m, c_m: $c_m, M_m: $M_m,
             v_eps: $v_eps_motor}

  # ---- winch and cable: the secondary diagram's blocks and values -------------------------
  - id: gear
    type: gearbox
    params: {i: $i_gear, k_g: $k_g, c_g: $c_g}
  - id: drum
    type: winch_drum
    params: {I_w: $I_w, c_w: $c_w, R_w: $R_w, M_w0: $M_w0, mu_F: $mu_F, v_eps: $v_eps_drum}
  - id: acc
    type: rope_accumulator
    params: {n: $n_reeve, A_p: $A_p, V_g: $V_g, p_pre: $p_pre, chi: $chi, m_p: $m_p,
             c_p: $c_p, F_cp: $F_cp, v_eps: $v_eps_acc, x_pmax: $x_pmax,
             precharge: $accumulator_precharge}
  - id: acc_switch
    type: gain
    params: {k: $rope_accumulator, unit: m/s}
  - id: reel_net
    type: sum
    params: {signs: "+-", unit: m/s}
  - id: cable
    type: cable
    params: {k_f: $k_f, c_f: $c_f}

connections:
  - {from: tension_setpoint.y, to: tension_command.u}
  - {from: tension_command.y, to: [reg.F_set, acc.F_set]}
  - {from: cable.tension, to: [reg.tension, drum.tension, acc.tension]}
  - {from: drum.theta_dot, to: [reg.theta_dot, gear.theta_dot]}
  - {from: reg.eps, to: loop.eps}
  - {from: motor.q_m, to: loop.q_m}
  - {from: loop.p_A, to: motor.p_A}
  - {from: loop.p_B, to: motor.p_B}
  - {from: gear.M_g, to: motor.M_g}
  - {from: motor.omega, to: gear.phi_dot}
  - {from: gear.M_drum, to: drum.M_drum}
  - {from: drum.v_reel, to: reel_net.in1}
  - {from: acc.v_s, to: acc_switch.u}
  - {from: acc_switch.y, to: reel_net.in2}
  - {from: reel_net.y, to: cable.v_reel}
  - {from: heave.v_e, to: cable_end.u}
  - {from: cable_end.y, to: cable.v_e}

aliases:
  tension: cable.tension
  cable_speed: cable_end.y
  reel_speed: drum.v_reel
  supply_pressure: loop.p_A
  q_pump: loop.q_p
  q_motor: motor.q_m
  motor_power: motor.power
  pump_stroke: reg.eps
  tension_command: tension_command.y
  accumulator_stroke: acc.x_s
  loop_pressure_B: loop.p_B

# Solver: stiff while a charge or relief valve is open (0.34-0.9 ms time constants) and with
# zero-crossing events (valves, clips, end stops, slack; 116 in the 850 lbf case): the
# compiled rosenbrock, which locates and applies the events inside its loop, 2.1 s for that
# case against 7.1 s for lsoda (2-core VM, load about 1, warm numba cache); the 21 cases of
# `rastflow compare ... --scenario paper` agree with lsoda at rtol 1e-6 and with both at rtol
# 1e-8 to 0.01 %. Log at 2 kHz, as the secondary diagram.
simulation:
  t_end: 38 s          # 6 heave periods, as secondary_control.yaml
  solver: rosenbrock
  rtol: 1e-6
  # two rates, as secondary_control.yaml: the aliases at 2 kHz, every other output at 200 Hz
  log:
    rate: 2 kHz
    slow_rate: 200 Hz
    fast: [tension, cable_speed, reel_speed, supply_pressure, q_pump, q_motor, motor_power,
           pump_stroke, tension_command, accumulator_stroke, loop_pressure_B]
  # the start: at rest under the inputs at t = 0; the drum and motor angles integrate speed
  # (no rest) and are pinned. The rest is a smooth point of every valve and stop (the
  # charge check valve on the low side open, the reliefs shut, the piston between its stops)
  initial: steady
  pin: [drum.theta, motor.phi]
