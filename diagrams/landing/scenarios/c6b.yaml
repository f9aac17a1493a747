# Condition 6b (beyond the paper, a labelled extra): condition 6's landings with the cable
# driven by the RA secondary-control winch itself (subsystems/winch_secondary.yaml: the
# primary and secondary units of diagrams/secondary_control.yaml, params/ra_cable.yaml), its
# cable end moving with the probe-trap pay-out rate. The hydraulics are stiff: rosenbrock.
# The angles of the motor and drum have no rest, and the swash cylinder's chamber level is
# free at rest (as in secondary_control.yaml): pinned for the trimmed start.
version: 1
name: c6b
description: "Condition 6b: as 5, the cable driven by the RA secondary-control winch at 3000 lbf."
set: {sigma_heave: 0.7 m, sigma_roll: 4 deg, sigma_pitch: 1.5 deg, wind: 25 kn, turbulence: 1,
      tension_set: 3000 lbf, winch: subsystems/winch_secondary.yaml}
simulation:
  solver: rosenbrock
  pin: [winch/secondary/motor.phi, winch/secondary/drum.theta, winch/secondary/cylinder.p_a]
