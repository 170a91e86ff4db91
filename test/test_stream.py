"""
core.stream (the INS input: pairing, ordering, period, initial epoch) and the streamed forms of
core.evaluate (RunningStats, ErrorAccumulator, StreamMatcher): splitting a run into pieces of
any size changes nothing, bit for bit.

No tolerances where the contract is exact (the same float operations on the same values in the
same order); the RMS of a series longer than one block is compared with an exactly rounded
reference (math.fsum) to the error bound of a pairwise float sum, n * eps relative.
"""

import math

import numpy as np
import pytest

from trajgen_ros.core.evaluate import (PLOT_POINTS, RMS_BLOCK, ErrorAccumulator, RunningStats,
                                       StreamMatcher, errors)
from trajgen_ros.core.rotation import quat_from_rotvec, quat_multiply
from trajgen_ros.core.samples import NavStates
from trajgen_ros.core.strapdown import STAMP_TOLERANCE
from trajgen_ros.core.stream import (PERIOD_SPACINGS, ImuInput, StampPairer, imu_period_ns,
                                     initial_epoch, order_notes, unpaired_notes)
from trajgen_ros.core.validation import InputError

DT = 10_000_000                           # 100 Hz [ns]


def _splits(n, rng, pieces):
    """Random cut points of range(n) into about ``pieces`` parts (empty parts included)."""
    cuts = np.sort(rng.integers(0, n + 1, pieces - 1))
    return np.concatenate([[0], cuts, [n]])


def _feed_in_pieces(inp, batches, rng, pieces):
    """Give each (key, stamps, values) batch to ``inp`` in random pieces, interleaving the
    keys piece by piece; returns the events and everything taken."""
    events, taken = [], []
    cut = {k: _splits(len(s), rng, pieces) for k, s, _ in batches}
    for p in range(pieces):
        for k, s, v in batches:
            a, b = cut[k][p], cut[k][p + 1]
            events += inp.add(k, s[a:b], v[a:b])
        taken.append(inp.take())
    events += inp.close()
    taken.append(inp.take())
    return events, tuple(np.concatenate(x) for x in zip(*taken))


def test_pairing_in_any_pieces_equals_the_whole_topics_and_says_what_it_dropped():
    rng = np.random.default_rng(3)
    n = 400
    stamps = np.arange(1, n + 1, dtype=np.int64) * DT
    th, dv = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    # Δθ loses 17 and 200, Δv loses 50; Δθ repeats 100 once, Δv has 300 earlier again
    ith = np.setdiff1d(np.arange(n), [17, 200])
    ith = np.insert(ith, np.searchsorted(ith, 100) + 1, 100)
    idv = np.setdiff1d(np.arange(n), [50])
    idv = np.insert(idv, np.searchsorted(idv, 300) + 1, 250)
    batches = [("dtheta", stamps[ith], th[ith]), ("dv", stamps[idv], dv[idv])]
    want = np.setdiff1d(np.arange(n), [17, 200, 50])
    for pieces in (1, 2, 7, 60, 500):
        inp = ImuInput(source="increments", topics={"dtheta": "/imu/delta_theta",
                                                    "dv": "/imu/delta_velocity"})
        events, (s, a, b) = _feed_in_pieces(inp, batches, np.random.default_rng(pieces), pieces)
        assert np.array_equal(s, stamps[want]), pieces
        assert np.array_equal(a, th[want]) and np.array_equal(b, dv[want])
        kinds = {}
        for e in events:
            kinds[(e.kind, e.topic)] = kinds.get((e.kind, e.topic), 0) + e.n
        assert kinds == {("duplicate", "/imu/delta_theta"): 1,
                         ("out_of_order", "/imu/delta_velocity"): 1,
                         ("unpaired", "/imu/delta_theta"): 1,         # its Δv (50) is lost
                         ("unpaired", "/imu/delta_velocity"): 2}, (pieces, kinds)
        assert [e.stamp_ns for e in events if e.kind == "duplicate"] == [stamps[100]]
        assert inp.held is None
    notes = unpaired_notes(inp.counts, {"dtheta": ("/a", "/b"), "dv": ("/b", "/a")})
    assert notes == ["/a: 1 message(s) without a /b message of the same stamp; skipped",
                     "/b: 2 message(s) without a /a message of the same stamp; skipped"]
    assert len(order_notes(inp.counts, inp.topics)) == 2


def test_what_waits_for_a_partner_is_bounded_by_the_skew_of_the_topics():
    """A Δθ whose Δv is lost is dropped as soon as Δv has moved past it, not at the end."""
    inp = StampPairer(("a", "b"), (1, 1))
    s = np.arange(1, 1001, dtype=np.int64) * DT
    for k in range(0, 1000, 10):
        inp.add("a", s[k:k + 10], np.zeros((10, 1)))
        keep = [i for i in range(k, k + 10) if i != 5]          # b never has stamp 6 DT
        inp.add("b", s[keep], np.zeros((len(keep), 1)))
        assert inp.held is None                               # nothing waits: both caught up
    assert inp.counts == {("unpaired", "a"): 1}
    assert len(inp.take()[0]) == 999


def test_rates_pass_through_ordered():
    inp = ImuInput(source="imu")
    s = np.array([1, 2, 2, 3, 1, 4], dtype=np.int64) * DT
    v = np.arange(36, dtype=float).reshape(6, 6)
    events = inp.add("imu", s, v)
    got_s, got_v = inp.take()
    assert np.array_equal(got_s, np.array([1, 2, 3, 4]) * DT)
    assert np.array_equal(got_v, v[[0, 1, 3, 5]])
    assert [(e.kind, e.n) for e in events] == [("duplicate", 1), ("out_of_order", 1)]
    with pytest.raises(InputError, match="imu"):
        inp.add("dtheta", s, v[:, :3])


def test_the_period_is_the_median_spacing_robust_to_gaps_and_jitter():
    rng = np.random.default_rng(5)
    s = np.cumsum(np.full(300, DT)) + rng.integers(-DT // 50, DT // 50, 300)   # 2 % jitter
    s = np.delete(s, [10, 11, 12, 100, 200])                                   # gaps
    est = imu_period_ns(s)
    assert abs(est / DT - 1.0) < 0.02          # within the jitter, well inside STAMP_TOLERANCE
    d = np.diff(s)
    # the minimum spacing would be off by the jitter, the mean by the gaps
    assert abs(d.min() / DT - 1.0) > abs(est / DT - 1.0)
    assert abs(d.mean() / DT - 1.0) > 0.01
    # only the first PERIOD_SPACINGS spacings count (the same offline and live)
    long = np.concatenate([np.arange(PERIOD_SPACINGS + 1) * DT,
                           PERIOD_SPACINGS * DT + np.arange(1, 5000) * 2 * DT])
    assert imu_period_ns(long) == DT
    with pytest.raises(InputError, match="fewer than 2"):
        imu_period_ns([5])


def test_the_initial_epoch_is_the_first_truth_sample_that_starts_an_interval():
    imu = np.arange(1, 20, dtype=np.int64) * DT + 3 * DT // 10    # 0.3 periods off the truth
    truth = np.arange(0, 25, dtype=np.int64) * DT
    assert initial_epoch(truth, imu, DT, STAMP_TOLERANCE) is None   # never aligned
    imu = np.arange(5, 20, dtype=np.int64) * DT
    i, j = initial_epoch(truth, imu, DT, STAMP_TOLERANCE)
    assert (truth[i], imu[j], j) == (4 * DT, 5 * DT, 0)
    # truth that starts later: the increments before its first sample are not integrated
    i, j = initial_epoch(truth[8:], imu, DT, STAMP_TOLERANCE)
    assert (truth[8:][i], imu[j], j) == (8 * DT, 9 * DT, 4)
    # undecided while the increment after the last truth sample has not arrived
    assert initial_epoch(np.array([30 * DT]), imu, DT, STAMP_TOLERANCE) is None
    # a 4 % late stamp still starts the run (STAMP_TOLERANCE), a 6 % one does not
    assert initial_epoch(np.array([0]), np.array([DT * 104 // 100]), DT, STAMP_TOLERANCE) == (0, 0)
    assert initial_epoch(np.array([0]), np.array([DT * 106 // 100]), DT, STAMP_TOLERANCE) is None


# --- streamed evaluation ---------------------------------------------------------------------

def test_running_stats_are_the_same_for_any_split():
    rng = np.random.default_rng(7)
    x = rng.normal(size=3 * RMS_BLOCK + 123) * np.exp(rng.normal(size=3 * RMS_BLOCK + 123))
    ref = None
    for pieces in (1, 3, 50, 1000):
        acc = RunningStats()
        cut = _splits(len(x), rng, pieces)
        for a, b in zip(cut[:-1], cut[1:]):
            acc.add(x[a:b])
        got = acc.result()
        ref = ref or got
        assert got == ref, pieces
    assert ref["max"] == float(np.max(np.abs(x))) and ref["final"] == float(x[-1])
    exact = math.sqrt(math.fsum((x * x).tolist()) / len(x))
    assert abs(ref["rms"] / exact - 1.0) < len(x) * np.finfo(float).eps
    short = x[:RMS_BLOCK]                              # one block: numpy's mean, bit for bit
    acc = RunningStats()
    acc.add(short[:1000])
    acc.add(short[1000:])
    assert acc.result()["rms"] == float(np.sqrt(np.mean(short * short)))


def _nav(t, rng, base=None, scale=0.0):
    n = len(t)
    if base is None:
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return NavStates(t=t, q_nb=q, v_n=rng.normal(size=(n, 3)),
                         lat=rng.uniform(-1.0, 1.0, n), lon=rng.uniform(-3, 3, n),
                         h=rng.uniform(0, 1000, n))
    d = quat_from_rotvec(scale * rng.normal(size=(n, 3)))
    return NavStates(t=t, q_nb=quat_multiply(d, base.q_nb), v_n=base.v_n + scale * 10,
                     lat=base.lat + scale * 1e-6, lon=base.lon, h=base.h + scale)


def test_streamed_matching_and_summary_equal_the_whole_run_for_any_split():
    rng = np.random.default_rng(11)
    t_true = np.arange(3000) * 0.01
    truth = _nav(t_true, rng)
    # the estimate: every third truth time, a few of them off by 50 ns (matched) or 1 us (not),
    # and a run past the end of the truth
    pick = np.arange(0, 3000, 3)
    t_est = t_true[pick].copy()
    t_est[5] += 5e-8
    t_est[9] += 1e-6
    est = _nav(t_est, rng, base=NavStates(**{f: getattr(truth, f)[pick] for f in
                                              ("t", "q_nb", "v_n", "lat", "lon", "h")}),
               scale=1e-3)
    whole = errors(est, truth)
    want = whole.summary()
    for pieces in (1, 4, 37, 400):
        m, acc = StreamMatcher(), ErrorAccumulator(plot_points=10 ** 6)
        ct, ce = _splits(len(t_true), rng, pieces), _splits(len(t_est), rng, pieces)
        parts = []
        for p in range(pieces):
            sl_t, sl_e = slice(ct[p], ct[p + 1]), slice(ce[p], ce[p + 1])
            m.add(truth=NavStates(**{f: getattr(truth, f)[sl_t] for f in
                                     ("t", "q_nb", "v_n", "lat", "lon", "h")}),
                  estimate=NavStates(**{f: getattr(est, f)[sl_e] for f in
                                        ("t", "q_nb", "v_n", "lat", "lon", "h")}))
            parts.append(m.errors())
        parts.append(m.errors(final=True))
        for e in parts:
            if e is not None:
                acc.add(e)
        assert acc.summary() == want, pieces
        series = acc.series()
        for name in ("t", "attitude_rad", "attitude_axes_rad", "velocity_mps", "position_m",
                     "euler_rad"):
            assert np.array_equal(getattr(series, name), getattr(whole, name)), (pieces, name)
    assert want["samples"] == len(t_est) - 1                      # the 1 us one is not matched


def test_the_plot_copy_is_bounded_and_evenly_strided():
    rng = np.random.default_rng(2)
    t = np.arange(50_000) * 0.01
    truth = _nav(t, rng)
    err = errors(_nav(t, rng, base=truth, scale=1e-4), truth)
    acc = ErrorAccumulator(plot_points=1000)
    for a in range(0, len(t), 777):
        acc.add(type(err)(**{f: getattr(err, f)[a:a + 777] for f in
                             ("t", "attitude_rad", "attitude_axes_rad", "velocity_mps",
                              "position_m", "euler_rad")}))
    s = acc.series()
    assert 500 < len(s.t) <= 1000
    assert np.array_equal(s.t, t[::acc.stride][:len(s.t)])
    assert acc.summary() == err.summary()
    assert PLOT_POINTS >= 1000
