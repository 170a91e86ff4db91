"""``type: turn`` -- coordinated turn: roll-in, constant bank, roll-out (paper eq. 3-5)."""

import math
from dataclasses import dataclass, field

from .. import earth
from ..fields import DEG
from ..motion import EulerPiece, NoseVelocity
from ..validation import InputError
from .base import Segment, register
from .common import (DURATION, HEADING_CHANGE, PLAUSIBLE, ZERO, Quantity, const, euler_chain,
                     nose_start, ramp, require_nonzero)

BANK = Quantity("bank_deg", "rad", lo=-90, hi=90, lo_open=True, hi_open=True, scale=DEG)
ROLL_RATE = Quantity("roll_rate_dps", "rad/s", lo=0, lo_open=True, hi=3600, scale=DEG)
TURN_DURATION = Quantity("turn_duration_s", "s", lo=DURATION.lo, lo_open=True, hi=DURATION.hi)


@register
@dataclass(frozen=True, kw_only=True)
class Turn(Segment):
    """
    Coordinated turn at constant speed and pitch: roll to ``bank`` at ``roll_rate``
    (eq. 3), turn at ``psi' = -g tan(bank) / V`` (eq. 4), roll back level (eq. 5).

    Starts wings level with the velocity along the nose and speed V > 0.  Exactly one of
    ``heading_change`` and ``turn_duration`` is set; the other follows from the start state.

    With smooth joins each rate is ramped in and out by smooth steps
    (:func:`~.common.ramp`): the roll rate in both rolls (ramps of ``min(transition,
    |bank| / roll_rate)``), so the bank is still exactly ``bank``; then, at constant bank,
    the yaw rate from 0 to ``psi'`` and back (ramps of ``tr = min(transition, T)``, ``T``
    the instant time in the bank), the constant-rate part lasting ``T - tr``, so the
    heading change is still exactly ``psi' T`` (``heading_change``, or ``psi'
    turn_duration``).  Roll and yaw never change together, as in the instant turn: the
    body rate keeps its axis within every piece.

    Attributes
    ----------
    bank : float
        [rad], YAML ``bank_deg`` in (-90, 90), non-zero; positive = right wing down,
        turning right.
    roll_rate : float
        [rad/s], YAML ``roll_rate_dps`` in (0, 3600].
    heading_change : float or None
        Magnitude of the heading change in the bank [rad], YAML ``heading_change_deg``
        in (0, 36000].
    turn_duration : float or None
        Time in the bank [s], YAML ``turn_duration_s`` in (0, 1e7].
    """

    type = "turn"

    bank: float = field(metadata=BANK.meta())
    roll_rate: float = field(metadata=ROLL_RATE.meta())
    heading_change: float = field(default=None, metadata=HEADING_CHANGE.meta())
    turn_duration: float = field(default=None, metadata=TURN_DURATION.meta())

    @classmethod
    def parse(cls, f, ctx):
        bank = BANK.read(f)
        require_nonzero(f, BANK.key, bank, "must be non-zero (use flat_turn for a yaw-only turn)")
        roll_rate = ROLL_RATE.read(f)
        which = f.one_of((HEADING_CHANGE.key, TURN_DURATION.key))
        if which == HEADING_CHANGE.key:
            return cls(**ctx.common, bank=bank, roll_rate=roll_rate,
                       heading_change=HEADING_CHANGE.read(f))
        return cls(**ctx.common, bank=bank, roll_rate=roll_rate,
                   turn_duration=TURN_DURATION.read(f))

    def pieces(self, state, gravity_model):
        speed, perp = nose_start(
            state, self.path,
            moving=("a turn", "psi' = g tan(bank) / V is undefined at V = 0"),
            level=(2, "a turn must start wings level; roll at its start [deg] is"))
        psi0, th0, _ = state.euler
        bank, rate = self.bank, self.roll_rate
        g = float(earth.gravity_magnitude(state.lat, state.h, gravity_model))
        psi_dot = -g * math.tan(bank) / speed  # (eq. 4, sign: turn toward the lowered wing)
        bound = PLAUSIBLE["body_rate_dps"]
        if abs(psi_dot) / DEG > bound:
            raise InputError(f"{self.path}.{BANK.key}", f"at {speed:.3g} m/s this bank turns at "
                             f"g tan(bank) / V = {abs(psi_dot) / DEG:.3g} deg/s, above the "
                             f"plausibility bound {bound:g} deg/s (README, 'Scenario "
                             "reference')", self.bank / DEG)
        t_roll = abs(bank) / rate
        t_turn = self.turn_duration
        if t_turn is None:
            t_turn = self.heading_change / abs(psi_dot)
        sgn = math.copysign(1.0, bank)
        if self.transition is not None:
            return self._smooth_pieces(state, speed, perp, psi_dot)
        pieces = []
        roll_in = EulerPiece(t_roll, (psi0, th0, 0.0), (ZERO, ZERO, const(sgn * rate)), "roll-in")
        pieces.append(roll_in)  # (eq. 3)
        turn = EulerPiece(t_turn, (psi0, th0, bank), (const(psi_dot), ZERO, ZERO), "bank")
        pieces.append(turn)  # (eq. 4)
        psi1 = psi0 + psi_dot * t_turn
        roll_out = EulerPiece(t_roll, (psi1, th0, bank), (ZERO, ZERO, const(-sgn * rate)),
                              "roll-out")
        pieces.append(roll_out)  # (eq. 5)
        for pc in pieces:
            pc.velocity_model = NoseVelocity(speed, 0.0, perp)
        return pieces

    def _smooth_pieces(self, state, speed, perp, psi_dot):
        span = abs(self.bank) / self.roll_rate
        sgn = math.copysign(1.0, self.bank)
        if self.turn_duration is not None:
            t_turn = self.turn_duration
        else:
            t_turn = self.heading_change / abs(psi_dot)
        parts = [(T, (ZERO, ZERO, p), f"roll-in {part}")
                 for T, p, part in ramp(sgn * self.roll_rate, span, self.transition)]  # (eq. 3)
        parts += [(T, (p, ZERO, ZERO), "bank" if part == "hold" else f"bank yaw {part}")
                  for T, p, part in ramp(psi_dot, t_turn, self.transition)]  # (eq. 4)
        parts += [(T, (ZERO, ZERO, p), f"roll-out {part}")
                  for T, p, part in ramp(-sgn * self.roll_rate, span, self.transition)]  # (eq. 5)
        pieces = euler_chain(state.euler, parts, "")
        for pc in pieces:
            pc.velocity_model = NoseVelocity(speed, 0.0, perp)
        return pieces
