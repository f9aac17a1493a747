# Condition 6: as 5, with the RA cable holding 3000 lbf (MIL-R-85111A's range is 850-4000
# lbf, paper Table 1) plus the fluctuation the RA winch is specified to hold: the
# prototype's +-110 lbf at 18 ft/s (physics.md; rastflow report paper, Table 1 at 3000 lbf),
# a tension change of c_fl = 110 lbf / 18 ft/s per unit pay-out rate. The paper's condition
# 6 is such an ideal constant-tension cable.
version: 1
name: c6
description: "Condition 6: as 5, with the RA cable at 3000 lbf (constant tension +- its specified fluctuation)."
set: {sigma_heave: 0.7 m, sigma_roll: 4 deg, sigma_pitch: 1.5 deg, wind: 25 kn, turbulence: 1,
      tension_set: 3000 lbf, c_fl: "110 lbf / (18 ft/s)"}
