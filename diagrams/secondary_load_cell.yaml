# Secondary control with a real load cell in the loop (the raw sensor): sampled at 1 kHz,
# band-limited and noisy, then the measurement filter. A variant diagram: the RA diagram
# with one parameter changed; compare it with secondary_kalman.yaml.
version: 1
name: secondary_load_cell
description: Secondary control, tension from a 1 kHz noisy load cell through the measurement filter.
variant_of: secondary_control.yaml
set:
  tension_sensing: subsystems/sensing_load_cell.yaml
