# The legacy RA drive on the landing cable (condition 6c, beyond the paper, a labelled
# extra): the closed-loop hydrostatic transmission, hydromechanical regulator and rope
# accumulator of ../../legacy_pump_control.yaml, with the same parameter set
# (params/ra_cable.yaml and params/legacy.yaml) and switches (accumulator in, fixed gains,
# one fielded precharge), its cable end moving with the probe-trap pay-out rate.
version: 1
name: winch_legacy
description: Legacy pump-controlled RA drive with its rope accumulator on the landing cable (6c).
params: [../../params/ra_cable.yaml, ../../params/legacy.yaml]
parameters:
  tension_set: {value: "3000 lbf", chosen: "condition 6's set tension"}
  c_fl: {value: "0 N*s/m", chosen: "not used: the drive's own dynamics make the fluctuation"}
  rope_accumulator: {value: 1, chosen: "as legacy_pump_control.yaml: the accumulator in"}
  gain_schedule: {value: none, chosen: "as legacy_pump_control.yaml: fixed gains"}
  accumulator_precharge: {value: fixed, chosen: "as legacy_pump_control.yaml: one fielded unit"}
  setpoint_omega: {value: "6 rad/s", chosen: "as legacy_pump_control.yaml"}
blocks:
  - id: tension_setpoint
    type: constant
    params: {value: $tension_set, unit: N}
  - id: tension_command
    type: second_order
    params: {omega: $setpoint_omega, zeta: 1, unit: N}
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
ports:
  inputs:
    L_dot: [cable.v_e]
  outputs:
    F: cable.tension
