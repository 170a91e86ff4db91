"""``type: flat_turn`` -- yaw-only turn of a vehicle at constant speed."""

from dataclasses import dataclass, field

from ..fields import DEG
from ..motion import EulerPiece, NoseVelocity
from .base import Segment, register
from .common import (DURATION, HEADING_CHANGE, ZERO, Quantity, const, euler_chain, nose_start,
                     ramp, require_nonzero)

YAW_RATE = Quantity("yaw_rate_dps", "rad/s", lo=-3600, hi=3600, scale=DEG)


@register
@dataclass(frozen=True, kw_only=True)
class FlatTurn(Segment):
    """
    Constant yaw rate at constant pitch and roll, the velocity turning with the nose.

    Starts with the velocity along the nose (speed may be 0).  With smooth joins the yaw
    rate is ramped in and out (:func:`~.common.ramp`): the heading change stays
    ``yaw_rate * duration`` exactly, the segment lasting ``duration + tr``.

    Attributes
    ----------
    yaw_rate : float
        [rad/s], YAML ``yaw_rate_dps`` in [-3600, 3600], non-zero; positive = left.
    duration : float
        [s], YAML ``duration_s`` in (0, 1e7], or ``heading_change_deg`` in (0, 36000]
        divided by ``|yaw_rate|``.
    """

    type = "flat_turn"

    yaw_rate: float = field(metadata=YAW_RATE.meta())
    duration: float = field(metadata=DURATION.meta(HEADING_CHANGE))

    @classmethod
    def parse(cls, f, ctx):
        yaw_rate = YAW_RATE.read(f)
        require_nonzero(f, YAW_RATE.key, yaw_rate)
        which = f.one_of((DURATION.key, HEADING_CHANGE.key))
        if which == DURATION.key:
            duration = DURATION.read(f)
        else:
            duration = HEADING_CHANGE.read(f) / abs(yaw_rate)
        return cls(**ctx.common, yaw_rate=yaw_rate, duration=duration)

    def pieces(self, state, gravity_model):
        speed, perp = nose_start(state, self.path)
        if self.transition is not None:
            parts = [(T, (p, ZERO, ZERO), part)
                     for T, p, part in ramp(self.yaw_rate, self.duration, self.transition)]
            pieces = euler_chain(state.euler, parts, "flat turn")
            for pc in pieces:
                pc.velocity_model = NoseVelocity(speed, 0.0, perp)
            return pieces
        pc = EulerPiece(self.duration, state.euler, (const(self.yaw_rate), ZERO, ZERO),
                        "flat turn")
        pc.velocity_model = NoseVelocity(speed, 0.0, perp)
        return [pc]
