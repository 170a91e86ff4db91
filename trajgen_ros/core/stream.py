"""
The INS input stream: IMU messages in arbitrary batches -> ordered, paired increments.

One code path for the offline ``trajgen ins`` (a bag read in windows) and the live ``ins`` node
(whatever arrived since the last timer tick): both hand their decoded batches to
:class:`ImuInput`, take the paired increments from it, pick the initial epoch with
:func:`initial_epoch` and the IMU period with :func:`imu_period_ns`, and integrate with
:class:`trajgen_ros.core.strapdown.StrapdownIns` -- which stays the only classifier of the
stamp spacing (regular, gap, irregular, long gap; :meth:`StrapdownIns.screen`).

Nothing here logs: every irregularity is returned as a :class:`StreamEvent`, and the caller
says it (the node logs the first of each kind, the CLI prints a note per topic).

Stamps are integer nanoseconds (ROS time) throughout, ``int64`` arrays of shape (N,).
"""

from dataclasses import dataclass

import numpy as np

from .samples import NavStates
from .strapdown import STAMP_TOLERANCE, StrapdownIns
from .validation import InputError

__all__ = ["EVENT_KINDS", "PERIOD_SPACINGS", "StreamEvent", "StampPairer", "ImuInput",
           "InsInput", "time_base_ns", "imu_period_ns",
           "initial_epoch", "order_notes", "unpaired_notes"]

#: What a :class:`StreamEvent` can say.
EVENT_KINDS = ("duplicate", "out_of_order", "unpaired", "before_initial", "irregular", "gap",
               "long_gap", "halted")

#: Stamp spacings the period estimator looks at (the first ones of the stream).
PERIOD_SPACINGS = 1000


@dataclass(frozen=True)
class StreamEvent:
    """
    Something the input stream dropped, and why.

    Attributes
    ----------
    kind : str
        One of :data:`EVENT_KINDS`: ``duplicate`` (a stamp equal to the newest of its topic),
        ``out_of_order`` (an earlier one), ``unpaired`` (a Δθ or Δv whose partner of the same
        stamp can no longer come), ``before_initial`` (paired increments that end at or before
        the initial epoch).
    n : int
        How many messages (increments) this event covers (>= 1).
    stamp_ns : int
        The first stamp concerned [ns].
    topic : str
        The input key (``dtheta``, ``dv``, ``imu``) or topic name the caller gave.
    seconds : float or None
        The length of a ``long_gap`` [s].
    """

    kind: str
    n: int
    stamp_ns: int
    topic: str = ""
    seconds: float = None


def _as_stamps(stamps, field):
    s = np.asarray(stamps)
    if s.ndim != 1 or (s.size and s.dtype.kind not in "iu"):
        raise InputError(field, "stamps must be integer nanoseconds of shape (N,)",
                         getattr(s, "shape", None))
    return s.astype(np.int64, copy=False)


class StampPairer:
    """
    Messages of one or two topics in arbitrary batches -> rows paired by stamp, in stamp
    order; duplicate and out-of-order stamps of a topic, and rows whose partner can no longer
    arrive, dropped with an event.

    Parameters
    ----------
    keys : tuple of one or two str
        The topics' keys (one key: the ordering filter alone).
    widths : tuple of int
        Columns of each key's values.
    topics : mapping key -> str, optional
        Names put in the events' ``topic`` (default: the keys).

    Notes
    -----
    A stamp of one topic that is older than the newest stamp of the other topic and has no
    partner is unpaired for good: a partner could only come out of order, and would be dropped.
    So what is held back (:attr:`held`) is bounded by the skew between the two topics, and
    :meth:`take` returns rows in increasing stamp order, across calls.
    """

    def __init__(self, keys, widths, topics=None):
        self.keys = tuple(keys)
        self.topics = {k: (topics or {}).get(k, k) for k in self.keys}
        self.last = {k: None for k in self.keys}
        self._pend = {k: (np.empty(0, np.int64), np.empty((0, w)))
                      for k, w in zip(self.keys, widths)}
        self._ready = []
        #: Totals of the events so far: (kind, key) -> count.
        self.counts = {}

    def _event(self, events, kind, key, stamps):
        if len(stamps):
            self.counts[(kind, key)] = self.counts.get((kind, key), 0) + len(stamps)
            events.append(StreamEvent(kind, int(len(stamps)), int(stamps[0]),
                                      self.topics[key]))

    def add(self, key, stamps, values):
        """
        One decoded batch of one topic, in arrival order.

        Parameters
        ----------
        key : str
            One of ``keys``.
        stamps : array_like of int, shape (N,)
            Header stamps [ns].
        values : array_like, shape (N, width)

        Returns
        -------
        list of StreamEvent
            Duplicates, out-of-order stamps and unpaired rows found by this batch.
        """
        if key not in self.keys:
            raise InputError("key", f"must be one of {', '.join(self.keys)}", key)
        s = _as_stamps(stamps, f"{self.topics[key]}.stamp")
        v = np.asarray(values, dtype=float)
        if v.shape != (len(s), self._pend[key][1].shape[1]):
            raise InputError(f"{self.topics[key]}.values", "must have one row per stamp",
                             v.shape)
        events = []
        if len(s):
            last = self.last[key]
            prior = np.maximum.accumulate(np.concatenate([[np.iinfo(np.int64).min if last is
                                                           None else last], s]))[:-1]
            keep = s > prior
            self._event(events, "duplicate", key, s[s == prior])
            self._event(events, "out_of_order", key, s[s < prior])
            s, v = s[keep], v[keep]
            if len(s):
                self.last[key] = int(s[-1])
                ps, pv = self._pend[key]
                self._pend[key] = (np.concatenate([ps, s]), np.concatenate([pv, v]))
        if len(self.keys) == 1:
            ps, pv = self._pend[key]
            if len(ps):
                self._ready.append((ps, pv))
                self._pend[key] = (ps[:0], pv[:0])
            return events
        ka, kb = self.keys
        (sa, va), (sb, vb) = self._pend[ka], self._pend[kb]
        common, ia, ib = np.intersect1d(sa, sb, assume_unique=True, return_indices=True)
        if len(common):
            self._ready.append((common, va[ia], vb[ib]))
        for k, (ps, pv), used, other in ((ka, (sa, va), ia, kb), (kb, (sb, vb), ib, ka)):
            rest = np.ones(len(ps), dtype=bool)
            rest[used] = False
            newest = self.last[other]
            stale = rest & (ps < newest) if newest is not None else np.zeros_like(rest)
            self._event(events, "unpaired", k, ps[stale])
            held = rest & ~stale
            self._pend[k] = (ps[held], pv[held])
        return events

    def take(self):
        """
        The rows paired since the last call.

        Returns
        -------
        stamps : int64 ndarray (K,)
            Increasing [ns].
        *values : ndarray (K, width)
            Each key's values at those stamps, in the order of ``keys``.
        """
        parts, self._ready = self._ready, []
        if not parts:
            return (np.empty(0, np.int64),) + tuple(np.empty((0, p[1].shape[1]))
                                                    for p in self._pend.values())
        if len(parts) == 1:
            return parts[0]
        return tuple(np.concatenate(x) for x in zip(*parts))

    @property
    def held(self):
        """Smallest stamp held back waiting for its partner [ns], or None."""
        firsts = [int(p[0][0]) for p in self._pend.values() if len(p[0])]
        return min(firsts) if firsts else None

    def close(self):
        """
        End of the stream: what still waits for a partner is unpaired (two keys).

        Returns
        -------
        list of StreamEvent
        """
        events = []
        if len(self.keys) == 2:
            for k in self.keys:
                ps, pv = self._pend[k]
                self._event(events, "unpaired", k, ps)
                self._pend[k] = (ps[:0], pv[:0])
        return events


class ImuInput(StampPairer):
    """
    The IMU side of the INS input: Δθ and Δv paired by stamp, or ``imu/data_raw`` rates.

    Parameters (keyword-only)
    -------------------------
    source : {"increments", "imu"}
        ``increments``: batches come as ``add("dtheta", stamps, (N, 3) rad)`` and
        ``add("dv", stamps, (N, 3) m/s)``, and :meth:`take` returns ``(stamps, dtheta, dv)``;
        ``imu``: as ``add("imu", stamps, values)`` with ``values`` (N, 6) angular velocity
        [rad/s] then linear acceleration [m/s^2], and :meth:`take` returns
        ``(stamps, rates (K, 6))`` (the caller multiplies by the nominal period).
    topics : mapping key -> str, optional
        Names put in the events' ``topic``.
    """

    def __init__(self, *, source="increments", topics=None):
        if source not in ("increments", "imu"):
            raise InputError("source", "must be increments or imu", source)
        self.source = source
        if source == "increments":
            super().__init__(("dtheta", "dv"), (3, 3), topics)
        else:
            super().__init__(("imu",), (6,), topics)


def unpaired_notes(counts, names):
    """
    One line per topic that had unpaired increments (what ``trajgen ins`` prints).

    Parameters
    ----------
    counts : dict
        :attr:`ImuInput.counts`.
    names : mapping key -> (topic, partner topic)

    Returns
    -------
    list of str
    """
    out = []
    for key, (topic, other) in names.items():
        n = counts.get(("unpaired", key), 0)
        if n:
            out.append(f"{topic}: {n} message(s) without a {other} message of the same stamp; "
                       "skipped")
    return out


def order_notes(counts, topics):
    """
    One line per topic and kind that had repeated or earlier stamps dropped.

    Parameters
    ----------
    counts : dict
        :attr:`StampPairer.counts`.
    topics : mapping key -> topic name

    Returns
    -------
    list of str
    """
    out = []
    for (kind, key), n in counts.items():
        if kind in ("duplicate", "out_of_order"):
            what = "the stamp of" if kind == "duplicate" else "an earlier stamp than"
            out.append(f"{topics[key]}: {n} message(s) with {what} the one before; dropped")
    return out


def imu_period_ns(stamps):
    """
    The nominal IMU period [ns] from stamps, when nothing (metadata, a parameter) says it.

    The median of the first :data:`PERIOD_SPACINGS` spacings of increasing stamps.  The
    median, not the minimum: a missing message makes a spacing of two or more periods and a
    jittered stamp one a little shorter or longer, and the median ignores both as long as
    they are fewer than half -- the minimum takes the shortest jittered spacing, and with it
    every regular spacing looks irregular.  The first spacings only, so that the estimate
    needs bounded memory and is the same offline (a bag read in windows) and live (what
    arrived in the first second).

    Parameters
    ----------
    stamps : array_like of int, shape (N,), N >= 2
        Increasing stamps [ns].

    Returns
    -------
    float
        The period [ns].

    Raises
    ------
    InputError
        Fewer than two stamps.
    """
    s = _as_stamps(stamps, "stamps")
    if len(s) < 2:
        raise InputError("stamps", "cannot infer the IMU period from fewer than 2 messages",
                         len(s))
    return float(np.median(np.diff(s[:PERIOD_SPACINGS + 1])))


def initial_epoch(truth_ns, imu_ns, dt_ns, tolerance):
    """
    The initial epoch: the first truth stamp that starts an IMU interval.

    The interval of the increment stamped ``s`` is ``(s - dt, s]``.  The epoch is the first
    truth stamp ``s0`` whose next increment (the first with a stamp after ``s0``) ends
    ``dt`` later, within ``tolerance * dt``.  The increments up to ``s0`` come before it and
    are not integrated.

    Parameters
    ----------
    truth_ns : array_like of int, shape (M,)
        Increasing stamps of the truth samples (odom and fix paired) [ns].
    imu_ns : array_like of int, shape (K,)
        Increasing stamps of the paired increments [ns].
    dt_ns : float
        IMU period [ns].
    tolerance : float
        Relative tolerance of the spacing (``core.strapdown.STAMP_TOLERANCE``).

    Returns
    -------
    (i, j) or None
        ``truth_ns[i]`` is the epoch and ``imu_ns[j]`` the first increment after it; None
        while undecided (no truth stamp matched and the last truth stamp has no increment
        after it yet, or nothing to look at).  ``j`` increments come before the epoch.
    """
    t = _as_stamps(truth_ns, "truth_ns")
    s = _as_stamps(imu_ns, "imu_ns")
    if not len(t) or not len(s):
        return None
    j = np.searchsorted(s, t, side="right")
    has = j < len(s)
    jj = np.minimum(j, len(s) - 1)
    ok = has & (np.abs((s[jj] - t) / dt_ns - 1.0) <= tolerance)
    if not ok.any():
        return None
    i = int(np.argmax(ok))
    return i, int(j[i])


def time_base_ns(start_ns):
    """
    The whole second at or before ``start_ns`` [ns]: the time base of the INS (its ``t`` are
    seconds after it, exact as floats for the first 2**53 ns).
    """
    return (int(start_ns) // 1_000_000_000) * 1_000_000_000


class InsInput:
    """
    A live INS input in batches of any size -> runs of :class:`StrapdownIns` (what the ins
    node does between receiving messages and publishing states).

    The IMU side is :class:`ImuInput`; the truth side (``initial_source="truth"``) a
    :class:`StampPairer` of the odom and fix stamps (the caller keeps the messages by stamp
    and decodes the one :meth:`epoch` picks).  Once :meth:`start` has begun a run,
    :meth:`step` screens the paired increments with :meth:`StrapdownIns.screen` (irregular
    ones dropped, gaps bridged, a gap longer than ``max_gap_s`` ending the run) and
    integrates them.  Every drop is a :class:`StreamEvent`; nothing is logged.

    Parameters (keyword-only)
    -------------------------
    source : {"increments", "imu"}
        As :class:`ImuInput`; ``imu`` rates are made increments with the nominal period.
    initial_source : {"truth", "parameters"}
        A long gap re-initialises from the next truth pair (truth) or halts the integration.
    topics : mapping key -> str, optional
        Names for the events (``dtheta``, ``dv``, ``imu``, ``odom``, ``fix``).
    """

    def __init__(self, *, source="increments", initial_source="truth", topics=None):
        if initial_source not in ("truth", "parameters"):
            raise InputError("initial_source", "must be truth or parameters", initial_source)
        self.initial_source = initial_source
        self.imu = ImuInput(source=source, topics=topics)
        self.truth = StampPairer(("odom", "fix"), (0, 0), topics) \
            if initial_source == "truth" else None
        self.ins = None
        self.halted = False
        self.runs = 0
        self.dt_ns = None
        self.base_ns = None
        self._ready = []              # paired increments not yet integrated: (stamps, a, b)
        self._truth_ns = np.empty(0, np.int64)

    # -- input

    def add(self, key, stamps, values=None):
        """
        One decoded batch of one topic; ``values`` for the IMU keys (see :class:`ImuInput`),
        none for ``odom`` / ``fix``.

        Returns
        -------
        list of StreamEvent
        """
        if key in ("odom", "fix"):
            if self.truth is None:
                return []
            s = _as_stamps(stamps, key)
            events = self.truth.add(key, s, np.empty((len(s), 0)))
            got = self.truth.take()[0]
            if len(got):
                self._truth_ns = np.concatenate([self._truth_ns, got])
            return events
        events = self.imu.add(key, stamps, values)
        got = self.imu.take()
        if len(got[0]):
            if len(got) == 2:
                got = (got[0], got[1][:, :3], got[1][:, 3:])
            self._ready.append(got)
        return events

    @property
    def pending(self):
        """Paired increments waiting to be integrated."""
        return sum(len(r[0]) for r in self._ready)

    def ready_stamps(self):
        """Stamps [ns] of the paired increments waiting to be integrated."""
        r = self._ready_arrays()
        return np.empty(0, np.int64) if r is None else r[0]

    def stale_truth(self, stamps, keep):
        """
        Forget all but the newest ``keep`` paired truth stamps; returns those of ``stamps``
        (the caller's truth messages, by stamp [ns]) that can no longer be an epoch: older
        than the oldest one kept.
        """
        if len(self._truth_ns) > keep:
            self._truth_ns = self._truth_ns[len(self._truth_ns) - keep:]
        if not len(self._truth_ns):
            return []
        oldest = int(self._truth_ns[0])
        return [s for s in stamps if s < oldest]

    def _ready_arrays(self):
        if len(self._ready) > 1:
            self._ready = [tuple(np.concatenate(x) for x in zip(*self._ready))]
        return self._ready[0] if self._ready else None

    def period_ns(self, given_s=None):
        """
        The nominal IMU period [ns]: ``given_s`` [s] (a parameter, the metadata) if set, else
        :func:`imu_period_ns` of the paired increments so far, or None (fewer than 2).
        """
        if given_s:
            return float(given_s) * 1e9
        r = self._ready_arrays()
        return imu_period_ns(r[0]) if r is not None and len(r[0]) >= 2 else None

    def epoch(self, dt_ns):
        """
        The initial epoch [ns] (:func:`initial_epoch` of the held truth and increments, with
        the tolerance of :data:`core.strapdown.STAMP_TOLERANCE`), or None while undecided.
        """
        r = self._ready_arrays()
        if r is None:
            return None
        pick = initial_epoch(self._truth_ns, r[0], dt_ns, STAMP_TOLERANCE)
        return None if pick is None else int(self._truth_ns[pick[0]])

    # -- runs

    def start(self, initial, *, epoch_ns, dt_ns, start_ns, mount=None, vibration=None,
              **ins_options):
        """
        Begin a run at ``epoch_ns`` from the state ``initial`` (its ``t`` is replaced by the
        epoch in the run's time base).

        Parameters
        ----------
        initial : NavStates
            One state: the truth at the epoch, or the initial parameters.
        epoch_ns : int
        dt_ns : float
            The nominal IMU period [ns].
        start_ns : int
            ROS time of the scenario start (the metadata's), else the epoch: the time base is
            its whole second (:func:`time_base_ns`).
        mount : ImuMount, optional
            An IMU mounting to compensate (:class:`~.mount_ins.MountedIns`: the run
            navigates base_link from imu_link increments).
        vibration : Vibration, optional
            The IMU's vibration on ``mount`` (:func:`~.mount_ins.vibration_from_metadata`):
            the run starts at the vibrating IMU's state at the epoch, its time from
            ``start_ns`` (the scenario start) for the vibration.
        **ins_options
            Keyword arguments of :class:`StrapdownIns` (``dt``, ``initial`` and ``gaps``
            excepted: the live stream bridges).

        Returns
        -------
        (NavStates, list of StreamEvent)
            The initial state (to publish first) and ``before_initial`` for the increments
            up to the epoch, which are not integrated.
        """
        self.dt_ns = float(dt_ns)
        self.base_ns = time_base_ns(start_ns)
        t0 = (int(epoch_ns) - self.base_ns) / 1e9
        init = NavStates(t=np.array([t0]), q_nb=initial.q_nb[:1], v_n=initial.v_n[:1],
                         lat=initial.lat[:1], lon=initial.lon[:1], h=initial.h[:1],
                         omega_nb_b=initial.omega_nb_b[:1], a_n=initial.a_n[:1])
        if mount is None:
            self.ins = StrapdownIns(initial=init, dt=self.dt_ns / 1e9, gaps="bridge",
                                    **ins_options)
        else:
            from .mount_ins import MountedIns
            t_vib = np.array([(int(epoch_ns) - int(start_ns)) / 1e9])
            self.ins = MountedIns(initial=init, dt=self.dt_ns / 1e9, mount=mount,
                                  vibration=vibration, t_vibration=t_vib, gaps="bridge",
                                  **ins_options)
        self.runs += 1
        self._truth_ns = self._truth_ns[self._truth_ns > epoch_ns]
        events = []
        r = self._ready_arrays()
        if r is not None:
            before = r[0] <= epoch_ns
            if before.any():
                events.append(StreamEvent("before_initial", int(before.sum()), int(epoch_ns)))
                self._ready = [tuple(x[~before] for x in r)] if (~before).any() else []
        return init, events

    @property
    def start_s(self):
        """The run's time base as whole seconds (what the encoders take as ``start_time``)."""
        return self.base_ns // 1_000_000_000

    def step(self, tail="single_sample"):
        """
        Integrate the paired increments received so far.

        Returns
        -------
        states : list of NavStates
            To publish, in order (a run ended by a long gap included its tail).
        events : list of StreamEvent
            ``irregular`` (dropped), ``gap`` (bridged), ``long_gap`` (with ``seconds``; the
            run is finished: :attr:`ins` is None again for a new :meth:`start`, or
            :attr:`halted`), ``halted`` (not integrated).
        """
        r = self._ready_arrays()
        self._ready = []
        if r is None or not len(r[0]):
            return [], []
        stamps, a, b = r
        if self.halted:
            return [], [StreamEvent("halted", len(stamps), int(stamps[0]))]
        if self.imu.source == "imu":
            dt = self.dt_ns / 1e9
            a, b = a * dt, b * dt                       # as io.decode.imu_samples does
        t = (stamps - self.base_ns) / 1e9
        keep, gaps, long_gap = self.ins.screen(t)
        events = [StreamEvent("gap", n, int(stamps[i])) for i, n in gaps]
        end = len(t) if long_gap is None else long_gap[0]
        bad = ~keep[:end]
        if bad.any():
            events.append(StreamEvent("irregular", int(bad.sum()),
                                      int(stamps[:end][bad][0])))
        states = []
        if keep.any():
            states.append(self.ins.feed(t[keep], a[keep], b[keep]))
        if long_gap is None:
            return states, events
        i, seconds = long_gap
        events.append(StreamEvent("long_gap", 1, int(stamps[i]), seconds=float(seconds)))
        states.append(self.ins.finish(tail=tail))
        rest = (stamps[i:], r[1][i:], r[2][i:])
        if self.initial_source == "truth":
            self.ins = None
            self._ready = [rest]                    # for the next epoch
        else:
            self.halted = True
            events.append(StreamEvent("halted", len(rest[0]), int(rest[0][0])))
        return states, events
