"""rastflow's controller library (installed as ``rastflow.controllers``).

Controllers are ordinary blocks; they live here so a diagram can swap one for another.
Importing this package imports none of them: the registry reads :data:`BLOCK_INDEX`, as for
``rastflow.blocks``.
"""

#: module -> the block types it registers (tests/test_registry.py keeps it complete)
BLOCK_INDEX = {
    "feedforward": ("acceleration_feedforward", "speed_feedforward"),
    "filters": ("measurement_filter",),
    "kalman": ("kalman_tension_estimator",),
    "legacy_regulator": ("legacy_regulator",),
    "pi": ("pi",),
    "pilot": ("hover_pilot", "pilot_remnant"),
    "scas": ("attitude_scas",),
    "swash": ("swash_position_loop",),
    "tension": ("tension_forward", "tension_pi"),
}
