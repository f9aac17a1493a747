# Condition 2: steady wind. As 1, plus 25 kn over the deck from 20 deg to starboard of the
# bow, with the hangar wake's mean-speed deficit near the deck (0.3 exp(-h / 3 m), chosen:
# landing.md). The trimmed hover absorbs the steady wind; what remains is the deficit's
# shear as the helicopter descends through it.
version: 1
name: c2
description: "Condition 2: steady 25 kn wind over deck with the hangar-wake deficit."
set: {wind: 25 kn}
