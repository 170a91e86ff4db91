"""
The low-rate recursion of the strapdown INS, as named scalar steps.

One update m spans ``T`` seconds; its body-frame inputs (rotation vector ``phi``,
specific-force increment ``dv_sf`` in b(m-1)) come from the vectorized high-rate part (``core.strapdown_algorithms.compensate``).  The steps follow
Savage (1998), "Strapdown inertial navigation integration algorithm design part 2:
velocity and position algorithms", JGCD 21(2), in its notation (zeta: rotation of the
navigation frame over the update; Delta v_SF, Delta v_G/COR: the specific-force and the
gravity/Coriolis velocity increments)::

    mid_interval       v, lat, h at t_(m-1/2), extrapolated from the previous update's rates
    mid_interval_rates omega_ie^n, omega_en^n, g, zeta = (omega_ie^n + omega_en^n) T  there
    velocity_rotation  Delta v_SF^n = (I - 1/2 [zeta x]) C_b^n(m-1) dv_sf
    velocity_update    v_m = v_(m-1) + Delta v_SF^n + Delta v_G/COR,
                       Delta v_G/COR = (g^n - (2 omega_ie^n + omega_en^n) x v_mid) T
    position_update    trapezoidal, lat/lon/h summed with Kahan compensation
    nav_rotation       zeta' from the update-average velocity (v_(m-1) + v_m)/2
    rotation_quaternion q_b(m-1)b(m) = q(phi)
    attitude_update    q_nb(m) = q(-zeta') q_nb(m-1) q_b(m-1)b(m)
    update_average_rates  the outputs omega_nb_b = (dTheta - C_n^b zeta')/T, a_n = dv_n/T

The velocity-dependent terms (Coriolis, zeta', position) use the velocity at the middle of
the update (extrapolated) or the trapezoidal average: second order, an error of the order of
``T^2 j`` in the average velocity (``j`` = jerk), which the transport rate carries into the
attitude and the Coriolis term into the velocity.  With ``quadrature = 1``
(:data:`QUADRATURES` ``"adams_moulton"``) they use instead the two-step Adams-Moulton mean
``v_avg = v_(m-1) + (5 (v_m - v_(m-1)) + (v_(m-1) - v_(m-2))) / 12``, exact for velocities
quadratic in time (``v_(m-1) - v_(m-2) = T a_n`` of the previous update, carried in the
state), and the Coriolis term is corrected once with it (:func:`adams_moulton_average`).

:func:`integrate` chains them over a block of updates.  It runs as plain Python, or, when
numba is installed, compiled by :func:`compiled_integrate` from the same source (the steps
and the ``core.earth_scalar`` formulas they call), with the same arithmetic; the two agree
to rounding (``test/test_strapdown_kernel.py``).

State vector (``STATE_SIZE`` floats, carried between blocks)::

    0-3   q_nb (x, y, z, w)          4-6   v_n (E, N, U) [m/s]      7-9   lat, lon [rad], h [m]
    10-12 a_n of the last update     13-14 lat', h' of the last update
    15-17 Kahan compensation of lat, lon, h
"""

import hashlib
import math
import sys
import types

import numpy as np

from . import earth, earth_scalar
from .earth_scalar import earth_rate_n, gravity, radii, transport_rate_n

__all__ = ["KERNELS", "QUADRATURES", "STATE_SIZE", "mid_interval", "mid_interval_rates",
           "velocity_rotation", "velocity_update", "adams_moulton_average", "position_step",
           "position_update", "nav_rotation", "attitude_update",
           "rotation_quaternion", "update_average_rates", "integrate", "compiled_integrate", "compiled_available",
           "compiled_unavailable_reason"]

#: Kernel choices: "auto" (compiled when numba can build it, else Python), "compiled", "python".
KERNELS = ("auto", "compiled", "python")
#: Length of the state vector carried between blocks (see the module docstring).
STATE_SIZE = 18
#: Quadratures of the velocity-dependent terms, by ``quadrature`` code (module docstring).
QUADRATURES = ("midpoint", "adams_moulton")


def mid_interval(ve, vn, vu, lat, h, ae, an, au, lat_rate, h_rate, half_t):
    """
    Velocity, latitude and height at the middle of the update, extrapolated linearly with
    the previous update's average rates (Savage 1998 part 2: the mid-interval values of
    the gravity/Coriolis integrand).

    Returns
    -------
    ve_m, vn_m, vu_m, lat_m, h_m : float
    """
    return (ve + half_t * ae, vn + half_t * an, vu + half_t * au,
            lat + half_t * lat_rate, h + half_t * h_rate)


def mid_interval_rates(lat_m, h_m, ve_m, vn_m, w_ie, g_code, T):
    """
    Earth quantities at the mid-interval point: radii, Earth rate (eq. 14), transport rate
    (eq. 15), gravity (model ``g_code``) and the navigation-frame rotation over the update
    ``zeta = (omega_ie^n + omega_en^n) T`` (Savage 1998 part 2, zeta_m).

    Returns
    -------
    zeta : (float, float, float)
        ENU [rad].
    w_ie_n, w_ie_u, w_en_e, w_en_n, w_en_u, g : float
        Earth rate (north, up), transport rate (E, N, U) [rad/s], gravity magnitude [m/s^2].
    r_m, r_n, cos_lat, tan_lat : float
        Radii [m] and the trigonometry at ``lat_m``, for the position and attitude steps.
    """
    sl = math.sin(lat_m)
    cl = math.cos(lat_m)
    s2 = sl * sl
    r_m, r_n = radii(s2)
    g = gravity(g_code, s2, h_m)
    wie_n, wie_u = earth_rate_n(w_ie, sl, cl)  # (eq. 14)
    tl = sl / cl
    wen_e, wen_n, wen_u = transport_rate_n(ve_m, vn_m, r_m + h_m, r_n + h_m, tl)  # (eq. 15)
    zeta = (wen_e * T, (wie_n + wen_n) * T, (wie_u + wen_u) * T)
    return zeta, wie_n, wie_u, wen_e, wen_n, wen_u, g, r_m, r_n, cl, tl


def velocity_rotation(qx, qy, qz, qw, bx, by, bz, ze, zn, zu):
    """
    Specific-force velocity increment in the navigation frame (Savage 1998 part 2,
    Delta v_SF^n): ``(I - 1/2 [zeta x]) C_b^n(m-1) dv_sf``, the body increment rotated by
    the attitude at the start of the update, then by half the navigation-frame rotation.

    Parameters
    ----------
    qx, qy, qz, qw : float
        q_nb(m-1).
    bx, by, bz : float
        dv_sf in b(m-1) [m/s] (with the rotation and sculling terms).
    ze, zn, zu : float
        zeta [rad].
    """
    tx = 2.0 * (qy * bz - qz * by)
    ty = 2.0 * (qz * bx - qx * bz)
    tz = 2.0 * (qx * by - qy * bx)
    nx = bx + qw * tx + (qy * tz - qz * ty)
    ny = by + qw * ty + (qz * tx - qx * tz)
    nz = bz + qw * tz + (qx * ty - qy * tx)
    return (nx - 0.5 * (zn * nz - zu * ny),
            ny - 0.5 * (zu * nx - ze * nz),
            nz - 0.5 * (ze * ny - zn * nx))


def velocity_update(ve, vn, vu, dve, dvn, dvu, ve_m, vn_m, vu_m, wie_n, wie_u, wen_e, wen_n,
                    wen_u, g, T):
    """
    ``v_m = v_(m-1) + Delta v_SF^n + Delta v_G/COR`` with
    ``Delta v_G/COR = (g^n - (2 omega_ie^n + omega_en^n) x v_mid) T`` at the mid-interval
    point, ``g^n = (0, 0, -g)`` (Savage 1998 part 2, velocity update).

    Returns
    -------
    ve, vn, vu : float
        v_m [m/s].
    """
    ce = 2.0 * wie_n + wen_n
    cu = 2.0 * wie_u + wen_u
    ax = -(ce * vu_m - cu * vn_m)             # -(2 w_ie + w_en) x v, east
    ay = -(cu * ve_m - wen_e * vu_m)          # north
    az = -(wen_e * vn_m - ce * ve_m) - g      # up
    return ve + dve + ax * T, vn + dvn + ay * T, vu + dvu + az * T


def _kahan(x, comp, dx):
    """Compensated sum ``x + dx`` with the running compensation ``comp``: (sum, comp)."""
    y = dx - comp
    s = x + y
    return s, (s - x) - y


def adams_moulton_average(ve, vn, vu, ve1, vn1, vu1, ae, an, au, T):
    """
    Average velocity over the update by the two-step Adams-Moulton rule:
    ``v_avg = v_(m-1) + (5 (v_m - v_(m-1)) + T a) / 12`` with ``a = (v_(m-1) - v_(m-2)) / T``
    the previous update's average acceleration; exact for velocities quadratic in time
    (error ``T^3 v^(3) / 24``, against ``T^2 v^(2) / 12`` of the trapezoid).

    Returns
    -------
    ve_a, vn_a, vu_a : float
    """
    return (ve + (5.0 * (ve1 - ve) + T * ae) / 12.0, vn + (5.0 * (vn1 - vn) + T * an) / 12.0,
            vu + (5.0 * (vu1 - vu) + T * au) / 12.0)


def position_step(lat, lon, h, c_lat, c_lon, c_h, vea, vna, vua, r_m, r_n, cos_lat, T):
    """
    Position update with a given average velocity over the update (Savage 1998 part 2,
    position update in geodetic coordinates): ``h += vU_avg T``,
    ``lat += vN_avg T / (R_M + h_avg)``, ``lon += vE_avg T / ((R_N + h_avg) cos lat_mid)``,
    summed with Kahan compensation (see :func:`position_update`).

    Returns
    -------
    lat, lon, h, c_lat, c_lon, c_h : float
        New position and compensations.
    h_a, d_lat : float
        Mid height and the latitude step.
    """
    dh = vua * T
    ha = h + 0.5 * dh
    dlat = vna * T / (r_m + ha)
    dlon = vea * T / ((r_n + ha) * cos_lat)
    h1, c_h = _kahan(h, c_h, dh)
    lat1, c_lat = _kahan(lat, c_lat, dlat)
    lon1, c_lon = _kahan(lon, c_lon, dlon)
    return lat1, lon1, h1, c_lat, c_lon, c_h, ha, dlat


def position_update(lat, lon, h, c_lat, c_lon, c_h, ve, vn, vu, ve1, vn1, vu1, r_m, r_n,
                    cos_lat, T):
    """
    Trapezoidal position update with the update-average velocity (Savage 1998 part 2,
    position update in geodetic coordinates): ``h += vU_avg T``,
    ``lat += vN_avg T / (R_M + h_avg)``, ``lon += vE_avg T / ((R_N + h_avg) cos lat_mid)``.

    The sums are compensated (Kahan): a step of lat at 100 Hz and 1 m/s is ~1e-9 rad, only
    1e7 ulps of lat, so plain sums would bias the position by ~1e-7 relative.

    Returns
    -------
    lat, lon, h, c_lat, c_lon, c_h : float
        New position and compensations.
    ve_a, vn_a, vu_a, h_a, d_lat : float
        Update-average velocity, mid height and the latitude step, for the next steps.
    """
    vea = 0.5 * (ve + ve1)
    vna = 0.5 * (vn + vn1)
    vua = 0.5 * (vu + vu1)
    lat1, lon1, h1, c_lat, c_lon, c_h, ha, dlat = position_step(
        lat, lon, h, c_lat, c_lon, c_h, vea, vna, vua, r_m, r_n, cos_lat, T)
    return lat1, lon1, h1, c_lat, c_lon, c_h, vea, vna, vua, ha, dlat


def nav_rotation(ve_a, vn_a, h_a, r_m, r_n, wie_n, wie_u, tan_lat, T):
    """
    The navigation-frame rotation over the update recomputed from the update-average
    velocity and mid height: ``zeta' = (omega_ie^n + omega_en^n(v_avg)) T`` (eq. 14-15).
    """
    rnh = r_n + h_a
    return (-vn_a / (r_m + h_a) * T, (wie_n + ve_a / rnh) * T, (wie_u + ve_a * tan_lat / rnh) * T)


def attitude_update(qx, qy, qz, qw, px, py, pz, pw, ze, zn, zu):
    """
    ``q_nb(m) = q(-zeta') q_nb(m-1) q_b(m-1)b(m)``, renormalized (Savage 1998 part 1 and 2:
    the body update by the rotation vector, the navigation-frame update by zeta).

    Parameters
    ----------
    qx, qy, qz, qw : float
        q_nb(m-1) (x, y, z, w).
    px, py, pz, pw : float
        q_b(m-1)b(m) = q(phi).
    ze, zn, zu : float
        zeta' [rad].
    """
    a2 = ze * ze + zn * zn + zu * zu
    if a2 < 1e-4:
        s = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0 - a2 * a2 * a2 / 46080.0
    else:
        ang = math.sqrt(a2)
        s = math.sin(0.5 * ang) / ang
        c = math.cos(0.5 * ang)
    rx, ry, rz = -s * ze, -s * zn, -s * zu
    # p = q * q_bb
    sx = qw * px + pw * qx + (qy * pz - qz * py)
    sy = qw * py + pw * qy + (qz * px - qx * pz)
    sz = qw * pz + pw * qz + (qx * py - qy * px)
    sw = qw * pw - (qx * px + qy * py + qz * pz)
    # q = r * p
    qx = c * sx + sw * rx + (ry * sz - rz * sy)
    qy = c * sy + sw * ry + (rz * sx - rx * sz)
    qz = c * sz + sw * rz + (rx * sy - ry * sx)
    qw = c * sw - (rx * sx + ry * sy + rz * sz)
    nrm = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    return qx * nrm, qy * nrm, qz * nrm, qw * nrm


def rotation_quaternion(px, py, pz):
    """
    ``q(phi)`` (x, y, z, w) of a rotation vector [rad], as ``rotation.quat_from_rotvec``:
    ``(sin(|phi|/2) phi/|phi|, cos(|phi|/2))``, series for ``sin(a/2)/a`` below 1e-4 rad
    (Savage 1998 part 1: the body attitude update from the rotation vector).
    """
    ang = math.sqrt(px * px + py * py + pz * pz)
    if ang < 1e-4:
        a2 = ang * ang
        s = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        s = math.sin(0.5 * ang) / ang
    return px * s, py * s, pz * s, math.cos(0.5 * ang)


def update_average_rates(qx, qy, qz, qw, thx, thy, thz, ze, zn, zu, dve, dvn, dvu, T):
    """
    The output rates of an update: ``omega_nb_b = (dTheta - C_n^b zeta') / T`` with
    ``C_n^b`` of q_nb(m), and ``a_n = (v_m - v_(m-1)) / T``.

    Returns
    -------
    wx, wy, wz, ae, an, au : float
        [rad/s] (body), [m/s^2] (ENU).
    """
    m00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    m01 = 2.0 * (qx * qy - qz * qw)
    m02 = 2.0 * (qx * qz + qy * qw)
    m10 = 2.0 * (qx * qy + qz * qw)
    m11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    m12 = 2.0 * (qy * qz - qx * qw)
    m20 = 2.0 * (qx * qz - qy * qw)
    m21 = 2.0 * (qy * qz + qx * qw)
    m22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    return ((thx - (m00 * ze + m10 * zn + m20 * zu)) / T,
            (thy - (m01 * ze + m11 * zn + m21 * zu)) / T,
            (thz - (m02 * ze + m12 * zn + m22 * zu)) / T,
            dve / T, dvn / T, dvu / T)


def integrate(state, phi, dtheta_sum, dv_sf, T, w_ie, g_code, out_q, out_v, out_lat,
              out_lon, out_h, out_omega, out_acc, quadrature=0):
    """
    Run the updates of one block in sequence.

    Parameters
    ----------
    state : list or ndarray, shape (STATE_SIZE,)
        Read at the start, written at the end (see the module docstring).
    phi, dtheta_sum, dv_sf : sequences of 3-sequences, length M
        Per update: rotation vector of b(m) relative to b(m-1) [rad], the sum of the
        update's gyro increments [rad], the specific-force increment in b(m-1) [m/s].
    T : float
        Update period [s].
    w_ie : float
        Earth rate [rad/s] (0 to switch it off).
    g_code : int
        ``earth_scalar.gravity_code`` of the gravity model.
    out_q, out_v, out_lat, out_lon, out_h, out_omega, out_acc : list or ndarray, length M
        Receive per update q_nb (4), v_n (3), lat, lon, h, and the update-average
        omega_nb_b (3) and a_n (3) (:func:`update_average_rates`).
    quadrature : int
        Index into :data:`QUADRATURES` of the velocity-dependent terms: 0 the mid-interval
        extrapolation and the trapezoid, 1 the Adams-Moulton mean (module docstring).

    The same code runs on Python lists (plain Python) and on float arrays (compiled).
    """
    qx, qy, qz, qw = state[0], state[1], state[2], state[3]
    ve, vn, vu = state[4], state[5], state[6]
    lat, lon, h = state[7], state[8], state[9]
    ae, an, au = state[10], state[11], state[12]
    lat_rate, h_rate = state[13], state[14]
    c_lat, c_lon, c_h = state[15], state[16], state[17]
    half_t = 0.5 * T
    inv_t = 1.0 / T
    for m in range(len(phi)):
        ve_m, vn_m, vu_m, lat_m, h_m = mid_interval(ve, vn, vu, lat, h, ae, an, au,
                                                     lat_rate, h_rate, half_t)
        (ze, zn, zu), wie_n, wie_u, wen_e, wen_n, wen_u, g, r_m, r_n, cl, tl = \
            mid_interval_rates(lat_m, h_m, ve_m, vn_m, w_ie, g_code, T)
        bx, by, bz = dv_sf[m]
        dve, dvn, dvu = velocity_rotation(qx, qy, qz, qw, bx, by, bz, ze, zn, zu)
        ve1, vn1, vu1 = velocity_update(ve, vn, vu, dve, dvn, dvu, ve_m, vn_m, vu_m, wie_n,
                                        wie_u, wen_e, wen_n, wen_u, g, T)
        if quadrature == 1:
            # corrector: the Coriolis term with the Adams-Moulton mean of the predicted v_m
            vea, vna, vua = adams_moulton_average(ve, vn, vu, ve1, vn1, vu1, ae, an, au, T)
            ve1, vn1, vu1 = velocity_update(ve, vn, vu, dve, dvn, dvu, vea, vna, vua, wie_n,
                                            wie_u, wen_e, wen_n, wen_u, g, T)
            vea, vna, vua = adams_moulton_average(ve, vn, vu, ve1, vn1, vu1, ae, an, au, T)
            lat1, lon1, h1, c_lat, c_lon, c_h, ha, dlat = position_step(
                lat, lon, h, c_lat, c_lon, c_h, vea, vna, vua, r_m, r_n, cl, T)
        else:
            lat1, lon1, h1, c_lat, c_lon, c_h, vea, vna, vua, ha, dlat = position_update(
                lat, lon, h, c_lat, c_lon, c_h, ve, vn, vu, ve1, vn1, vu1, r_m, r_n, cl, T)
        ze, zn, zu = nav_rotation(vea, vna, ha, r_m, r_n, wie_n, wie_u, tl, T)
        px, py, pz = phi[m]
        qbx, qby, qbz, qbw = rotation_quaternion(px, py, pz)
        qx, qy, qz, qw = attitude_update(qx, qy, qz, qw, qbx, qby, qbz, qbw, ze, zn, zu)
        thx, thy, thz = dtheta_sum[m]
        wx, wy, wz, a_e, a_n, a_u = update_average_rates(qx, qy, qz, qw, thx, thy, thz, ze,
                                                         zn, zu, ve1 - ve, vn1 - vn,
                                                         vu1 - vu, T)
        out_omega[m] = (wx, wy, wz)
        out_acc[m] = (a_e, a_n, a_u)
        # rates over this update, for the next mid-interval extrapolation
        ae, an, au = (ve1 - ve) * inv_t, (vn1 - vn) * inv_t, (vu1 - vu) * inv_t
        lat_rate, h_rate = dlat * inv_t, vua
        ve, vn, vu, lat, lon, h = ve1, vn1, vu1, lat1, lon1, h1
        out_q[m] = (qx, qy, qz, qw)
        out_v[m] = (ve, vn, vu)
        out_lat[m] = lat
        out_lon[m] = lon
        out_h[m] = h
    state[0], state[1], state[2], state[3] = qx, qy, qz, qw
    state[4], state[5], state[6] = ve, vn, vu
    state[7], state[8], state[9] = lat, lon, h
    state[10], state[11], state[12] = ae, an, au
    state[13], state[14] = lat_rate, h_rate
    state[15], state[16], state[17] = c_lat, c_lon, c_h


# --- the compiled copy ----------------------------------------------------------------------

#: The functions compiled together, in dependency order: (module, name).
_COMPILED_FUNCTIONS = (
    (earth_scalar, "radii"), (earth_scalar, "gravity_wgs84"), (earth_scalar, "gravity_paper"),
    (earth_scalar, "gravity"), (earth_scalar, "earth_rate_n"),
    (earth_scalar, "transport_rate_n"), (None, "mid_interval"), (None, "mid_interval_rates"),
    (None, "velocity_rotation"), (None, "velocity_update"), (None, "_kahan"),
    (None, "adams_moulton_average"), (None, "position_step"), (None, "position_update"), (None, "nav_rotation"), (None, "attitude_update"),
    (None, "rotation_quaternion"), (None, "update_average_rates"), (None, "integrate"))

_compiled = {}


def compiled_integrate():
    """
    :func:`integrate` compiled by numba (``nopython``, no fast-math: IEEE arithmetic as in
    Python), built once per process from the Python source of the steps above and of the
    ``core.earth_scalar`` formulas; the machine code is cached on disk where numba can
    write (``cache=True``), so later processes load it instead of compiling.

    Returns
    -------
    callable or None
        Same signature as :func:`integrate`, with float arrays for ``state``, ``q_bb``,
        ``dv_sf`` and the outputs; None when it cannot be built (numba missing or failing:
        :func:`compiled_unavailable_reason` says why).
    """
    if "integrate" not in _compiled:
        try:
            _compiled["integrate"] = _build()
        except Exception as exc:  # ImportError, or any numba failure: the Python kernel runs
            _compiled["integrate"] = None
            _compiled["reason"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
    return _compiled["integrate"]


def compiled_available():
    """True when the compiled kernel can be built (builds it on the first call)."""
    return compiled_integrate() is not None


def compiled_unavailable_reason():
    """Why the compiled kernel cannot be built (None when it can)."""
    compiled_integrate()
    return _compiled.get("reason")


def _build():
    import numba  # the only place numba is imported

    # Copies of the functions whose globals name the compiled copies: numba resolves a
    # call to another function through the caller's globals at compile time.  numba's disk
    # cache checks only the file of each function, while the compiled integrate also holds
    # the earth_scalar formulas and the earth constants: the name of every cached function
    # carries a digest of the three files, so that a change in any of them recompiles.
    digest = hashlib.sha1()
    for module in (earth, earth_scalar, sys.modules[__name__]):
        with open(module.__file__, "rb") as f:
            digest.update(f.read())
    tag = digest.hexdigest()[:12]
    glb = dict(vars(earth_scalar))
    glb.update(globals())
    for module, name in _COMPILED_FUNCTIONS:
        fn = getattr(module, name) if module is not None else globals()[name]
        copy = types.FunctionType(fn.__code__, glb, name, fn.__defaults__, fn.__closure__)
        copy.__qualname__ = f"{fn.__qualname__}_{tag}"
        copy.__module__ = fn.__module__
        try:
            glb[name] = numba.njit(cache=True)(copy)
        except RuntimeError:  # no writable cache location: compile per process
            glb[name] = numba.njit(copy)
    fn = glb["integrate"]
    # compile (or load from the cache) now, for the argument types the INS passes, so that
    # the first block of a stream does not wait for it
    e3, e1 = np.empty((0, 3)), np.empty(0)
    fn(np.zeros(STATE_SIZE), e3, e3, e3, 1.0, 0.0, 0, np.empty((0, 4)), e3, e1, e1, e1, e3, e3,
       0)
    return fn
