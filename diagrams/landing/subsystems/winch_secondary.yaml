# The RA secondary-control winch on the landing cable (condition 6b, beyond the paper): the
# same primary unit, sensing and secondary unit, parameter set and tuning as
# ../../secondary_control.yaml (params/ra_cable.yaml), its cable end moving with the
# probe-trap cable's pay-out rate instead of the MIL heave profile.
version: 1
name: winch_secondary
description: RA secondary-control winch driving the landing cable (6b).
params: ../../params/ra_cable.yaml
parameters:
  tension_set: {value: "3000 lbf", chosen: "condition 6's set tension"}
  c_fl: {value: "0 N*s/m", chosen: "not used: the winch's own dynamics make the fluctuation"}
  friction: {value: tanh, chosen: "as secondary_control.yaml"}
  controller_period: {value: "0 s", chosen: "as secondary_control.yaml"}
  setpoint_omega: {value: "6 rad/s", chosen: "as secondary_control.yaml"}
subsystems:
  - id: primary
    file: ../../subsystems/primary_unit.yaml
    parameters: {
      E: $E, rho: $rho, p0: $p0, p_set: $p_set, c_d: $c_d, dp_tr: $dp_tr,
      v_eps_piston: $v_eps_piston, n_pump: $n_pump, V_p: $V_p, eta_v: $eta_v,
      x1max: $x1max, m_c1: $m_c1, c_c1: $c_c1, mu1: $mu1, k_c1: $k_c1, f_c0: $f_c0,
      A_s: $A_s, A_v: $A_v, d_s: $d_s, V2: $V2, zeta1: $zeta1, k_l: $k_l, m_v1: $m_v1,
      c_v1: $c_v1, k_v1: $k_v1, A_pv: $A_pv, f_v0: $f_v0, R_port: $R_port, y0: $y0,
      theta_jet: $theta_jet, A0: $A0, V1: $V1, V_ao: $V_ao, p_ao: $p_ao, chi: $chi,
      k_leak: $k_leak}
  - id: sensing
    file: ../../subsystems/sensing_filter.yaml
    parameters: {controller_period: $controller_period, tension0: $tension_set, tau_F: $tau_F}
  - id: secondary
    file: ../../subsystems/secondary_unit.yaml
    parameters: {
      friction: $friction, controller_period: $controller_period, E: $E, p0: $p0, dp_tr: $dp_tr,
      v_eps_piston: $v_eps_piston, V_phi: $V_phi, I_m: $I_m, c_m: $c_m, M_m: $M_m,
      v_eps_motor: $v_eps_motor, x2max: $x2max, A_cyl: $A_cyl, m_c2: $m_c2, c_c2: $c_c2,
      mu2: $mu2, V_ab: $V_ab, zeta2: $zeta2, c_fg: $c_fg, Q_n: $Q_n, p_n: $p_n,
      omega_sv: $omega_sv, xi2: $xi2, i_gear: $i_gear, k_g: $k_g, c_g: $c_g, R_w: $R_w,
      I_w: $I_w, c_w: $c_w, M_w0: $M_w0, mu_F: $mu_F, v_eps_drum: $v_eps_drum, K_p: $K_p,
      K_i: $K_i, k_v: $k_v, k_a: $k_a, K_x: $K_x, tau_a: $tau_a,
      dp_min: $dp_min}
blocks:
  - id: tension_setpoint
    type: constant
    params: {value: $tension_set, unit: N}
  - id: tension_command
    type: second_order
    params: {omega: $setpoint_omega, zeta: 1, unit: N}
  - id: cable
    type: cable
    params: {k_f: $k_f, c_f: $c_f}
connections:
  - {from: primary.p_s, to: secondary.p_s}
  - {from: secondary.q_motor, to: primary.q_motor}
  - {from: secondary.q_servo, to: primary.q_servo}
  - {from: tension_setpoint.y, to: tension_command.u}
  - {from: tension_command.y, to: secondary.F_set}
  - {from: cable.tension, to: [secondary.tension, sensing.tension]}
  - {from: sensing.F_m, to: secondary.F_m}
  - {from: secondary.v_reel, to: cable.v_reel}
ports:
  inputs:
    L_dot: [cable.v_e]
  outputs:
    F: cable.tension
