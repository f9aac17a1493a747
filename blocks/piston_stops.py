"""End stops and selectable friction of a hydraulic piston: the events and resets the
pump's adjust cylinder (eq 2) and the swash cylinder (eq 9) share.

A piston moves between ``-x_max`` and ``+x_max`` under a net ``drive`` force (the block
computes it: pressures, springs, viscous damping). On a stop it rests (mode ``stop`` = +1
or -1) until the drive pulls it away by more than ``lift`` (0 for tanh friction, the
breakaway force otherwise). With exact ``sign`` friction it also sticks and slips (mode
``slip``). The helpers below are the event functions and the mode decisions; each block's
kernels compute their drive forces and add their own states to what they return. Plain
float functions, so the generated code and numba call them as they call the blocks.
"""

from __future__ import annotations

from rastflow.block import Block, State, ZeroCrossing
from rastflow.numerics import friction_crossings, friction_derived, friction_new_mode, sign

#: the stop events fire this far (relative to the travel) beyond the stop, so that a piston
#: released exactly on its stop (event function exactly 0) still sees a sign change if it
#: comes straight back; the reset puts it back on the stop exactly.
STOP_MARGIN = 1e-12

#: the stick/slip events, declared after the stop events for `sign` friction.
SLIP_CROSSINGS = (
    ZeroCrossing("halt", 0, "a slipping piston reaches zero speed"),
    ZeroCrossing("breakaway", +1, "the force on a stuck piston exceeds breakaway",
                 fire_at_start=True),
)


def stop_crossings(piston: str, limit: str) -> tuple[ZeroCrossing, ...]:
    """The end-stop events (upper, lower, lift-off) of ``piston`` travelling to ``limit``."""
    return (
        ZeroCrossing("upper_stop", +1, f"{piston} reaches +{limit}"),
        ZeroCrossing("lower_stop", -1, f"{piston} reaches -{limit}"),
        ZeroCrossing("lift_off", +1, "the net force pulls a resting piston off its stop"),
    )


def stop_events(x, x_max, stop, drive_at_rest, lift):
    """(upper, lower, lift_off) event functions: a free piston's distance beyond each stop,
    or, resting on one, whether the drive pulls it off."""
    if stop == 0.0:
        reach = x_max * (1.0 + STOP_MARGIN)
        return x - reach, x + reach, -1.0
    return -1.0, 1.0, -stop * drive_at_rest - lift


def stop_side(event):
    """+1 for the upper stop's event (0), -1 for the lower one's (1)."""
    return 1.0 if event == 0.0 else -1.0


def landing_mode(side, drive_at_stop, lift):
    """The ``stop`` mode after reaching the stop on ``side``: 0 (free) if the drive already
    pulls the piston away by more than ``lift``, else ``side`` (resting)."""
    return 0.0 if -side * drive_at_stop > lift else side


def slip_stop_events(x, v, x_max, stop, slip, drive, f_s):
    """The five event functions with ``sign`` friction: (upper, lower, lift_off, halt,
    breakaway)."""
    if stop != 0.0:
        return -1.0, 1.0, -stop * drive - f_s, 1.0, -1.0
    halt, breakaway = friction_crossings(v, slip, drive, f_s)
    if slip == 0.0:  # stuck: it cannot reach a stop
        return -1.0, 1.0, -1.0, halt, breakaway
    reach = x_max * (1.0 + STOP_MARGIN)
    return x - reach, x + reach, -1.0, halt, breakaway


def slip_stop_reset(event, x, x_max, stop, drive_here, drive_at_stop, f_s):
    """(x, stop, slip) after an event with ``sign`` friction; the speed is 0 after each.
    ``drive_here`` is the drive at rest at ``x``, ``drive_at_stop`` at the stop the event
    reached (events 0 and 1)."""
    if event == 2.0:  # lift-off: slip away from the stop
        return x, 0.0, -stop
    if event == 4.0:  # breakaway: slip in the direction of the drive
        return x, 0.0, sign(drive_here)
    if event == 3.0:  # halt: stick, or reverse if the drive exceeds breakaway
        return x, 0.0, friction_new_mode(drive_here, f_s)
    side = stop_side(event)
    if -side * drive_at_stop > f_s:
        return side * x_max, 0.0, -side
    return side * x_max, side, 0.0


class PistonWithStops(Block):
    """Base of a block with a piston between end stops and a selectable ``friction``
    parameter: its modes (``stop``, and ``slip`` with ``sign`` friction), its events
    (:attr:`stop_events_declared`, then :data:`SLIP_CROSSINGS`), the friction code, and the
    ``crossings_sign``/``reset_sign`` kernels chosen for ``sign`` friction. A subclass
    declares ``stop_events_declared`` and writes the kernels; :meth:`initial` adds the
    modes' start to what :meth:`initial_states` gives."""

    stop_events_declared: tuple[ZeroCrossing, ...] = ()

    def __init__(self, params=None):
        super().__init__(params)
        stop = State("stop", "1", doc="+1/-1 resting on the upper/lower end stop, 0 free")
        if self.params.friction == "sign":
            self.modes = (stop, State("slip", "1", doc="+1/-1 slipping, 0 stuck"))
            self.zero_crossings = self.stop_events_declared + SLIP_CROSSINGS
        else:
            self.modes = (stop,)
            self.zero_crossings = self.stop_events_declared

    def derived(self):
        return friction_derived(self.params.friction)

    def kernel(self, name):
        if self.params.friction == "sign" and name in ("crossings", "reset"):
            return getattr(type(self), f"{name}_sign")
        return super().kernel(name)

    def initial_states(self) -> dict:
        return {}

    def initial(self):
        values = dict(self.initial_states(), stop=0.0)
        if self.params.friction == "sign":
            values["slip"] = 0.0  # starts stuck; breaks away when the drive exceeds f_s
        return values
