# Tension sensing through a real load cell (the raw sensor): sampled at 1 kHz, band-limited
# and noisy (params/ra_cable.yaml `lc_*`), then the controller's measurement filter.
# The raw-sensor baseline of the Kalman estimator (sensing_kalman.yaml).
version: 1
name: sensing_load_cell
description: Load cell (1 kHz, band-limited, noisy) then the measurement filter.
params: ../params/ra_cable.yaml
parameters:
  controller_period: {value: "0 s", chosen: "continuous filter, as sensing_filter.yaml"}
  tension0: {value: "850 lbf", chosen: "tension at t = 0 (the load cell and filter start on it)"}
blocks:
  - id: load_cell
    type: load_cell
    params: {bandwidth: $lc_bandwidth, noise_std: $lc_noise, period: $lc_period}
    initial: {F_lag: $tension0}
  - id: measurement_filter
    type: measurement_filter
    params: {tau: $tau_F, unit: N, period: $controller_period}
    initial: {y: $tension0}
connections:
  - {from: load_cell.F_meas, to: measurement_filter.u}
ports:
  inputs:
    tension: [load_cell.tension]
  outputs:
    F_m: measurement_filter.y
aliases:
  tension_measured: load_cell.F_meas
