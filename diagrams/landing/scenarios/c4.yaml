# Condition 4: wind and hangar turbulence. As 2, plus the MIL-F-8785C low-altitude Dryden
# field (W20 = the wind over deck) and the hangar wake's own turbulence (12 % of the wind,
# scale 6 m, chosen: airwake studies quote 10-20 % behind a frigate hangar). No ship motion.
version: 1
name: c4
description: "Condition 4: 25 kn wind with Dryden and hangar-wake turbulence; no ship motion."
set: {wind: 25 kn, turbulence: 1}
