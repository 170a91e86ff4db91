"""
Vibration of the IMU on its mount: a sum of sinusoids per axis, linear and angular.

The IMU frame ``s`` moves relative to its nominal mounting frame ``m`` (imu_link as the
``imu_mount`` places it): a displacement ``d(t)`` [m] and a rotation vector ``theta(t)``
[rad], both resolved in ``m`` axes, each component a sum of ``A sin(omega t + phi)``
(``t`` from the scenario start).  Then (:mod:`.sensor`)

    r(t) = r_0 + C_m^b d(t),        C_s^m(t) = exp([theta(t) x])                  (V1)
    omega_ms^s = J_r(theta) theta',
    J_r(theta) = I - (1 - cos|theta|)/|theta|^2 [theta x]
                   + (|theta| - sin|theta|)/|theta|^3 [theta x]^2                  (V2)

(V2) is the rotation-vector kinematics of Bortz 1971 in closed form (the right Jacobian of
SO(3); Savage 1998 part 1 eq. 7 is its inverse).  Rotation-vector vibration about x and y
of equal amplitude ``a`` and frequency, 90 deg apart, ``theta = a (cos Wt, sin Wt, 0)``, is
exactly the classical coning motion of :mod:`.coning` (attitude ``q = [cos a/2,
sin a/2 cos Wt, sin a/2 sin Wt, 0]``).

Two sources, one model:

``sinusoidal``
    listed lines, per axis and kind: ``{axis: x|y|z, kind: linear|angular,
    frequency_hz, amplitude_m | amplitude_deg | amplitude_rad, phase_deg}``.
``random``
    band-limited random vibration from a one-sided PSD, flat over ``[f_lo_hz, f_hi_hz]``:
    ``linear_psd_g2_hz`` (acceleration, g^2/Hz, g = 9.80665 m/s^2) and ``angular_psd_rad2_s2_hz``
    (angular rate, (rad/s)^2/Hz), per axis (3 values).  Discretization: a random-phase
    multisine on the grid ``f_j = f_lo + (j + 1/2) df`` inside the band (``df =
    resolution_hz``), line amplitude ``sqrt(2 S df)`` of the acceleration (rate), so that
    ``A^2 / 2 = S df`` (the power in each grid cell); displacement (angle) amplitudes are
    that over ``omega^2`` (``omega``); phases uniform in [0, 2 pi), drawn from the run seed on a
    stream of their own (``SeedSequence([seed, VIBRATION_STREAM])``: the IMU error streams
    are untouched).  The realization is then a deterministic sum of sinusoids: its
    increments are exact for it, like the sinusoidal part's.  It repeats after ``1 / df``
    seconds; its PSD estimated over a window ``T`` resolves ``df`` only for ``T > 1/df``.
"""

import math
from dataclasses import dataclass

import numpy as np

from .ddouble import two_prod, two_sum
from .fields import DEG, Fields
from .validation import InputError

__all__ = ["G0", "MAX_LINES", "VIBRATION_STREAM", "Vibration", "parse_vibration"]

#: Standard gravity [m/s^2] of the ``g^2/Hz`` unit.
G0 = 9.80665
#: The seed-sequence key of the random vibration's own stream.
VIBRATION_STREAM = 0x76696272
#: Most sinusoids of one vibration (every axis and kind together).
MAX_LINES = 20000
#: Largest amplitude of a linear [m] and of an angular [rad] line, and of the sum of the
#: random part's line amplitudes per axis (its peak, whatever the phases).
MAX_LINEAR_M = 0.1
MAX_ANGULAR_RAD = 10.0 * DEG
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Vibration:
    """
    The vibration as sinusoid arrays (one row per line).

    Attributes
    ----------
    kind : (L,) int, 0 linear, 1 angular.
    axis : (L,) int, 0..2 (m axes, FLU labels of imu_link).
    amplitude : (L,) [m] or [rad].
    omega : (L,) [rad/s].
    phase : (L,) [rad].
    """

    kind: np.ndarray
    axis: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    @property
    def max_omega(self):
        """The largest line frequency [rad/s] (0 without lines)."""
        return float(self.omega.max()) if len(self.omega) else 0.0

    @property
    def angular(self):
        """True when any line is angular."""
        return bool(np.any(self.kind == 1))

    @property
    def linear(self):
        """True when any line is linear."""
        return bool(np.any(self.kind == 0))

    def evaluate(self, t_hi, t_lo=None, *, chunk=1 << 20):
        """
        Displacement and rotation vector with their derivatives at times ``t_hi + t_lo``
        [s] from the scenario start, phases in double-double.

        Returns
        -------
        d, d1, d2 : (N, 3) displacement [m], velocity [m/s], acceleration [m/s^2] (m axes)
        th, th1 : (N, 3) rotation vector [rad] and its rate [rad/s] (m axes)
        """
        t_hi = np.atleast_1d(np.asarray(t_hi, dtype=float))
        t_lo = np.zeros_like(t_hi) if t_lo is None else np.asarray(t_lo, dtype=float)
        n = len(t_hi)
        out = [np.zeros((n, 3)) for _ in range(5)]
        # rows at a time so that rows x lines stays near ``chunk`` (memory); each row's sum
        # runs over its lines in the same order whatever the rows with it (the line sums
        # are explicit, not a BLAS product), so a value does not depend on the batch
        rows = max(1, chunk // max(1, len(self.omega)))
        for r0 in range(0, n, rows):
            sl = slice(r0, r0 + rows)
            th, tl = t_hi[sl, None], t_lo[sl, None]
            for kind, names in ((0, (0, 1, 2)), (1, (3, 4))):
                for ax in range(3):
                    lines = np.flatnonzero((self.kind == kind) & (self.axis == ax))
                    if not len(lines):
                        continue
                    a, w, ph = self.amplitude[lines], self.omega[lines], self.phase[lines]
                    hi, lo = two_prod(w[None, :], th)
                    hi, e = two_sum(hi, ph[None, :])
                    lo = lo + e + w[None, :] * tl
                    s, c = np.sin(hi), np.cos(hi)
                    sn, cs = s + lo * c, c - lo * s
                    out[names[0]][sl, ax] = np.sum(sn * a, axis=1)
                    out[names[1]][sl, ax] = np.sum(cs * (a * w), axis=1)
                    if kind == 0:
                        out[names[2]][sl, ax] = -np.sum(sn * (a * w * w), axis=1)
        return tuple(out)


def _lines(kind, axis, amplitude, omega, phase):
    return (np.asarray(kind, dtype=np.int64), np.asarray(axis, dtype=np.int64),
            np.asarray(amplitude, dtype=float), np.asarray(omega, dtype=float),
            np.asarray(phase, dtype=float))


def _parse_sine(raw, path):
    f = Fields(raw, path)
    axis = f.choice("axis", tuple(_AXES), None)              # required: None is refused
    kind = f.choice("kind", ("linear", "angular"), None)
    freq = f.number("frequency_hz", lo=0.0, hi=1000.0, lo_open=True, required=True)
    phase = f.number("phase_deg", 0.0, lo=-360.0, hi=360.0) * DEG
    if kind == "linear":
        amp = f.number("amplitude_m", lo=0.0, hi=MAX_LINEAR_M, required=True)
    else:
        keys = [k for k in ("amplitude_deg", "amplitude_rad") if f.has(k)]
        if len(keys) != 1:
            raise InputError(f"{path}", "an angular line needs one of amplitude_deg, "
                             "amplitude_rad", keys)
        amp = (f.number("amplitude_deg", lo=0.0, hi=MAX_ANGULAR_RAD / DEG) * DEG
               if keys[0] == "amplitude_deg"
               else f.number("amplitude_rad", lo=0.0, hi=MAX_ANGULAR_RAD))
    f.finish()
    return 0 if kind == "linear" else 1, _AXES[axis], amp, 2.0 * math.pi * freq, phase


def _per_axis(f, key, hi):
    v = f.vector(key, (0.0, 0.0, 0.0))
    for i, x in enumerate(v):
        if not (math.isfinite(x) and 0.0 <= x <= hi):
            raise InputError(f"{f.sub(key)}[{i}]", f"must be in [0, {hi:g}]", f.data[key][i])
    return v


def _parse_random(raw, path, seed):
    f = Fields(raw, path)
    f_lo = f.number("f_lo_hz", lo=0.0, hi=1000.0, lo_open=True, required=True)
    f_hi = f.number("f_hi_hz", lo=0.0, hi=1000.0, lo_open=True, required=True)
    if not f_hi > f_lo:
        raise InputError(f"{path}.f_hi_hz", f"must be above f_lo_hz = {f_lo:g}",
                         raw.get("f_hi_hz"))
    df = f.number("resolution_hz", 0.05, lo=1e-4, hi=f_hi - f_lo)
    lin = _per_axis(f, "linear_psd_g2_hz", 10.0)
    ang = _per_axis(f, "angular_psd_rad2_s2_hz", 1.0)
    f.finish()
    n = int(math.floor((f_hi - f_lo) / df * (1 + 1e-12)))
    freqs = f_lo + (np.arange(n) + 0.5) * df
    w = 2.0 * math.pi * freqs
    cells = [(0, ax, lin[ax]) for ax in range(3) if lin[ax] > 0] + \
        [(1, ax, ang[ax]) for ax in range(3) if ang[ax] > 0]
    if n * len(cells) > MAX_LINES:
        raise InputError(f"{path}.resolution_hz", f"gives {n * len(cells)} lines, more than "
                         f"{MAX_LINES}: widen it or narrow the band", raw.get("resolution_hz",
                                                                             0.05))
    for kind, ax, psd in cells:     # the peak can reach the sum of the line amplitudes
        amp = (np.sqrt(2.0 * psd * G0 ** 2 * df) / w ** 2 if kind == 0
               else np.sqrt(2.0 * psd * df) / w)
        cap = MAX_LINEAR_M if kind == 0 else MAX_ANGULAR_RAD
        if amp.sum() > cap:
            key = "linear_psd_g2_hz" if kind == 0 else "angular_psd_rad2_s2_hz"
            what = (f"{amp.sum():.3g} m of displacement" if kind == 0
                    else f"{amp.sum() / DEG:.3g} deg of rotation")
            raise InputError(f"{path}.{key}[{ax}]",
                             f"over [{f_lo:g}, {f_hi:g}] Hz gives up to {what} (the sum of its "
                             f"line amplitudes; at most {cap:g} m, {MAX_ANGULAR_RAD / DEG:g} "
                             "deg, as a sinusoidal line): lower it or raise f_lo_hz",
                             f.data[key][ax])
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed),
                                                                      VIBRATION_STREAM])))
    kinds, axes, amps, omegas, phases = [], [], [], [], []
    for kind, ax, psd in cells:     # drawn in a fixed order: linear x, y, z, angular x, y, z
        ph = rng.uniform(0.0, 2.0 * math.pi, size=n)
        if kind == 0:
            amp = np.sqrt(2.0 * psd * G0 ** 2 * df) / w ** 2     # acceleration -> m
        else:
            amp = np.sqrt(2.0 * psd * df) / w                   # rate -> rad
        kinds.append(np.full(n, kind))
        axes.append(np.full(n, ax))
        amps.append(amp)
        omegas.append(w)
        phases.append(ph)
    if not kinds:
        return _lines([], [], [], [], [])
    return _lines(*(np.concatenate(x) for x in (kinds, axes, amps, omegas, phases)))


def parse_vibration(raw, *, seed=0, field="vibration"):
    """
    The ``vibration:`` section (``sinusoidal:`` list, ``random:`` mapping), or None.

    Parameters
    ----------
    raw : dict or None
    seed : int
        The run seed (the random part's phases, :data:`VIBRATION_STREAM`).

    Raises
    ------
    InputError
        A bad key or value, naming its field path.
    """
    if raw is None:
        return None
    f = Fields(raw, field)
    sines = f.raw("sinusoidal", [])
    rnd = f.raw("random", None)
    f.finish()
    if not isinstance(sines, list):
        raise InputError(f"{field}.sinusoidal", "must be a list of lines", sines)
    parts = [_parse_sine(s, f"{field}.sinusoidal[{i}]") for i, s in enumerate(sines)]
    lines = _lines(*zip(*parts)) if parts else _lines([], [], [], [], [])
    if rnd is not None:
        r = _parse_random(rnd, f"{field}.random", seed)
        lines = tuple(np.concatenate([a, b]) for a, b in zip(lines, r))
    if len(lines[0]) > MAX_LINES:
        raise InputError(field, f"more than {MAX_LINES} lines", len(lines[0]))
    return Vibration(*lines)


def check_vibration(raw, field="vibration"):
    """Validate a ``vibration:`` section without building its random part's lines."""
    if raw is None:
        return
    parse_vibration(raw, seed=0, field=field)

