# Condition 3: ship motion in a quiescent period. Sea state 5 (Bretschneider, H_s 3.25 m,
# T_p 9.7 s) through the ship's heave, roll and pitch responses; the collective step is
# applied at the start of a quiescent period picked by the oracle selector (it looks
# ahead: blocks/ship_motion.py). Still air, no cable.
version: 1
name: c3
description: "Condition 3: SS5 ship motion, the landing started in a quiescent period."
set: {sigma_heave: 0.7 m, sigma_roll: 4 deg, sigma_pitch: 1.5 deg}
