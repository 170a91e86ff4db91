"""``type: paddling`` -- pitch oscillation with a body-frame lateral acceleration (paper eq. 10)."""

import math
from dataclasses import dataclass, field

from ..fields import DEG
from ..motion import BodyAccelVelocity, EulerPiece, Profile, Sinusoid
from .base import Segment, register
from .common import (DURATION, FREQUENCY, MAX_BODY_ACCEL_CYCLES, OMEGA, ZERO, Quantity,
                     check_cycles, euler_chain, fade_spans, faded, read_omega)

ANGLE = Quantity("angle_deg", "rad", lo=-90, hi=90, lo_open=True, hi_open=True, scale=DEG)
AMPLITUDE = Quantity("amplitude_m", "m", lo=-1e3, hi=1e3)


@register
@dataclass(frozen=True, kw_only=True)
class Paddling(Segment):
    """
    Paddling (eq. 10): ``theta' = a w cos(w t)`` and the body acceleration
    ``a_y^b = p w^2 sin(w t)`` (RFU y, forward), integrated with the attitude.

    With smooth joins the motion is faded in and out within ``duration``
    (:func:`~.common.fade_spans`: the rates and the body acceleration times the smooth step over
    ``min(transition, duration / 2)`` at each end, still a constant plus sinusoids, so the
    angles stay closed form); the segment starts and ends at rest.

    Attributes
    ----------
    duration : float
        [s], YAML ``duration_s`` in (0, 1e7]; at most ``MAX_BODY_ACCEL_CYCLES`` cycles.
    alpha : float
        Pitch amplitude a [rad], YAML ``angle_deg`` in (-90, 90).
    omega : float
        w [rad/s], YAML ``omega_rad_s`` or ``frequency_hz`` in (0, 1e5].
    amplitude : float
        p [m], YAML ``amplitude_m`` in [-1e3, 1e3].
    """

    type = "paddling"

    duration: float = field(metadata=DURATION.meta())
    alpha: float = field(metadata=ANGLE.meta())
    omega: float = field(metadata=OMEGA.meta(FREQUENCY))
    amplitude: float = field(metadata=AMPLITUDE.meta())

    @classmethod
    def parse(cls, f, ctx):
        duration, alpha, omega = DURATION.read(f), ANGLE.read(f), read_omega(f)
        amplitude = AMPLITUDE.read(f)
        check_cycles(f, omega, duration, MAX_BODY_ACCEL_CYCLES)
        return cls(**ctx.common, duration=duration, alpha=alpha, omega=omega,
                   amplitude=amplitude)

    def pieces(self, state, gravity_model):
        a, w, amp = self.alpha, self.omega, self.amplitude  # (eq. 10)
        if self.transition is not None:
            return self._smooth_pieces(state)
        pc = EulerPiece(self.duration, state.euler,
                        (ZERO, Profile(0.0, (Sinusoid(a * w, w, math.pi / 2),)), ZERO), "paddling")
        prof = (ZERO, Profile(0.0, (Sinusoid(amp * w * w, w, 0.0),)), ZERO)
        pc.velocity_model = BodyAccelVelocity(state.v_n, prof, pc)
        return [pc]

    def _smooth_pieces(self, state):
        a, w, amp = self.alpha, self.omega, self.amplitude
        rates = (ZERO, Profile(0.0, (Sinusoid(a * w, w, math.pi / 2),)), ZERO)
        accel = (ZERO, Profile(0.0, (Sinusoid(amp * w * w, w, 0.0),)), ZERO)
        pieces, euler, v_n = [], state.euler, state.v_n
        for sp in fade_spans(self.duration, self.transition):
            pc = EulerPiece(sp[0], euler, tuple(faded(p, sp) for p in rates),
                            f"paddling {sp[1] or ''}".strip())
            pc.blended = True
            pc.velocity_model = BodyAccelVelocity(v_n, tuple(faded(p, sp) for p in accel), pc)
            euler, v_n = pc.end_euler(), pc.end_velocity()
            pieces.append(pc)
        return pieces
