# Condition 6: as 5, with the RA cable holding 3000 lbf (MIL-R-85111A's range is 850-4000
# lbf, paper Table 1) plus the fluctuation the RA winch is specified to hold: MIL-R-85111A's
# band at that tension, +-400 lbf at 13.3 ft/s peak cable speed (paper Table 1, row 4), as a
# tension change of c_fl = 400 lbf / 13.3 ft/s per unit pay-out rate (the specification's
# worst case: the secondary winch itself holds +-106 lbf there, `rastflow report paper`;
# condition 6b runs that winch). The paper's condition 6 is such an ideal constant-tension
# cable.
version: 1
name: c6
description: "Condition 6: as 5, with the RA cable at 3000 lbf (constant tension +- its specified fluctuation)."
set: {sigma_heave: 0.7 m, sigma_roll: 4 deg, sigma_pitch: 1.5 deg, wind: 25 kn, turbulence: 1,
      tension_set: 3000 lbf, c_fl: "400 lbf / (13.3 ft/s)"}
