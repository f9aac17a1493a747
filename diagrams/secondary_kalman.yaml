# Secondary control with the Kalman tension estimator in the loop: the same load cell as
# secondary_load_cell.yaml, its reading filtered by the estimator instead of the measurement
# filter. The one edit: `tension_sensing` (here as a variant; in secondary_control.yaml it is
# the value of that parameter).
version: 1
name: secondary_kalman
description: Secondary control, tension from the load cell through the Kalman tension estimator.
variant_of: secondary_control.yaml
set:
  tension_sensing: subsystems/sensing_kalman.yaml
