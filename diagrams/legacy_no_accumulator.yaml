# The legacy drive without its rope accumulator: the bare cable on the closed-loop HST.
# A variant diagram: legacy_pump_control.yaml with these overrides (scenarios and --set
# apply on top, as on any diagram). It fails the MIL limits: the slow hydromechanical
# regulator cannot follow the heave (rastflow compare, README).
version: 1
name: legacy_no_accumulator
description: Legacy closed-loop HST on the bare cable, without the rope accumulator.
variant_of: legacy_pump_control.yaml
set:
  rope_accumulator: 0   # the accumulator's cable release is cut (see legacy_pump_control.yaml)
  K_Fr: 0.1             # chosen: physics.md section 7's no-accumulator grid (0.01-1); K_Fr = 2 limit-cycles on the bare cable
