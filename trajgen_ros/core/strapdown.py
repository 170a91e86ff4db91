"""
Reference strapdown INS: two-speed mechanization in the ENU frame on WGS-84.

The INS integrates IMU increments (``ImuSamples``: FLU body frame, ``dtheta`` [rad] and
``dv`` [m/s] over ``(t_k - dt, t_k]``) from a known initial state.  It is written to be
trusted to the digit: under pure coning and sculling its error is the error theory
predicts (``core.coning``), and with exact data under benign motion it adds nothing
measurable.

Structure (Savage 1998, "Strapdown inertial navigation integration algorithm design",
parts 1 and 2, JGCD 21(1), (2))
----------------------------------------------------------------------------------
An update m spans ``N`` increments (``T = N dt``, nominal period; see *Time base*).

- High rate, vectorized over all the updates of a chunk: rotation vector ``phi`` (coning)
  and specific-force increment ``dv_sf`` (rotation and sculling) in b(m-1), with the
  algorithm's weights (``core.strapdown_algorithms``: :data:`ALGORITHMS`,
  :func:`compensate`).
- Low rate, sequential, one pass per update (``core.strapdown_kernel``, named steps)::

    mid-interval values by linear extrapolation from the previous update:
        v_mid, lat_mid, h_mid;   omega_ie^n(lat_mid), omega_en^n(lat_mid, h_mid, v_mid)
    zeta   = (omega_ie^n + omega_en^n) T                       nav-frame rotation
    dv_sf^n = (I - 1/2 [zeta x]) C_b^n(m-1) dv_sf
    v_m    = v_(m-1) + dv_sf^n + (g^n - (2 omega_ie^n + omega_en^n) x v_mid) T
    position, trapezoidal (compensated sums): v_avg = (v_(m-1) + v_m)/2,
        h_m = h + vU_avg T,  lat_m = lat + vN_avg T/(R_M + h_avg),
        lon_m = lon + vE_avg T/((R_N + h_avg) cos lat_mid)
    q_nb(m) = q(-zeta') * q_nb(m-1) * q(phi)
        with zeta' recomputed from the interpolated mid-interval velocity v_avg.

  The loop runs compiled (numba) when available, else as plain Python, from the same
  source (``kernel`` option; the two agree to rounding).

- ``higher_order=True``: the next terms of the high-rate series (the third- and
  fourth-order rotation vector terms, the second-order velocity term on the polynomial fit
  of the increments and the third-order one; ``core.strapdown_algorithms``) and the two-step Adams-Moulton mean of
  the velocity in the Coriolis, transport-rate and position terms (``core.strapdown_kernel``,
  ``quadrature = 1``).  On smooth motion each of them removes a truncation that the
  second-order forms leave: the time variation of rate and force inside an update
  (``T^4`` per update), the cube of the rotation (``|dTheta|^2 |dTheta x dV| / 24``), and
  ``T^2 j / 12`` of the trapezoidal mean velocity.

The neglected terms are second order in ``zeta`` (|zeta| ~ 7e-7 rad at T = 0.01 s): at rest
the split form leaves ``-1/4 zeta x (zeta x dV^n)`` per update (~7e-15 m/s at 100 Hz,
growing as T^2 per unit time).  Measured at rest, 1 h, 45 deg, exact data: horizontal
4e-5 m (single_sample) to 3e-5 m (four_sample), attitude <= 7e-12 rad (roundoff), and
the unstable vertical channel 6e-5 m to 9e-4 m.  The first update extrapolates with the
initial ``a_n``.

One-time effects: ``one_plus_previous`` has no previous increment at the first update
(zeros are used, reported); the ``omega_nb_b`` and ``a_n`` of the output are
update averages (``(dTheta - C_n^b zeta') / T`` and ``(v_m - v_(m-1)) / T``).

Input policy (the same in :func:`run_ins` and in the streaming :class:`StrapdownIns`)
-------------------------------------------------------------------------------------
- non-finite ``dtheta``/``dv``/``t`` -> :class:`InputError` naming the array and index;
- stamp spacing ``d`` with ``d <= 0`` (duplicate or out of order) -> ``InputError``;
- ``|d/dt - 1| <= STAMP_TOLERANCE``: regular (jitter tolerated, nominal period used);
- ``d/dt`` within ``STAMP_TOLERANCE`` of an integer ``k >= 2``: a gap of ``k - 1``
  missing increments.  ``gaps="error"`` (default) -> ``InputError``; ``gaps="bridge"``
  fills them by linear interpolation between the increments on either side and counts
  them in the report (``bridged_increments``, ``gaps``) -- a gap longer than ``max_gap_s``
  (default 1 s) is an ``InputError`` all the same (interpolating over it would be fiction,
  and a stamp jump of hours would allocate gigabytes);
- any other spacing -> ``InputError`` (irregular stamps);
- increments left over when the count is not a multiple of ``N``: ``tail="single_sample"``
  (default) integrates each with the single-sample form, ``tail="drop"`` leaves them out;
  either way the count is in the report, never silent.

Time base
---------
The integration uses the nominal period (``T = N dt``), by the design contract that the
increments are recovered exactly with it; stamps are only checked.  The output states
carry the stamp of the last increment of each update; the initial state is at
``t[0] - dt``, the start of the first increment.

Gravity
-------
``gravity_model`` is ``"wgs84"`` or ``"paper"`` as in ``core.earth`` (the same formulas,
written out for scalars in ``core.earth_scalar``), or ``"none"`` (zero gravity) for
algorithm studies in inertial space together with ``earth_rate=False``.
"""

import math
import numpy as np

from . import earth, earth_scalar, strapdown_kernel
from .samples import ImuSamples, NavStates
from .strapdown_algorithms import ALGORITHMS, AlgorithmSpec, compensate
from .strapdown_kernel import KERNELS
from .strapdown_report import InsReport, InsResult
from .validation import InputError

__all__ = ["AlgorithmSpec", "ALGORITHMS", "GRAVITY_MODELS", "KERNELS", "STAMP_TOLERANCE",
           "TAIL_POLICIES", "GAP_POLICIES", "InsReport", "InsResult", "StrapdownIns",
           "compensate", "prepare_kernel", "run_ins"]

#: Gravity models accepted by the INS ("none": zero gravity, for inertial-space studies).
GRAVITY_MODELS = earth.GRAVITY_MODELS + ("none",)
#: Relative tolerance of the stamp spacing against ``dt`` (regular / gap classification).
STAMP_TOLERANCE = 0.05
#: What happens to increments left over when their count is not a multiple of N.
TAIL_POLICIES = ("single_sample", "drop")
#: What happens at a gap in the stamps.
GAP_POLICIES = ("error", "bridge")
#: Longest gap bridged by default [s].
MAX_GAP_S = 1.0
#: Increments integrated per block inside :meth:`StrapdownIns.feed` (bounds the size of the
#: vectorized temporaries; the result does not depend on it).
BLOCK = 1 << 16
_FIELDS = ("t", "q_nb", "v_n", "lat", "lon", "h", "omega_nb_b", "a_n")


def prepare_kernel(kernel: str = "auto") -> str:
    """
    Build (or load from numba's disk cache) the compiled low-rate loop now, once per process.

    A real-time consumer (the ROS ins node) calls it before it subscribes, so that its first
    updates do not wait for the compilation (seconds on the first run after an install).

    Parameters
    ----------
    kernel : {"auto", "compiled", "python"}

    Returns
    -------
    str
        The kernel a :class:`StrapdownIns` with this choice runs: "compiled" or "python".

    Raises
    ------
    InputError
        Unknown choice, or "compiled" where numba cannot build it.
    """
    _check_choice("kernel", kernel, KERNELS)
    if kernel == "python":
        return "python"
    if strapdown_kernel.compiled_available():
        return "compiled"
    if kernel == "compiled":
        raise InputError("kernel", "the compiled kernel needs numba (pip install numba): "
                         f"{strapdown_kernel.compiled_unavailable_reason()}", kernel)
    return "python"


def _empty_states():
    """A NavStates of no element."""
    return NavStates(t=np.empty(0), q_nb=np.empty((0, 4)), v_n=np.empty((0, 3)),
                     lat=np.empty(0), lon=np.empty(0), h=np.empty(0),
                     omega_nb_b=np.empty((0, 3)), a_n=np.empty((0, 3)))


def _concat_states(parts):
    """One NavStates from consecutive ones."""
    return NavStates(**{name: np.concatenate([getattr(p, name) for p in parts])
                        for name in _FIELDS})


def _check_choice(field_name, value, choices):
    if not isinstance(value, str) or value not in choices:
        raise InputError(field_name, f"must be one of {', '.join(choices)}", value)


def _check_finite(field_name, arr, width):
    a = np.asarray(arr, dtype=float)
    if width is None:
        if a.ndim != 1:
            raise InputError(field_name, "must have shape (N,)", a.shape)
    elif a.ndim != 2 or a.shape[1] != width:
        raise InputError(field_name, f"must have shape (N, {width})", a.shape)
    bad = ~np.isfinite(a)
    if bad.any():
        idx = int(np.argwhere(bad)[0][0])
        raise InputError(f"{field_name}[{idx}]", "must be finite", a[idx].tolist())
    return a


#: Largest rotation one increment may carry [rad]: at pi or more per IMU period the attitude
#: is aliased and no strapdown algorithm can integrate it.
MAX_DTHETA_RAD = math.pi
#: Largest specific force an increment may imply [m/s^2] (1e5 g: beyond any IMU).
MAX_SPECIFIC_FORCE = 1e6


def _check_plausible(dth, dv, dt):
    """InputError naming the first increment no IMU can produce (e.g. an overflowed 1e30)."""
    for name, x, bound, unit in (("imu.dtheta", dth, MAX_DTHETA_RAD, "rad"),
                                 ("imu.dv", dv, MAX_SPECIFIC_FORCE * dt, "m/s")):
        norm = np.sqrt(np.einsum("ij,ij->i", x, x))
        bad = norm > bound
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(f"{name}[{k}]", f"is implausible: |{name.split('.')[1]}| = "
                             f"{float(norm[k]):.3g} {unit} in one period of {dt:g} s (at most "
                             f"{bound:.3g} {unit})", x[k].tolist())


class StrapdownIns:
    """
    Streaming form of the INS (the ROS ins node uses it; :func:`run_ins` wraps it).

    Parameters (keyword-only)
    -------------------------
    initial : NavStates
        Element 0 is the state at ``t0 = initial.t[0]``, the start of the first increment.
    dt : float
        Nominal IMU period [s].
    algorithm : str
        Key of :data:`ALGORITHMS`.
    gravity_model : {"wgs84", "paper", "none"}
    earth_rate : bool
        False treats OMEGA_IE as 0 everywhere (attitude, Coriolis).
    second_order_rotation : bool
    higher_order : bool
        The higher-order terms and quadrature (module doc).
    gaps : {"error", "bridge"}
    max_gap_s : float
        Longest gap ``gaps="bridge"`` fills [s].
    kernel : {"auto", "compiled", "python"}
        The low-rate loop: compiled by numba (``"auto"`` when numba imports) or plain
        Python; the same steps, agreeing to rounding.

    Use :meth:`feed` with consecutive chunks and :meth:`finish` once at the end; each
    returns the states of the updates it completed, and :meth:`report` says what was done.
    """

    def __init__(self, *, initial: NavStates, dt: float, algorithm: str,
                 gravity_model: str = "wgs84", earth_rate: bool = True,
                 second_order_rotation: bool = False, gaps: str = "error",
                 kernel: str = "auto", max_gap_s: float = MAX_GAP_S,
                 higher_order: bool = False):
        _check_choice("algorithm", algorithm, tuple(ALGORITHMS))
        if isinstance(max_gap_s, bool) or not isinstance(max_gap_s, (int, float)) \
                or not max_gap_s > 0.0:
            raise InputError("max_gap_s", "must be a number > 0 [s]", max_gap_s)
        self.max_gap_s = float(max_gap_s)
        _check_choice("gravity_model", gravity_model, GRAVITY_MODELS)
        _check_choice("gaps", gaps, GAP_POLICIES)
        self.kernel = prepare_kernel(kernel)
        if not isinstance(earth_rate, (bool, np.bool_)):
            raise InputError("earth_rate", "must be a bool", earth_rate)
        if not isinstance(second_order_rotation, (bool, np.bool_)):
            raise InputError("second_order_rotation", "must be a bool", second_order_rotation)
        if not isinstance(higher_order, (bool, np.bool_)):
            raise InputError("higher_order", "must be a bool", higher_order)
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise InputError("imu.dt", "must be a number", dt) from None
        if not (math.isfinite(dt) and dt > 0.0):
            raise InputError("imu.dt", "must be finite and > 0", dt)
        if not isinstance(initial, NavStates) or len(initial) < 1:
            raise InputError("initial", "must be a non-empty NavStates", type(initial).__name__)
        q = np.asarray(initial.q_nb[0], dtype=float)
        v = np.asarray(initial.v_n[0], dtype=float)
        a = np.asarray(initial.a_n[0], dtype=float)
        pos = np.array([initial.lat[0], initial.lon[0], initial.h[0]], dtype=float)
        for name, val in (("initial.t", np.array([initial.t[0]], dtype=float)),
                          ("initial.q_nb", q), ("initial.v_n", v), ("initial.a_n", a),
                          ("initial.lat/lon/h", pos)):
            if not np.all(np.isfinite(val)):
                raise InputError(name, "must be finite", val.tolist())
        nq = float(np.linalg.norm(q))
        if abs(nq - 1.0) > 1e-6:
            raise InputError("initial.q_nb", "must be a unit quaternion (x, y, z, w)", q.tolist())
        if abs(pos[0]) >= 0.5 * math.pi - 1e-9:
            raise InputError("initial.lat", "must be inside (-pi/2, pi/2)", pos[0])
        self.spec = ALGORITHMS[algorithm]
        self.dt = dt
        self.T = self.spec.n * dt
        self.gravity_model = gravity_model
        self.earth_rate = bool(earth_rate)
        self.second_order_rotation = bool(second_order_rotation)
        self.higher_order = bool(higher_order)
        self._quadrature = 1 if self.higher_order else 0
        self.gaps_policy = gaps
        self._w_ie = earth.OMEGA_IE if self.earth_rate else 0.0
        self._g_code = earth_scalar.gravity_code(gravity_model)
        q = q / nq
        lat, h = float(pos[0]), float(pos[2])
        r_m, _ = earth.radii(lat)
        # strapdown_kernel's state: attitude, velocity, position, the previous update's rates
        # (for the mid-interval extrapolation) and the Kahan compensation of lat, lon, h
        self._state = ([float(x) for x in q] + [float(x) for x in v] + [float(x) for x in pos]
                       + [float(x) for x in a] + [float(v[1]) / (float(r_m) + h), float(v[2])]
                       + [0.0, 0.0, 0.0])
        self._t_last = float(initial.t[0])
        self._last_th = None            # last increment of the last update (previous-update term)
        self._last_v = None
        self._recv_th = None            # last increment received (gap bridging)
        self._recv_v = None
        self._pend_t = np.empty(0)
        self._pend_th = np.empty((0, 3))
        self._pend_v = np.empty((0, 3))
        self._updates = 0
        self._received = 0
        self._bridged = 0
        self._gap_list = []
        self._tail = 0
        self._tail_integrated = 0
        self._dropped = 0
        self._tail_policy = None
        self._finished = False
        self._first_without_prev = False

    # --- input checking ------------------------------------------------------------------

    def _regularize(self, t, dth, dv):
        """Check stamps against the last one seen; bridge gaps if asked (policy in module doc)."""
        full = np.concatenate([[self._t_last], t])
        d = np.diff(full) / self.dt
        bad = d <= 0.0
        if bad.any():
            i = int(np.argmax(bad))
            what = "duplicated" if d[i] == 0.0 else "out-of-order"
            where = "the initial state's time / previous stamp" if i == 0 else f"t[{i - 1}]"
            raise InputError(f"imu.t[{i}]", f"{what} stamp (not after {where} = {float(full[i])!r})",
                             float(full[i + 1]))
        k = np.rint(d)
        off = np.abs(d - k) > STAMP_TOLERANCE
        if off.any():
            i = int(np.argmax(off))
            raise InputError(f"imu.t[{i}]", f"irregular stamp spacing: {float(d[i] * self.dt)!r} s after "
                             f"{float(full[i])!r} is not a whole number of periods dt={self.dt!r}",
                             float(full[i + 1]))
        gap_idx = np.flatnonzero(k >= 2)
        if gap_idx.size == 0:
            return t, dth, dv
        long_gap = gap_idx[(k[gap_idx] - 1) * self.dt > self.max_gap_s]
        if self.gaps_policy == "bridge" and long_gap.size:
            i = int(long_gap[0])
            raise InputError(f"imu.t[{i}]", f"gap of {float((k[i] - 1) * self.dt):.6g} s "
                             f"({int(k[i]) - 1} missing increments) after {float(full[i])!r} "
                             f"is longer than max_gap_s = {self.max_gap_s:g} s (trajgen ins "
                             "--max-gap-s); not bridged", float(full[i + 1]))
        if self.gaps_policy == "error":
            i = int(gap_idx[0])
            raise InputError(f"imu.t[{i}]", f"gap of {int(k[i]) - 1} missing increment(s) after "
                             f"{float(full[i])!r} (dt={float(self.dt)!r}; gaps='bridge', "
                             "trajgen ins --gaps bridge, would interpolate them)",
                             float(full[i + 1]))
        out_t, out_th, out_v = [], [], []
        start = 0
        for i in gap_idx:
            i = int(i)
            miss = int(k[i]) - 1
            if i == 0 and self._recv_th is None:
                raise InputError("imu.t[0]", "gap before the first increment cannot be bridged "
                                 "(no increment before it)", float(full[1]))
            out_t.append(t[start:i])
            out_th.append(dth[start:i])
            out_v.append(dv[start:i])
            before_th = dth[i - 1] if i > 0 else self._recv_th
            before_v = dv[i - 1] if i > 0 else self._recv_v
            frac = (np.arange(1, miss + 1) / (miss + 1.0))[:, None]
            out_th.append(before_th + frac * (dth[i] - before_th))
            out_v.append(before_v + frac * (dv[i] - before_v))
            out_t.append(full[i] + self.dt * np.arange(1, miss + 1))
            self._bridged += miss
            self._gap_list.append((float(t[i]), miss))
            start = i
        out_t.append(t[start:])
        out_th.append(dth[start:])
        out_v.append(dv[start:])
        return np.concatenate(out_t), np.concatenate(out_th), np.concatenate(out_v)

    # --- public streaming interface -----------------------------------------------------

    def screen(self, t):
        """
        Classify stamps the way :meth:`feed` would, without raising: for a live stream that
        drops what :meth:`feed` would refuse instead of stopping.

        Each stamp is taken against the last one kept (the last one fed, at first): an
        irregular spacing (not within :data:`STAMP_TOLERANCE` of a whole number ``k >= 1`` of
        periods, duplicates and earlier stamps included) is not kept, ``k >= 2`` is a gap of
        ``k - 1`` increments, and a gap longer than ``max_gap_s`` ends the screening (what
        follows it is for a new run).

        Parameters
        ----------
        t : array_like, shape (K,)
            Interval end stamps [s], in the time base of :meth:`feed`.

        Returns
        -------
        keep : bool ndarray (K,)
            The stamps :meth:`feed` accepts, if given only those (up to ``long_gap``).
        gaps : list of (int, int)
            ``(index into t, missing increments)`` of each gap before a kept stamp.
        long_gap : (int, float) or None
            Index of the first stamp after a gap longer than ``max_gap_s`` and the gap's
            length [s]; nothing from it on is kept.
        """
        t = np.asarray(t, dtype=float)
        keep = np.zeros(len(t), dtype=bool)
        gaps = []
        last = self._t_last
        for i, s in enumerate(t.tolist()):
            d = (s - last) / self.dt
            k = round(d)
            if k < 1 or abs(d - k) > STAMP_TOLERANCE:
                continue
            if k >= 2 and (k - 1) * self.dt > self.max_gap_s:
                return keep, gaps, (i, (k - 1) * self.dt)
            if k >= 2:
                gaps.append((i, k - 1))
            keep[i] = True
            last = s
        return keep, gaps, None

    def feed(self, t, dtheta, dv):
        """
        Add consecutive increments; integrate every complete update.

        Parameters
        ----------
        t : array_like, shape (K,)
            Interval end stamps [s], continuing the previous chunk (or the initial time).
        dtheta, dv : array_like, shape (K, 3)
            FLU increments [rad], [m/s].

        Returns
        -------
        NavStates
            States at the end of each update completed by this chunk (may be empty).
        """
        parts = self._feed_parts(t, dtheta, dv)
        return parts[0] if len(parts) == 1 else _concat_states(parts)

    def _feed_parts(self, t, dtheta, dv):
        """:meth:`feed`, returning the states of each block (so a caller concatenates once)."""
        if self._finished:
            raise InputError("imu", "feed() after finish()", None, show_value=False)
        t = _check_finite("imu.t", t, None)
        dth = _check_finite("imu.dtheta", dtheta, 3)
        dvv = _check_finite("imu.dv", dv, 3)
        _check_plausible(dth, dvv, self.dt)
        if not (len(t) == len(dth) == len(dvv)):
            raise InputError("imu", "t, dtheta and dv must have the same length",
                             (len(t), len(dth), len(dvv)))
        if len(t) == 0:
            return [_empty_states()]
        self._received += len(t)
        t, dth, dvv = self._regularize(t, dth, dvv)
        self._t_last = float(t[-1])
        self._recv_th = dth[-1].copy()
        self._recv_v = dvv[-1].copy()
        # in blocks, so that the vectorized temporaries stay small (the result does not
        # depend on the block size: streaming = batch, bit for bit)
        return [self._feed_block(t[i:i + BLOCK], dth[i:i + BLOCK], dvv[i:i + BLOCK])
                for i in range(0, len(t), BLOCK)]

    def _feed_block(self, t, dth, dvv):
        """Integrate the complete updates of checked, regular increments."""
        pt = np.concatenate([self._pend_t, t])
        pth = np.concatenate([self._pend_th, dth])
        pv = np.concatenate([self._pend_v, dvv])
        n = self.spec.n
        m = len(pt) // n
        cut = m * n
        self._pend_t, self._pend_th, self._pend_v = pt[cut:], pth[cut:], pv[cut:]
        if m == 0:
            return _empty_states()
        if self.spec.uses_previous and self._last_th is None and self._updates == 0:
            self._first_without_prev = True
        phi, dv_sf, th_sum = compensate(pth[:cut], pv[:cut], self.spec.name,
                                        second_order_rotation=self.second_order_rotation,
                                        prev_dtheta=self._last_th, prev_dv=self._last_v,
                                        higher_order=self.higher_order)
        self._last_th = pth[cut - 1].copy()
        self._last_v = pv[cut - 1].copy()
        return self._integrate(pt[n - 1:cut:n], phi, dv_sf, th_sum, self.T)

    def finish(self, tail: str = "single_sample"):
        """
        Handle the increments left over (count not a multiple of N) and close the stream.

        Parameters
        ----------
        tail : {"single_sample", "drop"}
            Integrate each leftover increment with the single-sample form, or drop them;
            either way counted in :meth:`report`.

        Returns
        -------
        NavStates
            States of the tail updates (empty when nothing is left or ``tail="drop"``).
        """
        _check_choice("tail", tail, TAIL_POLICIES)
        if self._finished:
            raise InputError("imu", "finish() called twice", None, show_value=False)
        self._finished = True
        self._tail_policy = tail
        r = len(self._pend_t)
        self._tail = r
        if r == 0 or tail == "drop":
            self._dropped = r
            return _empty_states()
        self._tail_integrated = r
        th, vv = self._pend_th, self._pend_v
        phi, dv_sf, th_sum = compensate(th, vv, "single_sample",
                                        second_order_rotation=self.second_order_rotation,
                                        higher_order=self.higher_order)
        return self._integrate(self._pend_t, phi, dv_sf, th_sum, self.dt)

    def report(self):
        """The :class:`InsReport` of what was done so far."""
        return InsReport(algorithm=self.spec.name, increments_per_update=self.spec.n,
                         updates=self._updates, increments_received=self._received,
                         bridged_increments=self._bridged, gaps=tuple(self._gap_list),
                         tail_policy=self._tail_policy or "pending",
                         tail_increments=self._tail, tail_integrated=self._tail_integrated,
                         dropped_increments=self._dropped,
                         first_update_without_previous=self._first_without_prev,
                         gravity_model=self.gravity_model, earth_rate=self.earth_rate,
                         second_order_rotation=self.second_order_rotation,
                         higher_order=self.higher_order)

    # --- the sequential recursion ---------------------------------------------------------

    def _integrate(self, t_end, phi, dv_sf, th_sum, T):
        """The low-rate loop over precomputed updates (``core.strapdown_kernel``)."""
        m = len(phi)
        if self.kernel == "compiled":
            state = np.array(self._state, dtype=float)
            out = (np.empty((m, 4)), np.empty((m, 3)), np.empty(m), np.empty(m), np.empty(m),
                   np.empty((m, 3)), np.empty((m, 3)))
            strapdown_kernel.compiled_integrate()(
                state, *(np.ascontiguousarray(x, dtype=float) for x in (phi, th_sum, dv_sf)),
                float(T), self._w_ie, self._g_code, *out, self._quadrature)
            self._state = state.tolist()
        else:
            out = tuple([None] * m for _ in range(7))
            strapdown_kernel.integrate(self._state, phi.tolist(), th_sum.tolist(),
                                       dv_sf.tolist(), float(T), self._w_ie, self._g_code,
                                       *out, self._quadrature)
            out = tuple(np.array(x, dtype=float).reshape((m, w) if w > 1 else (m,))
                        for x, w in zip(out, (4, 3, 1, 1, 1, 3, 3)))
        self._updates += m
        q, v, lat, lon, h, omega, acc = out
        return NavStates(t=np.asarray(t_end, dtype=float), q_nb=q, v_n=v, lat=lat, lon=lon,
                         h=h, omega_nb_b=omega, a_n=acc)


def _select_initial(initial, t_start, dt):
    """The element of ``initial`` at ``t_start`` (within 1e-6 dt), as a one-element NavStates."""
    if not isinstance(initial, NavStates) or len(initial) < 1:
        raise InputError("initial", "must be a non-empty NavStates", type(initial).__name__)
    t = np.asarray(initial.t, dtype=float)
    hit = np.flatnonzero(np.abs(t - t_start) <= 1e-6 * dt)
    if hit.size == 0:
        raise InputError("initial.t", f"no state at the start of the first increment "
                         f"(imu.t[0] - imu.dt = {t_start!r})", float(t[0]))
    i = int(hit[0])
    sl = slice(i, i + 1)
    return NavStates(t=np.array([t_start]), q_nb=np.asarray(initial.q_nb)[sl],
                     v_n=np.asarray(initial.v_n)[sl], lat=np.asarray(initial.lat)[sl],
                     lon=np.asarray(initial.lon)[sl], h=np.asarray(initial.h)[sl],
                     omega_nb_b=np.asarray(initial.omega_nb_b)[sl],
                     a_n=np.asarray(initial.a_n)[sl])


def run_ins(imu: ImuSamples, *, initial: NavStates, algorithm: str,
            gravity_model: str = "wgs84", earth_rate: bool = True,
            second_order_rotation: bool = False, tail: str = "single_sample",
            gaps: str = "error", kernel: str = "auto",
            max_gap_s: float = None, higher_order: bool = False) -> InsResult:
    """
    Integrate a whole increment stream.

    Parameters
    ----------
    imu : ImuSamples
        Increments (FLU) over ``(t[k] - dt, t[k]]``.
    initial : NavStates
        Truth (or any) states; the element at ``imu.t[0] - imu.dt`` (within 1e-6 dt,
        normally the first) initializes the INS.  Its ``a_n`` seeds the first mid-interval
        extrapolation (zeros when unknown).
    algorithm : str
        Key of :data:`ALGORITHMS`.
    gravity_model : {"wgs84", "paper", "none"}
    earth_rate : bool
        False: OMEGA_IE treated as 0 everywhere, Coriolis included.
    second_order_rotation : bool
        Add ``1/6 dTheta x (dTheta x dV)`` to the velocity rotation term (Savage 1998).
    tail : {"single_sample", "drop"}
        Leftover increments when ``len(imu)`` is not a multiple of N (see module doc).
    gaps : {"error", "bridge"}
        Policy for missing increments (see module doc).
    kernel : {"auto", "compiled", "python"}
        The low-rate loop (see :class:`StrapdownIns`).
    max_gap_s : float, optional
        Longest gap bridged [s] (default :data:`MAX_GAP_S`).
    higher_order : bool
        The higher-order terms and quadrature of the module doc (implies the second-order
        rotation term).

    Returns
    -------
    InsResult
        ``states`` (initial state first, then one per update) and ``report``.

    Raises
    ------
    InputError
        Unknown algorithm/option, non-finite samples, bad stamps, no initial state at the
        start of the first increment.
    """
    if not isinstance(imu, ImuSamples):
        raise InputError("imu", "must be ImuSamples", type(imu).__name__)
    _check_choice("algorithm", algorithm, tuple(ALGORITHMS))
    _check_choice("tail", tail, TAIL_POLICIES)
    if len(imu) == 0:
        raise InputError("imu", "no increments", 0)
    t = _check_finite("imu.t", imu.t, None)
    try:
        dt = float(imu.dt)
    except (TypeError, ValueError):
        raise InputError("imu.dt", "must be a number", imu.dt) from None
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputError("imu.dt", "must be finite and > 0", imu.dt)
    t_start = float(t[0]) - dt
    init = _select_initial(initial, t_start, dt)
    ins = StrapdownIns(initial=init, dt=dt, algorithm=algorithm, gravity_model=gravity_model,
                       earth_rate=earth_rate, second_order_rotation=second_order_rotation,
                       gaps=gaps, kernel=kernel,
                       max_gap_s=MAX_GAP_S if max_gap_s is None else max_gap_s,
                       higher_order=higher_order)
    body = ins._feed_parts(t, imu.dtheta, imu.dv)
    rest = ins.finish(tail=tail)
    return InsResult(states=_concat_states([init] + body + [rest]), report=ins.report())
