version: 1
description: >
  RA cable system under secondary control (paper: "Computer simulation of recovery assist
  constant tension cable system ..."): THE parameter set of the primary unit, the
  secondary unit, the winch, the cable and the controllers. The paper gives no numbers;
  the values and their reasons follow /work/shared/reference/physics.md section 2 (the
  prototype set), changed where noted. Every value says where it comes from: `source:`
  (a public fact), `chosen:` (an engineering choice, with the reason) or `calibrated:`
  (fitted against a named paper figure; those figures are then not predictions).
  Units are written as in the literature and converted once, at compile time.

parameters:
  # ---- fluid and common ------------------------------------------------------------------
  E: {value: "1.4 GPa", chosen: "effective bulk modulus of mineral oil with hoses (1.0-1.8 GPa range); physics.md"}
  rho: {value: "870 kg/m^3", source: "mineral oil (ISO VG 32/46) density"}
  p0: {value: "2 bar", chosen: "tank / case pressure (boosted case); physics.md"}
  p_set: {value: "3000 psi", source: "the 3000 psi standard of naval and military hydraulic systems (physics.md)"}
  c_d: {value: 0.7, source: "paper eqs 6-7 (0.7 discharge coefficient)"}
  dp_tr: {value: "1 bar", chosen: "laminar zone of the regularized orifice roots; physics.md section 6 (finite slope at zero drop)"}
  v_eps_piston: {value: "1 mm/s", chosen: "tanh smoothing speed of the piston Coulomb friction; physics.md section 3"}

  # ---- primary unit: pump (eqs 1-4) ------------------------------------------------------
  n_pump: {value: "1780 rpm", source: "4-pole 60 Hz induction motor at rated slip"}
  V_p: {value: "140 cc/rev", chosen: "A10VSO-140 class, 242 L/min at 1780 rpm (physics.md: 125 cc/rev, 209 L/min, sized on the 40 000 ft*lbf/s constant-power curve): the bounce starts from the cable reeling in at 12 ft/s against 4000 lbf, 48 000 ft*lbf/s = 65 kW at the drum and 230 L/min with friction; 125 cc/rev saturates there and p_s collapses to 177 bar"}
  eta_v: {value: 0.97, chosen: "typical volumetric efficiency of an axial piston pump"}
  x1max: {value: "20 mm", chosen: "stroke-piston travel either side of centre (over-centre pump, it motors in the reversed cycle as the paper says)"}
  m_c1: {value: "2 kg", chosen: "moving mass of stroke piston and swash plate; physics.md"}
  c_c1: {value: "1500 N*s/m", chosen: "viscous damping of the adjust cylinder; physics.md"}
  mu1: {value: "100 N", chosen: "Coulomb friction of the adjust cylinder; physics.md"}
  k_c1: {value: "150 N/mm", chosen: "bias spring rate, 30x physics.md's 5 N/mm: the spring turns the control-chamber flow balance into a proportional (droop) path, which damps the pressure loop; with 5 N/mm it is two integrators (linearised zeta 0.01, p_s rings +-4 bar for tens of seconds after a load step). 3000 N over the 20 mm half stroke still leaves p_v between case and supply at every stroke"}
  f_c0: {value: "200 N", chosen: "bias spring preload; physics.md"}
  A_s: {value: "2.0 cm^2", chosen: "bias piston, 16 mm bore; physics.md"}
  A_v: {value: "3.0 cm^2", chosen: "control piston, 20 mm bore, 1.5x the bias piston (physics.md: 8 cm^2): the control pressure sits mid-range (about 107 bar at zero stroke), and the damping of the bleed and valve terms grows as 1/A_v^2"}
  d_s: {value: "0.5 cm^2", chosen: "swash reaction coefficient (-d_s p_s de-strokes); physics.md"}
  V2: {value: "50 cm^3", chosen: "control-chamber volume at centre; physics.md"}
  zeta1: {value: "1e-12 m^3/(s*Pa)", chosen: "supply -> control chamber leak; physics.md"}
  k_l: {value: "1e-12 m^3/(s*Pa)", chosen: "bias chamber -> case leak; physics.md"}
  # ---- primary unit: pressure control valve (eqs 5-6) and bleed orifice (eq 7) -----------
  m_v1: {value: "20 g", chosen: "pilot spool mass (about 160 Hz with k_v1); physics.md"}
  c_v1: {value: "15 N*s/m", chosen: "pilot spool damping; physics.md"}
  k_v1: {value: "20 N/mm", chosen: "pilot spool spring rate; physics.md"}
  A_pv: {value: "19.6 mm^2", chosen: "pilot spool area, 5 mm bore; physics.md"}
  f_v0: {value: "395.8 N", chosen: "spring preload trimmed so that the regulated pressure at zero pump flow is 3000 psi: A_pv * 3000 psi = 405.4 N less the spring and jet force of the opening that passes the bleed flow (4.9 bar); retrim with A_pv, p_set, A0 or k_v1"}
  R_port: {value: "1.5 mm", chosen: "radius of the round metering port; physics.md"}
  y0: {value: "0 mm", chosen: "zero lap about the spool null; physics.md"}
  theta_jet: {value: "69 deg", source: "paper eq 5 (jet angle 69 deg)"}
  A0: {value: "0.6 mm^2", chosen: "bleed orifice, 0.87 mm (physics.md: 0.3 mm^2): its flow-pressure slope is the damping term of the pressure loop; about 4 L/min pilot flow (1.4 kW, 2.5 % of the drive power)"}
  # ---- primary unit: supply line and accumulator (eq 8) ---------------------------------
  V1: {value: "5 L", chosen: "line volume, hoses and the pump's bias chamber; physics.md"}
  V_ao: {value: "10 L", chosen: "bladder accumulator; physics.md"}
  p_ao: {value: "140 bar", chosen: "precharge about 0.68 p_set (bladder rule of thumb 0.6-0.9 of minimum working pressure)"}
  chi: {value: 1.4, source: "adiabatic exponent of nitrogen (fast gas-spring cycles)"}
  k_leak: {value: "1.6e-12 m^3/(s*Pa)", chosen: "external leakage, about 2 L/min at 207 bar; physics.md"}

  # ---- secondary unit: motor (eqs 13-14) --------------------------------------------------
  V_phi: {value: "250 cc/rev", chosen: "an A4VSO-250-class secondary unit: 820 N*m at 206 bar, enough for 4000 lbf on the 0.15 m drum through i = 5 (534 N*m) with margin; physics.md"}
  I_m: {value: "0.06 kg*m^2", chosen: "rotor inertia of the order of the A4VSO data sheets; physics.md"}
  c_m: {value: "0.10 N*m*s/rad", chosen: "motor viscous friction; physics.md"}
  M_m: {value: "2.5 N*m", chosen: "motor Coulomb friction, physics.md's value (0.3 % of the 820 N*m rated torque); the friction fit to Table 1 is carried by the drum's M_w0"}
  v_eps_motor: {value: "0.5 rad/s", chosen: "tanh smoothing speed of the motor friction; physics.md section 3"}
  # ---- secondary unit: swash cylinder (eqs 9, 12) and servo valve (eqs 10-11) ------------
  x2max: {value: "25 mm", chosen: "swash piston travel to full displacement; physics.md"}
  A_cyl: {value: "12.6 cm^2", chosen: "swash cylinder, 40 mm bore; physics.md"}
  m_c2: {value: "3 kg", chosen: "piston and swash plate mass; physics.md"}
  c_c2: {value: "2000 N*s/m", chosen: "swash cylinder damping; physics.md"}
  mu2: {value: "200 N", chosen: "swash cylinder Coulomb friction; physics.md"}
  V_ab: {value: "50 cm^3", chosen: "dead volume of each swash chamber with its line; physics.md"}
  zeta2: {value: "1e-12 m^3/(s*Pa)", chosen: "cross leak A -> B, like zeta1"}
  c_fg: {value: 0, chosen: "swash restoring force f_g of eq 9 left out (undefined in the paper); physics.md"}
  Q_n: {value: "40 L/min", chosen: "Moog D633/D634-class rated flow (the largest D633 spool); physics.md"}
  p_n: {value: "70 bar", source: "Moog rated total valve drop (1000 psi), the Q_n/p_n form of eq 11"}
  omega_sv: {value: "2*pi*60 rad/s", chosen: "second-order fit of a D633-class valve, the form of Thayer, Transfer functions for Moog servovalves; physics.md"}
  xi2: {value: 0.7, chosen: "damping of the same second-order fit; physics.md"}
  # ---- winch: gearbox (eq 15) and drum (eq 16) --------------------------------------------
  i_gear: {value: 5, chosen: "motor at about 1750 rpm at 18 ft/s on the 0.15 m drum"}
  k_g: {value: "1e5 N*m/rad", chosen: "motor-side torque per drum-side twist (drum-side stiffness 5e5 N*m/rad); physics.md"}
  c_g: {value: "50 N*m*s/rad", chosen: "gear damping; physics.md"}
  R_w: {value: "0.15 m", chosen: "drum radius, D/d about 32 for a 3/8 in rope (wire-rope D/d >= 30)"}
  I_w: {value: "1.5 kg*m^2", chosen: "drum inertia; physics.md"}
  c_w: {value: "5 N*m*s/rad", chosen: "drum viscous friction; physics.md"}
  M_w0: {value: "19.9 N*m", calibrated: "fitted against Figure 8 only, the 850 lbf / 18 ft/s case (paper: +-108 lbf); the one fitted value of the set. It carries all the Coulomb friction behind the spikes at the speed reversals (about 2 (M_w + i M_m) / R_w), so it also absorbs any error in M_m; every other case is a prediction"}
  mu_F: {value: 0, chosen: "no load-dependent friction, as the paper's eq 16 (constant M_w); the paper's 108, 108, 108 lbf at 850-2000 lbf and equal speed say the spike does not grow with tension. (physics.md's 0.004 came from the rise of the last three rows: using it would turn every row into a fit)"}
  v_eps_drum: {value: "0.1 rad/s", chosen: "tanh smoothing speed of the drum friction; physics.md section 3"}
  # ---- cable (eq 17) ----------------------------------------------------------------------
  k_f: {value: "1.85e5 N/m", source: "3/8 in 6x19 IWRC: E about 12-14 Msi on 0.58 pi d^2/4 metallic area, EA about 3.7e6 N over about 20 m of cable"}
  c_f: {value: "4000 N*s/m", chosen: "lumped damping of cable, sheaves and probe side, zeta about 0.4 of the cable-drum mode; physics.md"}

  # ---- controllers (paper section 2.2, physics.md section 4) -------------------------------
  K_p: {value: 0.2, chosen: "tension PI proportional gain; physics.md"}
  K_i: {value: "5 1/s", chosen: "tension PI integral gain; physics.md"}
  k_v: {value: 1.0, chosen: "speed feed-forward cancels the modelled viscous torque"}
  k_a: {value: 0.3, chosen: "acceleration feed-forward gain; k_a >= 0.8 destabilises the cable-drum mode (physics.md section 4)"}
  K_x: {value: 10, chosen: "swash position loop gain; physics.md"}
  tau_F: {value: "2 ms", chosen: "tension measurement filter; physics.md"}
  # ---- tension sensing alternatives (subsystems/sensing_load_cell.yaml, sensing_kalman.yaml)
  lc_bandwidth: {value: "200 Hz", chosen: "strain-gauge load pin with its conditioning amplifier (100-1000 Hz class), above the 2 ms filter's 80 Hz"}
  lc_noise: {value: "100 N", chosen: "0.1 % of a 100 kN (22 000 lbf) full scale, white at the sample rate"}
  lc_period: {value: "1 ms", chosen: "1 kHz ADC: well above the heave and the 10-20 ms reversal spikes"}
  kf_q_jerk: {value: "1e9 N^2/s^3", chosen: "the estimator block's default: tension-jerk spectral density for reversal spikes of ~500 N in ~10 ms"}
  tau_a: {value: "2 ms", chosen: "filtered derivative of the motor speed; physics.md"}
  dp_min: {value: "1 bar", chosen: "floor of p_s - p0 in the torque-to-stroke division (start-up only)"}
