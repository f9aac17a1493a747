version: 1
description: >
  The legacy RA drive (physics.md section 7): a closed-loop hydrostatic transmission (HST,
  variable pump in a closed loop with a fixed motor), a hydromechanical stroke regulator
  and a rope accumulator (moving sheave block on a gas spring). Only the legacy-only values
  are here; the fluid, the motor's mechanics, the gearbox, the drum and the cable come from
  ra_cable.yaml, unchanged, so the two drives differ only in what physics.md section 7
  changes. Every value is physics.md section 7's table unless noted; none is calibrated.

parameters:
  # ---- closed loop: pump and lines (hst_loop) ---------------------------------------------
  D_p: {value: "280 cc/rev", source: "physics.md section 7: a closed HST carries the full motor flow, 18 ft/s needs 437 L/min at 1780 rpm"}
  V_l: {value: "4 L", source: "physics.md section 7: per line, hoses plus unit volumes"}
  k_lp: {value: "1e-11 m^3/(s*Pa)", source: "physics.md section 7: pump cross leakage (about 18 L/min at 300 bar with the motor's)"}
  k_lm: {value: "1e-11 m^3/(s*Pa)", source: "physics.md section 7: motor cross leakage"}
  k_ext: {value: "2e-12 m^3/(s*Pa)", source: "physics.md section 7: external leakage of each line"}
  p_case: {value: "0 bar", source: "physics.md section 7 writes k_ext p (case at 0 gauge), the hst_loop default"}
  p_ch: {value: "20 bar", source: "physics.md section 7: charge pressure"}
  K_ck: {value: "3.3e-9 m^3/(s*Pa)", source: "physics.md section 7: 20 L/min per bar of check-valve under-pressure"}
  p_rel: {value: "350 bar", source: "physics.md section 7: cross-port relief, caps the tension near 10 000 lbf"}
  K_rel: {value: "8.3e-9 m^3/(s*Pa)", source: "physics.md section 7: 500 L/min at 10 bar override"}
  # ---- fixed motor (the secondary drive's 250 cc unit at full stroke) ---------------------
  eta_hm: {value: 0.95, source: "physics.md section 7: hydromechanical efficiency, multiplied motoring, divided driven"}
  # ---- hydromechanical regulator (legacy_regulator) ---------------------------------------
  K_Fr: {value: 2.0, source: "physics.md section 7: tension gain tuned with the accumulator (K_Fr = 2, K_v = 0.9); without the accumulator K_Fr = 2 limit-cycles on the bare cable (physics.md pitfalls): lower it (physics.md's grid 0.01-1) with rope_accumulator 0"}
  K_v: {value: 0.9, source: "physics.md section 7: speed gain, < 1 keeps the loop type-1 and stable"}
  F_ref: {value: "1300 lbf", chosen: "the fixed normalisation of the tension gain (K_Fr / F_ref per newton at every set point): tuned for margin on the fixed design, 850-2000 lbf deviations 134-147 lbf against 214 with 1844 lbf (rastflow report table1 --diagram diagrams/legacy_pump_control.yaml); 4000 lbf stays stable"}
  tau_lc: {value: "20 ms", source: "physics.md section 7: hydraulic load-cell lag"}
  T_d: {value: "30 ms", source: "physics.md section 7: transport delay (2nd-order Pade)"}
  tau_servo: {value: "0.15 s", source: "physics.md section 7: stroke servo time constant (0.1-0.25 s class)"}
  t_stroke: {value: "0.12 s", source: "physics.md section 7: rate limit, a full stroke in 0.12 s"}
  # ---- rope accumulator (rope_accumulator) -------------------------------------------------
  n_reeve: {value: 4, source: "physics.md section 7: two-sheave moving block, reeving 4"}
  A_p: {value: "7.853982e-3 m^2", source: "physics.md section 7: 100 mm bore gas piston"}
  V_g: {value: "29.6 L", chosen: "sized for one fixed precharge over 850-4000 lbf: the gas volume at mid-stroke; the rests of 850 and 4000 lbf lie symmetric about it (44.5 and 14.7 L, the 4000 lbf rest as stiff as physics.md's 20 L unit at 3000 lbf); README, legacy sizing"}
  p_pre: {value: "34.1 bar", chosen: "fixed precharge at mid-stroke: n F_c / A_p with F_c = 1505 lbf, the tension whose rest is mid-stroke when 850 and 4000 lbf rest symmetric about it"}
  m_p: {value: "80 kg", source: "physics.md section 7: sheave block, piston and rod (a guess there)"}
  c_p: {value: "2000 N*s/m", source: "physics.md section 7: orifice plus seals"}
  F_cp: {value: "800 N", source: "physics.md section 7: piston seal Coulomb friction (45 lbf cable side)"}
  v_eps_acc: {value: "0.01 m/s", source: "physics.md section 7: tanh speed of the seal friction"}
  x_pmax: {value: "2.6 m", chosen: "half stroke: the rests at +-1.89 m (850 / 4000 lbf) plus the heave excursion about them (to -2.29 m at 850 lbf, +2.13 m at 4000 lbf), +-10.4 m of cable"}
