"""rastflow's block library (installed as ``rastflow.blocks``).

Importing this package registers every block type; the engine finds it through the
``rastflow.blocks`` entry-point group, like any third-party block package.
"""

from rastflow.blocks import (  # noqa: F401 - registers
    airwake,
    cable,
    contact,
    discrete,
    expressions,
    fixed_motor,
    gearbox,
    heave,
    helicopter,
    hst_loop,
    linear,
    load_cell,
    mechanical,
    motor,
    orifice,
    pressure_valve,
    probe_cable,
    pump,
    rope_accumulator,
    servo_valve,
    ship_motion,
    sources,
    supply,
    swash_cylinder,
    touchdown,
    winch,
)
