"""
The IMU as a body of its own: its mounting on ``base_link`` (lever arm and rotation) and
its vibration on that mount (:mod:`.vibration`; equations S5, S6 in :class:`SensorModel`).

The truth trajectory describes ``base_link``; the IMU sits at the point ``r`` of the body
(the lever arm, base_link axes) with its own axes ``s`` (``imu_link``).  An ideal IMU at
that point, in those axes, measures

    omega_is^s = C_b^s omega_ib^b                                             (S1)
    f^s = C_b^s (f^b + alpha_ib^b x r + omega_ib^b x (omega_ib^b x r))        (S2)

with ``alpha_ib^b = d omega_ib^b / dt`` (the same in b and i: ``omega x omega = 0``).  (S2)
is the second derivative of the IMU position ``R_s = R_b + C_b^i r`` (the rotating-frame
theorem twice; the lever-arm equation of Titterton & Weston 2004, *Strapdown Inertial
Navigation Technology*, 2nd ed., sec. 10.3.2, and of Savage 1998 part 2 sec. 6) minus the
gravitation at ``R_s``, which is taken equal to that at ``R_b``: the gravity gradient
over ``r`` (about ``3e-6 s^-2`` times ``|r|``) is neglected, i.e. "specific force at the
IMU point" means ``d^2 R_s / dt^2 - G(R_b)``.

Exact increments need no angular acceleration: for a constant ``r`` the integral of
``alpha x r`` over ``(t_{k-1}, t_k]`` is ``(omega(t_k) - omega(t_{k-1})) x r``, so the
increments are the integrals of the smooth integrand

    g^s = C_b^s (f^b + omega_ib^b x (omega_ib^b x r))                       (S3)

(the Chebyshev cells of :func:`~.imu.exact_increments_rfu`, or Gauss-Legendre quadrature)
plus the boundary term ``C_b^s (omega_ib^b x r)`` at the interval's two ends (S4).  A rate
that steps at a piece boundary (``joins: instant``) is an angular acceleration impulse;
(S4) puts its velocity step ``C_b^s (d omega x r)`` into the interval that holds the
boundary (the IMU point's velocity does step), consistently from block to block.

Pointwise values (:meth:`SensorModel.rates_and_force`, the ``traditional`` inversion) need
``alpha_ib^b`` itself: :func:`angular_acceleration_rfu` differentiates a Chebyshev
interpolant of ``omega_ib^b`` on a cell of the piece around each time.

Conventions: the lever arm is given in base_link FLU axes, always (``body_axes`` does not
apply to it); the mounting rotation ``rpy_deg: [roll, pitch, yaw]`` is the REP-103 /
tf2 fixed-axis roll-pitch-yaw of imu_link relative to base_link:
``C_s^b = R_z(yaw) R_y(pitch) R_x(roll)`` (``tf2::Quaternion::setRPY``), so that
``vec_b = C_s^b vec_s``; ``/tf_static`` publishes exactly this rotation (as ``q_bs``,
x, y, z, w) and the lever arm as the translation of ``base_link -> imu_link``.
Internally (RFU trajectory, :data:`~trajgen_ros.core.MAT_FLU_RFU`) the model works with
``r`` in RFU and with the sensor axes relabelled the same way, so that the one
``rfu_to_flu`` at the end of the increment pipeline yields imu_link components.
"""

import math
from dataclasses import dataclass

import numpy as np

from . import MAT_FLU_RFU, MAT_RFU_FLU, chebyshev
from .fields import DEG, Fields
from .validation import InputError

__all__ = ["ImuMount", "MAX_LEVER_ARM_M", "SensorModel", "VIBRATION_LINE_NODE_S",
           "angular_acceleration_rfu", "mat_from_rpy", "parse_mount", "rows_times",
           "sensor_model", "vibration_cost_s"]

#: Largest lever-arm component [m] accepted (a vehicle, not a planet).
MAX_LEVER_ARM_M = 100.0


def mat_from_rpy(roll, pitch, yaw):
    """
    ``R_z(yaw) R_y(pitch) R_x(roll)`` (REP-103 fixed-axis roll, pitch, yaw [rad], as
    ``tf2::Quaternion::setRPY``), shape (3, 3).
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class ImuMount:
    """
    The IMU's mounting on base_link.

    Attributes
    ----------
    lever_arm : (3,) IMU point from the base_link origin, base_link FLU axes [m].
    rpy : (3,) roll, pitch, yaw of imu_link relative to base_link [rad] (REP-103).
    """

    lever_arm: tuple
    rpy: tuple

    @property
    def mat_bs(self):
        """``C_s^b`` (imu_link vectors to base_link FLU), (3, 3)."""
        return mat_from_rpy(*self.rpy)

    @property
    def mat_sb(self):
        """``C_b^s`` (base_link FLU vectors to imu_link), (3, 3)."""
        return self.mat_bs.T.copy()

    @property
    def q_bs(self):
        """``C_s^b`` as a quaternion (x, y, z, w): the rotation of ``base_link -> imu_link``
        in ``/tf_static``."""
        from .rotation import mat_to_quat
        return mat_to_quat(self.mat_bs[None])[0]

    @property
    def is_identity(self):
        """True for a zero lever arm and no rotation."""
        return not any(self.lever_arm) and not any(self.rpy)

    def to_dict(self):
        """What the bag metadata records: ``{"lever_arm_m": [..], "rpy_deg": [..]}``."""
        return {"lever_arm_m": [float(x) for x in self.lever_arm],
                "rpy_deg": [float(math.degrees(x)) for x in self.rpy]}


def parse_mount(raw, field="imu_mount"):
    """
    The ``imu_mount:`` section (``lever_arm_m: [x, y, z]``, ``rpy_deg: [roll, pitch, yaw]``),
    or None when absent.

    Raises
    ------
    InputError
        Not a mapping, an unknown key, a component not a number, a lever-arm component
        beyond :data:`MAX_LEVER_ARM_M`, roll or yaw outside [-180, 180] deg, pitch outside
        [-90, 90] deg.
    """
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise InputError(field, "must be a mapping with lever_arm_m and/or rpy_deg", raw)
    f = Fields(raw, field)
    arm = f.vector("lever_arm_m", (0.0, 0.0, 0.0))
    rpy = f.vector("rpy_deg", (0.0, 0.0, 0.0))
    f.finish()
    for i, x in enumerate(arm):
        if not (math.isfinite(x) and abs(x) <= MAX_LEVER_ARM_M):
            raise InputError(f"{field}.lever_arm_m[{i}]",
                             f"must be within +-{MAX_LEVER_ARM_M:g} m", raw["lever_arm_m"][i])
    for i, (name, lim) in enumerate((("roll", 180.0), ("pitch", 90.0), ("yaw", 180.0))):
        if not (math.isfinite(rpy[i]) and abs(rpy[i]) <= lim):
            raise InputError(f"{field}.rpy_deg[{i}]", f"{name} must be within +-{lim:g} deg",
                             raw["rpy_deg"][i])
    return ImuMount(lever_arm=tuple(float(x) for x in arm),
                    rpy=tuple(float(x) * DEG for x in rpy))


def rows_times(mat, v):
    """
    ``mat @ v_i`` for each row ``v_i`` of ``v`` ((N, 3), ``mat`` (3, 3) or (N, 3, 3)) as
    explicit sums in a fixed order: the result of a row never depends on how many rows come
    with it (a BLAS or einsum product may round differently for other array sizes, and the
    output must be the same for every window size).
    """
    mat = np.asarray(mat, dtype=float)
    v = np.asarray(v, dtype=float)
    out = np.empty(np.broadcast_shapes(v.shape, mat.shape[:-1]))
    for i in range(3):
        out[..., i] = (mat[..., i, 0] * v[..., 0] + mat[..., i, 1] * v[..., 1]) \
            + mat[..., i, 2] * v[..., 2]
    return out


def _cross(a, b):
    """Row-wise cross product of (N, 3) arrays (or a (3,) with an (N, 3))."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _rotvec_coefficients(x):
    """``sin x / x``, ``(1 - cos x) / x^2``, ``(x - sin x) / x^3`` without cancellation."""
    a = np.ones_like(x)
    b = np.full_like(x, 0.5)
    c = np.full_like(x, 1.0 / 6.0)
    small = x < 0.5
    xs = x[small] ** 2
    # the three series to x^16 (first neglected term < 2e-19 at x = 0.5)
    sa, sb, sc = np.zeros_like(xs), np.zeros_like(xs), np.zeros_like(xs)
    for k in range(8, -1, -1):
        sa = sa * xs + (-1) ** k / math.factorial(2 * k + 1)
        sb = sb * xs + (-1) ** k / math.factorial(2 * k + 2)
        sc = sc * xs + (-1) ** k / math.factorial(2 * k + 3)
    a[small], b[small], c[small] = sa, sb, sc
    big = ~small
    xb = x[big]
    a[big] = np.sin(xb) / xb
    b[big] = 2.0 * np.sin(0.5 * xb) ** 2 / xb ** 2
    c[big] = (xb - np.sin(xb)) / xb ** 3
    return a, b, c


class SensorModel:
    """
    The sensor integrands of a mounted, possibly vibrating IMU (module docstring, S1-S6;
    :mod:`.vibration`, V1-V2), internal RFU labels.

    With vibration the lever arm ``r(t)`` and the rotation ``C_b^s(t)`` vary: (S1) becomes
    ``omega_is^s = C_b^s omega_ib^b + omega_bs^s`` and (S2) gains ``2 omega x r' + r''``
    (the rotating-frame theorem with ``r`` moving in b):

        f^s = C_b^s (f^b + alpha x r + omega x (omega x r) + 2 omega x r' + r'')       (S5)

    For the increments, ``alpha`` is integrated by parts,
    ``int C (alpha x r) = [C (omega x r)] - int (C' (omega x r) + C (omega x r'))`` with
    ``C' = -[omega_bs^s x] C``, so the smooth integrand is

        g^s = C (f^b + omega x (omega x r) + omega x r' + r'') + omega_bs^s x C (omega x r)   (S6)

    and the boundary term is (S4), ``C (omega x r)`` at the interval's ends.

    Parameters
    ----------
    mount : ImuMount or None
    vibration : Vibration or None
    """

    def __init__(self, mount, vibration=None):
        if mount is None:
            mount = ImuMount(lever_arm=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0))
        self.mount = mount
        self.vibration = vibration if vibration is not None and len(vibration.omega) else None
        #: lever arm, RFU [m]
        self.r = MAT_RFU_FLU @ np.asarray(mount.lever_arm, dtype=float)
        #: C_b^s with both sides in RFU labels: rfu_to_flu of its output is imu_link
        self.c = MAT_RFU_FLU @ mount.mat_sb @ MAT_FLU_RFU
        self._rotated = bool(any(mount.rpy))
        vib = self.vibration
        self._lever = bool(np.any(self.r)) or (vib is not None and vib.linear)
        self._moving = vib is not None
        #: peak of the vibration's own angular rate [rad/s] (rounding floor of the rates)
        self.rate_extra = 0.0 if vib is None else float(np.sum(
            (vib.amplitude * vib.omega)[vib.kind == 1]))

    def bandwidth(self, bandwidth):
        """
        Cell bandwidth [rad/s] of the sensor integrands from the pieces' (array): the
        centripetal term ``omega x (omega x r)`` is a product of rates, so its frequencies
        reach twice theirs; products with the vibration's rotation and lever arm add its
        frequencies (and the rotation's harmonics, small: the cells refine where needed).
        """
        out = 2.0 * bandwidth if self._lever else bandwidth
        if self._moving:
            out = out + 4.0 * self.vibration.max_omega
        return out

    def motion(self, t_hi, t_lo=None):
        """
        ``C_b^s`` ((N, 3, 3) or (3, 3)), ``r``, ``r'``, ``r''`` (RFU [m], [m/s], [m/s^2]) and
        ``omega_bs^s`` (RFU labels [rad/s], None without vibration) at times ``t_hi + t_lo``.
        """
        if not self._moving:
            return self.c, self.r, None, None, None
        d, d1, d2, th, th1 = self.vibration.evaluate(t_hi, t_lo)
        c_bm = self.mount.mat_sb                     # C_b^m (FLU)
        c_mb = self.mount.mat_bs
        r = rows_times(MAT_RFU_FLU, np.asarray(self.mount.lever_arm) + rows_times(c_mb, d))
        rd = rows_times(MAT_RFU_FLU, rows_times(c_mb, d1))
        rdd = rows_times(MAT_RFU_FLU, rows_times(c_mb, d2))
        x = np.sqrt(np.sum(th * th, axis=1))
        a, b, c = _rotvec_coefficients(x)
        # omega_ms^s = J_r(theta) theta'  (V2)
        w = th1 - b[:, None] * _cross(th, th1) + c[:, None] * _cross(th, _cross(th, th1))
        # C_m^s = exp([theta x])^T: its columns are exp(-[theta x]) applied to the unit
        # vectors, (V1) Rodrigues
        eye = np.eye(3)
        cols = []
        for j in range(3):
            e = np.broadcast_to(eye[j], th.shape)
            u = _cross(th, e)
            cols.append(e - a[:, None] * u + b[:, None] * _cross(th, u))
        c_ms = np.stack(cols, axis=-1)               # (N, 3, 3), FLU
        c_bs_flu = np.empty_like(c_ms)
        for j in range(3):
            c_bs_flu[:, :, j] = rows_times(c_ms, np.broadcast_to(c_bm[:, j], th.shape))
        # RFU labels: P C P^T with P = MAT_RFU_FLU, a permutation with a sign
        c_rfu = np.empty_like(c_bs_flu)
        for j in range(3):
            col = rows_times(c_bs_flu, np.broadcast_to(MAT_FLU_RFU[:, j], th.shape))
            c_rfu[:, :, j] = rows_times(MAT_RFU_FLU, col)
        return c_rfu, r, rd, rdd, rows_times(MAT_RFU_FLU, w)

    def _apply(self, c, v):
        if c is self.c:
            return rows_times(c, v) if self._rotated else v
        return rows_times(c, v)

    def integrand(self, om, f, t_hi=None, t_lo=None):
        """
        The smooth integrands (S1, S3 / S6) from ``omega_ib^b``, ``f^b`` (RFU, (M, 3)) at
        times ``t_hi + t_lo`` [s from the scenario start] (used with vibration only).

        Returns
        -------
        (M, 3), (M, 3)
            Gyro rate and the smooth part of the specific force, sensor axes (RFU labels).
        """
        c, r, rd, rdd, w = self.motion(t_hi, t_lo)
        if self._lever:
            f = f + _cross(om, _cross(om, r))
        if rd is not None:
            f = f + _cross(om, rd) + rdd
        gyro, acc = self._apply(c, om), self._apply(c, f)
        if w is not None:
            gyro = gyro + w
            if self._lever:
                acc = acc + _cross(w, self._apply(c, _cross(om, r)))
        return gyro, acc

    def boundary(self, om, t=None):
        """The boundary term (S4) ``C_b^s (omega_ib^b x r)`` [m/s] at each row, (M, 3)."""
        c, r, _, _, _ = self.motion(t)
        return self._apply(c, _cross(om, r))

    def boundary_increments(self, traj, edges):
        """
        ``B(t_k) - B(t_{k-1})`` of (S4) for the intervals between consecutive ``edges``
        ((N + 1,) times [s]; each time evaluated by the piece that holds it, a boundary by
        the later piece), (N, 3) [m/s].
        """
        if not self._lever:
            return np.zeros((len(edges) - 1, 3))
        edges = np.asarray(edges, dtype=float)
        om, _, _ = traj.rates_and_force(edges)
        b = self.boundary(om, edges)
        return b[1:] - b[:-1]

    def rates_and_force(self, traj, t, piece=None, *, truth=None):
        """
        Pointwise ideal gyro rate and specific force of the mounted IMU (S1, S2 / S5), RFU
        labels.  ``alpha_ib^b`` from :func:`angular_acceleration_rfu`.  ``truth``: the
        base_link truth at ``t`` to use instead of evaluating it
        (``Trajectory.rates_and_force``), its position also for the angular acceleration
        (``near`` of :func:`angular_acceleration_rfu`).

        Returns
        -------
        (N, 3), (N, 3)
            [rad/s], [m/s^2].
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        om, f, _ = traj.rates_and_force(t, piece, truth=truth)
        c, r, rd, rdd, w = self.motion(t)
        if self._lever:
            alpha = angular_acceleration_rfu(traj, t, piece, near=truth)
            f = f + _cross(alpha, r) + _cross(om, _cross(om, r))
        if rd is not None:
            f = f + 2.0 * _cross(om, rd) + rdd
        gyro, acc = self._apply(c, om), self._apply(c, f)
        if w is not None:
            gyro = gyro + w
        return gyro, acc


#: Seconds per vibration line and integrand node (the dd phase, a sine and a cosine, the
#: sums), on the reference machine of the cost estimate (:mod:`.cost`), rounded up.
VIBRATION_LINE_NODE_S = 1.5e-7


def vibration_cost_s(model, duration_s, dt, *, points, wr, max_cell):
    """
    Estimated seconds the vibration's sinusoids add to the exact increments of a run:
    integrand nodes per second of run (``points`` Chebyshev points per cell of half-length
    ``min(max_cell / 2, wr / (4 omega_max))``, at least one cell per sample interval: the
    cells of :func:`.imu.exact_increments_rfu`) times the lines times
    :data:`VIBRATION_LINE_NODE_S`; 0 without vibration.
    """
    if model is None or model.vibration is None:
        return 0.0
    rad = min(0.5 * max_cell, wr / (4.0 * model.vibration.max_omega))
    per_s = points * max(math.ceil(dt / (2.0 * rad)) / dt, 1.0 / (2.0 * rad))
    return float(duration_s * per_s * len(model.vibration.omega) * VIBRATION_LINE_NODE_S)


def sensor_model(scenario, seed=0):
    """The :class:`SensorModel` of a scenario (its ``imu_mount`` and ``vibration``, the
    random part's phases from ``seed``), or None for an IMU at base_link in its axes that
    does not vibrate (then nothing in the increment pipeline changes, bit for bit)."""
    mount = getattr(scenario, "imu_mount", None)
    raw_vib = getattr(scenario, "vibration", None)
    vib = None
    if raw_vib is not None:
        from .vibration import parse_vibration
        vib = parse_vibration(raw_vib, seed=seed)
        if not len(vib.omega):
            vib = None
    if (mount is None or mount.is_identity) and vib is None:
        return None
    return SensorModel(mount, vib)


#: Chebyshev points of the cell :func:`angular_acceleration_rfu` differentiates.
ALPHA_POINTS = 16
#: Its half-length times the piece bandwidth (at most; the cell also stays in its piece).
ALPHA_WR = 0.5


def angular_acceleration_rfu(traj, t, piece=None, *, points=ALPHA_POINTS, wr=ALPHA_WR,
                             near=None):
    """
    ``alpha_ib^b = d omega_ib^b / dt`` (RFU) at times ``t``: the derivative of the
    Chebyshev interpolant of ``omega_ib^b`` on a cell of ``points`` nodes inside the piece
    of each time, half-length ``min(wr / bandwidth, 1 s, T / 2)`` (T: the piece length),
    placed around the time where the piece allows.

    The interpolation error (``2 J_p(wr)`` of the rate amplitude, far below rounding)
    is negligible; the rounding noise of the node values, ``eps |omega|``, is amplified
    by the derivative of the interpolant, at most ``p^2 / rad`` (Markov's inequality):
    about ``1e-13 |omega| bandwidth`` at a cell's centre, more for a time at a short
    piece's end (``test/test_sensor.py`` measures it against a double-double finite
    difference).

    Parameters
    ----------
    traj : Trajectory
    t : (N,) times [s].
    piece : (N,) int, optional
        The piece of each time (default: the piece holding it, a boundary the later one).
    near : TruthRFU, optional
        A truth at ``t`` (e.g. ``Trajectory.dead_reckoned``) whose position stands for the
        position over each cell: no position is solved.  The position enters
        ``omega_ib^b`` only through the earth and transport rates, whose change over a
        cell (at most 1 s) is left out of the derivative then (for run means, not for
        the increments).

    Returns
    -------
    (N, 3) ndarray [rad/s^2]
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    k = traj.piece_index(t) if piece is None else np.broadcast_to(piece, t.shape)
    starts = traj.starts[k]
    length = np.array([pc.T for pc in traj.pieces])[k]
    bw = np.array([pc.bandwidth() for pc in traj.pieces])[k]
    tau = np.clip(t - starts, 0.0, length)
    half = np.minimum(np.minimum(wr / np.maximum(bw, 1e-300), 1.0), 0.5 * length)
    a = np.clip(tau - half, 0.0, length - 2.0 * half)
    mid = a + half
    x = chebyshev.nodes(points)
    nodes = mid[:, None] + half[:, None] * x[None, :]
    if near is None:
        om, _, _ = traj.rates_and_force(nodes.ravel(), np.repeat(k, points), local=True)
    else:
        tr = traj.evaluate_local(nodes.ravel(), np.repeat(k, points), position=False)
        for name in ("lat", "lon", "h"):
            getattr(tr, name)[:] = np.repeat(getattr(near, name), points)
        om, _, _ = traj.rates_and_force(None, truth=tr)
    coef = chebyshev.fit(om.reshape(len(t), points, 3), points)      # (N, p, 3)
    dcoef = np.polynomial.chebyshev.chebder(coef, axis=1)           # (N, p - 1, 3)
    s = (tau - mid) / half
    val = np.polynomial.chebyshev.chebval(s, np.moveaxis(dcoef, 1, 0).transpose(0, 2, 1),
                                          tensor=False)             # (3, N)
    return (val / half).T
