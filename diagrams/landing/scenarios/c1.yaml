# Condition 1: no disturbance. No ship motion, no wind, no turbulence, no cable: only the
# pilot's remnant and the random start about the trimmed hover spread the landings.
version: 1
name: c1
description: "Condition 1: no disturbance (remnant and start offset only)."
set: {}
