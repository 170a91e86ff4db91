"""
The ins node's message handling, without rclpy: the node only decodes and hands each batch to
``core.stream.InsInput``, so these tests drive that class the way the node does (batches as
timer ticks deliver them) and check what it returns -- the events the node logs and the states
it publishes -- against ``run_ins`` on the increments that should survive.

Exactness: the streamed INS equals ``run_ins`` on the same increments bit for bit (the same
float operations in the same order), so states are compared with ``array_equal``.
"""

import numpy as np
import pytest

from stamp_faults import faulty_order

from trajgen_ros.core.generate import generate
from trajgen_ros.core.samples import ImuSamples, NavStates
from trajgen_ros.core.scenario import parse_scenario
from trajgen_ros.core.strapdown import run_ins
from trajgen_ros.core.stream import InsInput

START_NS = 1_700_000_000_250_000_000          # the ROS time of t = 0 (not a whole second)
FIELDS = ("t", "q_nb", "v_n", "lat", "lon", "h")


@pytest.fixture(scope="module")
def gen():
    sc = parse_scenario({
        "origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0}, "imu_rate_hz": 100,
        "truth_rate_hz": 10, "initial": {"speed_mps": 5.0},
        "segments": [{"type": "accelerate", "duration_s": 2.0, "accel_mps2": 1.0},
                     {"type": "coning", "duration_s": 3.0, "cone_angle_deg": 1.0,
                      "frequency_hz": 1.0}]})
    return generate(sc, ideal=True)


def _ns(t):
    return START_NS + np.rint(np.asarray(t) * 1e9).astype(np.int64)


def _truth_row(gen, i):
    tr = gen.truth
    return NavStates(**{f: getattr(tr, f)[i:i + 1] for f in FIELDS})


def _run(inp, gen, batches, *, truth_rows=(), dt_given=None, initial=None, epoch_ns=None):
    """Drive ``inp`` as the node does; returns (published states, counts by kind)."""
    counts, published = {}, []

    def note(events):
        for e in events:
            counts[e.kind] = counts.get(e.kind, 0) + e.n

    tr_ns = _ns(gen.truth.t)
    for i in truth_rows:
        note(inp.add("odom", tr_ns[i:i + 1]))
        note(inp.add("fix", tr_ns[i:i + 1]))
    for batch in batches:
        for key, idx, values in batch:
            note(inp.add(key, _ns(gen.imu.t[idx]), values))
        for _ in range(2):                     # a long gap ends a run and starts the next
            if inp.ins is None and not inp.halted:
                dt_ns = inp.period_ns(dt_given)
                chosen = inp.epoch(dt_ns) if initial is None else epoch_ns
                if dt_ns is None or chosen is None:
                    break
                i = int(np.flatnonzero(tr_ns == chosen)[0]) if initial is None else None
                first, events = inp.start(_truth_row(gen, i) if initial is None else initial,
                                          epoch_ns=chosen, dt_ns=dt_ns, start_ns=START_NS,
                                          algorithm="two_sample", max_gap_s=1.0)
                note(events)
                published.append(first)
            if inp.ins is None:
                break
            states, events = inp.step()
            note(events)
            published += states
            if inp.ins is not None or inp.halted:
                break
    if inp.ins is not None and not inp.halted:
        published.append(inp.ins.finish())
    return published, counts


def _expected(gen, keep, i0):
    """run_ins on the increments ``keep`` (bridged) from truth row ``i0``, in the node's time
    base (the whole second before START_NS)."""
    base = (START_NS // 10 ** 9) * 10 ** 9
    t = (_ns(gen.imu.t[keep]) - base) / 1e9
    imu = ImuSamples(t=t, dt=gen.imu.dt, dtheta=gen.imu.dtheta[keep], dv=gen.imu.dv[keep])
    row = _truth_row(gen, i0)
    init = NavStates(t=np.array([t[0] - gen.imu.dt]), q_nb=row.q_nb, v_n=row.v_n,
                     lat=row.lat, lon=row.lon, h=row.h)
    return run_ins(imu, initial=init, algorithm="two_sample", gaps="bridge").states


def _same(published, expected):
    for f in FIELDS:
        got = np.concatenate([getattr(s, f) for s in published if len(s)])
        assert np.array_equal(got, getattr(expected, f)), f


def test_bad_stamps_are_events_and_the_estimate_is_the_core_on_what_survives(gen):
    """As the live test: a duplicate of 10, 15 again after 20, 30-32 missing, 40 on Δθ only;
    delivered in uneven batches, Δv lagging Δθ."""
    n = len(gen.imu)
    order = np.array(faulty_order(n))
    dv_order = order[order != 40]
    th, dv = gen.imu.dtheta, gen.imu.dv
    batches, a, b = [], 0, 0
    rng = np.random.default_rng(4)
    while a < len(order) or b < len(dv_order):
        na, nb = rng.integers(0, 40, 2)
        ia, ib = order[a:a + na], dv_order[b:b + nb]
        batches.append([("dtheta", ia, th[ia]), ("dv", ib, dv[ib])])
        a, b = a + na, b + nb
    inp = InsInput(source="increments", initial_source="truth")
    published, counts = _run(inp, gen, batches, truth_rows=[0], dt_given=gen.imu.dt)
    assert counts == {"duplicate": 2, "out_of_order": 2, "unpaired": 1, "gap": 4}
    keep = np.array([k for k in range(n) if k not in (30, 31, 32, 40)])
    _same(published, _expected(gen, keep, 0))
    assert inp.ins.report().bridged_increments == 4


def test_the_period_is_estimated_and_the_epoch_waits_for_its_truth(gen):
    """No period given: the median spacing of what arrived; truth from 1.0 s on only, so the
    increments before it are ``before_initial``; rates (imu/data_raw) times the period."""
    n = len(gen.imu)
    rates = np.hstack([gen.imu.dtheta, gen.imu.dv]) / gen.imu.dt
    batches = [[("imu", np.arange(k, min(k + 25, n)), rates[k:k + 25])] for k in range(0, n, 25)]
    inp = InsInput(source="imu", initial_source="truth")
    published, counts = _run(inp, gen, batches, truth_rows=range(10, len(gen.truth)))
    assert counts == {"before_initial": 100}       # 1.0 s at 100 Hz: the truth at 1.0 s
    assert inp.ins.dt == pytest.approx(gen.imu.dt, rel=1e-9)
    assert published[0].t[0] == pytest.approx((START_NS % 10 ** 9) / 1e9 + 1.0, abs=1e-9)
    got = np.concatenate([s.v_n for s in published])
    want = _expected(gen, np.arange(100, n), 10)
    assert len(got) == len(want.v_n)
    np.testing.assert_allclose(got, want.v_n, rtol=0, atol=1e-9)   # rate x dt: ulp of dθ


def test_an_irregular_stamp_is_dropped_and_a_long_gap_restarts_from_truth(gen):
    n = len(gen.imu)
    th, dv = gen.imu.dtheta, gen.imu.dv
    before, after = np.arange(0, 100), np.arange(250, n)      # 1.5 s missing: > max_gap_s
    irregular_at = 60
    inp = InsInput(source="increments", initial_source="truth")
    batch = []
    for idx in (before, after):
        batch.append([("dtheta", idx, th[idx]), ("dv", idx, dv[idx])])
    # shift one stamp by 0.3 periods: it is neither regular nor a gap
    orig = gen.imu.t.copy()
    gen.imu.t[irregular_at] += 0.3 * gen.imu.dt
    try:
        published, counts = _run(inp, gen, batch, truth_rows=range(len(gen.truth)),
                                 dt_given=gen.imu.dt)
    finally:
        gen.imu.t[:] = orig
    assert counts == {"irregular": 1, "gap": 1, "long_gap": 1}     # the dropped one: a gap
    assert inp.runs == 2
    first_run = before[before != irregular_at]                     # bridged over 60
    want = [_expected(gen, first_run, 0), _expected(gen, after, 25)]
    _same(published, NavStates(**{f: np.concatenate([getattr(w, f) for w in want])
                                  for f in FIELDS}))


def test_without_truth_a_long_gap_halts_and_counts_the_rest(gen):
    th, dv = gen.imu.dtheta, gen.imu.dv
    before, after = np.arange(0, 100), np.arange(250, 300)
    row = _truth_row(gen, 0)
    inp = InsInput(source="increments", initial_source="parameters")
    batches = [[("dtheta", idx, th[idx]), ("dv", idx, dv[idx])]
               for idx in (before, after[:20], after[20:])]
    published, counts = _run(inp, gen, batches, dt_given=gen.imu.dt, initial=row,
                             epoch_ns=int(_ns(gen.truth.t[:1])[0]))
    assert counts == {"long_gap": 1, "halted": len(after)}
    assert inp.halted and inp.runs == 1
    _same(published, _expected(gen, before, 0))
