"""``type: coning_precession`` -- coning with a precessing axis (paper eq. 11)."""

import math
from dataclasses import dataclass, field

from ..motion import ConstVelocity, EulerPiece, Profile, Sinusoid
from .base import Segment, register
from .coning import CONE_ANGLE
from .common import (DURATION, FREQUENCY, MAX_CYCLES_PER_SEGMENT, OMEGA, ZERO, Quantity,
                     check_cycles, euler_chain, fade_spans, faded, read_omega)

PRECESSION_RATE = Quantity("precession_rate_rad_s", "rad/s", lo=-100, hi=100)


@register
@dataclass(frozen=True, kw_only=True)
class ConingPrecession(Segment):
    """
    Coning whose axis precesses, at constant velocity (eq. 11, read as
    ``theta' = a w cos(w t) + c``, ``gamma' = a w sin(w t)``).

    With smooth joins the motion is faded in and out within ``duration``
    (:func:`~.common.fade_spans`: the rates (precession included) times the smooth step over
    ``min(transition, duration / 2)`` at each end, still a constant plus sinusoids, so the
    angles stay closed form); the segment starts and ends at rest.

    Attributes
    ----------
    duration : float
        [s], YAML ``duration_s`` in (0, 1e7]; at most ``MAX_CYCLES_PER_SEGMENT`` cycles.
    alpha : float
        Cone angle [rad], YAML ``cone_angle_deg`` in (-90, 90).
    omega : float
        Coning frequency [rad/s], YAML ``omega_rad_s`` or ``frequency_hz`` in (0, 1e5].
    precession_rate : float
        c [rad/s], YAML ``precession_rate_rad_s`` in [-100, 100].
    """

    type = "coning_precession"

    duration: float = field(metadata=DURATION.meta())
    alpha: float = field(metadata=CONE_ANGLE.meta())
    omega: float = field(metadata=OMEGA.meta(FREQUENCY))
    precession_rate: float = field(metadata=PRECESSION_RATE.meta())

    @classmethod
    def parse(cls, f, ctx):
        duration, alpha, omega = DURATION.read(f), CONE_ANGLE.read(f), read_omega(f)
        precession_rate = PRECESSION_RATE.read(f)
        check_cycles(f, omega, duration, MAX_CYCLES_PER_SEGMENT)
        return cls(**ctx.common, duration=duration, alpha=alpha, omega=omega,
                   precession_rate=precession_rate)

    def pieces(self, state, gravity_model):
        a, w, c = self.alpha, self.omega, self.precession_rate  # (eq. 11)
        rates = (ZERO, Profile(c, (Sinusoid(a * w, w, math.pi / 2),)),
                 Profile(0.0, (Sinusoid(a * w, w, 0.0),)))
        if self.transition is not None:
            pieces = euler_chain(state.euler, [
                (sp[0], tuple(faded(p, sp) for p in rates), sp[1] or "")
                for sp in fade_spans(self.duration, self.transition)], "coning with precession")
        else:
            pieces = [EulerPiece(self.duration, state.euler, rates, "coning with precession")]
        for pc in pieces:
            pc.velocity_model = ConstVelocity(state.v_n)
        return pieces
