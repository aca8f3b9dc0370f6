"""One push for both simulators (the reduced model of :mod:`stlc.loco.reduced_sim` and Cassie in
:mod:`stlc.sim`).

A push is a horizontal force of ``force`` newtons towards ``direction_deg`` (0 = forward/+x,
90 = left/+y, counter-clockwise seen from above), lasting ``duration`` seconds, starting at stance
phase ``phase`` in [0, 1) of a left-leg stance: ``phase`` x T_nominal after that stance's touchdown.
Which left stance is counted the way each simulator starts walking:

* the reduced model starts on the periodic gait at a touchdown: the ``step``-th stance (touchdowns
  counted from the start; the default 2 is the third stance, a left one);
* Cassie starts from standing: the first left stance that begins at least ``after`` seconds after
  walking started (the gait must settle first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Push"]


@dataclass(frozen=True)
class Push:
    force: float
    direction_deg: float
    phase: float = 0.0
    duration: float = 0.1
    step: int = 2          # reduced model: the stance that begins at the step-th touchdown
    after: float = 3.0     # Cassie: the first left stance that begins >= after s into walking

    @property
    def impulse(self) -> float:
        return self.force * self.duration

    def unit(self) -> tuple:
        """The direction (cos, sin) of the force."""
        th = math.radians(self.direction_deg)
        return (math.cos(th), math.sin(th))

    def vector(self) -> tuple:
        """The force (fx, fy) [N]."""
        c, s = self.unit()
        return (self.force * c, self.force * s)

    @classmethod
    def parse(cls, text: str, **timing) -> "Push":
        """``FORCE,DIRECTION_DEG[,PHASE[,DURATION]]`` (the form of every command's ``--push``, see
        :func:`stlc.loco.options.parse_push`), with ``step=`` / ``after=`` keywords for the timing;
        raises :class:`~stlc.loco.options.OptionError`, a ``ValueError``."""
        from .options import parse_push

        return cls(*parse_push(text), **timing)
