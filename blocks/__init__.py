"""rastflow's block library (installed as ``rastflow.blocks``).

The engine finds it through the ``rastflow.blocks`` entry-point group, like any third-party
block package. Importing this package imports no block: the registry reads
:data:`BLOCK_INDEX` and imports a module when a diagram names one of its types (a run of a
small diagram then imports two modules of the library, not all of them).
"""

#: module -> the block types it registers. A new block module adds its line here
#: (tests/test_registry.py fails until it does, naming the line).
BLOCK_INDEX = {
    "airwake": ("air_wake",),
    "cable": ("cable",),
    "contact": ("friction_mass", "saturation", "stop_mass"),
    "discrete": ("unit_delay", "zero_order_hold"),
    "expressions": ("divide", "expr", "product"),
    "fixed_motor": ("fixed_motor",),
    "gearbox": ("gearbox",),
    "heave": ("cable_end_velocity",),
    "helicopter": ("helicopter_hover",),
    "hst_loop": ("hst_loop",),
    "linear": ("first_order_lag", "gain", "integrator", "second_order", "sum"),
    "load_cell": ("load_cell",),
    "mechanical": ("damper", "mass", "spring"),
    "motor": ("variable_motor",),
    "orifice": ("orifice",),
    "pressure_valve": ("pressure_control_valve",),
    "probe_cable": ("cable_load", "constant_tension_cable", "probe_kinematics"),
    "pump": ("pressure_compensated_pump",),
    "rope_accumulator": ("rope_accumulator",),
    "servo_valve": ("servo_valve",),
    "ship_motion": ("ship_motion",),
    "sources": ("constant", "ramp", "sine", "step", "table", "white_noise"),
    "supply": ("supply_node",),
    "swash_cylinder": ("swash_cylinder",),
    "touchdown": ("deck_touchdown",),
    "winch": ("winch_drum",),
}
