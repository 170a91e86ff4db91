"""
Errors of an estimate against the truth, matched by time stamp, by axis and as norms.

- Attitude: the angle of the error rotation ``q_est q_true^-1`` (a rotation in ENU); its
  rotation vector by ENU axis, split into *tilt* (the horizontal part, East and North: the
  error of the local level) and *heading* (about Up); and the differences of the paper's 3-1-2
  Euler angles (roll right wing down, pitch nose up, yaw counter-clockwise from North; yaw
  wrapped to (-pi, pi]), estimate minus truth.
- Velocity: ENU components, estimate minus truth, and the norm.
- Position: ENU components at the truth position (through ECEF, so the error is exact on the
  ellipsoid), and the norm.

Each component is summarised by ``max`` (of the magnitude), ``rms`` and ``final`` (signed).
The summary is accumulated (:class:`RunningStats`, :class:`ErrorAccumulator`) so that a run
evaluated in windows (``trajgen compare`` on a long bag, :class:`StreamMatcher`) gives the
numbers of the whole-run :func:`errors`, bit for bit, for any window size.
"""

from dataclasses import dataclass

import numpy as np

from . import MAT_RFU_FLU, earth
from .rotation import (euler_from_mat_bn, quat_conj, quat_multiply, quat_to_mat, quat_to_rotvec,
                       rotation_angle_between)
from .samples import NavStates
from .validation import InputError

#: Names of the components in :meth:`ErrorSeries.summary`, in array column order.
EULER_AXES = ("roll", "pitch", "yaw")
ENU_AXES = ("east", "north", "up")


#: Values per block of the sum of squares of :class:`RunningStats`.
RMS_BLOCK = 1 << 16
#: Most points :class:`ErrorAccumulator` keeps for the plots.
PLOT_POINTS = 20000


class RunningStats:
    """
    ``max |x|``, RMS and the final value of a series given in pieces of any size.

    The sum of squares is taken over fixed blocks of :data:`RMS_BLOCK` consecutive values
    (numpy's pairwise sum within a block), the block sums added in order: the result depends
    on the values only, not on how they were split into pieces.  A series of at most
    ``RMS_BLOCK`` values has the RMS ``sqrt(mean(x * x))`` of numpy, bit for bit.
    """

    def __init__(self):
        self.n = 0
        self.max = 0.0
        self.final = None
        self._sum = 0.0
        self._part = []          # squares of the open block
        self._part_n = 0

    def add(self, x):
        """Append the values ``x`` (array_like, shape (K,))."""
        x = np.asarray(x, dtype=float).ravel()
        if not len(x):
            return
        self.n += len(x)
        self.max = float(np.max([self.max, np.max(np.abs(x))]))     # NaN propagates
        self.final = float(x[-1])
        sq = x * x
        while len(sq):
            take = min(RMS_BLOCK - self._part_n, len(sq))
            self._part.append(sq[:take])
            self._part_n += take
            sq = sq[take:]
            if self._part_n == RMS_BLOCK:
                self._close_block()

    def _close_block(self):
        block = self._part[0] if len(self._part) == 1 else np.concatenate(self._part)
        self._sum += float(np.add.reduce(block))
        self._part, self._part_n = [], 0

    def result(self):
        """``{"max", "rms", "final"}`` (InputError if no value was added)."""
        if not self.n:
            raise InputError("series", "no values", 0)
        total = self._sum
        if self._part_n:
            block = self._part[0] if len(self._part) == 1 else np.concatenate(self._part)
            total += float(np.add.reduce(block))
        return {"max": self.max, "rms": float(np.sqrt(total / self.n)), "final": self.final}


def _stats(x):
    """max |x|, RMS and the final value of a series (:class:`RunningStats`)."""
    acc = RunningStats()
    acc.add(x)
    return acc.result()


@dataclass(frozen=True)
class ErrorSeries:
    """Per-sample errors at the matched times ``t`` (estimate minus truth)."""

    t: np.ndarray
    attitude_rad: np.ndarray       #: (N,) rotation angle
    attitude_axes_rad: np.ndarray  #: (N, 3) rotation vector of q_est q_true^-1: the error rotation in ENU
    velocity_mps: np.ndarray       #: (N, 3) ENU
    position_m: np.ndarray         #: (N, 3) ENU at the truth position
    euler_rad: np.ndarray = None   #: (N, 3) roll, pitch, yaw differences (yaw wrapped)

    @property
    def tilt_rad(self):
        """(N,) horizontal part of the error rotation: the local-level error."""
        return np.hypot(self.attitude_axes_rad[:, 0], self.attitude_axes_rad[:, 1])

    @property
    def heading_rad(self):
        """(N,) error rotation about Up (positive: counter-clockwise, like yaw)."""
        return self.attitude_axes_rad[:, 2]

    def components(self):
        """
        The summarised series, by summary key: ``(group, name) -> (N,)`` array (group None
        for the norms).
        """
        out = {(None, "attitude_error_rad"): self.attitude_rad,
               (None, "velocity_error_mps"): np.linalg.norm(self.velocity_mps, axis=1),
               (None, "position_error_m"): np.linalg.norm(self.position_m, axis=1)}
        if self.euler_rad is not None:
            out.update({("attitude_error_by_axis_rad", k): self.euler_rad[:, i]
                        for i, k in enumerate(EULER_AXES)})
        out[("attitude_error_by_axis_rad", "tilt")] = self.tilt_rad
        out[("attitude_error_by_axis_rad", "heading")] = self.heading_rad
        out.update({("velocity_error_enu_mps", k): self.velocity_mps[:, i]
                    for i, k in enumerate(ENU_AXES)})
        out.update({("position_error_enu_m", k): self.position_m[:, i]
                    for i, k in enumerate(ENU_AXES)})
        return out

    def summary(self):
        """
        The ``trajgen compare --json`` object.

        Keys: ``attitude_error_rad``, ``velocity_error_mps``, ``position_error_m`` (norms);
        ``attitude_error_by_axis_rad`` with ``roll``, ``pitch``, ``yaw``, ``tilt``,
        ``heading``; ``velocity_error_enu_mps`` and ``position_error_enu_m`` with ``east``,
        ``north``, ``up``; each a ``{"max", "rms", "final"}``; ``duration_s``, ``samples``.
        """
        acc = ErrorAccumulator(plot_points=0)
        acc.add(self)
        return acc.summary()


_GROUPS = ("attitude_error_by_axis_rad", "velocity_error_enu_mps", "position_error_enu_m")


class ErrorAccumulator:
    """
    The summary of an :class:`ErrorSeries` given in consecutive pieces, and a decimated copy
    of it for the plots.

    ``summary()`` is :meth:`ErrorSeries.summary` of the concatenated pieces, bit for bit, for
    any split (:class:`RunningStats`).  The plot copy keeps every ``stride``-th sample
    (counted from the first); ``stride`` doubles whenever more than ``plot_points`` samples
    would be kept, so the copy has between ``plot_points / 2`` and ``plot_points`` samples
    once the run is longer than that, and every sample before.

    Parameters
    ----------
    plot_points : int
        Most samples of the plot copy (0: keep none).
    """

    def __init__(self, plot_points=PLOT_POINTS):
        self.plot_points = int(plot_points)
        self.stats = None
        self.samples = 0
        self.t_first = None
        self.t_last = None
        self.stride = 1
        self._kept = []           # (global indices, ErrorSeries) of the plot copy
        self._kept_n = 0
        self._euler = None

    def add(self, err):
        """Append the samples of ``err`` (an :class:`ErrorSeries`, after the previous ones)."""
        n = len(err.t)
        if not n:
            return
        comps = err.components()
        if self.stats is None:
            self.stats = {k: RunningStats() for k in comps}
            self._euler = err.euler_rad is not None
            self.t_first = err.t[0]
        for k, x in comps.items():
            self.stats[k].add(x)
        self.t_last = err.t[-1]
        if self.plot_points > 0:
            idx = np.arange(self.samples, self.samples + n)
            keep = idx % self.stride == 0
            if keep.any():
                self._kept.append((idx[keep], _take(err, keep)))
                self._kept_n += int(keep.sum())
            while self._kept_n > self.plot_points:
                self.stride *= 2
                self._kept = [(i[i % self.stride == 0], _take(e, i % self.stride == 0))
                              for i, e in self._kept]
                self._kept_n = sum(len(i) for i, _ in self._kept)
        self.samples += n

    def summary(self):
        """The ``trajgen compare --json`` object (see :meth:`ErrorSeries.summary`)."""
        if self.stats is None:
            raise InputError("ins", "no estimate shares a time stamp with the truth", None,
                             show_value=False)
        out = {}
        for (group, name), acc in self.stats.items():
            if group is None:
                out[name] = acc.result()
        for group in _GROUPS:
            out[group] = {name: acc.result() for (g, name), acc in self.stats.items()
                          if g == group}
        out["duration_s"] = float(self.t_last - self.t_first)
        out["samples"] = int(self.samples)
        return out

    def series(self):
        """The plot copy: an :class:`ErrorSeries` of every ``stride``-th sample."""
        parts = [e for _, e in self._kept]
        if not parts:
            raise InputError("ins", "no estimate shares a time stamp with the truth", None,
                             show_value=False)
        cat = (lambda name: np.concatenate([getattr(e, name) for e in parts]))
        return ErrorSeries(t=cat("t"), attitude_rad=cat("attitude_rad"),
                           attitude_axes_rad=cat("attitude_axes_rad"),
                           velocity_mps=cat("velocity_mps"), position_m=cat("position_m"),
                           euler_rad=cat("euler_rad") if self._euler else None)


def _take(err, mask):
    return ErrorSeries(t=err.t[mask], attitude_rad=err.attitude_rad[mask],
                       attitude_axes_rad=err.attitude_axes_rad[mask],
                       velocity_mps=err.velocity_mps[mask], position_m=err.position_m[mask],
                       euler_rad=None if err.euler_rad is None else err.euler_rad[mask])


_NAV = ("t", "q_nb", "v_n", "lat", "lon", "h")


def _cat_nav(parts):
    return NavStates(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in _NAV})


def _slice_nav(nav, sl):
    return NavStates(**{f: getattr(nav, f)[sl] for f in _NAV})


class StreamMatcher:
    """
    :func:`errors` of an estimate against the truth, both given in pieces (each stream in
    increasing time): the same matches as :func:`match_times` on the whole streams (the
    nearest truth time, the later one on a tie, accepted within ``tol``), so the pieces of
    :class:`ErrorSeries` it returns concatenate to the whole-run one.

    Memory: the truth is kept from ``tol`` before the newest estimate time on (all of it
    until the first estimate), the estimates until a later truth time has arrived.

    Parameters
    ----------
    tol : float
        Matching tolerance [s] (as :func:`match_times`).
    """

    def __init__(self, tol=1e-7):
        self.tol = tol
        self._truth = []
        self._est = []

    def add(self, *, estimate=None, truth=None):
        """Give the next estimate and / or truth states (NavStates, increasing ``t``)."""
        if truth is not None and len(truth):
            self._truth.append(truth)
        if estimate is not None and len(estimate):
            self._est.append(estimate)

    def errors(self, final=False):
        """
        The errors of the estimates whose match is decided (every one when ``final``).

        Returns
        -------
        ErrorSeries or None
            None when no estimate is decided or none of them matched.
        """
        if not self._est or not self._truth:
            if final:
                self._est = []
            return None
        truth = self._truth[0] if len(self._truth) == 1 else _cat_nav(self._truth)
        est = self._est[0] if len(self._est) == 1 else _cat_nav(self._est)
        n = len(est.t) if final else int(np.searchsorted(est.t, truth.t[-1], side="right"))
        ready, rest = _slice_nav(est, slice(0, n)), _slice_nav(est, slice(n, None))
        self._est = [rest] if len(rest.t) else []
        if n:
            keep = int(np.searchsorted(truth.t, ready.t[-1] - self.tol, side="left"))
            truth_kept = _slice_nav(truth, slice(keep, None))
        else:
            truth_kept = truth
        self._truth = [truth_kept] if len(truth_kept.t) else []
        if not n:
            return None
        i, j = match_times(np.asarray(ready.t), np.asarray(truth.t), self.tol)
        if not len(i):
            return None
        return _series(ready, truth, i, j)


def euler_angles(q_nb):
    """
    The paper's 3-1-2 Euler angles of attitudes ``q_nb`` (body FLU -> ENU, (x, y, z, w)).

    Returns
    -------
    ndarray, shape (N, 3)
        roll, pitch, yaw [rad] (paper eq. 12, RFU body axes).
    """
    mat_bn_rfu = MAT_RFU_FLU @ np.swapaxes(quat_to_mat(q_nb), -1, -2)
    psi, theta, gamma = euler_from_mat_bn(mat_bn_rfu)
    return np.stack([gamma, theta, psi], axis=-1)


def euler_differences(q_est, q_true):
    """roll, pitch, yaw of ``q_est`` minus those of ``q_true`` [rad], each wrapped to (-pi, pi]."""
    d = euler_angles(q_est) - euler_angles(q_true)
    return d - 2.0 * np.pi * np.ceil((d - np.pi) / (2.0 * np.pi))


def match_times(t_est, t_true, tol=1e-7):
    """Indices (i_est, i_true) of equal stamps (within ``tol`` seconds)."""
    j = np.searchsorted(t_true, t_est)
    j = np.clip(j, 0, len(t_true) - 1)
    jl = np.clip(j - 1, 0, len(t_true) - 1)
    pick = np.where(np.abs(t_true[jl] - t_est) < np.abs(t_true[j] - t_est), jl, j)
    ok = np.abs(t_true[pick] - t_est) <= tol
    return np.nonzero(ok)[0], pick[ok]


def errors(estimate, truth):
    """
    :class:`ErrorSeries` of ``estimate`` against ``truth`` (both NavStates) at shared stamps.
    """
    i, j = match_times(np.asarray(estimate.t), np.asarray(truth.t))
    if len(i) == 0:
        raise InputError("ins", "no estimate shares a time stamp with the truth", None,
                         show_value=False)
    return _series(estimate, truth, i, j)


def _series(estimate, truth, i, j):
    """The :class:`ErrorSeries` of the matched rows ``estimate[i]`` and ``truth[j]``."""
    qe, qt = estimate.q_nb[i], truth.q_nb[j]
    ang = rotation_angle_between(qe, qt)
    d = quat_multiply(qe, quat_conj(qt))       # q_est q_true^-1: error rotation in ENU
    axes = quat_to_rotvec(d)
    dv = estimate.v_n[i] - truth.v_n[j]
    r_e = earth.geodetic_to_ecef(estimate.lat[i], estimate.lon[i], estimate.h[i])
    r_t = earth.geodetic_to_ecef(truth.lat[j], truth.lon[j], truth.h[j])
    dp = np.einsum("nij,nj->ni", earth.mat_ne(truth.lat[j], truth.lon[j]), r_e - r_t)
    return ErrorSeries(t=np.asarray(truth.t)[j], attitude_rad=ang, attitude_axes_rad=axes,
                       velocity_mps=dv, position_m=dp, euler_rad=euler_differences(qe, qt))


def format_table(summary, title=""):
    """A plain-text table of a summary (``trajgen compare``): norms, then every component."""
    rows = [("attitude [rad]", summary["attitude_error_rad"])]
    rows += [(f"  {k}", v) for k, v in summary.get("attitude_error_by_axis_rad", {}).items()]
    rows.append(("velocity [m/s]", summary["velocity_error_mps"]))
    rows += [(f"  {k}", v) for k, v in summary.get("velocity_error_enu_mps", {}).items()]
    rows.append(("position [m]", summary["position_error_m"]))
    rows += [(f"  {k}", v) for k, v in summary.get("position_error_enu_m", {}).items()]
    lines = []
    if title:
        lines.append(title)
    lines.append(f"{'error':<16}{'max':>14}{'rms':>14}{'final':>14}")
    for name, s in rows:
        lines.append(f"{name:<16}{s['max']:>14.6e}{s['rms']:>14.6e}{s['final']:>14.6e}")
    lines.append(f"{summary['samples']} samples over {summary['duration_s']:.3f} s")
    return "\n".join(lines)
