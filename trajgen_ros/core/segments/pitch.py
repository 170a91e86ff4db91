"""``type: pitch`` -- climb or descent: pitch-up, climb, level-off (paper eq. 6-8)."""

import math

import numpy as np
from dataclasses import dataclass, field

from ..fields import DEG
from ..motion import EulerPiece, NoseVelocity
from ..validation import InputError
from .base import Segment, register
from .common import ZERO, Quantity, const, euler_chain, nose_start, ramp, require_nonzero

PITCH = Quantity("pitch_deg", "rad", lo=-90, hi=90, lo_open=True, hi_open=True, scale=DEG)
PITCH_RATE = Quantity("pitch_rate_dps", "rad/s", lo=0, lo_open=True, hi=3600, scale=DEG)
CLIMB_DURATION = Quantity("climb_duration_s", "s", lo=0.0, lo_open=True, hi=1e7)
HEIGHT_CHANGE = Quantity("height_change_m", "m", lo=-1e6, hi=1e6)


@register
@dataclass(frozen=True, kw_only=True)
class Pitch(Segment):
    """
    Climb or descent at constant speed along the nose: pitch to ``pitch`` at
    ``pitch_rate`` (eq. 6), fly straight (eq. 7), pitch back level (eq. 8).

    Starts level (pitch 0) with the velocity along the nose and speed V > 0.  Exactly
    one of ``climb_duration`` and ``height_change`` is set; with ``height_change`` the
    straight part lasts ``(dh - 2 sgn V (1 - cos pitch) / rate) / (V sin pitch)``.

    With smooth joins the pitch rate is ramped in and out of both pitch changes
    (:func:`~.common.ramp`), so the pitch is still exactly ``pitch``; the height the
    ramped phases gain, ``V int sin(theta) dt``, has no elementary closed form and is
    integrated by Gauss-Legendre quadrature on panels of the phases' bandwidth (to
    rounding: the integrand is entire), and the straight part is lengthened or shortened
    by it, so the height change is still exactly ``height_change``.

    Attributes
    ----------
    pitch : float
        [rad], YAML ``pitch_deg`` in (-90, 90), non-zero; positive = nose up.
    pitch_rate : float
        [rad/s], YAML ``pitch_rate_dps`` in (0, 3600].
    climb_duration : float or None
        Time of the straight part [s], YAML ``climb_duration_s`` in (0, 1e7].
    height_change : float or None
        Height change of the whole segment [m], YAML ``height_change_m`` in [-1e6, 1e6].
    """

    type = "pitch"

    pitch: float = field(metadata=PITCH.meta())
    pitch_rate: float = field(metadata=PITCH_RATE.meta())
    climb_duration: float = field(default=None, metadata=CLIMB_DURATION.meta())
    height_change: float = field(default=None, metadata=HEIGHT_CHANGE.meta())

    @classmethod
    def parse(cls, f, ctx):
        pitch = PITCH.read(f)
        require_nonzero(f, PITCH.key, pitch)
        pitch_rate = PITCH_RATE.read(f)
        which = f.one_of((CLIMB_DURATION.key, HEIGHT_CHANGE.key))
        if which == CLIMB_DURATION.key:
            return cls(**ctx.common, pitch=pitch, pitch_rate=pitch_rate,
                       climb_duration=CLIMB_DURATION.read(f))
        return cls(**ctx.common, pitch=pitch, pitch_rate=pitch_rate,
                   height_change=HEIGHT_CHANGE.read(f))

    def pieces(self, state, gravity_model):
        speed, perp = nose_start(
            state, self.path,
            moving=("a climb or descent", "it flies along the nose, so without speed it gains "
                    "no height"),
            level=(1, "a pitch segment must start level; pitch at its start [deg] is"))
        psi0, _, ga0 = state.euler
        pitch, rate = self.pitch, self.pitch_rate
        t1 = abs(pitch) / rate
        tc = self.climb_duration
        if tc is None:
            dh_phases = 2.0 * math.copysign(1.0, pitch) * speed * (1.0 - math.cos(pitch)) / rate
            vs = speed * math.sin(pitch)
            tc = (self.height_change - dh_phases) / vs
            if tc < 0.0:
                raise InputError(f"{self.path}.{HEIGHT_CHANGE.key}", "is less than the pitch-up "
                                 f"and level-off phases alone gain ({dh_phases:.6g} m)",
                                 self.height_change)
        sgn = math.copysign(1.0, pitch)
        if self.transition is not None:
            return self._smooth_pieces(state, speed, perp, sgn)
        pieces = [EulerPiece(t1, (psi0, 0.0, ga0), (ZERO, const(sgn * rate), ZERO), "pitch-up"),
                  EulerPiece(tc, (psi0, pitch, ga0), (ZERO, ZERO, ZERO), "climb"),
                  EulerPiece(t1, (psi0, pitch, ga0), (ZERO, const(-sgn * rate), ZERO), "level-off")]
        pieces = [pc for pc in pieces if pc.T > 0.0]  # (eq. 6-8)
        for pc in pieces:
            pc.velocity_model = NoseVelocity(speed, 0.0, perp)
        return pieces

    def _smooth_pieces(self, state, speed, perp, sgn):
        psi0, _, ga0 = state.euler
        span = abs(self.pitch) / self.pitch_rate
        up = euler_chain((psi0, 0.0, ga0), [(T, (ZERO, p, ZERO), f"pitch-up {part}") for T, p, part
                                            in ramp(sgn * self.pitch_rate, span, self.transition)],
                         "")
        off = euler_chain((psi0, self.pitch, ga0),
                          [(T, (ZERO, p, ZERO), f"level-off {part}") for T, p, part
                           in ramp(-sgn * self.pitch_rate, span, self.transition)], "")
        tc = self.climb_duration
        if tc is None:
            dh_phases = speed * sum(_integral_sin_pitch(pc) for pc in up + off)
            tc = (self.height_change - dh_phases) / (speed * math.sin(self.pitch))
            if tc < 0.0:
                raise InputError(f"{self.path}.{HEIGHT_CHANGE.key}", "is less than the pitch-up "
                                 f"and level-off phases alone gain ({dh_phases:.6g} m)",
                                 self.height_change)
        climb = [EulerPiece(tc, up[-1].end_euler(), (ZERO, ZERO, ZERO), "climb")] if tc > 0 else []
        pieces = up + climb + euler_chain((climb or up)[-1].end_euler(),
                                          [(pc.T, pc.rate_profiles, pc.label) for pc in off], "")
        for pc in pieces:
            pc.velocity_model = NoseVelocity(speed, 0.0, perp)
        return pieces


#: Gauss-Legendre points per panel of :func:`_integral_sin_pitch` and the longest panel
#: times the piece's bandwidth.
_GL_POINTS, _GL_WR = 24, 1.0


def _integral_sin_pitch(pc):
    """``int_0^T sin(theta(tau)) dtau`` of an Euler piece [s], Gauss-Legendre on panels."""
    n = max(1, int(math.ceil(pc.T * pc.bandwidth() / (2.0 * _GL_WR))))
    x, w = np.polynomial.legendre.leggauss(_GL_POINTS)
    h = pc.T / n
    tau = ((np.arange(n)[:, None] + 0.5) + 0.5 * x[None, :]) * h
    _, theta, _ = pc.angles(tau.ravel())
    return float(0.5 * h * np.sum(np.tile(w, n) * np.sin(theta)))
