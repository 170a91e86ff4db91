"""
Motion segments of the seed paper as smooth *pieces* of a trajectory.

Every scenario segment (:mod:`~trajgen_ros.core.segments`) expands into one or more
pieces, each smooth on its interval (a turn is three: roll-in, constant bank, roll-out).
A piece gives, at local time ``tau`` in ``[0, T]`` (vectorized, shape (N,)):

- ``attitude(tau) -> (mat_bn, omega_nb_b)``: C_n^b (ENU -> RFU body), shape (N, 3, 3), and
  the body rate relative to the navigation frame in RFU [rad/s], (N, 3);
- ``velocity(tau) -> (v_n, a_n)``: ENU velocity [m/s] and its time derivative [m/s^2].

Attitude pieces are either Euler pieces (the paper's 3-1-2 angles with rates written as a
constant plus sinusoids, integrated in closed form) or classical coning (closed-form
quaternion).  Velocity is along the nose for vehicle segments (no sideslip), constant in
the navigation frame, or the integral of a body- or navigation-frame acceleration profile.
Closed form is used wherever it exists; the integral of a body-frame acceleration is
computed from Chebyshev interpolants of the navigation-frame acceleration on short cells
(relative error ~1e-16).
"""

import math
from dataclasses import dataclass

import numpy as np

from . import chebyshev
from .ddouble import two_prod, two_sum
from .rotation import (mat_bn_from_euler, omega_nb_b_from_euler_rates, quat_to_mat,
                       euler_from_mat_bn)


def _phase(s, tau, tau_lo):
    """``omega (tau + tau_lo) + phase`` as a (hi, lo) pair, to double-double accuracy."""
    hi, lo = two_prod(s.omega, tau)
    hi, e = two_sum(hi, s.phase)
    return hi, lo + e + s.omega * tau_lo


@dataclass(frozen=True)
class Sinusoid:
    """``amplitude * sin(omega * tau + phase)`` (SI units, tau from segment start)."""

    amplitude: float
    omega: float  #: [rad/s]
    phase: float  #: [rad]


@dataclass(frozen=True)
class Profile:
    """A constant plus sinusoids, as a function of segment time."""

    constant: float = 0.0
    sines: tuple = ()


@dataclass(frozen=True)
class StepProfile(Profile):
    """
    The smooth step ``r0 + (r1 - r0) E(tau / T)`` of :func:`step_profile`: ``constant``
    and ``sines`` hold its closed form (integrals, bandwidth), while its value is computed
    as ``E(x) = sin^4(pi x / 2) (2 + cos(pi x))`` (``int sin^3 = 4 sin^4(y/2) (2 + cos y) / 3``)
    from the nearer end, so that near its flat ends it rounds relative to its distance from
    the end value instead of to its amplitude (the cosine sum cancels there).
    """

    r0: float = 0.0
    r1: float = 0.0
    T: float = 1.0


def _step_value(p, tau, tau_lo):
    x = tau / p.T if tau_lo is None else tau / p.T + tau_lo / p.T
    d = p.r1 - p.r0
    near = np.where(x <= 0.5, x, 1.0 - x)
    e = np.sin(0.5 * math.pi * near) ** 4 * (2.0 + np.cos(math.pi * near))
    return np.where(x <= 0.5, p.r0 + d * e, p.r1 - d * e)


def _sin(s, tau, tau_lo):
    if tau_lo is None:
        return np.sin(s.omega * tau + s.phase)
    hi, lo = _phase(s, tau, tau_lo)
    return np.sin(hi) + lo * np.cos(hi)


def _cos(s, tau, tau_lo):
    if tau_lo is None:
        return np.cos(s.omega * tau + s.phase)
    hi, lo = _phase(s, tau, tau_lo)
    return np.cos(hi) - lo * np.sin(hi)


def profile_value(p, tau, tau_lo=None):
    """
    Value of a :class:`Profile` at ``tau``.

    ``tau_lo`` (optional, same shape): a small correction to ``tau`` (the time is
    ``tau + tau_lo``); the sinusoids' phases are then formed in double-double, so a node
    time known to better than its own rounding keeps that accuracy.
    """
    if isinstance(p, StepProfile):
        return _step_value(p, np.asarray(tau, dtype=float), tau_lo)
    out = np.full_like(tau, p.constant, dtype=float)
    for s in p.sines:
        out = out + s.amplitude * _sin(s, tau, tau_lo)
    return out


def profile_integral(p, tau, tau_lo=None):
    """Integral of a :class:`Profile` from 0 to ``tau`` (``tau_lo``: :func:`profile_value`)."""
    out = p.constant * tau
    if tau_lo is not None:
        out = out + p.constant * tau_lo
    for s in p.sines:
        out = out + s.amplitude / s.omega * (math.cos(s.phase) - _cos(s, tau, tau_lo))
    return out


def profile_max_omega(p):
    return max([s.omega for s in p.sines] or [0.0])


# --------------------------------------------------------------------------- blends

#: The smooth step ``E(x) = 1/2 - (9/16) cos(pi x) + (1/16) cos(3 pi x)`` on ``x = tau / T``
#: in [0, 1] as (coefficient, multiple of pi / T) of its cosines: ``E' = (3 pi / 4T) sin^3(pi x)``
#: (``sin^3 = (3 sin x - sin 3x) / 4``), so E rises monotonically from 0 to 1 and its
#: first three derivatives vanish at both ends; ``E(x) + E(1 - x) = 1``, hence
#: ``int_0^T E = T / 2``.  A constant plus cosines, so a rate blended with it keeps the
#: closed-form angle of :func:`profile_integral`.
STEP_COSINES = ((-9.0 / 16.0, 1), (1.0 / 16.0, 3))


def step_profile(r0, r1, T):
    """
    A :class:`Profile` going from ``r0`` at ``tau = 0`` to ``r1`` at ``tau = T`` by the smooth
    step :data:`STEP_COSINES`: ``r0 + (r1 - r0) E(tau / T)``; its first three derivatives
    vanish at both ends and its integral over ``[0, T]`` is ``(r0 + r1) T / 2``.
    A :class:`StepProfile` (its value free of the cosines' cancellation at the ends).

    Parameters
    ----------
    r0, r1 : float
        Start and end values (SI).
    T : float
        Duration of the blend [s], > 0.
    """
    d = float(r1) - float(r0)
    nu = math.pi / float(T)
    return StepProfile(constant=0.5 * (float(r0) + float(r1)),
                       sines=tuple(Sinusoid(b * d, k * nu, 0.5 * math.pi)
                                   for b, k in STEP_COSINES),
                       r0=float(r0), r1=float(r1), T=float(T))


def shift_profile(p, dt):
    """The :class:`Profile` ``tau -> p(tau + dt)`` (phases advanced by ``omega dt``, mod 2 pi)."""
    return Profile(p.constant, tuple(Sinusoid(s.amplitude, s.omega,
                                              math.fmod(s.phase + s.omega * dt, 2.0 * math.pi))
                                     for s in p.sines))


def enveloped_profile(p, T, rising):
    """
    ``p(tau) E(tau / T)`` (``rising``) or ``p(tau) (1 - E(tau / T))`` as a :class:`Profile`:
    a constant plus sinusoids times the smooth step is again one (product-to-sum,
    ``sin(w t + f) cos(v t) = (sin((w + v) t + f) + sin((w - v) t + f)) / 2``), so a
    profile faded in or out keeps its closed-form integral.

    Parameters
    ----------
    p : Profile
    T : float
        Duration of the fade [s], > 0.
    rising : bool
        True: from 0 to ``p``; False: from ``p`` to 0.
    """
    nu = math.pi / float(T)               # 1 - E = 1/2 + (9/16) cos - (1/16) cos 3
    cos_terms = [(b if rising else -b, k * nu) for b, k in STEP_COSINES]
    const = 0.5 * p.constant
    sines = [Sinusoid(b * p.constant, w, 0.5 * math.pi) for b, w in cos_terms if p.constant]
    for s in p.sines:
        sines.append(Sinusoid(0.5 * s.amplitude, s.omega, s.phase))
        for b, w in cos_terms:
            half = 0.5 * b * s.amplitude
            sines.append(Sinusoid(half, s.omega + w, s.phase))
            dw = s.omega - w
            if dw > 0.0:
                sines.append(Sinusoid(half, dw, s.phase))
            elif dw < 0.0:    # sin(-u + f) = -sin(u - f)
                sines.append(Sinusoid(-half, -dw, -s.phase))
            else:
                const += half * math.sin(s.phase)
    return Profile(constant=const, sines=tuple(sines))


# --------------------------------------------------------------------------- velocity

class ConstVelocity:
    """Constant ENU velocity."""

    def __init__(self, v0):
        self.v0 = np.asarray(v0, dtype=float)

    def __call__(self, piece, tau, tau_lo=None):
        n = len(tau)
        return np.broadcast_to(self.v0, (n, 3)).copy(), np.zeros((n, 3))

    max_omega = 0.0


class NoseVelocity:
    """
    ``v_n = (V0 + c tau) nose(psi, theta) + v_extra``: motion along the nose (eq. 1-8).

    With ``accel_profile`` (a :class:`Profile`, e.g. a blended acceleration) the speed is
    ``V0 + int_0^tau c(s) ds`` in closed form (:func:`profile_integral`) and ``accel`` is
    ignored.
    """

    def __init__(self, speed0, accel, v_extra=(0.0, 0.0, 0.0), accel_profile=None):
        self.speed0, self.accel = float(speed0), float(accel)
        self.v_extra = np.asarray(v_extra, dtype=float)
        self.accel_profile = accel_profile
        self.max_omega = 0.0 if accel_profile is None else profile_max_omega(accel_profile)

    def __call__(self, piece, tau, tau_lo=None):
        psi, theta, _ = piece.angles(tau, tau_lo)
        psi_d, theta_d, _ = piece.rates(tau, tau_lo)
        sp, cp, st, ct = np.sin(psi), np.cos(psi), np.sin(theta), np.cos(theta)
        nose = np.stack([-sp * ct, cp * ct, st], axis=-1)
        dnose = np.stack([-cp * ct * psi_d + sp * st * theta_d,
                          -sp * ct * psi_d - cp * st * theta_d,
                          ct * theta_d], axis=-1)
        if self.accel_profile is not None:
            speed = self.speed0 + profile_integral(self.accel_profile, tau, tau_lo)
            accel = profile_value(self.accel_profile, tau, tau_lo)[:, None]
            speed = speed[:, None]
            return speed * nose + self.v_extra, accel * nose + speed * dnose
        speed = self.speed0 + self.accel * tau
        if tau_lo is not None:
            speed = speed + self.accel * tau_lo
        speed = speed[:, None]
        return speed * nose + self.v_extra, self.accel * nose + speed * dnose


class NavAccelVelocity:
    """Velocity from a navigation-frame acceleration profile per ENU axis (closed form)."""

    def __init__(self, v0, profiles):
        self.v0 = np.asarray(v0, dtype=float)
        self.profiles = profiles
        self.max_omega = max(profile_max_omega(p) for p in profiles)

    def __call__(self, piece, tau, tau_lo=None):
        a = np.stack([profile_value(p, tau, tau_lo) for p in self.profiles], axis=-1)
        v = self.v0 + np.stack([profile_integral(p, tau, tau_lo) for p in self.profiles], axis=-1)
        return v, a


class BodyAccelVelocity:
    """
    Velocity from a body-frame (RFU) acceleration profile: ``v = v0 + int C_b^n a_b``.

    ``a_n = C_b^n a_b`` is interpolated on cells of half-length at most
    ``CELL_WR / bandwidth`` at ``POINTS`` Chebyshev points (:mod:`.chebyshev`; the first
    neglected coefficient of a sinusoid is then ``2 J_16(1) ~ 1.4e-18`` of its amplitude).  The velocity at any ``tau``
    is the anchor of its cell (``v0`` plus the exact integrals of the interpolants before
    it) plus the exact integral of the cell's interpolant up to ``tau``: one short series
    per evaluation, no quadrature of the attitude.
    """

    POINTS = 16
    CELL_WR = 1.0
    MAX_CELLS = 1_000_000

    def __init__(self, v0, profiles, piece):
        self.v0 = np.asarray(v0, dtype=float)
        self.profiles = profiles
        self.max_omega = max(profile_max_omega(p) for p in profiles)
        w = max(piece.bandwidth() + self.max_omega, 1e-9)
        n_cells = max(1, int(math.ceil(piece.T * w / (2.0 * self.CELL_WR))))
        n_cells = min(n_cells, self.MAX_CELLS)
        self.cell = piece.T / n_cells
        rad = 0.5 * self.cell
        x = chebyshev.nodes(self.POINTS)
        coef = []
        for c in range(0, n_cells, 20000):
            mids = (np.arange(c, min(c + 20000, n_cells)) + 0.5) * self.cell
            a = self.accel_n(piece, (mids[:, None] + rad * x[None, :]).ravel())
            coef.append(chebyshev.fit(a.reshape(len(mids), self.POINTS, 3), self.POINTS))
        self.coef = np.concatenate(coef)
        # exact integral of each cell's interpolant: int_{-1}^{1} T_j = 2 / (1 - j^2), j even
        j = np.arange(self.POINTS)
        w_int = np.where(j % 2 == 0, 2.0 / (1.0 - j * j + (j == 1)), 0.0)
        inc = rad * np.einsum("j,njw->nw", w_int, self.coef)
        self.anchors = np.vstack([np.zeros(3), np.cumsum(inc, axis=0)]) + self.v0

    def accel_n(self, piece, tau, tau_lo=None, mat_bn=None):
        """``C_b^n a_b`` at ``tau`` (``mat_bn``: the piece's attitude there, if known)."""
        a_b = np.stack([profile_value(p, tau, tau_lo) for p in self.profiles], axis=-1)
        if mat_bn is None:
            mat_bn, _ = piece.attitude(tau, tau_lo)
        return np.einsum("nji,nj->ni", mat_bn, a_b)

    def __call__(self, piece, tau, tau_lo=None, mat_bn=None):
        tau = np.asarray(tau, dtype=float)
        n_cells = len(self.coef)
        j = np.clip(np.floor(tau / self.cell).astype(int), 0, n_cells - 1)
        start = j * self.cell
        s = (tau - start) / (0.5 * self.cell) - 1.0
        mean = chebyshev.integrate_points(self.coef, j, np.full_like(s, -1.0), s)
        a = self.accel_n(piece, tau, tau_lo, mat_bn)
        v = self.anchors[j] + (tau - start)[:, None] * mean
        if tau_lo is not None:
            v = v + a * tau_lo[:, None]
        return v, a


# --------------------------------------------------------------------------- pieces

class Piece:
    """Base: a smooth stretch of motion on ``[t0, t0 + T]``."""

    kind = "piece"
    t0 = 0.0
    T = 0.0
    max_omega = 0.0
    velocity_model = None

    def velocity(self, tau, tau_lo=None):
        """``(v_n, a_n)`` at ``tau`` (``tau_lo``: see :func:`profile_value`)."""
        return self.velocity_model(self, np.asarray(tau, dtype=float), tau_lo)

    def kinematics(self, tau, tau_lo=None):
        """
        ``(mat_bn, omega_nb_b, v_n, a_n)`` at ``tau``: :meth:`attitude` and :meth:`velocity`,
        the attitude computed once where the velocity model needs it too.
        """
        tau = np.asarray(tau, dtype=float)
        m, w = self.attitude(tau, tau_lo)
        if isinstance(self.velocity_model, BodyAccelVelocity):
            v, a = self.velocity_model(self, tau, tau_lo, mat_bn=m)
        else:
            v, a = self.velocity(tau, tau_lo)
        return m, w, v, a

    def bandwidth(self):
        """
        A bound [rad/s] on the angular frequencies in the piece's rates and specific
        force (sets the cell length of the exact increments; an underestimate costs
        time there, not accuracy).
        """
        return self.max_omega + getattr(self.velocity_model, "max_omega", 0.0)

    def rate_peak(self):
        """
        A bound [rad/s] on the terms summed into the body rate: its evaluation rounds
        to about ``eps`` times this even where the terms cancel (a smooth step near its
        flat ends), the noise floor the exact increments' convergence check allows.
        """
        return 0.0

    def end_euler(self):
        m, _ = self.attitude(np.array([self.T]))
        return tuple(float(x[0]) for x in euler_from_mat_bn(m))

    def end_velocity(self):
        v, _ = self.velocity(np.array([self.T]))
        return v[0]


class EulerPiece(Piece):
    """
    Attitude by the paper's Euler angles (psi, theta, gamma) whose rates are profiles.
    """

    kind = "euler"

    def __init__(self, T, angles0, rate_profiles, label=""):
        self.T = float(T)
        self.angles0 = tuple(float(a) for a in angles0)
        self.rate_profiles = tuple(rate_profiles)
        self.max_omega = max(profile_max_omega(p) for p in self.rate_profiles)
        self.label = label

    def bandwidth(self):
        """
        Carson's rule: the sinusoids' fastest frequency plus the largest rate of each
        Euler angle (the trigonometric functions of an angle turning at rate ``r``
        oscillate at ``r``), plus the velocity model's own frequencies.
        """
        peak = sum(abs(p.constant) + sum(abs(s.amplitude) for s in p.sines)
                   for p in self.rate_profiles)
        return self.max_omega + peak + getattr(self.velocity_model, "max_omega", 0.0)

    #: True for the pieces of smooth joins (blends of :func:`step_profile` and
    #: :func:`enveloped_profile`, whose terms cancel at their flat ends)
    blended = False

    def rate_peak(self):
        """
        For a :attr:`blended` piece the sum of ``|constant| + sum |amplitude|`` of the rate
        profiles [rad/s], else 0 (the instant pieces keep the relative check alone).
        """
        if not self.blended:
            return 0.0
        return float(sum(abs(p.constant) + sum(abs(s.amplitude) for s in p.sines)
                         for p in self.rate_profiles))

    def angles(self, tau, tau_lo=None):
        return tuple(a0 + profile_integral(p, tau, tau_lo)
                     for a0, p in zip(self.angles0, self.rate_profiles))

    def rates(self, tau, tau_lo=None):
        return tuple(profile_value(p, tau, tau_lo) for p in self.rate_profiles)

    def attitude(self, tau, tau_lo=None):
        tau = np.asarray(tau, dtype=float)
        psi, theta, gamma = self.angles(tau, tau_lo)
        psi_d, theta_d, gamma_d = self.rates(tau, tau_lo)
        mat_bn = mat_bn_from_euler(psi, theta, gamma)  # (eq. 12)
        w = omega_nb_b_from_euler_rates(theta, gamma, psi_d, theta_d, gamma_d)  # (eq. 13)
        return mat_bn, w

    def end_euler(self):
        a = self.angles(np.array([self.T]))
        return tuple(float(x[0]) for x in a)


class ClassicalConingPiece(Piece):
    """
    Classical coning about the body z axis relative to the body attitude at the start.

    Relative to the start attitude the body rotates by
    ``q(tau) = q_c(0)^* q_c(tau)`` with ``q_c = [sin(a/2) cos(W tau), sin(a/2) sin(W tau), 0,
    cos(a/2)]`` (x, y, z, w), the motion of PSINS ``conesimu``; the body rate is
    ``[-W sin a sin W tau, W sin a cos W tau, -2 W sin^2(a/2)]``.
    """

    kind = "classical_coning"

    def __init__(self, T, mat_bn0, alpha, omega, *, phase0=0.0, phase_rate=None,
                 label="classical coning"):
        self.T, self.alpha, self.omega = float(T), float(alpha), float(omega)
        self.label = label
        self.mat_bn0 = np.asarray(mat_bn0, dtype=float)
        self.phase0, self.phase_rate = float(phase0), phase_rate
        self.max_omega = abs(self.omega)
        if phase_rate is not None:
            self.max_omega += profile_max_omega(phase_rate)
        s, c = math.sin(alpha / 2), math.cos(alpha / 2)
        # q_c(0)^* as a matrix: rotation from body(tau) to body(0) is C0^T C(tau)
        self._mat0_t = quat_to_mat(np.array([s, 0.0, 0.0, c])).T

    def bandwidth(self):
        """The attitude matrix is quadratic in the quaternion: frequencies up to 2 W."""
        extra = 0.0 if self.phase_rate is None else profile_max_omega(self.phase_rate)
        return 2.0 * abs(self.omega) + extra + getattr(self.velocity_model, "max_omega", 0.0)

    def rate_peak(self):
        """With a ``phase_rate``: the peak of its terms [rad/s]; else 0 (see EulerPiece)."""
        if self.phase_rate is None:
            return 0.0
        p = self.phase_rate
        return abs(p.constant) + sum(abs(s.amplitude) for s in p.sines)

    def _phase_general(self, tau, tau_lo):
        """
        ``(cos phi, sin phi, phi')`` of the cone phase ``phi = phase0 + int_0^tau phi'``
        (``phi'`` the profile ``phase_rate``, or the constant W), its linear part in
        double-double.
        """
        p = self.phase_rate if self.phase_rate is not None else Profile(self.omega)
        hi, lo = two_prod(p.constant, tau)
        hi, e = two_sum(hi, self.phase0)
        hi, e2 = two_sum(hi, profile_integral(Profile(0.0, p.sines), tau, tau_lo))
        lo = lo + e + e2
        if tau_lo is not None:
            lo = lo + p.constant * tau_lo
        cos_h, sin_h = np.cos(hi), np.sin(hi)
        return cos_h - lo * sin_h, sin_h + lo * cos_h, profile_value(p, tau, tau_lo)

    def attitude(self, tau, tau_lo=None):
        tau = np.asarray(tau, dtype=float)
        if self.phase_rate is not None or self.phase0 != 0.0:
            return self._attitude_general(tau, tau_lo)
        s, c = math.sin(self.alpha / 2), math.cos(self.alpha / 2)
        wt = self.omega * tau
        if tau_lo is None:
            cos_wt, sin_wt = np.cos(wt), np.sin(wt)
        else:  # the phase in double-double (see profile_value)
            wt, lo = two_prod(self.omega, tau)
            lo = lo + self.omega * tau_lo
            cos_wt, sin_wt = np.cos(wt), np.sin(wt)
            cos_wt, sin_wt = cos_wt - lo * sin_wt, sin_wt + lo * cos_wt
        q = np.stack([s * cos_wt, s * sin_wt, np.zeros_like(wt), np.full_like(wt, c)], -1)
        mat_b0_b = self._mat0_t @ quat_to_mat(q)          # body(tau) -> body(0)
        mat_bn = np.einsum("nji,jk->nik", mat_b0_b, self.mat_bn0)  # C_n^b = C_b0^b C_n^b0
        sa = math.sin(self.alpha)
        w = np.stack([-self.omega * sa * sin_wt, self.omega * sa * cos_wt,
                      np.full_like(wt, -2 * self.omega * s * s)], -1)
        return mat_bn, w

    def _attitude_general(self, tau, tau_lo):
        """
        The cone at phase ``phi(tau)`` instead of ``W tau``: ``q_c(phi)``, body rate
        ``phi' [-sin a sin phi, sin a cos phi, -2 sin^2(a/2)]`` (the constant-W rate with W
        replaced by ``phi'``), so a phase rate faded in from 0 starts the cone without a
        rate step.
        """
        s, c = math.sin(self.alpha / 2), math.cos(self.alpha / 2)
        cos_p, sin_p, rate = self._phase_general(tau, tau_lo)
        q = np.stack([s * cos_p, s * sin_p, np.zeros_like(tau), np.full_like(tau, c)], -1)
        mat_b0_b = self._mat0_t @ quat_to_mat(q)
        mat_bn = np.einsum("nji,jk->nik", mat_b0_b, self.mat_bn0)
        sa = math.sin(self.alpha)
        w = np.stack([-rate * sa * sin_p, rate * sa * cos_p, -2.0 * rate * s * s], -1)
        return mat_bn, w
