"""``type: accelerate`` -- speed change along the nose (paper eq. 2)."""

from dataclasses import dataclass, field

import numpy as np

from ..motion import EulerPiece, NoseVelocity, profile_integral
from .base import Segment, register
from .common import DURATION, ZERO, Quantity, ramp

ACCEL = Quantity("accel_mps2", "m/s^2", lo=-1e3, hi=1e3)


@register
@dataclass(frozen=True, kw_only=True)
class Accelerate(Segment):
    """
    Constant attitude, constant acceleration along the nose (paper eq. 2): the velocity
    at the start is kept and ``accel * tau`` along the nose added to it.

    With smooth joins the acceleration is ramped in and out (:func:`~.common.ramp`): the
    speed gain stays ``accel * duration`` exactly, the segment lasting ``duration + tr``
    (``tr = min(transition, duration)``).

    Attributes
    ----------
    duration : float
        [s], YAML ``duration_s`` in (0, 1e7].
    accel : float
        [m/s^2], YAML ``accel_mps2`` in [-1e3, 1e3].
    """

    type = "accelerate"

    duration: float = field(metadata=DURATION.meta())
    accel: float = field(metadata=ACCEL.meta())

    @classmethod
    def parse(cls, f, ctx):
        return cls(**ctx.common, duration=DURATION.read(f), accel=ACCEL.read(f))

    def pieces(self, state, gravity_model):
        if self.transition is not None:
            return self._smooth_pieces(state)
        pc = EulerPiece(self.duration, state.euler, (ZERO, ZERO, ZERO), "accelerate")  # (eq. 2)
        pc.velocity_model = NoseVelocity(0.0, self.accel, state.v_n)
        return [pc]

    def _smooth_pieces(self, state):
        out, gained = [], 0.0
        for T, accel, _ in ramp(self.accel, self.duration, self.transition):
            pc = EulerPiece(T, state.euler, (ZERO, ZERO, ZERO), "accelerate")
            pc.blended = True
            pc.velocity_model = NoseVelocity(gained, 0.0, state.v_n, accel_profile=accel)
            gained += float(profile_integral(accel, np.array([T]))[0])
            out.append(pc)
        return out
