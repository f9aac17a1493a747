# The paper's condition-6 cable: an ideal constant-tension winch with its specified
# fluctuation, F = F_set + c_fl dL/dt (blocks/probe_cable.py). F_set = 0 is no cable.
# The alternatives, chosen in ../landing.yaml by `winch`:
#   winch_secondary.yaml  the RA secondary-control winch (6b)
#   winch_legacy.yaml     the legacy drive with its rope accumulator (6c)
# All three take `L_dot` (the cable's pay-out rate, > 0 paying out) and give `F`.
version: 1
name: winch_constant
description: Ideal constant-tension cable (the paper's condition 6).
parameters:
  tension_set: {value: "0 lbf", chosen: "no cable unless the diagram passes one"}
  c_fl: {value: "0 N*s/m", chosen: "no fluctuation unless the diagram passes one"}
blocks:
  - id: tension
    type: constant_tension_cable
    params: {F_set: $tension_set, c_fl: $c_fl}
ports:
  inputs:
    L_dot: [tension.L_dot]
  outputs:
    F: tension.F
