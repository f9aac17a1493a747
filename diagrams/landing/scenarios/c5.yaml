# Condition 5: ship motion (quiescent start) + wind + turbulence, no cable: conditions 3 and
# 4 together.
version: 1
name: c5
description: "Condition 5: SS5 ship motion (quiescent start), 25 kn wind and turbulence."
set: {sigma_heave: 0.7 m, sigma_roll: 4 deg, sigma_pitch: 1.5 deg, wind: 25 kn, turbulence: 1}
