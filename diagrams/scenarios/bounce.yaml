# Paper section 3.2 / Figure 9, the landing bounce: preset 4000 lbf, the cable end (the
# helicopter probe) approaching the winch at 12 ft/s is stopped to 0 within 0.2 s
# (MIL-R-85111A: peak below 5500 lbf; the paper's ACSL model peaked at 4460 lbf).
# A prediction: nothing in the parameter set was fitted to it.
#
# The approach speed ramps in over 3 s (raised cosine) and holds at 12 ft/s (reeling in
# 48 000 ft*lbf/s); the stop (0.2 s, linear, the diagram's stop_duration) starts at 6 s.
# Metric: the peak tension after the stop begins.
#   rastflow run diagrams/secondary_control.yaml --scenario diagrams/scenarios/bounce.yaml
version: 1
name: bounce
description: Landing bounce, 4000 lbf preset, 12 ft/s to 0 in 0.2 s (limit 5500 lbf, paper 4460 lbf).
set:
  tension_set: 4000 lbf
  v_peak: 12 ft/s
  profile: bounce
  stop_time: 6 s
simulation:
  t_end: 8 s
metric: {kind: bounce_peak, signal: tension, after: 6 s, limit_lbf: 5500, paper_lbf: 4460}
