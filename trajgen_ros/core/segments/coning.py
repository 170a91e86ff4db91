"""``type: coning`` -- coning motion, the paper's Euler form (eq. 9) or classical."""

import math

import numpy as np
from dataclasses import dataclass, field

from ..fields import DEG
from ..motion import (ClassicalConingPiece, ConstVelocity, EulerPiece, Profile, Sinusoid,
                      profile_integral)
from ..rotation import mat_bn_from_euler
from .base import Segment, meta, register
from .common import (DURATION, FREQUENCY, MAX_CYCLES_PER_SEGMENT, OMEGA, ZERO, Quantity,
                     check_cycles, const, euler_chain, fade_spans, faded, read_omega)

CONE_ANGLE = Quantity("cone_angle_deg", "rad", lo=-90, hi=90, lo_open=True, hi_open=True,
                      scale=DEG)
MODELS = ("paper", "classical")


@register
@dataclass(frozen=True, kw_only=True)
class Coning(Segment):
    """
    Coning at constant velocity.

    ``model: paper`` (eq. 9): ``theta' = a w cos(w t)``, ``gamma' = a w sin(w t)``.
    ``model: classical``: the cone of PSINS ``conesimu`` about the body z axis
    (:class:`~trajgen_ros.core.motion.ClassicalConingPiece`).

    With smooth joins the cone is faded in and out within ``duration``
    (:func:`~.common.fade_spans`, ``min(transition, duration / 2)`` at each end): the
    paper's Euler rates are multiplied by the smooth step (still a constant plus
    sinusoids: closed-form angles); the classical cone's phase rate rises from 0 to W and
    falls back by the smooth step (the phase, its integral, is closed form), so its body
    rate ``phi' [...]`` starts and ends at 0.  The segment starts and ends at rest.

    Attributes
    ----------
    duration : float
        [s], YAML ``duration_s`` in (0, 1e7]; at most ``MAX_CYCLES_PER_SEGMENT`` cycles.
    alpha : float
        Cone angle [rad], YAML ``cone_angle_deg`` in (-90, 90).
    omega : float
        Coning frequency [rad/s], YAML ``omega_rad_s`` or ``frequency_hz`` in (0, 1e5].
    model : {"paper", "classical"}
    """

    type = "coning"

    duration: float = field(metadata=DURATION.meta())
    alpha: float = field(metadata=CONE_ANGLE.meta())
    omega: float = field(metadata=OMEGA.meta(FREQUENCY))
    model: str = field(default="paper", metadata=meta("-", "model", " | ".join(MODELS)))

    @classmethod
    def parse(cls, f, ctx):
        duration, alpha, omega = DURATION.read(f), CONE_ANGLE.read(f), read_omega(f)
        model = f.choice("model", MODELS, "paper")
        check_cycles(f, omega, duration, MAX_CYCLES_PER_SEGMENT)
        return cls(**ctx.common, duration=duration, alpha=alpha, omega=omega, model=model)

    def pieces(self, state, gravity_model):
        a, w = self.alpha, self.omega
        if self.transition is not None:
            return self._smooth_pieces(state)
        if self.model == "classical":
            pc = ClassicalConingPiece(self.duration, mat_bn_from_euler(*state.euler), a, w)
        else:  # (eq. 9): theta' = a w cos(w t), gamma' = a w sin(w t)
            pc = EulerPiece(self.duration, state.euler,
                            (ZERO, Profile(0.0, (Sinusoid(a * w, w, math.pi / 2),)),
                             Profile(0.0, (Sinusoid(a * w, w, 0.0),))), "coning")
        pc.velocity_model = ConstVelocity(state.v_n)
        return [pc]

    def _smooth_pieces(self, state):
        a, w = self.alpha, self.omega
        spans = fade_spans(self.duration, self.transition)
        if self.model == "classical":
            mat_bn0, phase, pieces = mat_bn_from_euler(*state.euler), 0.0, []
            for span in spans:
                rate = faded(const(w), span)
                pieces.append(ClassicalConingPiece(
                    span[0], mat_bn0, a, w, phase0=phase, phase_rate=rate,
                    label=f"classical coning {span[1] or ''}".strip()))
                phase = phase + float(profile_integral(rate, np.array([span[0]]))[0])
        else:  # (eq. 9), faded
            rates = (ZERO, Profile(0.0, (Sinusoid(a * w, w, math.pi / 2),)),
                     Profile(0.0, (Sinusoid(a * w, w, 0.0),)))
            pieces = euler_chain(state.euler, [(sp[0], tuple(faded(p, sp) for p in rates),
                                                sp[1] or "") for sp in spans], "coning")
        for pc in pieces:
            pc.velocity_model = ConstVelocity(state.v_n)
        return pieces
