"""
An INS that navigates ``base_link`` from a mounted IMU (:mod:`.sensor`).

The compensation chosen: the increments are rotated into base_link axes
(``dtheta^b = C_s^b dtheta^s``, ``dv^b = C_s^b dv^s``: exact for a fixed mounting, they are
then the increments of an IMU at the IMU point with base axes), the INS navigates the IMU
*point* (its initial state moved there from the base_link truth), and each output state is
moved back to base_link by the lever arm:

    x_b^e = x_s^e - C_b^e r,          C_b^e = C_{n_s}^e C_b^{n_s}                 (M1)
    v_b^e = v_s^e - C_b^e (omega_eb^b x r),   omega_eb^b = omega_ib^b - C_e^b omega_ie^e   (M2)

(Titterton & Weston 2004 sec. 10.3.2, the lever-arm position and velocity), the attitude
re-expressed in the local-level frame at the base point (``C_b^{n_b} = C_e^{n_b} C_b^e``).
Why this and not increments compensated back to the base point: the navigation itself then
uses only exact increments (an INS algorithm's own error is all that enters it), and the
lever-arm conversion (M1, M2) acts on each output state alone -- its error does not
accumulate.  Compensating the increments would need ``omega x (omega x r)`` and
``alpha x r`` inside each interval from the sampled increments, an error that the
velocity and position integrate.

``omega_ib^b`` at an output stamp ``t_k`` is extrapolated from the interval means
``m_j = dtheta_j / dt`` of the last three increments, ``(11 m_k - 7 m_{k-1} + 2 m_{k-2}) / 6``
(exact for a quadratic rate; error ``O(dt^3 omega''')``; at the start, fewer points, lower
order).  (M2)'s error is that times ``|r|``; position (M1) and attitude are exact.

A vibrating IMU (:mod:`.vibration`): the INS starts at the true state of the IMU frame at
the initial epoch ``t0``, with the lever arm ``r(t0) = r_0 + C_m^b d(t0)``, its rate
``r'(t0) = C_m^b d'(t0)`` and the rotation ``C_b^s(t0)`` of :meth:`.sensor.SensorModel.motion`
(V1, V2) in (M1, M2) forwards,

    x_s^e = x_b^e + C_b^e r(t0),   v_s^e = v_b^e + C_b^e (omega_eb^b x r(t0) + r'(t0)),
    C_{b'}^{n_s} = C_e^{n_s} C_b^e C_s^b(t0) C_b^m                                   (M3)

(``b'``: the IMU axes turned by the nominal ``C_m^b``, the axes the rotated increments
are in; the vibration is rebuilt from the run's ``vibration`` section and seed,
:func:`vibration_from_metadata`, exactly as the generator built it).  Otherwise the
vibration's ``theta(t0)``, ``d(t0)``, ``d'(t0)`` would be a permanent initial error whose
velocity and tilt parts ramp the position.  The output is moved back to base_link with the
*nominal* mount (M1, M2): a real INS does not know its IMU's vibration, so the output
carries the vibration itself, bounded -- ``|r| theta_max + d_max`` in position,
``omega_v (d_max + |r| theta_max)`` in velocity, ``theta_max`` in attitude -- on top of the
algorithm's error.
"""

import numpy as np

from . import earth
from .rotation import mat_to_quat, quat_to_mat
from . import MAT_FLU_RFU
from .samples import NavStates
from .sensor import SensorModel, _cross, rows_times
from .strapdown import StrapdownIns
from .vibration import parse_vibration

__all__ = ["MountedIns", "base_to_imu_point", "imu_point_to_base", "vibration_from_metadata"]


def _t(mat):
    """Transposes of (N, 3, 3) matrices."""
    return np.swapaxes(mat, -1, -2)


def _mm(a, b):
    """``a_n @ b_n`` of (N, 3, 3) stacks, explicit sums (see :func:`.sensor.rows_times`)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    for j in range(3):
        out[..., :, j] = rows_times(a, b[..., :, j])
    return out


def vibration_from_metadata(meta, field="metadata.vibration"):
    """
    The run's :class:`~.vibration.Vibration` from its metadata (``vibration``, the scenario's
    section as given, and ``seed``, the random part's phases; a missing seed is the
    generator's default 0), or None when the run does not vibrate.

    Raises
    ------
    InputError
        A bad ``vibration`` section, named under ``field``.
    """
    raw = (meta or {}).get("vibration")
    if raw is None:
        return None
    seed = meta.get("seed")
    vib = parse_vibration(raw, seed=0 if seed is None else int(seed), field=field)
    return vib if len(vib.omega) else None


def _vibrating_mount(mount, vibration, t):
    """
    ``r(t)``, ``r'(t)``, ``r''(t)`` (base_link FLU [m], [m/s], [m/s^2]), ``C_{b'}^b(t)``
    ((N, 3, 3), the rotated-increment axes ``b'`` in base axes) and ``omega_bb'^{b'}``
    [rad/s] of a vibrating IMU at times ``t`` [s from the scenario start], from
    :meth:`.sensor.SensorModel.motion` (V1, V2; its RFU labels turned back to FLU).
    """
    c_rfu, r, rd, rdd, w = SensorModel(mount, vibration).motion(
        np.atleast_1d(np.asarray(t, dtype=float)))
    flu = [rows_times(MAT_FLU_RFU, x) for x in (r, rd, rdd, w)]
    # C_b^s (FLU) = P C P^T (P = MAT_FLU_RFU); C_{b'}^b = C_s^b C_m^s = (C_b^s)^T C_b^m
    c_bs = np.empty_like(c_rfu)
    for j in range(3):
        col = rows_times(c_rfu, np.broadcast_to(MAT_FLU_RFU[j], (len(c_rfu), 3)))
        c_bs[:, :, j] = rows_times(MAT_FLU_RFU, col)
    c_b1b = _mm(_t(c_bs), np.broadcast_to(mount.mat_sb, c_bs.shape))
    w_b1 = rows_times(mount.mat_bs, flu[3])                           # C_s^{b'} omega_bs^s
    return flu[0], flu[1], flu[2], c_b1b, w_b1


def base_to_imu_point(states, mount, *, earth_rate=True, vibration=None, t_vibration=None):
    """
    Move base_link states to the IMU point, base axes kept (M1, M2 forwards), with the
    truth's rate (``omega_nb_b``, FLU) for the velocity; with ``vibration``, to the
    vibrating IMU's point and axes at the states' times (M3).

    Parameters
    ----------
    states : NavStates (base_link)
    mount : ImuMount
    vibration : Vibration, optional
        The IMU's vibration on the mount (None: a rigid mount).
    t_vibration : (N,) array, optional
        The states' times from the scenario start [s] for the vibration (default
        ``states.t``).

    Returns
    -------
    NavStates at the IMU point (attitude: base axes -- with vibration the nominally
    rotated IMU axes ``b'`` -- in the local-level frame there).
    """
    rigid = vibration is None
    if rigid:
        r, rd, rdd, c_b1b = np.asarray(mount.lever_arm, dtype=float), None, None, None
    else:
        r, rd, rdd, c_b1b, w_b1 = _vibrating_mount(
            mount, vibration, states.t if t_vibration is None else t_vibration)
    c_nb = quat_to_mat(np.asarray(states.q_nb, dtype=float))          # C_b^{n_b}
    c_ne = earth.mat_ne(states.lat, states.lon)                       # C_e^{n_b}
    c_eb = _mm(_t(c_ne), c_nb)                                        # C_b^e
    w_en = earth.transport_rate_n(states.lat, states.h, states.v_n)
    w_eb = states.omega_nb_b + rows_times(_t(c_nb), w_en)             # + C_n^b w_en^n
    x_s = earth.geodetic_to_ecef(states.lat, states.lon, states.h) + rows_times(c_eb, r)
    v_rel = _cross(w_eb, r) if rigid else _cross(w_eb, r) + rd
    v_e = rows_times(_t(c_ne), states.v_n) + rows_times(c_eb, v_rel)
    lat, lon, h = earth.ecef_to_geodetic(x_s)
    c_ne_s = earth.mat_ne(lat, lon)
    c_nb_s = _mm(c_ne_s, c_eb if rigid else _mm(c_eb, c_b1b))         # C_{b'}^{n_s}
    # a_n seeds the INS's first mid-interval extrapolation: the lever arm's centripetal
    # (and with vibration its Coriolis and relative) accelerations are added (S5 without
    # alpha x r: the angular acceleration is not known from the truth states)
    a_rel = _cross(w_eb, _cross(w_eb, r))
    if rigid:
        w_nb1 = np.asarray(states.omega_nb_b, dtype=float)
    else:
        a_rel = a_rel + 2.0 * _cross(w_eb, rd) + rdd
        # the rate of b': the base's turned into b', plus the vibration's own (V2)
        w_nb1 = rows_times(_t(c_b1b), np.asarray(states.omega_nb_b, dtype=float)) + w_b1
    a_s = states.a_n + rows_times(c_nb, a_rel)
    return NavStates(t=np.asarray(states.t, dtype=float), q_nb=mat_to_quat(c_nb_s),
                     v_n=rows_times(c_ne_s, v_e), lat=lat, lon=lon, h=h,
                     omega_nb_b=w_nb1, a_n=a_s)


def imu_point_to_base(states, mount, omega_ib_b, *, earth_rate=True):
    """
    Move IMU-point states (base axes) to base_link (M1, M2).

    Parameters
    ----------
    states : NavStates at the IMU point.
    mount : ImuMount
    omega_ib_b : (N, 3) body rate relative to inertial space at the states' times, FLU
        [rad/s].
    earth_rate : bool
        Whether the Earth turns (as the INS assumes).

    Returns
    -------
    NavStates at base_link (``omega_nb_b`` and ``a_n`` kept as the INS's).
    """
    if len(states) == 0:
        return states
    r = np.asarray(mount.lever_arm, dtype=float)
    c_nb = quat_to_mat(np.asarray(states.q_nb, dtype=float))          # C_b^{n_s}
    c_ne = earth.mat_ne(states.lat, states.lon)                       # C_e^{n_s}
    c_eb = _mm(_t(c_ne), c_nb)                                        # C_b^e
    w_ie_e = np.array([0.0, 0.0, earth.OMEGA_IE if earth_rate else 0.0])
    w_eb = omega_ib_b - rows_times(_t(c_eb), w_ie_e)                  # - C_e^b w_ie^e
    x_b = earth.geodetic_to_ecef(states.lat, states.lon, states.h) - rows_times(c_eb, r)
    v_e = rows_times(_t(c_ne), states.v_n) - rows_times(c_eb, _cross(w_eb, r))
    lat, lon, h = earth.ecef_to_geodetic(x_b)
    c_ne_b = earth.mat_ne(lat, lon)
    return NavStates(t=states.t, q_nb=mat_to_quat(_mm(c_ne_b, c_eb)),
                     v_n=rows_times(c_ne_b, v_e), lat=lat, lon=lon, h=h,
                     omega_nb_b=states.omega_nb_b, a_n=states.a_n)


#: Increments kept to estimate the rate at an output stamp.
_HISTORY = 16


class MountedIns:
    """
    :class:`~.strapdown.StrapdownIns` over the increments of a mounted IMU (imu_link axes),
    navigating base_link (module docstring).

    Parameters
    ----------
    initial : NavStates
        base_link state(s), as for StrapdownIns (element 0 starts the run).
    dt : float
        Nominal IMU period [s].
    mount : ImuMount
    vibration : Vibration, optional
        The IMU's vibration on the mount (:func:`vibration_from_metadata`): the INS then
        starts at the vibrating IMU's state (M3); the output is moved back to base_link with
        the nominal mount all the same (the vibration stays in it, bounded: module
        docstring).
    t_vibration : (N,) array, optional
        The initial states' times from the scenario start [s] (default ``initial.t``: a
        time base that is the scenario's).
    **StrapdownIns keywords (algorithm, gravity_model, earth_rate, ...), passed on.
    """

    def __init__(self, *, initial, dt, mount, earth_rate=True, vibration=None,
                 t_vibration=None, **strapdown):
        self.mount = mount
        self.vibration = vibration
        self.dt = float(dt)
        self.earth_rate = bool(earth_rate)
        self._c_bs = mount.mat_bs
        self.initial_point = base_to_imu_point(initial, mount, earth_rate=self.earth_rate,
                                               vibration=vibration, t_vibration=t_vibration)
        self.ins = StrapdownIns(initial=self.initial_point, dt=dt, earth_rate=earth_rate,
                                **strapdown)
        self._t = np.empty(0)
        self._m = np.empty((0, 3))

    def _remember(self, t, dth_b):
        self._t = np.concatenate([self._t, np.asarray(t, dtype=float)])[-(_HISTORY + len(t)):]
        self._m = np.concatenate([self._m, dth_b / self.dt])[-(_HISTORY + len(t)):]

    def _rate_at(self, t):
        """omega_ib^b [rad/s] at stamps ``t`` from the remembered increments (FLU)."""
        i = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, len(self._t) - 1)
        m0 = self._m[i]
        out = m0.copy()
        tol = 1e-6 * self.dt
        ok1 = (i >= 1) & (np.abs(self._t[i] - self._t[np.maximum(i - 1, 0)] - self.dt) < tol)
        ok2 = ok1 & (i >= 2) & (np.abs(self._t[np.maximum(i - 1, 0)]
                                       - self._t[np.maximum(i - 2, 0)] - self.dt) < tol)
        m1 = self._m[np.maximum(i - 1, 0)]
        m2 = self._m[np.maximum(i - 2, 0)]
        out[ok1] = (1.5 * m0 - 0.5 * m1)[ok1]
        out[ok2] = ((11.0 * m0 - 7.0 * m1 + 2.0 * m2) / 6.0)[ok2]
        return out

    def _base(self, states):
        if len(states) == 0:
            return states
        return imu_point_to_base(states, self.mount, self._rate_at(states.t),
                                 earth_rate=self.earth_rate)

    def _rotate(self, x):
        """Rows in base axes; anything not (K, 3) numbers is passed on unchanged for the
        INS to name."""
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            return x
        if arr.ndim != 2 or arr.shape[1] != 3:
            return x
        return rows_times(self._c_bs, arr)

    def feed(self, t, dtheta, dv):
        """:meth:`StrapdownIns.feed` with imu_link increments; base_link states."""
        dth_b, dv_b = (self._rotate(x) for x in (dtheta, dv))
        if isinstance(dth_b, np.ndarray) and np.shape(t) == (len(dth_b),):
            self._remember(t, dth_b)
        return self._base(self.ins.feed(t, dth_b, dv_b))

    def finish(self, tail="single_sample"):
        """:meth:`StrapdownIns.finish`; base_link states."""
        return self._base(self.ins.finish(tail=tail))

    def report(self):
        """:meth:`StrapdownIns.report`."""
        return self.ins.report()

    def screen(self, t):
        """:meth:`StrapdownIns.screen` (stamps only: the mount does not enter)."""
        return self.ins.screen(t)
