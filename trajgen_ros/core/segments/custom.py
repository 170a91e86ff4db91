"""``type: custom`` -- Euler-angle rates and an acceleration, each a constant plus sinusoids."""

import math
from dataclasses import dataclass, field

from ..fields import DEG, Fields
from ..motion import (BodyAccelVelocity, ConstVelocity, EulerPiece, NavAccelVelocity, Profile,
                      Sinusoid)
from ..validation import InputError
from .base import Segment, meta, register
from .common import (DURATION, MAX_BODY_ACCEL_CYCLES, MAX_CYCLES_PER_SEGMENT, MAX_PROFILE_ACCEL,
                     MAX_PROFILE_RATE, fade_spans, faded, parse_profile)

FRAMES = ("body", "nav")


@register
@dataclass(frozen=True, kw_only=True)
class Custom(Segment):
    """
    Euler-angle rates (psi', theta', gamma') and an acceleration in the body or the
    navigation frame, each axis a :class:`~trajgen_ros.core.motion.Profile` (a constant
    plus sinusoids ``{constant, sines: [{amplitude, frequency_hz | omega_rad_s,
    phase_deg}]}``, or a bare number for a constant).

    With smooth joins every profile is faded in and out within ``duration``
    (:func:`~.common.fade_spans`: times the smooth step over ``min(transition,
    duration / 2)`` at each end, still a constant plus sinusoids, so the angles and a
    navigation-frame velocity stay closed form); the segment starts and ends at rest.

    Attributes
    ----------
    duration : float
        [s], YAML ``duration_s`` in (0, 1e7]; at most ``MAX_CYCLES_PER_SEGMENT`` cycles
        of the fastest sinusoid (``MAX_BODY_ACCEL_CYCLES`` with a body acceleration).
    euler_rates : tuple of 3 Profile
        (yaw, pitch, roll) rates [rad/s], YAML ``euler_rates_dps: {yaw, pitch, roll}`` [deg/s].
    accel_frame : {"body", "nav"}
        YAML ``accel_mps2.frame``.
    accel : tuple of 3 Profile
        Acceleration [m/s^2], YAML ``accel_mps2: {x, y, z}``; ENU for ``nav``; for
        ``body`` in the internal RFU axes (typed in the scenario's ``body_axes``).
    """

    type = "custom"

    duration: float = field(metadata=DURATION.meta())
    euler_rates: tuple = field(metadata=meta("rad/s", "euler_rates_dps",
                                             "yaw, pitch, roll profiles [deg/s]"))
    accel_frame: str = field(default="body", metadata=meta("-", "accel_mps2.frame",
                                                           " | ".join(FRAMES)))
    accel: tuple = field(metadata=meta("m/s^2", "accel_mps2", "x, y, z profiles [m/s^2]"))

    @classmethod
    def parse(cls, f, ctx):
        duration = DURATION.read(f)
        rates = f.raw("euler_rates_dps", {})
        g = Fields(rates if rates is not None else {}, f.sub("euler_rates_dps"))
        euler_rates = tuple(parse_profile(g, axis, DEG, peak_max=MAX_PROFILE_RATE, unit="deg/s")
                            for axis in ("yaw", "pitch", "roll"))
        g.finish()
        acc = f.raw("accel_mps2", {})
        g = Fields(acc if acc is not None else {}, f.sub("accel_mps2"))
        frame = g.choice("frame", FRAMES, "body")
        prof = [parse_profile(g, axis, 1.0, peak_max=MAX_PROFILE_ACCEL, unit="m/s^2")
                for axis in ("x", "y", "z")]
        g.finish()
        if frame == "body" and ctx.body_axes == "flu":
            # FLU (x fwd, y left, z up) -> RFU (x right, y fwd, z up): x_r = -y_f, y_r = x_f
            neg = Profile(-prof[1].constant,
                          tuple(Sinusoid(-s.amplitude, s.omega, s.phase) for s in prof[1].sines))
            prof = [neg, prof[0], prof[2]]
        accel = tuple(prof)
        wmax = max([s.omega for pr in list(euler_rates) + list(accel) for s in pr.sines] or [0.0])
        body = frame == "body" and any(pr.constant or pr.sines for pr in accel)
        limit = MAX_BODY_ACCEL_CYCLES if body else MAX_CYCLES_PER_SEGMENT
        if wmax * duration / (2 * math.pi) > limit:
            raise InputError(f.sub(DURATION.key), f"segment holds more than {limit} oscillation "
                             "cycles (split it into several segments)", f.raw(DURATION.key))
        return cls(**ctx.common, duration=duration, euler_rates=euler_rates, accel_frame=frame,
                   accel=accel)

    def pieces(self, state, gravity_model):
        if self.transition is not None:
            return self._smooth_pieces(state)
        pc = EulerPiece(self.duration, state.euler, self.euler_rates, "custom")
        pc.velocity_model = self._velocity(pc, state.v_n, self.accel)
        return [pc]

    def _velocity(self, pc, v0, accel):
        if all(pr.constant == 0.0 and not pr.sines for pr in accel):
            return ConstVelocity(v0)
        if self.accel_frame == "nav":
            return NavAccelVelocity(v0, accel)
        return BodyAccelVelocity(v0, accel, pc)

    def _smooth_pieces(self, state):
        pieces, euler, v_n = [], state.euler, state.v_n
        for sp in fade_spans(self.duration, self.transition):
            pc = EulerPiece(sp[0], euler, tuple(faded(p, sp) for p in self.euler_rates),
                            f"custom {sp[1] or ''}".strip())
            pc.blended = True
            pc.velocity_model = self._velocity(pc, v_n, tuple(faded(p, sp) for p in self.accel))
            euler, v_n = pc.end_euler(), pc.end_velocity()
            pieces.append(pc)
        return pieces
