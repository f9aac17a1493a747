# The paper's Figure 4 landing: a helicopter in low hover over a frigate's deck lands with a
# step reduction in collective, under ship motion, wind over deck, hangar-wake turbulence
# and (conditions 6, 6b, 6c) the RA cable's tension.
#
#   helicopter (13 states) <- SCAS (attitude hold) <- pilot (delayed position hold, height
#   hold, the collective step at t_step); air wake (steady wind + deficit + Dryden);
#   ship motion (Bretschneider wave train through RAO shapes, quiescent start); probe
#   kinematics -> cable tension -> cable load on the helicopter; touchdown on the tilted,
#   heaving deck ends the run (a terminal event).
#
# The conditions are scenario files (scenarios/c1.yaml ... c6.yaml) that set only the
# parameters below marked "the condition"; one parameter set and one tuning for all. Every
# value is from ../shared/reference/landing.md section 2 unless its note says otherwise.
#   rastflow run diagrams/landing/landing.yaml --scenario diagrams/landing/scenarios/c5.yaml --seed 3
#   rastflow report landing -o out/landing
#
# One seed draws every random source of a landing: the start offset (helicopter), the
# collective step (pilot), the remnant (pilot noise), the wave train and the quiescent
# start (ship), the turbulence (air wake), each from its own stream of the run seed.
version: 1
name: landing
description: RA helicopter landing on a moving deck (paper Figure 4), one landing per seed.

parameters:
  # ---- the condition: set by the scenario files ------------------------------------------
  sigma_heave: {value: "0 m", chosen: "ship off (conditions 1, 2, 4); 0.7 m in SS5 (physics.md section 8)"}
  sigma_roll: {value: "0 deg", chosen: "ship off; 4 deg in SS5 (physics.md section 8)"}
  sigma_pitch: {value: "0 deg", chosen: "ship off; 1.5 deg in SS5 (physics.md section 8; STANAG 4154 quotes 1.5 deg pitch as a limit)"}
  wind: {value: "0 kn", chosen: "still air (conditions 1, 3); 25 kn over deck, inside typical recovery envelopes"}
  turbulence: {value: 0, chosen: "0 off, 1 the MIL-F-8785C field plus the hangar wake (conditions 4-6)"}
  tension_set: {value: "0 lbf", chosen: "no cable (conditions 1-5); 3000 lbf in 6 (MIL-R-85111A range 850-4000 lbf, paper Table 1)"}
  c_fl: {value: "0 N*s/m", chosen: "no cable; 6: 400 lbf per 13.3 ft/s, the band MIL-R-85111A specifies at 3000 lbf (paper Table 1 row 4)"}
  winch: {value: subsystems/winch_constant.yaml, chosen: "the paper's ideal constant-tension cable; 6b: subsystems/winch_secondary.yaml (the RA secondary-control winch), 6c: subsystems/winch_legacy.yaml (the legacy drive with its rope accumulator)"}
  # ---- the landing ------------------------------------------------------------------------
  t_step: {value: "20 s", chosen: "20 s of hover after the trimmed start, then the collective step (landing.md section 1)"}
  hover_height: {value: "3 m", source: "paper: low hover about 3 m above the deck (probe height)"}
  h_p: {value: "1.5 m", chosen: "RAST probe under the mid-fuselage, tip near gear level (landing.md)"}
  x_p: {value: "-0.3 m", chosen: "probe just aft of the CG (landing.md)"}
  mass: {value: "9000 kg", source: "SH-60B mission gross weight about 20 000 lb (landing.md; recalled, public spec)"}

subsystems:
  - id: winch
    file: $winch
    parameters: {tension_set: $tension_set, c_fl: $c_fl}

blocks:
  - id: heli
    type: helicopter_hover
    # the rotor, inertia and derivative values are landing.md section 2's (sources there:
    # UH-60A GenHel inertias, UH-60 rotor; derivatives chosen in the published ranges)
    params: {m: $mass, sigma_pos: "0.3 m", sigma_vel: "0.1 m/s"}
    initial: {x: "0.3 m", z: "-4.5 m"}
  - id: scas
    type: attitude_scas
    # landing.md: designed for pitch 2.5 rad/s, roll 3.5 rad/s, zeta 0.7 (its closed loop
    # is checked by rastflow linearize: tests/test_landing.py)
    params: {}
  - id: pilot
    type: hover_pilot
    # the probe over the mean trap: the CG x_p ahead of it (x_ref = -x_p), and
    # hover_height + h_p = 4.5 m above the mean deck (z_ref, z down)
    params: {m: $mass, t_step: $t_step, x_ref: "0.3 m", z_ref: "-4.5 m"}
  - id: remnant
    type: pilot_remnant
    params: {sigma: "0.3 deg", tau: "1 s"}   # chosen (landing.md): it sets condition 1's scatter
  - id: air
    type: air_wake
    params: {U: $wind, beta: "20 deg", turbulence: $turbulence}
  - id: ship
    type: ship_motion
    params: {sigma_heave: $sigma_heave, sigma_roll: $sigma_roll, sigma_pitch: $sigma_pitch,
             t_land: $t_step}
  - id: probe
    type: probe_kinematics
    params: {x_p: $x_p, h_p: $h_p}
  - id: load
    type: cable_load
    params: {x_p: $x_p, h_p: $h_p}
  - id: deck
    type: deck_touchdown
    params: {t_arm: $t_step}

connections:
  - {from: scas.e_phi_cmd, to: heli.e_phi_cmd}
  - {from: scas.e_theta_cmd, to: heli.e_theta_cmd}
  - {from: pilot.T_cmd, to: heli.T_cmd}
  - {from: remnant.r_theta, to: pilot.r_theta}
  - {from: remnant.r_phi, to: pilot.r_phi}
  - {from: pilot.theta_c, to: scas.theta_c}
  - {from: pilot.phi_c, to: scas.phi_c}
  - {from: heli.phi, to: [scas.phi, probe.phi, load.phi]}
  - {from: heli.theta, to: [scas.theta, probe.theta, load.theta]}
  - {from: heli.p, to: [scas.p, probe.p]}
  - {from: heli.q, to: [scas.q, probe.q]}
  - {from: heli.x, to: [pilot.x, probe.x]}
  - {from: heli.y, to: [pilot.y, probe.y]}
  - {from: heli.z, to: [pilot.z, probe.z]}
  - {from: heli.u, to: [pilot.u, probe.u]}
  - {from: heli.v, to: [pilot.v, probe.v]}
  - {from: heli.w, to: [pilot.w, probe.w]}
  - {from: air.u_air, to: heli.u_air}
  - {from: air.v_air, to: heli.v_air}
  - {from: air.w_air, to: heli.w_air}
  - {from: probe.h, to: air.h}
  - {from: ship.trap_x, to: [probe.trap_x, deck.trap_x]}
  - {from: ship.trap_y, to: [probe.trap_y, deck.trap_y]}
  - {from: ship.trap_z, to: [probe.trap_z, deck.trap_z]}
  - {from: ship.trap_u, to: [probe.trap_u, deck.trap_u]}
  - {from: ship.trap_v, to: [probe.trap_v, deck.trap_v]}
  - {from: ship.trap_w, to: [probe.trap_w, deck.trap_w]}
  - {from: ship.roll, to: deck.roll}
  - {from: ship.pitch, to: deck.pitch}
  - {from: ship.roll_rate, to: deck.roll_rate}
  - {from: ship.pitch_rate, to: deck.pitch_rate}
  - {from: probe.px, to: deck.px}
  - {from: probe.py, to: deck.py}
  - {from: probe.pz, to: deck.pz}
  - {from: probe.pu, to: deck.pu}
  - {from: probe.pv, to: deck.pv}
  - {from: probe.pw, to: deck.pw}
  - {from: probe.L_dot, to: winch.L_dot}
  - {from: winch.F, to: load.F}
  - {from: probe.ex, to: load.ex}
  - {from: probe.ey, to: load.ey}
  - {from: probe.ez, to: load.ez}
  - {from: load.F_cx, to: heli.F_cx}
  - {from: load.F_cy, to: heli.F_cy}
  - {from: load.F_cz, to: heli.F_cz}
  - {from: load.M_cx, to: heli.M_cx}
  - {from: load.M_cy, to: heli.M_cy}

aliases:
  probe_height: deck.h
  sink_rate: deck.h_dot
  tension: winch.F
  roll: heli.phi
  pitch: heli.theta
  deck_x: deck.x_td
  deck_y: deck.y_td

# Solver: dopri5, compiled with the touchdown located and applied inside its loop; the
# remnant and the air wake sample at 100 Hz (hits inside the loop too), and every step ends
# on a hit: at rtol 1e-6 the error control never shortens one. The touchdown point agrees to
# 1e-8 m with max_step 1 ms and rtol 1e-9 (tests/test_landing.py).
simulation:
  t_end: 50 s          # t_step + 30 s: a landing not down by then is counted as not landed
  solver: dopri5
  rtol: 1e-6
  log:
    rate: 50 Hz        # chosen: 16 samples per period of the fastest closed-loop mode (roll, ~20 rad/s)
  # the start: the trimmed hover under the condition's steady wind and cable pull (a steady
  # solve, rastflow.steady_state: the pilot's integrals put the CG over the trap at
  # z_ref), then each run's random offset about it (heli sigma_pos, sigma_vel)
  initial: steady
