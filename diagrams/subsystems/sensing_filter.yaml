# Tension sensing as the paper's ACSL model takes it: the true cable tension through the
# measurement filter (physics.md section 4), continuous or discrete with the controller.
# The alternatives, chosen in secondary_control.yaml by `tension_sensing`:
#   sensing_load_cell.yaml  a sampled, band-limited, noisy load cell, then this filter
#   sensing_kalman.yaml     the same load cell, then the Kalman tension estimator
# All three take `tension` and give `F_m`, the tension the controller sees.
version: 1
name: sensing_filter
description: Measurement filter on the true tension (the paper's model).
params: ../params/ra_cable.yaml
parameters:
  controller_period: {value: "0 s", chosen: "continuous, as the paper's analog ACSL model"}
  tension0: {value: "850 lbf", chosen: "tension at t = 0 (the filter starts on it)"}
blocks:
  - id: measurement_filter
    type: measurement_filter
    params: {tau: $tau_F, unit: N, period: $controller_period}
    initial: {y: $tension0}
ports:
  inputs:
    tension: [measurement_filter.u]
  outputs:
    F_m: measurement_filter.y
