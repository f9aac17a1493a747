"""rastflow's controller library (installed as ``rastflow.controllers``).

Controllers are ordinary blocks; they live here so a diagram can swap one for another.
Importing this package registers them.
"""

from rastflow.controllers import (  # noqa: F401 - registers
    feedforward,
    filters,
    kalman,
    legacy_regulator,
    pi,
    pilot,
    scas,
    swash,
    tension,
)
