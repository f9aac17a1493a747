# Paper Table 1, row 2: 1500 lbf nominal mean tension, 18 ft/s peak cable speed, sinusoid at
# 9.5 cycles/min (MIL-R-85111A); limit +-225 lbf, the paper's ACSL model +-108 lbf.
# A prediction: nothing in the parameter set was fitted to it.
#
# Metric: max |F - F_set| over the last two full heave cycles (t in [4T, 6T], T = 60/9.5 s =
# 6.316 s) after a 3 s ramp-in and three settled cycles; t_end = 38 s covers 6T = 37.9 s.
#   rastflow run diagrams/secondary_control.yaml --scenario diagrams/scenarios/table1_1500.yaml
version: 1
name: table1_1500
description: Table 1 row 2, 1500 lbf at 18 ft/s peak (limit +-225 lbf, paper +-108 lbf).
set:
  tension_set: 1500 lbf
  v_peak: 18 ft/s
  profile: sine
simulation:
  t_end: 38 s
metric: {kind: deviation, signal: tension, limit_lbf: 225, paper_lbf: 108}
