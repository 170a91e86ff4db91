"""
Ideal IMU increments from a truth :class:`~trajgen_ros.core.trajectory.Trajectory`.

Three methods (``INVERSIONS``):

``exact`` (default)
    ``dtheta_k = int omega_ib^b dt`` and ``dv_k = int f^b dt`` over ``(t_{k-1}, t_k]``: the
    outputs of ideal integrating sensors.  The integrands (eq. 13-20) are interpolated at
    Chebyshev points on cells of many samples within each piece and integrated exactly
    over every sample interval (:func:`exact_increments_rfu`); the error is at the level
    of double rounding (``test/test_imu.py``: against a double-double Gauss-Legendre
    reference on every piece type and against mpmath).  :func:`quadrature_increments_rfu`
    computes the same by Gauss-Legendre quadrature, as an independent reference.
``one_plus_previous``
    The paper's inversion (eq. 21-22, 24-27) from the truth attitude and velocity at the
    sample times: the body rotation vector over each interval (navigation-frame rotation
    included exactly), inverted through the one-sample-plus-one-previous coning relation;
    the specific-force velocity increment (gravity and Coriolis integrated exactly),
    inverted through the matching rotation and sculling relation.  Data made this way is
    exactly consistent with the one_plus_previous INS algorithm and therefore flatters it.
``traditional``
    Rates from the Euler-angle and force equations (eq. 12-20) sampled at the sample
    times, times the period.

All return RFU increments of shape (N, 3); :func:`increments` converts to FLU.
:class:`IncrementStream` gives the FLU increments of a run block by block (what
:mod:`.generate` streams), the ``one_plus_previous`` recursion carried across blocks.
"""

import math

import numpy as np

from . import chebyshev, earth
from .ddouble import two_sum
from .rotation import quat_to_rotvec, mat_to_quat
from .validation import InputError, ProgrammingError

INVERSIONS = ("exact", "one_plus_previous", "traditional")

_GL_CACHE = {}


def _gauss_legendre(n):
    if n not in _GL_CACHE:
        _GL_CACHE[n] = np.polynomial.legendre.leggauss(n)
    return _GL_CACHE[n]


def interval_integrals(traj, t_samples, dt, integrand, *, width, n_gl=8, panel_rad=0.5,
                       chunk=300_000, t_start=None):
    """
    ``int integrand dt`` over each ``(t_k - dt, t_k]`` by Gauss-Legendre quadrature.

    Sub-intervals are split at every piece boundary and cut into panels at most
    ``panel_rad / omega_max`` long (omega_max: the fastest angular frequency in the piece).

    Parameters
    ----------
    traj : Trajectory
    t_samples : (N,) interval end times [s].
    dt : float
        Sample period [s].
    integrand : callable ``(times (M,), pieces (M,)) -> (M, width)``
        Evaluated with the piece of each node forced (a node on a boundary belongs to the
        sub-interval it integrates).
    n_gl : int
        Gauss-Legendre points per panel.
    t_start : float, optional
        Start of the first interval (default ``t_samples[0] - dt``): the previous sample
        time, when the samples are one block of a longer run.

    Returns
    -------
    (N, width) ndarray
    """
    t_samples = np.asarray(t_samples, dtype=float)
    out = np.zeros((len(t_samples), width))
    if len(t_samples) == 0:
        return out
    edges = _edges(t_samples, dt, t_start)
    start, length, k, piece = _subintervals_edges(traj, edges)
    wmax = np.array([max(pc.max_omega, getattr(pc.velocity_model, "max_omega", 0.0))
                     for pc in traj.pieces])[piece]
    n_pan = np.maximum(1, np.ceil(length * wmax / panel_rad)).astype(int)
    rep = np.repeat(np.arange(len(start)), n_pan)
    first = np.repeat(np.cumsum(n_pan) - n_pan, n_pan)
    j = np.arange(len(rep)) - first
    plen = length[rep] / n_pan[rep]
    pstart = start[rep] + j * plen
    pk, ppiece = k[rep], piece[rep]
    x, w = _gauss_legendre(n_gl)
    per = max(1, chunk // n_gl)
    for c0 in range(0, len(pstart), per):
        sl = slice(c0, c0 + per)
        nodes = pstart[sl, None] + 0.5 * plen[sl, None] * (x[None, :] + 1.0)
        values = integrand(nodes.ravel(), np.repeat(ppiece[sl], n_gl))
        wts = (0.5 * plen[sl, None] * w[None, :]).ravel()
        idx = np.repeat(pk[sl], n_gl)
        for col in range(width):
            out[:, col] += np.bincount(idx, weights=wts * values[:, col], minlength=len(t_samples))
    return out


#: Chebyshev points per cell of :func:`exact_increments_rfu`.
CHEB_POINTS = 12
#: Largest ``w r`` of a cell (w: the piece's bandwidth [rad/s], r: the cell's half-length
#: [s]): the first neglected Chebyshev coefficient of ``sin(w t)`` is then
#: ``2 J_12(0.3) ~ 5e-19`` of its amplitude.
CHEB_WR = 0.3
#: Longest cell [s] (pieces of zero bandwidth: holds, straight flight).
CHEB_MAX_CELL = 2.0
#: A cell whose two last coefficients exceed this fraction of the largest integrand value
#: in it (rates and specific force separately), plus the noise that the rounding of the
#: node times leaves in the values (``8 eps |t| bandwidth`` of it), is halved and fitted
#: again.
CHEB_TAIL = 1e-15
_CHEB_MAX_LEVELS = 12


def exact_increments_rfu(traj, t_samples, dt, *, points=CHEB_POINTS, wr=CHEB_WR,
                         chunk=1 << 16, t_start=None, sensor=None):
    """
    Exact increments over ``(t_k - dt, t_k]`` from Chebyshev interpolants, RFU.

    The integrands (eq. 13-20) are smooth within a piece.  Each piece's stretch of the
    run is cut into cells of half-length at most ``wr / bandwidth`` (``bandwidth``: a bound
    on the angular frequencies of the piece's motion, :meth:`Piece.bandwidth`) made of
    whole sample intervals where they fit; the integrands are interpolated at ``points``
    Chebyshev points per cell, and each sample interval's increment is the exact integral
    of the interpolant over it (:func:`chebyshev.integrate_means`: the interval's length
    times the interpolant's mean over it, without the cancellation of an antiderivative
    difference).  A cell whose last coefficients are not at rounding level is halved and
    fitted again, so an unexpected bandwidth costs time, not accuracy.  Sample intervals
    are split at every piece boundary (a node on a boundary is evaluated by the piece it
    integrates).

    Parameters
    ----------
    traj : Trajectory
    t_samples : (N,) interval end times [s]; ``t_samples[k] - dt`` is the interval start.
    dt : float
        Sample period [s].
    points : int
        Chebyshev points per cell.
    wr : float
        Largest bandwidth times cell half-length.
    chunk : int
        Sample intervals per vectorized batch (bounds the memory).
    t_start : float, optional
        Start of the first interval (default ``t_samples[0] - dt``), see
        :func:`interval_integrals`.
    sensor : SensorModel, optional
        A mounted IMU (:mod:`.sensor`): its smooth integrands on the cells, its boundary
        term at the interval ends; None: the IMU at base_link in its axes.

    Returns
    -------
    dtheta, dv : (N, 3) [rad], [m/s] in the RFU body frame (sensor axes, RFU labels, with
        a ``sensor``).
    """
    t_samples = np.asarray(t_samples, dtype=float)
    n = len(t_samples)
    out = np.zeros((n, 6))
    if n == 0:
        return out[:, :3], out[:, 3:]
    edges = _edges(t_samples, dt, t_start)
    start, length, k, piece = _subintervals_edges(traj, edges)
    bandwidth = np.array([pc.bandwidth() for pc in traj.pieces])
    rate_floor = 8.0 * np.finfo(float).eps * np.array([getattr(pc, "rate_peak", float)()
                                                       for pc in traj.pieces])
    if sensor is not None:
        bandwidth = sensor.bandwidth(bandwidth)
        rate_floor = rate_floor + 8.0 * np.finfo(float).eps * sensor.rate_extra
    r_max = np.minimum(0.5 * CHEB_MAX_CELL, wr / np.maximum(bandwidth, 1e-300))
    # sub-intervals longer than a cell (low rates, fast motion) are cut into equal panels
    n_pan = np.maximum(1, np.ceil(length / (2.0 * r_max[piece]))).astype(int)
    if np.any(n_pan > 1):
        start, length, k, piece = _panels(start, length, k, piece, n_pan)
    # whole sample intervals per cell
    per_cell = np.maximum(1, np.floor(2.0 * r_max / dt)).astype(int)[piece]
    for _ in range(_CHEB_MAX_LEVELS):
        bad = []
        for sl in _cell_chunks(piece, per_cell, chunk):
            bad.append(_cheb_chunk(traj, bandwidth, start[sl], length[sl], k[sl], piece[sl],
                                   per_cell[sl], points, out, rate_floor=rate_floor,
                                   sensor=sensor))
        bad = np.concatenate(bad)
        if not bad.any():
            break
        start, length, k, piece, per_cell = (a[bad] for a in (start, length, k, piece,
                                                              per_cell))
        # halve the cells; a cell of one interval has its interval cut in two
        one = per_cell == 1
        if np.any(one):
            start, length, k, piece = _panels(start, length, k, piece, np.where(one, 2, 1))
            per_cell = np.repeat(per_cell, np.where(one, 2, 1))
        per_cell = np.maximum(1, per_cell // 2)
    else:  # pragma: no cover - a bandwidth beyond any cell size: accept the last fit
        for sl in _cell_chunks(piece, per_cell, chunk):
            _cheb_chunk(traj, bandwidth, start[sl], length[sl], k[sl], piece[sl],
                        per_cell[sl], points, out, accept=True, sensor=sensor)
    if sensor is not None:
        out[:, 3:] += sensor.boundary_increments(traj, edges)
    return out[:, :3], out[:, 3:]


def _panels(start, length, k, piece, n_pan):
    """Cut sub-interval i into ``n_pan[i]`` equal panels."""
    rep = np.repeat(np.arange(len(start)), n_pan)
    first = np.repeat(np.cumsum(n_pan) - n_pan, n_pan)
    j = np.arange(len(rep)) - first
    plen = length[rep] / n_pan[rep]
    pstart = start[rep] + j * plen
    # the last panel ends exactly where its sub-interval did
    last = j == n_pan[rep] - 1
    plen = np.where(last, start[rep] + length[rep] - pstart, plen)
    return pstart, plen, k[rep], piece[rep]


def _cell_ids(piece, per_cell):
    """Cell number of each sub-interval: runs of one piece cut every ``per_cell``."""
    n = len(piece)
    new_run = np.ones(n, dtype=bool)
    new_run[1:] = piece[1:] != piece[:-1]
    run_first = np.flatnonzero(new_run)
    run = np.cumsum(new_run) - 1
    pos = np.arange(n) - run_first[run]
    new_cell = new_run | (pos % per_cell == 0)
    return np.cumsum(new_cell) - 1, new_cell


def _cell_chunks(piece, per_cell, chunk):
    """Slices of about ``chunk`` sub-intervals that end on cell boundaries."""
    _, new_cell = _cell_ids(piece, per_cell)
    firsts = np.flatnonzero(new_cell)
    bounds = [0]
    while bounds[-1] < len(piece):
        j = np.searchsorted(firsts, bounds[-1] + chunk, side="left")
        bounds.append(int(firsts[j]) if j < len(firsts) else len(piece))
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def _cheb_chunk(traj, bandwidth, start, length, k, piece, per_cell, points, out,
                accept=False, rate_floor=None, sensor=None):
    """
    Fit, check and integrate the cells of one chunk; add the good cells' integrals to
    ``out`` (rows ``k``).  Returns the mask of sub-intervals in cells that failed.
    ``rate_floor`` (per piece, rad/s): the rounding noise of the rate values where their
    terms cancel, allowed in the rates' tail on top of the relative bound.
    """
    cell, new_cell = _cell_ids(piece, per_cell)
    first = np.flatnonzero(new_cell)
    last = np.append(first[1:], len(piece)) - 1
    a = start[first]
    b = start[last] + length[last]
    mid, rad = 0.5 * (a + b), 0.5 * (b - a)
    x = chebyshev.nodes(points)
    # Nodes in the piece's own time, in double-double: an increment averages the
    # integrand over a small part of its cell, so the rounding noise of the node values
    # is not averaged out as with many nodes per interval; their time arguments (and the
    # phases made from them) are therefore kept exact to well below their rounding.
    t0 = traj.starts[piece[first]]
    mid_l, mid_lo = two_sum(mid, -t0)
    tau, tau_lo = two_sum(mid_l[:, None], rad[:, None] * x[None, :])
    tau_lo = tau_lo + mid_lo[:, None]
    om, f, _ = traj.rates_and_force(tau.ravel(), np.repeat(piece[first], points), local=True,
                                    tau_lo=tau_lo.ravel())
    if sensor is not None:
        # global node times t0 + tau + tau_lo (a vibration's phases) in double-double
        t_hi, t_e = two_sum(np.repeat(t0, points), tau.ravel())
        om, f = sensor.integrand(om, f, t_hi, t_e + tau_lo.ravel())
    values = np.concatenate([om, f], axis=1).reshape(len(first), points, 6)
    # fit the variation about the middle node: a constant integrand fits with no noise
    ref = values[:, points // 2, :].copy()
    coef = chebyshev.fit(values - ref[:, None, :], points)
    coef[:, 0, :] += ref
    ok = np.ones(len(first), dtype=bool)
    if not accept:
        noise = 8.0 * np.finfo(float).eps * (np.abs(mid - t0) + rad) * bandwidth[piece[first]]
        for g in (slice(0, 3), slice(3, 6)):
            tail = np.abs(coef[:, -2:, g]).max(axis=(1, 2))
            scale = np.abs(values[:, :, g]).max(axis=(1, 2))
            floor = rate_floor[piece[first]] if rate_floor is not None and g.start == 0 else 0.0
            ok &= tail <= (CHEB_TAIL + noise) * scale + floor
    good = ok[cell]
    c = cell[good]
    # not clipped to [-1, 1]: the rounding of ``mid`` leaves the cell's ends a rounding
    # outside, and the interpolant holds there just as well
    u = (start[good] - mid[c]) / rad[c]
    v = (start[good] + length[good] - mid[c]) / rad[c]
    count = (last - first + 1)[ok]
    inc = length[good, None] * chebyshev.integrate_cells(coef[ok], count, u, v)
    kk = k[good]
    if len(kk):
        k0 = kk.min()
        kk = kk - k0
        span = int(kk.max()) + 1
        for col in range(6):
            out[k0:k0 + span, col] += np.bincount(kk, weights=inc[:, col], minlength=span)
    return ~good


def quadrature_increments_rfu(traj, t_samples, dt, *, n_gl=8, panel_rad=0.5, chunk=300_000,
                              sensor=None):
    """
    The exact increments by Gauss-Legendre quadrature (:func:`interval_integrals`), RFU:
    an independent way to the same numbers as :func:`exact_increments_rfu` (a reference
    for tests and the bench).

    Parameters
    ----------
    traj : Trajectory
    t_samples : (N,) interval end times [s]; ``t_samples[k] - dt`` is the interval start.
    dt : float
        Sample period [s].
    n_gl, panel_rad, chunk
        See :func:`interval_integrals`.
    sensor : SensorModel, optional
        As :func:`exact_increments_rfu`.

    Returns
    -------
    dtheta, dv : (N, 3) [rad], [m/s] in the RFU body frame (sensor axes with a ``sensor``).
    """
    def rates_and_force(times, pieces):
        om, f, _ = traj.rates_and_force(times, pieces)
        if sensor is not None:
            om, f = sensor.integrand(om, f, times)
        return np.hstack([om, f])

    both = interval_integrals(traj, t_samples, dt, rates_and_force, width=6, n_gl=n_gl,
                              panel_rad=panel_rad, chunk=chunk)
    if sensor is not None:
        both[:, 3:] += sensor.boundary_increments(traj, _edges(np.asarray(t_samples, dtype=float),
                                                               dt, None))
    return both[:, :3], both[:, 3:]


def _edges(t_samples, dt, t_start):
    """Interval edges: the start of the first interval, then the sample times."""
    first = t_samples[0] - dt if t_start is None else float(t_start)
    return np.concatenate([[first], t_samples])


def _subintervals_edges(traj, edges):
    bps = traj.breakpoints[1:-1]
    bps = bps[(bps > edges[0]) & (bps < edges[-1])]
    all_e = np.union1d(edges, bps)   # a boundary near a sample time leaves a tiny sub-interval
    start, stop = all_e[:-1], all_e[1:]
    mid = 0.5 * (start + stop)
    k = np.searchsorted(edges, mid) - 1
    piece = traj.piece_index(mid)
    return start, stop - start, k, piece


def traditional_increments_rfu(traj, t_samples, dt, *, sensor=None):
    """Rates and specific force at the sample times times ``dt`` (eq. 12-20), RFU (with a
    ``sensor``: its pointwise values, :meth:`.sensor.SensorModel.rates_and_force`)."""
    if sensor is not None:
        om, f = sensor.rates_and_force(traj, np.asarray(t_samples, dtype=float))
        return om * dt, f * dt
    om, f, _ = traj.rates_and_force(np.asarray(t_samples, dtype=float))
    return om * dt, f * dt


def _solve_i_plus_skew(u, b):
    """Solve ``(I + [u x]) x = b`` in closed form (rows of u, b)."""
    ub = np.sum(u * b, axis=-1, keepdims=True)
    return (b + ub * u - np.cross(u, b)) / (1.0 + np.sum(u * u, axis=-1, keepdims=True))


def _mat_rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def nav_frame_rotation(traj, tr_prev, tr_next, dt):
    """
    ``C_{n_k}^{n_{k-1}}``: the navigation frame at t_k seen from the one at t_{k-1}
    (inertial rotation of the local-level frame: Earth rotation and transport), exact.
    """
    w = earth.OMEGA_IE if traj.earth_rate else 0.0
    ne_prev = earth.mat_ne(tr_prev.lat, tr_prev.lon)
    ne_next = earth.mat_ne(tr_next.lat, tr_next.lon)
    # C_{e_k}^{e_{k-1}}: the Earth frame turns by w dt about z relative to inertial space
    rz = _mat_rz(w * dt)
    return np.einsum("nij,jk,nlk->nil", ne_prev, rz, ne_next)


def gravity_coriolis_increments(traj, t_samples, dt, *, n_gl=8, t_start=None):
    """
    ``int (g^n - (2 w_ie^n + w_en^n) x v^n) dt`` over each interval (exact quadrature), (N, 3).

    ``t_start``: start of the first interval (see :func:`interval_integrals`).
    """
    def gravity_coriolis(times, pieces):
        tr = traj.evaluate(times, pieces)
        w_ie = earth.earth_rate_n(tr.lat) if traj.earth_rate else np.zeros((len(tr.t), 3))
        w_en = earth.transport_rate_n(tr.lat, tr.h, tr.v_n)
        return (earth.gravity_n(tr.lat, tr.h, traj.gravity_model)
                - np.cross(2 * w_ie + w_en, tr.v_n))

    return interval_integrals(traj, t_samples, dt, gravity_coriolis, width=3, n_gl=n_gl,
                              t_start=t_start)


def one_plus_previous_increments_rfu(traj, t_samples, dt, *, t_start=None, carry=None):
    """
    The paper's one-sample-plus-one-previous inversion (eq. 21-22, 24-27), RFU.

    Parameters
    ----------
    traj : Trajectory
    t_samples : (N,) interval end times [s].
    dt : float
        Sample period [s].
    t_start : float, optional
        The sample time before ``t_samples[0]`` (default ``t_samples[0] - dt``).
    carry : list of 6 floats, optional
        ``dtheta_{k-1}, dv_{k-1}`` (RFU) of the sample before ``t_samples[0]``; zeros (the
        run's start) by default.  When given, it is updated in place to this block's last
        increments, so consecutive blocks continue the recursion exactly.

    Returns
    -------
    dtheta, dv : (N, 3) [rad], [m/s] in the RFU body frame.

    Notes
    -----
    The paper's eq. 25 prints the rotation term as ``1/12 dtheta x dv``; eq. 27 (and the
    velocity-update theory it inverts) uses ``1/2 dtheta x dv``, which is what is done here.
    """
    t_samples = np.asarray(t_samples, dtype=float)
    t_all = _edges(t_samples, dt, t_start)
    tr = traj.evaluate(t_all)
    n = len(t_samples)
    prev = _index(tr, slice(0, n))
    nxt = _index(tr, slice(1, n + 1))
    c_nn = nav_frame_rotation(traj, prev, nxt, dt)                    # C_{n_k}^{n_{k-1}}
    # C_{b_k}^{b_{k-1}} = C_n^b(k-1) C_{n_k}^{n_{k-1}} C_b^n(k)
    c_bb = np.einsum("nij,njk,nlk->nil", prev.mat_bn, c_nn, nxt.mat_bn)
    phi = quat_to_rotvec(mat_to_quat(c_bb))                           # rotation vector
    zeta = quat_to_rotvec(mat_to_quat(c_nn))
    dv_gc = gravity_coriolis_increments(traj, t_samples, dt, t_start=t_all[0])
    dv_n = nxt.v_n - prev.v_n - dv_gc
    # v_k = v_{k-1} + (I - 1/2 [zeta x]) C_b^n(k-1) dv_sf + dv_gc  ->  solve for dv_sf
    dv_sf_n = _solve_i_plus_skew(-0.5 * zeta, dv_n)
    dv_sf = np.einsum("nij,nj->ni", prev.mat_bn, dv_sf_n)
    dtheta = np.empty((n, 3))
    dv = np.empty((n, 3))
    last = _recursive_inversion(phi.tolist(), dv_sf.tolist(), dtheta, dv,
                                (0.0,) * 6 if carry is None else tuple(carry))
    if carry is not None:
        carry[:] = last
    return dtheta, dv


def _solve_scalar(ux, uy, uz, bx, by, bz):
    """``(I + [u x]) x = b`` for one vector, plain floats (the recursion's hot path)."""
    ub = ux * bx + uy * by + uz * bz
    d = 1.0 + ux * ux + uy * uy + uz * uz
    return ((bx + ub * ux - (uy * bz - uz * by)) / d,
            (by + ub * uy - (uz * bx - ux * bz)) / d,
            (bz + ub * uz - (ux * by - uy * bx)) / d)


def _recursive_inversion(phi, dv_sf, dtheta, dv, prev):
    """
    The sample-by-sample part of the inversion: eq. 22 and eq. 27 (plain floats), from
    ``prev = (dtheta_{k-1}, dv_{k-1})`` (6 floats); returns the last sample's 6 floats.
    """
    tpx, tpy, tpz, vpx, vpy, vpz = prev     # dtheta_{k-1}, dv_{k-1}
    for k, ((px, py, pz), (sx, sy, sz)) in enumerate(zip(phi, dv_sf)):
        tx, ty, tz = _solve_scalar(tpx / 12.0, tpy / 12.0, tpz / 12.0, px, py, pz)  # (eq. 22)
        # (eq. 27): rhs = dv_sf - 1/12 dv_{k-1} x dtheta_k
        rx = sx - (vpy * tz - vpz * ty) / 12.0
        ry = sy - (vpz * tx - vpx * tz) / 12.0
        rz = sz - (vpx * ty - vpy * tx) / 12.0
        vx, vy, vz = _solve_scalar(0.5 * tx + tpx / 12.0, 0.5 * ty + tpy / 12.0,
                                   0.5 * tz + tpz / 12.0, rx, ry, rz)
        dtheta[k] = (tx, ty, tz)
        dv[k] = (vx, vy, vz)
        tpx, tpy, tpz, vpx, vpy, vpz = tx, ty, tz, vx, vy, vz
    return tpx, tpy, tpz, vpx, vpy, vpz


def _index(tr, sl):
    from .trajectory import TruthRFU
    return TruthRFU(t=tr.t[sl], mat_bn=tr.mat_bn[sl], omega_nb_b=tr.omega_nb_b[sl], v_n=tr.v_n[sl],
                    a_n=tr.a_n[sl], lat=tr.lat[sl], lon=tr.lon[sl], h=tr.h[sl])


def increments(traj, t_samples, dt, *, inversion="exact"):
    """
    Ideal increments over ``(t_k - dt, t_k]`` in the FLU body frame.

    With an ``imu_mount`` in the trajectory's scenario, the increments of the mounted IMU in
    imu_link axes (:mod:`.sensor`).

    Returns
    -------
    dtheta, dv : (N, 3) FLU [rad], [m/s].
    """
    sensor = sensor_for(traj, inversion)
    if inversion == "exact":
        th, v = exact_increments_rfu(traj, t_samples, dt, sensor=sensor)
    elif inversion == "one_plus_previous":
        th, v = one_plus_previous_increments_rfu(traj, t_samples, dt)
    elif inversion == "traditional":
        th, v = traditional_increments_rfu(traj, t_samples, dt, sensor=sensor)
    else:
        raise InputError("inversion", f"must be one of {list(INVERSIONS)}", inversion)
    from .trajectory import rfu_to_flu
    return rfu_to_flu(th), rfu_to_flu(v)   # MAT_FLU_RFU @ each row


def sensor_for(traj, inversion, seed=0):
    """The scenario's :class:`.sensor.SensorModel` (None: IMU at base_link, no vibration;
    ``seed``: the random vibration's phases); refused with ``one_plus_previous``, which
    inverts the base_link truth attitude and velocity."""
    from .sensor import sensor_model
    sensor = sensor_model(getattr(traj, "scenario", None), seed)
    if sensor is not None and inversion == "one_plus_previous":
        raise InputError("inversion", "one_plus_previous inverts the base_link truth and "
                         "cannot model an imu_mount or vibration; use exact or traditional",
                         inversion)
    return sensor


class IncrementStream:
    """
    Ideal FLU increments of a run block by block: block ``(k_a, k_b]`` holds the samples
    ``k_a + 1 ... k_b`` (stamps ``k / rate``, intervals from ``(k - 1) / rate``).

    ``exact`` and ``traditional`` increments depend on the block only through the layout of
    its computation (Chebyshev cells start at the block's first sample); the
    ``one_plus_previous`` recursion carries ``dtheta_{k-1}, dv_{k-1}`` from block to block,
    so blocks must come in order, each starting where the last ended.

    Parameters
    ----------
    traj : Trajectory
    rate_hz : float
        IMU sample rate [Hz].
    inversion : {"exact", "one_plus_previous", "traditional"}
    seed : int
        The run seed (a random vibration's phases, :mod:`.vibration`).
    """

    def __init__(self, traj, rate_hz, inversion="exact", seed=0):
        if inversion not in INVERSIONS:
            raise InputError("inversion", f"must be one of {list(INVERSIONS)}", inversion)
        self.traj = traj
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.inversion = inversion
        self.sensor = sensor_for(traj, inversion, seed)
        self._carry = [0.0] * 6
        self._next = 0

    @property
    def carries_state(self):
        """True when a block depends on the ones before it (``one_plus_previous``)."""
        return self.inversion == "one_plus_previous"

    def block(self, k_a, k_b):
        """
        Increments of samples ``k_a + 1 ... k_b``.

        Returns
        -------
        dtheta, dv : (k_b - k_a, 3) FLU [rad], [m/s].

        Raises
        ------
        ProgrammingError
            A ``one_plus_previous`` block not starting where the last one ended.
        """
        from .trajectory import rfu_to_flu
        if self.carries_state and k_a != self._next:
            raise ProgrammingError(f"one_plus_previous blocks must be consecutive: block from "
                                   f"{k_a}, expected {self._next}")
        self._next = k_b
        t = np.arange(k_a + 1, k_b + 1) / self.rate_hz
        t_start = k_a / self.rate_hz
        if self.inversion == "exact":
            th, v = exact_increments_rfu(self.traj, t, self.dt, t_start=t_start,
                                         sensor=self.sensor)
        elif self.inversion == "one_plus_previous":
            th, v = one_plus_previous_increments_rfu(self.traj, t, self.dt, t_start=t_start,
                                                     carry=self._carry)
        else:
            th, v = traditional_increments_rfu(self.traj, t, self.dt, sensor=self.sensor)
        return rfu_to_flu(th), rfu_to_flu(v)
