"""
What several segment types share: the start state, quantities with their YAML keys and
bounds, profile / duration / frequency parsing, the oscillation-cycle limits and the
"along the nose, level" start check of vehicle manoeuvres, and the blends of smooth joins
(:func:`ramp`, :func:`fade_spans`, :func:`faded`, :func:`euler_chain`).
"""

import math
from dataclasses import dataclass

import numpy as np

from ..fields import DEG, Fields, to_float
from ..motion import (EulerPiece, Profile, Sinusoid, enveloped_profile, shift_profile,
                      step_profile)
from ..rotation import nose_n
from ..validation import InputError
from .base import meta

#: An oscillating segment may hold at most this many cycles (bounds time and memory).
MAX_CYCLES_PER_SEGMENT = 1_000_000
#: Physical plausibility of the motion anywhere on the run (checked piece by piece when the
#: trajectory is built): a value beyond one is a typo or a units slip, not a vehicle.  Body
#: rate 20000 deg/s (55 rev/s, a spinning projectile), acceleration 2e4 m/s^2 (2000 g),
#: speed 1e4 m/s, ellipsoidal height [-1e4, 1e5] m (where normal gravity holds).
PLAUSIBLE = {"body_rate_dps": 20000.0, "accel_mps2": 2e4, "speed_mps": 1e4,
             "h_m": (-1e4, 1e5)}
#: Body-frame accelerations (paddling, custom) are integrated numerically with the position,
#: at a cost per oscillation cycle: their cycle count is capped lower.
MAX_BODY_ACCEL_CYCLES = 20_000

#: The zero profile.
ZERO = Profile()


def const(c):
    """The constant profile ``c``."""
    return Profile(constant=float(c))


class State:
    """
    The state a segment starts from.

    Attributes
    ----------
    euler : tuple of float
        (psi, theta, gamma) [rad], the paper's 3-1-2 angles (eq. 12).
    v_n : (3,) ndarray
        ENU velocity [m/s].
    lat, lon : float
        Geodetic latitude and longitude [rad].
    h : float
        Ellipsoidal height [m].
    """

    def __init__(self, euler, v_n, lat, lon, h):
        self.euler = tuple(float(x) for x in euler)
        self.v_n = np.asarray(v_n, dtype=float)
        self.lat, self.lon, self.h = float(lat), float(lon), float(h)


@dataclass(frozen=True)
class Quantity:
    """
    A number read from one YAML key: its bounds (in the YAML unit) and the factor that
    takes it to SI.

    Attributes
    ----------
    key : str
        YAML key, unit in its name (``bank_deg``).
    unit : str
        SI unit of the parsed value.
    lo, hi : float or None
        Bounds of the typed value; ``lo_open`` / ``hi_open`` exclude the end.
    scale : float
        YAML unit -> SI (``DEG`` for degrees).
    """

    key: str
    unit: str
    lo: float = None
    hi: float = None
    lo_open: bool = False
    hi_open: bool = False
    scale: float = 1.0

    @property
    def bounds(self):
        """The interval as text, ``(-90, 90)``."""
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return (f"{'(' if self.lo_open or self.lo is None else '['}{lo}, "
                f"{hi}{')' if self.hi_open or self.hi is None else ']'}")

    def meta(self, *others):
        """
        Field metadata (:func:`~trajgen_ros.core.segments.base.meta`) of a field read
        from this key, or from one of this and ``others``.
        """
        qs = (self,) + others
        return meta(self.unit, [q.key for q in qs], ", ".join(f"{q.key} in {q.bounds}" for q in qs))

    def read(self, f, *, required=True):
        """The value in SI from mapping reader ``f`` (``None`` if absent and optional)."""
        x = f.number(self.key, required=required, lo=self.lo, hi=self.hi,
                     lo_open=self.lo_open, hi_open=self.hi_open)
        return None if x is None else x * self.scale


#: A segment's duration [s].
DURATION = Quantity("duration_s", "s", lo=0.0, lo_open=True, hi=1e7)
#: A heading change [rad] (turn, flat_turn).
HEADING_CHANGE = Quantity("heading_change_deg", "rad", lo=0, lo_open=True, hi=36000, scale=DEG)
#: An oscillation's angular frequency, typed as rad/s or Hz.
OMEGA = Quantity("omega_rad_s", "rad/s", lo=0.0, lo_open=True, hi=1e5)
FREQUENCY = Quantity("frequency_hz", "Hz", lo=0.0, lo_open=True, hi=1e5)


def read_omega(f):
    """Angular frequency [rad/s] from exactly one of ``omega_rad_s`` and ``frequency_hz``."""
    which = f.one_of((OMEGA.key, FREQUENCY.key))
    w = (OMEGA if which == OMEGA.key else FREQUENCY).read(f)
    return w * 2 * math.pi if which == FREQUENCY.key else w


def require_nonzero(f, key, value, message="must be non-zero"):
    """Refuse a parsed ``value`` of 0 for ``key``."""
    if value == 0.0:
        raise InputError(f.sub(key), message, f.raw(key))


def check_cycles(f, omega, duration, limit):
    """Refuse more than ``limit`` oscillation cycles ``omega * duration / 2 pi``."""
    cycles = omega * duration / (2 * math.pi)
    if cycles > limit:
        raise InputError(f.sub(DURATION.key), f"segment holds {cycles:.3g} oscillation cycles, "
                         f"more than {limit} (split it into several segments)",
                         f.raw(DURATION.key))


#: Plausibility bounds of a custom profile's peak (|constant| + sum of |amplitudes|), SI:
#: Euler rates up to 10 000 deg/s (28 rev/s), accelerations up to 1e4 m/s^2 (~1000 g).
MAX_PROFILE_RATE = 10_000.0 * DEG
MAX_PROFILE_ACCEL = 1e4


def parse_profile(f, key, scale, *, peak_max=None, unit=""):
    """
    A :class:`~trajgen_ros.core.motion.Profile` from ``f[key]``: a number, or
    ``{constant: c, sines: [{amplitude, frequency_hz | omega_rad_s, phase_deg}]}``,
    amplitudes and constant times ``scale`` (to SI); its peak ``|c| + sum |amplitude|`` at
    most ``peak_max`` (SI) when given -- an implausible profile is refused before it costs
    minutes of generation.
    """
    profile = _parse_profile(f, key, scale)
    peak = abs(profile.constant) + sum(abs(s.amplitude) for s in profile.sines)
    if peak_max is not None and peak > peak_max:
        raise InputError(f.sub(key), f"peak |constant| + sum |amplitude| is "
                         f"{peak / scale:.6g} {unit}, above the plausible "
                         f"{peak_max / scale:.6g} {unit}", f.raw(key))
    return profile


def _parse_profile(f, key, scale):
    raw = f.raw(key)
    if raw is None:
        return Profile()
    if not isinstance(raw, dict):
        return Profile(constant=to_float(raw, f.sub(key)) * scale)
    g = Fields(raw, f.sub(key))
    c = g.number("constant", 0.0)
    sines_raw = g.raw("sines", [])
    if not isinstance(sines_raw, list):
        raise InputError(g.sub("sines"), "must be a list", sines_raw)
    sines = []
    for i, s in enumerate(sines_raw):
        h = Fields(s, f"{g.sub('sines')}[{i}]")
        amp = h.number("amplitude", required=True)
        which = h.one_of(("frequency_hz", "omega_rad_s"))
        w = h.number(which, lo=0.0, lo_open=True, hi=1e5)
        if which == "frequency_hz":
            w *= 2 * math.pi
        phase = h.number("phase_deg", 0.0) * DEG
        h.finish()
        sines.append(Sinusoid(amp * scale, w, phase))
    g.finish()
    return Profile(constant=c * scale, sines=tuple(sines))


def nose_start(state, path, *, moving=None, level=None):
    """
    Check that a vehicle manoeuvre may start from ``state``: velocity along the nose (no
    sideslip), and optionally forward speed and one Euler angle at zero.

    Parameters
    ----------
    state : State
    path : str
        The segment's field path, for errors.
    moving : (str, str), optional
        ``(what, why)``: demand speed > 0, saying what needs it and why.
    level : (int, str), optional
        ``(axis, message)``: demand ``state.euler[axis] == 0`` (within 1e-9 rad).

    Returns
    -------
    speed : float
        Speed along the nose [m/s].
    perp : (3,) ndarray
        The velocity across the nose [m/s] (at rounding level), kept as it is.
    """
    psi, theta, _ = state.euler
    nose = nose_n(psi, theta)
    speed = float(nose @ state.v_n)
    perp = state.v_n - speed * nose
    if np.linalg.norm(perp) > 1e-6 * (1.0 + abs(speed)):
        raise InputError(path, "needs the velocity along the nose at its start (no sideslip); "
                         "the previous segment leaves a sideways velocity of "
                         f"{np.linalg.norm(perp):.3g} m/s", None, show_value=False)
    if moving is not None and speed <= 0.0:
        what, why = moving
        raise InputError(path, f"{what} needs forward speed > 0 at its start ({why}); "
                         "speed [m/s]", round(speed, 9))
    if level is not None:
        axis, message = level
        if abs(state.euler[axis]) > 1e-9:
            raise InputError(path, message, round(math.degrees(state.euler[axis]), 9))
    return speed, perp


# --------------------------------------------------------------------------- smooth joins

def ramp(rate, span, transition):
    """
    A rate ramped from 0 to ``rate``, held and ramped back to 0 (smooth steps,
    :func:`~trajgen_ros.core.motion.step_profile`) that integrates to ``rate * span``
    exactly, as the same rate held for ``span`` seconds would.

    Each ramp lasts ``tr = min(transition, span)`` and integrates to ``rate tr / 2``, so the
    hold lasts ``span - tr`` and the whole ``span + tr``.

    Parameters
    ----------
    rate : float
        Full rate (SI).
    span : float
        Duration at full rate of the instant equivalent [s], > 0.
    transition : float
        Longest ramp [s], > 0.

    Returns
    -------
    list of (float, Profile, str)
        ``(duration, profile, part)`` of the ``ramp-up``, the ``hold`` (left out when
        empty) and the ``ramp-down``.
    """
    tr = min(float(transition), float(span))
    out = [(tr, step_profile(0.0, rate, tr), "ramp-up")]
    if span - tr > 0.0:
        out.append((span - tr, const(rate), "hold"))
    out.append((tr, step_profile(rate, 0.0, tr), "ramp-down"))
    return out


def fade_spans(duration, transition):
    """
    Spans of a motion faded in and out within ``duration``: ``(T, fade, shift)`` with
    ``fade`` "fade-in", None (full motion) or "fade-out" and ``shift`` the span's start in the
    segment [s].  The fades last ``min(transition, duration / 2)``.
    """
    tr = min(float(transition), 0.5 * float(duration))
    spans = [(tr, "fade-in", 0.0)]
    if duration - 2.0 * tr > 0.0:
        spans.append((duration - 2.0 * tr, None, tr))
    spans.append((tr, "fade-out", duration - tr))
    return spans


def faded(profile, span):
    """
    ``profile`` (a function of the segment's time) over one span of :func:`fade_spans`,
    in the span's own time: shifted to its start and, in a fade, times the smooth step
    (:func:`~trajgen_ros.core.motion.enveloped_profile`; exact closed forms kept).
    """
    T, fade, shift = span
    p = shift_profile(profile, shift) if shift else profile
    if fade is None or (p.constant == 0.0 and not p.sines):
        return p
    return enveloped_profile(p, T, fade == "fade-in")


def euler_chain(euler0, parts, label):
    """
    Euler pieces one after the other, each starting at the closed-form end angles of the
    one before.

    Parameters
    ----------
    euler0 : (3,) start angles [rad].
    parts : list of (float, (Profile, Profile, Profile), str)
        Duration [s], (yaw, pitch, roll) rate profiles and the part's name.
    label : str
        Prefix of the pieces' labels.
    """
    pieces, angles = [], tuple(euler0)
    for T, profiles, part in parts:
        pc = EulerPiece(T, angles, profiles, f"{label} {part}".strip())
        pc.blended = True
        pieces.append(pc)
        angles = pc.end_euler()
    return pieces
