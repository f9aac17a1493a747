# Condition 6c (beyond the paper, a labelled extra): condition 6's landings with the cable
# driven by the legacy drive and its rope accumulator (subsystems/winch_legacy.yaml: the
# blocks and values of diagrams/legacy_pump_control.yaml), so the two drives are compared on
# landings as on the heave test. Stiff hydraulics with valve events: rosenbrock; the motor
# and drum angles have no rest and are pinned for the trimmed start.
version: 1
name: c6c
description: "Condition 6c: as 5, the cable driven by the legacy drive with its rope accumulator at 3000 lbf."
set: {sigma_heave: 0.7 m, sigma_roll: 4 deg, sigma_pitch: 1.5 deg, wind: 25 kn, turbulence: 1,
      tension_set: 3000 lbf, winch: subsystems/winch_legacy.yaml}
simulation:
  solver: rosenbrock
  pin: [winch/drum.theta, winch/motor.phi]
