# Tension sensing through the load cell and the Kalman tension estimator (filterpy's
# predict/update at the load cell's rate; estimate and covariance are the block's discrete
# states): the estimate replaces the filtered raw reading as the controller's F_m.
version: 1
name: sensing_kalman
description: Load cell (1 kHz, band-limited, noisy) then the Kalman tension estimator.
params: ../params/ra_cable.yaml
parameters:
  controller_period: {value: "0 s", chosen: "unused here: the estimator runs at the load cell's rate"}
  tension0: {value: "850 lbf", chosen: "tension at t = 0 (load cell and estimate start on it)"}
blocks:
  - id: load_cell
    type: load_cell
    params: {bandwidth: $lc_bandwidth, noise_std: $lc_noise, period: $lc_period}
    initial: {F_lag: $tension0}
  - id: estimator
    type: kalman_tension_estimator
    params: {noise_std: $lc_noise, q_jerk: $kf_q_jerk, period: $lc_period}
    initial: {F: $tension0}
connections:
  - {from: load_cell.F_meas, to: estimator.F_meas}
ports:
  inputs:
    tension: [load_cell.tension]
  outputs:
    F_m: estimator.F_est
aliases:
  tension_measured: load_cell.F_meas
  tension_estimate: estimator.F_est
