"""The recovery-assist cable: a spring-damper that can pull but not push (paper eq 17).

Sign convention (physics.md §3): the cable-end velocity ``v_e`` is positive away from the
winch, the drum's reel-in speed ``v_reel = R_w theta_dot`` positive reeling in; both
stretch the cable, ``d(stretch)/dt = v_e + v_reel``.
"""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.registry import register


def _tension(stretch, stretch_rate, k_f, c_f):
    """Eq 17 with the slack clamp: a slack cable (stretch <= 0) carries nothing, a taut one
    pulls with ``k_f stretch + c_f stretch_rate`` but never pushes."""
    if stretch <= 0.0:
        return 0.0
    return max(0.0, k_f * stretch + c_f * stretch_rate)


@register
class Cable(Block):
    """The RA cable between drum and helicopter probe, eq 17 with a slack clamp::

        d(stretch)/dt = v_e + v_reel
        F = k_f stretch + c_f d(stretch)/dt   if stretch > 0 and that is > 0,   else 0

    ``stretch`` (the paper's Delta L) is geometric: the distance drum-to-probe minus the
    unstretched cable paid out. It keeps integrating while the cable is slack, so a negative
    ``stretch`` is the slack length that must be reeled in before the cable carries load
    again; tension is therefore never negative (``F >= 0`` always).

    Two clamps, both in the paper's spirit: ``F = 0`` when ``k_f stretch + c_f rate < 0``
    (the damper cannot push, physics.md's ``max(0, .)``), and ``F = 0`` whenever
    ``stretch <= 0``, so a slack cable being retightened quickly takes no ``c_f rate``
    load before it is straight (physics.md's bare ``max(0, k_f dL + c_f dL')`` would pull
    with up to ``c_f * rate`` while still slack). When the cable snaps taut the tension jumps
    to ``c_f * rate``, as a snatch load does.

    The transitions are zero-crossing events on ``k_f stretch + min(0, c_f rate)``, which is
    positive exactly when ``F > 0``: ``slack`` (tension lost) and ``taut`` (load taken up);
    they change no state, but the solver lands on the kink and the run log records them.

    ================  ======  ==================================================
    port              unit    meaning
    ================  ======  ==================================================
    ``v_e``           m/s     cable-end velocity, positive away from the winch (in)
    ``v_reel``        m/s     cable speed at the drum, reel-in positive (in)
    ``tension``       N       cable tension F >= 0 (out)
    ``stretch``       m       stretch Delta L; negative = slack length (out)
    ``stretch_rate``  m/s     ``v_e + v_reel`` (out)
    ``energy``        J       elastic energy ``k_f max(stretch, 0)^2 / 2`` (out)
    ================  ======  ==================================================
    """

    type_name = "cable"
    inputs = (Port("v_e", "m/s", doc="cable-end velocity, positive away from the winch"),
              Port("v_reel", "m/s", doc="cable speed at the drum (R_w * theta_dot), reel-in "
                                        "positive"))
    outputs = (Port("tension", "N", doc="cable tension F (never negative)"),
               Port("stretch", "m", doc="stretch Delta L; negative is the slack length"),
               Port("stretch_rate", "m/s", doc="rate of stretch, v_e + v_reel"),
               Port("energy", "J", doc="elastic energy stored in the cable"))
    states = (State("stretch", "m", atol=1e-8, doc="stretch Delta L (negative: slack length)"),)
    feedthrough = ("v_e", "v_reel")
    zero_crossings = (ZeroCrossing("slack", -1, "the cable loses tension"),
                      ZeroCrossing("taut", +1, "the cable takes up load again"))

    @dataclass(frozen=True)
    class Params(Params):
        k_f: float = param("N/m", "cable stiffness (EA / length)", 1.85e5, positive=True)
        c_f: float = param("N*s/m", "cable damping (lumped, including sheaves and the "
                           "helicopter side)", 4000.0, nonnegative=True)

    @staticmethod
    def output(stretch, v_e, v_reel, k_f, c_f):
        rate = v_e + v_reel
        taut = max(stretch, 0.0)
        return _tension(stretch, rate, k_f, c_f), stretch, rate, 0.5 * k_f * taut * taut

    @staticmethod
    def derivative(v_e, v_reel):
        return v_e + v_reel

    @staticmethod
    def crossings(stretch, v_e, v_reel, k_f, c_f):
        load = k_f * stretch + min(0.0, c_f * (v_e + v_reel))
        return load, load

    @staticmethod
    def reset(stretch):
        return stretch
