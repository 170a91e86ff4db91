"""
The lazy position solution (``core.trajectory``, ``core.position``): a long run's position is
solved on first use, piece by piece and run of cells by run of cells, in order.

- The same numbers bit for bit: a scenario with every segment type (its turns read the gravity
  at their start, which solves the position before them while the pieces are built),
  generated with the position solved up front and lazily, with many short runs of cells and
  only one kept (every evicted run solved again), gives the same increments, truth and noise;
  the covariances, whose deterministic part then uses the dead-reckoned position, agree to
  the bound of that position's error.
- The dead reckoning itself against the solved position, within the trapezoid rule's bound.
- Opening a stream solves no position cell; the first window solves only the runs it spans.
- The altitude bound of a lazily solved piece: the pieces and every closed-form check pass
  up front; the windows before the violation come out complete and the next raises a one-line
  InputError naming the segment and the time; solved up front, the same scenario fails
  before any output as before.
"""

import pickle

import numpy as np
import pytest

from conftest import SCENARIOS
from test_generate_stream import EVERY_TERM
from trajgen_ros.config import load_scenario
from trajgen_ros.core import earth
from trajgen_ros.core import position as position_mod
from trajgen_ros.core import trajectory as trajectory_mod
from trajgen_ros.core.errors import parse_error_model
from trajgen_ros.core.generate import open_stream
from trajgen_ros.core.position import geo_rate
from trajgen_ros.core.scenario import parse_scenario
from trajgen_ros.core.trajectory import Trajectory
from trajgen_ros.core.validation import InputError

BLOCK = 1000


def _lazy(monkeypatch, chunk=37, keep=1):
    """Every run lazy, runs of ``chunk`` cells, ``keep`` of them kept per piece."""
    monkeypatch.setattr(trajectory_mod, "EAGER_CELLS", 0)
    monkeypatch.setattr(position_mod, "CHUNK_CELLS", chunk)
    monkeypatch.setattr(position_mod, "KEEP_CHUNKS", keep)


def _windows(stream, window_s):
    ws = list(stream.windows(window_s))
    cat = {"imu.dtheta": [w.imu.dtheta for w in ws], "imu.dv": [w.imu.dv for w in ws],
           "ideal.dtheta": [w.ideal_imu.dtheta for w in ws],
           "ideal.dv": [w.ideal_imu.dv for w in ws]}
    for f in ("t", "q_nb", "v_n", "lat", "lon", "h", "omega_nb_b", "a_n"):
        cat[f"truth.{f}"] = [getattr(w.truth, f) for w in ws]
    return {k: np.concatenate(v) for k, v in cat.items()}


def test_lazy_position_gives_the_same_run_bit_for_bit(monkeypatch):
    sc = load_scenario(SCENARIOS / "default.yaml")
    model = parse_error_model(EVERY_TERM)
    monkeypatch.setattr(position_mod, "CHUNK_CELLS", 11)      # the same runs both ways
    eager = open_stream(sc, error_model=model, seed=3, block_samples=BLOCK)
    assert eager.trajectory.position_up_front
    ref = _windows(eager, 7.0)
    _lazy(monkeypatch, chunk=11)
    lazy = open_stream(sc, error_model=model, seed=3, block_samples=BLOCK)
    assert not lazy.trajectory.position_up_front
    assert lazy.trajectory.segment_spans() == eager.trajectory.segment_spans()
    assert np.array_equal(lazy.trajectory.breakpoints, eager.trajectory.breakpoints)
    got = _windows(lazy, 7.0)
    for k in ref:
        assert np.array_equal(got[k], ref[k]), k
    # and evaluated again in any order (runs evicted, solved again from their start)
    lazy.trajectory.keep_span(0.0)                              # 2 runs kept per piece
    t = np.linspace(0.0, lazy.trajectory.duration, 2001)[::-1]
    a, b = eager.trajectory.evaluate(t), lazy.trajectory.evaluate(t)
    for f in ("lat", "lon", "h", "v_n", "mat_bn"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    positions = [lazy.trajectory.position_of(j) for j in range(len(lazy.trajectory.pieces))]
    assert all(p.solved for p in positions)
    assert any(p.solves > p.solved_runs for p in positions)      # some run solved again


#: A lever arm and a rotation: the mounted IMU's covariance set-up (alpha x r included).
MOUNT = {"lever_arm_m": [0.8, -0.5, 0.3], "rpy_deg": [10.0, -20.0, 135.0]}


@pytest.mark.parametrize("mount", [None, MOUNT], ids=["base_link", "mounted"])
def test_lazy_covariances_within_the_bound_of_the_dead_reckoned_position(monkeypatch, mount):
    """
    Only the deterministic terms (the covariance is then their run mean square alone): the
    lazy run evaluates them with the dead-reckoned position, which moves the specific force
    by the change of gravity, ``|dg| <= 3.1e-6 |dh| + 0.06 |dlat|`` (m/s^2 per m and per
    rad, normal gravity), and the rate by the change of the earth and transport rates,
    relatively ``<= |dlat| + |dh| / R``; a mean square moves by at most twice the relative
    change (plus the rounding of a mean over n points, n eps).  Mounted, the angular
    acceleration of ``alpha x r`` also holds the position over its cell: it leaves out the
    change of the earth and transport rates with the position, at most
    ``(omega_ie + 2 v / R) v / R`` [rad/s^2], times ``|r|`` in the specific force.
    """
    sc = load_scenario(SCENARIOS / "default.yaml")
    if mount is not None:
        import yaml
        data = yaml.safe_load((SCENARIOS / "default.yaml").read_text(encoding="utf-8"))
        sc = parse_scenario(dict(data, imu_mount=mount))
    det = {s: {k: v for k, v in EVERY_TERM[s].items()
               if k in ("scale_factor_ppm", "misalignment_urad", "g_sensitivity_deg_h_g")}
           for s in EVERY_TERM}
    model = parse_error_model(det)
    eager = open_stream(sc, error_model=model)
    _lazy(monkeypatch)
    lazy = open_stream(sc, error_model=model)
    t = (np.arange(eager.n_imu) + 0.5) * eager.dt          # n <= VARIANCE_POINTS: all
    dr, ex = lazy.trajectory.dead_reckoned(t), eager.trajectory.evaluate(t)
    d_lat, d_h = np.abs(dr.lat - ex.lat).max(), np.abs(dr.h - ex.h).max()
    rel_f = (3.1e-6 * d_h + 0.06 * d_lat) / 9.7
    rel_w = d_lat + d_h / earth.A
    rounding = eager.n_imu * np.finfo(float).eps
    checks = [(eager.gyro_var, lazy.gyro_var, max(rel_f, rel_w))]
    if mount is None:
        checks.append((eager.accel_var, lazy.accel_var, rel_f))
    for e, g, rel in checks:
        print("lazy covariance: relative difference", np.abs(g / e - 1.0), "bound",
              2.0 * rel + rounding)
        assert np.all(np.abs(g - e) <= (2.0 * rel + rounding) * e), (g, e)
    if mount is not None:
        # per axis: var_i = mean(e_i^2), e = (K - I) f, so |d var_i| <= 2 sqrt(var_i)
        # ||K - I|| |df| (+ its square); |df| the gravity change above plus |r| times the
        # angular acceleration left out, plus omega x (omega x r) at the moved earth rate
        v = np.linalg.norm(ex.v_n, axis=1).max() / earth.A
        w = np.linalg.norm(ex.omega_nb_b, axis=1).max() + earth.OMEGA_IE + v
        r = np.linalg.norm(mount["lever_arm_m"])
        df = (3.1e-6 * d_h + 0.06 * d_lat + r * (earth.OMEGA_IE + 2.0 * v) * v
              + 2.0 * r * w * (earth.OMEGA_IE + v) * rel_w)
        gain = np.linalg.norm(model.accel.gain_matrix - np.eye(3), 2)
        e, g = eager.accel_var, lazy.accel_var
        bound = 2.0 * np.sqrt(e) * gain * df + (gain * df) ** 2 + rounding * e
        print("lazy covariance (mounted accel): difference", np.abs(g - e), "bound", bound)
        assert np.all(np.abs(g - e) <= bound), (g, e, bound)


def test_dead_reckoning_within_the_trapezoid_bound():
    """
    Trapezoid rule on a grid of step ``s``: the error of the displacement is at most
    ``T s^2 / 12 max|x''|`` per component, x' the position rates (``max|x''|`` from the
    second differences of the rates on a grid 8x finer, margin 2), plus one more bound
    of the same size for the Picard pass (the rates evaluated at the first pass's position).
    """
    traj = Trajectory(load_scenario(SCENARIOS / "default.yaml"))
    n = 4000
    t = (np.arange(n) + 0.5) * traj.duration / n
    dr = traj.dead_reckoned(t)
    ex = traj.evaluate(t)
    assert np.array_equal(dr.v_n, ex.v_n) and np.array_equal(dr.mat_bn, ex.mat_bn)
    fine = np.linspace(0.0, traj.duration, 8 * n + 1)
    tf = traj.evaluate(fine)
    rate = geo_rate(tf.lat[0], tf.h[0], np.stack([tf.lat - tf.lat[0], tf.lon - tf.lon[0],
                                                  tf.h - tf.h[0]], axis=-1), tf.v_n)
    hs = fine[1] - fine[0]
    x2 = np.abs(np.diff(rate, 2, axis=0)).max(axis=0) / hs ** 2
    s = traj.duration / n
    bound = 2.0 * 2.0 * traj.duration * s ** 2 / 12.0 * x2
    err = np.array([np.abs(dr.lat - ex.lat).max(), np.abs(dr.lon - ex.lon).max(),
                    np.abs(dr.h - ex.h).max()])
    print("dead reckoning error", err, "bound", bound)
    assert np.all(err <= bound + 1e-9 * np.array([1e-6, 1e-6, 1.0]))
    # what the covariance sees: gravity moves by |dg/dh| dh + |dg/dlat| dlat
    g = earth.gravity_magnitude(ex.lat, ex.h, traj.gravity_model)
    g_dr = earth.gravity_magnitude(dr.lat, dr.h, traj.gravity_model)
    assert np.max(np.abs(g_dr - g)) <= 3.1e-6 * err[2] + 0.06 * err[0] + 1e-15


@pytest.mark.parametrize("mount", [None, MOUNT], ids=["base_link", "mounted"])
def test_opening_solves_no_position_and_the_first_window_only_its_runs(monkeypatch, mount):
    _lazy(monkeypatch, chunk=37, keep=4)
    sc = parse_scenario({"origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0},
                         "imu_rate_hz": 100, "truth_rate_hz": 100, "imu_errors": "tactical",
                         "initial": {"speed_mps": 5.0},
                         "segments": [{"type": "coning", "duration_s": 600.0,
                                       "cone_angle_deg": 1.0, "frequency_hz": 1.0}],
                         **({} if mount is None else {"imu_mount": mount})})
    stream = open_stream(sc, block_samples=2000)               # 20 s blocks
    pos = stream.trajectory.position_of(0)
    assert pos.n_chunks > 40
    runs = -(-20.0 // (37 * pos.cell))                          # runs the first block spans
    assert pos.solved_runs == 0                                 # nothing before a window
    next(stream.windows(1.0))
    assert 1 <= pos.solved_runs <= runs + 1, (pos.solved_runs, runs)
    # a lazy trajectory pickles (e.g. to a worker process) and goes on solving there
    copy = pickle.loads(pickle.dumps(stream.trajectory))
    # the whole stream: every run solved once (the runs of a block are kept while it is
    # computed), and no more runs held than a block spans, plus two
    for _ in stream.windows(20.0):
        pass
    assert pos.solves == pos.solved_runs == pos.n_chunks
    assert pos.kept_runs <= pos.keep == runs + 2 < pos.n_chunks
    t = np.linspace(0.0, 600.0, 301)
    assert np.array_equal(copy.evaluate(t).lat, stream.trajectory.evaluate(t).lat)


def _climb(**top):
    data = {"origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0},
            "imu_rate_hz": 10, "truth_rate_hz": 10, "initial": {"speed_mps": 300.0},
            "segments": [{"type": "hold", "duration_s": 200.0},
                         {"type": "pitch", "pitch_deg": 80, "pitch_rate_dps": 10,
                          "height_change_m": 2e5}]}
    data.update(top)
    return parse_scenario(data)


def test_altitude_of_a_lazy_piece_fails_when_reached_after_complete_windows(monkeypatch):
    with pytest.raises(InputError, match=r"^segments\[1\] \(pitch.*the altitude reaches "
                                         r"1\d{5} m, outside the plausibility bounds "
                                         r"\[-10000, 100000\] m \(README"):
        open_stream(_climb(), ideal=True)                       # solved up front: as before
    _lazy(monkeypatch, chunk=37, keep=4)
    stream = open_stream(_climb(), ideal=True, block_samples=500)
    got = []
    with pytest.raises(InputError) as info:
        for w in stream.windows(10.0):
            got.append(w)
    msg = str(info.value)
    print(msg)
    assert "\n" not in msg
    assert msg.startswith("segments[1] (pitch")
    found = float(msg.split(" at t = ")[1].split(" s ")[0])
    assert "the output before it is complete" in msg
    # the windows before are complete and contiguous: every sample up to the last window
    assert got and got[0].index == 0
    assert [w.index for w in got] == list(range(len(got)))
    n = sum(len(w.imu.t) for w in got)
    assert np.array_equal(np.concatenate([w.imu.t for w in got]), np.arange(1, n + 1) / 10.0)
    assert 200.0 < got[-1].t_end <= found


def test_trajgen_generate_reports_a_late_altitude_violation_in_one_line(tmp_path, monkeypatch,
                                                                       capsys):
    """Exit 2 with the one line, like every bad input; the bag folder is not left behind."""
    import yaml

    from trajgen_ros.apps import cli
    _lazy(monkeypatch, chunk=37, keep=4)
    data = {"name": "late_climb", "origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0},
            "imu_rate_hz": 10, "truth_rate_hz": 10, "initial": {"speed_mps": 300.0},
            "imu_errors": "ideal",
            "segments": [{"type": "hold", "duration_s": 200.0},
                         {"type": "pitch", "pitch_deg": 80, "pitch_rate_dps": 10,
                          "height_change_m": 2e5}]}
    sc = tmp_path / "climb.yaml"
    sc.write_text(yaml.safe_dump(data))
    assert cli.main(["generate", str(sc), "-o", str(tmp_path / "bag")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trajgen: error: segments[1] (pitch"), err
    assert " at t = " in err[0] and "the altitude reaches" in err[0]
    assert not (tmp_path / "bag").exists()
