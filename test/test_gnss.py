"""
The GNSS receiver model (``core.gnss``) and its topics ``gnss/fix``, ``gnss/vel``.

- Statistics over a long run, read back from the bag: ``gnss/fix - ground_truth/fix`` in ENU
  metres has the configured white sigma, Gauss-Markov sigma and correlation time (fitted from
  the autocovariance), ``gnss/vel`` minus the truth the configured velocity sigma; all within
  10 %, the estimators' spreads stated at each assertion.
- Outages publish NO_FIX with NaN position and unknown covariance (and no ``gnss/vel``); the
  status windows set SBAS / GBAS; the covariance is the model's.
- Latency shifts the stamps exactly: zero noise, the fix stamped s is the truth at s - latency
  to rounding, and a run with latency equals a run without, shifted by the latency.
- Lever arm: zero noise on a turning, rolling trajectory, the antenna position and velocity
  equal an independent computation from ``ground_truth/odom`` (map-frame pose and body twist).
- Window-size invariance: 1 s, 37 s, one block and the whole run give the same bag byte for
  byte; ``start_index`` resumes with the receiver state; the IMU errors do not change when a
  receiver is added; a scenario without ``gnss:`` has no GNSS topic.
- Bad input: each field, one-line InputError naming the field and the value, also via the CLI.
- ``trajgen ins`` and ``trajgen compare`` take a bag with the GNSS topics.
"""

import json

import numpy as np
import pytest
import yaml

from trajgen_ros.apps import cli
from trajgen_ros.core import earth
from trajgen_ros.core.generate import collect, open_stream
from trajgen_ros.core.gnss import parse_gnss
from trajgen_ros.core.scenario import parse_scenario
from trajgen_ros.core.validation import InputError
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import read_raw

ORIGIN = {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0}


def scenario(gnss, *, segments=None, imu_rate_hz=100, truth_rate_hz=None, imu_errors="tactical",
             speed=5.0):
    """A scenario mapping with this ``gnss:`` section (None: none)."""
    data = {"name": "gnss_test", "origin": ORIGIN, "initial": {"speed_mps": speed},
            "imu_rate_hz": imu_rate_hz, "truth_rate_hz": truth_rate_hz or imu_rate_hz,
            "imu_errors": imu_errors,
            "segments": segments or [{"type": "accelerate", "duration_s": 4.0, "accel_mps2": 1.0},
                                     {"type": "turn", "bank_deg": 30, "roll_rate_dps": 20,
                                      "heading_change_deg": 90},
                                     {"type": "coning", "duration_s": 6.0, "cone_angle_deg": 2.0,
                                      "frequency_hz": 0.5}]}
    if gnss is not None:
        data["gnss"] = gnss
    return data


def enu_error(lat, lon, h, lat_t, lon_t, h_t):
    """(N, 3) measured minus true position [m], ENU at the true position (radians in)."""
    d = earth.geodetic_to_ecef(lat, lon, h) - earth.geodetic_to_ecef(lat_t, lon_t, h_t)
    return np.einsum("nij,nj->ni", earth.mat_ne(lat_t, lon_t), d)


def bag_topics(tmp_path, data, name="bag", seed=0, **kw):
    """``trajgen generate`` of the mapping, read back: dict topic -> EncodedTopic."""
    out = tmp_path / name
    cli.generate_bag(parse_scenario(data, name="gnss_test"), out, seed=seed, **kw)
    return read_raw(out)


def matched_truth(topics, latency_s):
    """gnss/fix decoded, and ground_truth/fix at each fix's measurement time (stamp - latency)."""
    fix = m.decode_gnss_fix(topics[m.TOPIC_GNSS_FIX].data)
    truth = m.decode_navsatfix(topics[m.TOPIC_TRUTH_FIX].data)
    want = fix["stamp"] - int(round(latency_s * 1e9))
    idx = np.searchsorted(truth["stamp"], want)
    assert np.array_equal(truth["stamp"][idx], want)        # a truth sample at every t_meas
    return fix, {k: truth[k][idx] for k in ("latitude", "longitude", "altitude", "stamp")}


def autocov(e, lags):
    """Autocovariance of the columns of ``e`` (N, k) at lags 0..lags, averaged over columns."""
    n = len(e)
    return np.array([np.mean(np.sum(e[: n - j] * e[j:], axis=0) / (n - j)) for j in range(lags + 1)])


def fit_white_plus_gm(c, dt):
    """
    White variance, GM variance and GM time constant from an autocovariance ``c`` of
    ``white + GM``: c(0) = sw^2 + sg^2, c(j) = sg^2 phi^j (j >= 1), least squares over
    j = 1 .. len(c) - 1 (phi on a fine grid, sg^2 in closed form for each phi).
    """
    j = np.arange(1, len(c))
    best = None
    for phi in np.linspace(0.5, 0.999, 5000):
        w = phi ** j
        s = np.dot(c[1:], w) / np.dot(w, w)
        r = np.sum((c[1:] - s * w) ** 2)
        if best is None or r < best[0]:
            best = (r, phi, s)
    _, phi, s = best
    return c[0] - s, s, -dt / np.log(phi)


# --------------------------------------------------------------------------- statistics

STATS_GNSS = {"rate_hz": 20, "latency_s": 0.1,
              "position_sigma_h_m": 0.5, "position_sigma_v_m": 0.8,
              "position_gm_sigma_h_m": 1.0, "position_gm_sigma_v_m": 2.0,
              "position_gm_time_constant_s": 0.5,
              "velocity_sigma_h_mps": 0.05, "velocity_sigma_v_mps": 0.1}


@pytest.fixture(scope="module")
def long_run(tmp_path_factory):
    """2000 s at 20 Hz (IMU, truth and receiver): 40000 fixes, in a bag."""
    data = scenario(STATS_GNSS, imu_rate_hz=20, imu_errors="ideal", speed=20.0,
                    segments=[{"type": "hold", "duration_s": 1000.0},
                              {"type": "turn", "bank_deg": 20, "roll_rate_dps": 10,
                               "heading_change_deg": 180},
                              {"type": "hold", "duration_s": 990.0}])
    return bag_topics(tmp_path_factory.mktemp("long"), data, seed=11)


def test_position_statistics_match_the_configured_sigmas_and_time_constant(long_run):
    fix, truth = matched_truth(long_run, STATS_GNSS["latency_s"])
    # every measurement m / 20 Hz whose stamp m / 20 + 0.1 s is within the run, no other
    end_ns = m.decode_navsatfix(long_run[m.TOPIC_TRUTH_FIX].data)["stamp"].max()
    assert len(fix["stamp"]) == (end_ns - 100_000_000) // 50_000_000 + 1 > 40000
    e = enu_error(np.radians(fix["latitude"]), np.radians(fix["longitude"]), fix["altitude"],
                  np.radians(truth["latitude"]), np.radians(truth["longitude"]),
                  truth["altitude"])
    dt = 1.0 / STATS_GNSS["rate_hz"]
    tau = STATS_GNSS["position_gm_time_constant_s"]
    # Monte Carlo of this estimator (200 runs of 40000 samples, dt 0.05 s, tau 0.5 s, lags
    # 1..10): relative 1-sigma spread, horizontal (east and north pooled) 0.8 % of sigma_w,
    # 0.8 % of sigma_g, 2.4 % of tau; vertical (one axis) sqrt(2) of those: 1.1 %, 1.1 %,
    # 3.4 %.  10 % is more than 3 spreads for every estimate.
    for axes, sw, sg in (([0, 1], STATS_GNSS["position_sigma_h_m"],
                          STATS_GNSS["position_gm_sigma_h_m"]),
                         ([2], STATS_GNSS["position_sigma_v_m"],
                          STATS_GNSS["position_gm_sigma_v_m"])):
        c = autocov(e[:, axes], 10)
        var_w, var_g, tau_hat = fit_white_plus_gm(c, dt)
        assert abs(np.sqrt(var_w) / sw - 1) < 0.10, (axes, np.sqrt(var_w))
        assert abs(np.sqrt(var_g) / sg - 1) < 0.10, (axes, np.sqrt(var_g))
        assert abs(tau_hat / tau - 1) < 0.10, (axes, tau_hat)
        # the total: sample variance vs sigma_w^2 + sigma_g^2 (spread ~ 1 % here)
        assert abs(c[0] / (sw ** 2 + sg ** 2) - 1) < 0.10
    # the means: zero within 4 standard errors of a correlated mean (sg^2 2 tau / T dominates)
    t_run = len(e) * dt
    for ax, sw, sg in ((0, 0.5, 1.0), (1, 0.5, 1.0), (2, 0.8, 2.0)):
        se = np.sqrt(sw ** 2 / len(e) + sg ** 2 * 2 * tau / t_run)
        assert abs(e[:, ax].mean()) < 4 * se
    # the covariance the messages carry is the model's: diag(sw^2 + sg^2), E N U
    cov = fix["position_covariance"]
    np.testing.assert_array_equal(cov[:, [0, 4, 8]],
                                  np.tile([0.5 ** 2 + 1.0 ** 2] * 2 + [0.8 ** 2 + 2.0 ** 2], (len(cov), 1)))
    assert not cov[:, [1, 2, 3, 5, 6, 7]].any()
    assert (fix["position_covariance_type"] == 2).all()


def test_velocity_statistics_match_the_configured_sigma(long_run):
    vel = m.decode_gnss_vel(long_run[m.TOPIC_GNSS_VEL].data)
    meta = m.decode_metadata(long_run[m.TOPIC_METADATA].data[0])
    assert meta["gnss"]["velocity_sigma_enu_mps"] == [0.05, 0.05, 0.1]
    odom = m.decode_odometry(long_run[m.TOPIC_TRUTH_ODOM].data)
    t_meas = (vel["stamp"] - int(0.1e9)) * 1e-9
    idx = np.searchsorted(odom["stamp"], vel["stamp"] - int(0.1e9))
    assert np.array_equal(odom["stamp"][idx], vel["stamp"] - int(0.1e9))
    # truth ENU velocity from the odometry (map frame, base_link twist), rotated to the local
    # level at the vehicle (lever arm 0 here): independent of core.gnss
    from trajgen_ros.core.frames import q_map_n
    from trajgen_ros.core.rotation import quat_multiply, quat_conj, quat_to_mat
    truth = m.decode_navsatfix(long_run[m.TOPIC_TRUTH_FIX].data)
    lat, lon = np.radians(truth["latitude"][idx]), np.radians(truth["longitude"][idx])
    origin = m.metadata_origin(meta)
    q_map_b = odom["orientation"][idx]
    q_nb = quat_multiply(quat_conj(q_map_n(lat, lon, origin)), q_map_b)
    v_n = np.einsum("nij,nj->ni", quat_to_mat(q_nb), odom["linear"][idx])
    err = vel["linear"] - v_n
    assert len(t_meas) > 40000
    # white: the sample sigma's relative spread is 1/sqrt(2N) = 0.35 % (N > 40000, per axis)
    for ax, sigma in ((0, 0.05), (1, 0.05), (2, 0.1)):
        assert abs(err[:, ax].std() / sigma - 1) < 0.10, (ax, err[:, ax].std())
        # and white: lag-1 correlation within 4 / sqrt(N) = 0.02 of 0
        x = err[:, ax] - err[:, ax].mean()
        assert abs(np.dot(x[:-1], x[1:]) / np.dot(x, x)) < 0.02
    np.testing.assert_array_equal(vel["covariance"][:, [0, 7, 14]],
                                  np.tile([0.05 ** 2, 0.05 ** 2, 0.1 ** 2], (len(err), 1)))
    assert (vel["covariance"][:, [21, 28, 35]] == -1.0).all()
    assert not vel["angular"].any()
    assert vel["frame_id"] == "gnss_link"


# --------------------------------------------------------------------------- outages, status

def test_outages_publish_no_fix_without_a_position(tmp_path):
    g = {"rate_hz": 10, "position_sigma_h_m": 1.0, "velocity_sigma_h_mps": 0.1,
         "outages": [{"start_s": 2.0, "end_s": 3.5}, {"start_s": 12.0, "end_s": 1e4}],
         "status": [{"start_s": 0.0, "end_s": 1.0, "status": "sbas_fix"},
                    {"start_s": 1.0, "end_s": 2.5, "status": "gbas_fix"}],
         "service": ["gps", "galileo"]}
    topics = bag_topics(tmp_path, scenario(g), seed=2)
    fix = m.decode_gnss_fix(topics[m.TOPIC_GNSS_FIX].data)
    t = fix["stamp"] * 1e-9                       # latency 0: stamp = measurement time
    out = ((t >= 2.0) & (t < 3.5)) | (t >= 12.0)
    assert out.sum() == 15 + len(t[t >= 12.0]) and (t >= 12.0).any()
    assert (fix["status"][out] == -1).all()
    assert np.isnan(fix["latitude"][out]).all() and np.isnan(fix["longitude"][out]).all()
    assert np.isnan(fix["altitude"][out]).all()
    assert (fix["position_covariance_type"][out] == 0).all()
    assert not fix["position_covariance"][out].any()
    ok = ~out
    assert np.isfinite(fix["latitude"][ok]).all()
    np.testing.assert_array_equal(fix["status"][ok & (t < 1.0)], 1)     # SBAS
    np.testing.assert_array_equal(fix["status"][ok & (t >= 1.0) & (t < 2.5)], 2)   # GBAS
    np.testing.assert_array_equal(fix["status"][ok & (t >= 3.5)], 0)    # default: fix
    assert (fix["service"] == 1 | 8).all()
    # gnss/vel: one message per fix that has a position, same stamps
    vel = m.decode_gnss_vel(topics[m.TOPIC_GNSS_VEL].data)
    np.testing.assert_array_equal(vel["stamp"], fix["stamp"][ok])
    # the noise of the fixes outside the outages does not depend on the outages
    g2 = dict(g, outages=[])
    topics2 = bag_topics(tmp_path, scenario(g2), name="no_outage", seed=2)
    fix2 = m.decode_gnss_fix(topics2[m.TOPIC_GNSS_FIX].data)
    np.testing.assert_array_equal(fix2["latitude"][ok], fix["latitude"][ok])


def test_status_windows_may_not_overlap():
    with pytest.raises(InputError) as err:
        parse_gnss({"status": [{"start_s": 0, "end_s": 5, "status": "fix"},
                               {"start_s": 4, "end_s": 6, "status": "sbas_fix"}]})
    assert str(err.value).startswith("gnss.status[1].start_s: overlaps")


# --------------------------------------------------------------------------- latency

def test_latency_shifts_the_stamps_exactly(tmp_path):
    quiet = {"rate_hz": 10, "latency_s": 0.25}
    topics = bag_topics(tmp_path, scenario(quiet), seed=1)
    fix, truth = matched_truth(topics, 0.25)   # asserts a truth stamp at every stamp - latency
    e = enu_error(*(np.radians(fix[k]) for k in ("latitude", "longitude")), fix["altitude"],
                  *(np.radians(truth[k]) for k in ("latitude", "longitude")), truth["altitude"])
    # rounding of a geodetic -> ECEF -> geodetic round trip at 6.4e6 m (ulp 9.3e-10 m):
    # nanometres; 1e-7 m is ~100 ulp
    assert np.abs(e).max() < 1e-7
    assert fix["stamp"][0] == 250_000_000
    np.testing.assert_array_equal(np.diff(fix["stamp"]), 100_000_000)
    # noise on: latency 0 and 0.25 s give the same fixes, stamped 0.25 s apart (ns exact);
    # the latency run has fewer: stamps after the end are dropped
    noisy = {"rate_hz": 10, "position_sigma_h_m": 1.0, "position_gm_sigma_v_m": 2.0,
             "position_gm_time_constant_s": 5.0, "velocity_sigma_v_mps": 0.3}
    a = m.decode_gnss_fix(bag_topics(tmp_path, scenario(dict(noisy, latency_s=0.25)), "a",
                                     seed=5)[m.TOPIC_GNSS_FIX].data)
    b = m.decode_gnss_fix(bag_topics(tmp_path, scenario(noisy), "b",
                                     seed=5)[m.TOPIC_GNSS_FIX].data)
    n = len(a["stamp"])
    assert n == len(b["stamp"]) - 2 or n == len(b["stamp"]) - 3
    np.testing.assert_array_equal(a["stamp"], b["stamp"][:n] + 250_000_000)
    for k in ("latitude", "longitude", "altitude"):
        np.testing.assert_array_equal(a[k], b[k][:n])


def test_the_last_measurement_is_the_last_stamp_within_the_run():
    sc = parse_scenario(scenario({"rate_hz": 4, "latency_s": 0.37}), name="t")
    stream = open_stream(sc, seed=0)
    g = collect(stream).gnss
    end = stream.n_imu / stream.imu_rate_hz
    assert g.t[-1] <= end < g.t[-1] + 0.25
    np.testing.assert_array_equal(g.t, (np.arange(len(g)) * 25 + 37) / 100.0)


# --------------------------------------------------------------------------- lever arm

def test_lever_arm_is_exact_on_a_turning_rolling_trajectory(tmp_path):
    lever = [1.5, -0.4, 0.9]
    g = {"rate_hz": 20, "latency_s": 0.0, "antenna_lever_arm_m": lever}
    topics = bag_topics(tmp_path, scenario(g, speed=30.0), seed=0)
    fix = m.decode_gnss_fix(topics[m.TOPIC_GNSS_FIX].data)
    vel = m.decode_gnss_vel(topics[m.TOPIC_GNSS_VEL].data)
    odom = m.decode_odometry(topics[m.TOPIC_TRUTH_ODOM].data)
    meta = m.decode_metadata(topics[m.TOPIC_METADATA].data[0])
    origin = m.metadata_origin(meta)
    idx = np.searchsorted(odom["stamp"], fix["stamp"])
    assert np.array_equal(odom["stamp"][idx], fix["stamp"])
    from trajgen_ros.core.rotation import quat_to_mat
    c_map_b = quat_to_mat(odom["orientation"][idx])
    r = np.array(lever)
    # independent: the antenna in the map frame (a Cartesian frame rigidly tied to ECEF)
    p_ant = odom["position"][idx] + c_map_b @ r
    p_fix = earth.geodetic_to_enu(np.radians(fix["latitude"]), np.radians(fix["longitude"]),
                                  fix["altitude"], origin.lat, origin.lon, origin.h)
    # rounding: geodetic <-> ECEF round trips at 6.4e6 m, whose ulp is 9.3e-10 m (measured
    # 5e-9 m); 1e-7 m is ~100 ulp, far below any lever-arm term (metres)
    assert np.abs(p_fix - p_ant).max() < 1e-7
    assert np.abs(p_fix - odom["position"][idx]).max() > 1.0     # the lever arm matters
    # velocity: v_map = C_map_b (v_b + omega_eb_b x r), rotated to ENU at the antenna
    v_map = np.einsum("nij,nj->ni", c_map_b,
                      odom["linear"][idx] + np.cross(odom["angular"][idx], r))
    lat_a, lon_a = np.radians(fix["latitude"]), np.radians(fix["longitude"])
    rot = earth.mat_ne(lat_a, lon_a) @ earth.mat_ne(origin.lat, origin.lon).T
    v_ant = np.einsum("nij,nj->ni", rot, v_map)
    # rounding of ~30 m/s through a few rotations: ~100 ulp of 30 m/s (measured 3e-14)
    assert np.abs(vel["linear"] - v_ant).max() < 100 * 30.0 * np.finfo(float).eps
    # the rotation part is not small here: omega x r reaches 0.1 m/s and more
    w_x_r = np.linalg.norm(np.cross(odom["angular"][idx], r), axis=1)
    assert w_x_r.max() > 0.1


# --------------------------------------------------------------------------- streaming

NOISY = {"rate_hz": 10, "latency_s": 0.05, "position_sigma_h_m": 0.3, "position_sigma_v_m": 0.6,
         "position_gm_sigma_h_m": 1.0, "position_gm_sigma_v_m": 2.0,
         "position_gm_time_constant_s": 30, "velocity_sigma_h_mps": 0.05,
         "velocity_sigma_v_mps": 0.1, "antenna_lever_arm_m": [0.5, 0.0, 1.2],
         "outages": [{"start_s": 10, "end_s": 12}],
         "status": [{"start_s": 0, "end_s": 5, "status": "sbas_fix"}]}


def _files(path):
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def test_window_size_does_not_change_a_byte_with_gnss(tmp_path):
    data = scenario(NOISY, segments=[{"type": "hold", "duration_s": 80.0},
                                     {"type": "turn", "bank_deg": 30, "roll_rate_dps": 20,
                                      "heading_change_deg": 90}])
    sc = parse_scenario(data, name="gnss_test")
    dur = open_stream(sc).duration
    assert dur > 2 * 37.0
    bags = {}
    for window_s in (1.0, 37.0, None, 2 * dur):
        out = tmp_path / f"w{window_s}" / "bag"
        cli.generate_bag(sc, out, seed=4, window_s=window_s, start_time=3.5)
        bags[window_s] = _files(out)
    ref = bags.pop(1.0)
    for window_s, got in bags.items():
        assert got.keys() == ref.keys()
        for name in ref:
            assert got[name] == ref[name], (window_s, name)
    # and the small block length of the stream (many blocks): the same receiver output
    a = collect(open_stream(sc, seed=4), 1.0).gnss
    b = collect(open_stream(sc, seed=4, block_samples=333), 7.3).gnss
    for f in ("t", "lat", "lon", "h", "v_n", "status"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_start_index_resumes_with_the_receiver_state():
    sc = parse_scenario(scenario(NOISY), name="gnss_test")
    stream = open_stream(sc, seed=9, block_samples=500)
    full = list(stream.windows(2.0))
    later = list(stream.windows(2.0, start_index=4))
    assert len(later) == len(full) - 4
    for a, b in zip(full[4:], later):
        np.testing.assert_array_equal(a.gnss.lat, b.gnss.lat)
        np.testing.assert_array_equal(a.gnss.v_n, b.gnss.v_n)
        np.testing.assert_array_equal(a.gnss.t, b.gnss.t)


def test_windows_hold_the_measurements_whose_stamps_they_cover():
    sc = parse_scenario(scenario(dict(NOISY, latency_s=0.0)), name="gnss_test")
    stream = open_stream(sc, seed=1)
    wins = list(stream.windows(0.5))
    assert wins[0].gnss.t[0] == 0.0                      # a stamp at t = 0: window 0
    prev_end = 0.0
    for w in wins:
        if len(w.gnss):
            assert w.gnss.t.min() >= prev_end and w.gnss.t.max() <= w.t_end
            if w.index:
                assert w.gnss.t.min() > prev_end         # half open: (t_a, t_b]
        prev_end = w.t_end


def test_imu_errors_do_not_change_when_a_receiver_is_added():
    a = collect(open_stream(parse_scenario(scenario(None), name="x"), seed=3))
    b = collect(open_stream(parse_scenario(scenario(NOISY), name="x"), seed=3))
    assert a.gnss is None and len(b.gnss) > 0
    np.testing.assert_array_equal(a.imu.dtheta, b.imu.dtheta)
    np.testing.assert_array_equal(a.imu.dv, b.imu.dv)
    c = collect(open_stream(parse_scenario(scenario(NOISY), name="x"), seed=4))
    assert not np.array_equal(b.gnss.lat[:50], c.gnss.lat[:50])      # the seed matters


def test_no_gnss_section_no_gnss_topic(tmp_path):
    topics = bag_topics(tmp_path, scenario(None))
    assert m.TOPIC_GNSS_FIX not in topics and m.TOPIC_GNSS_VEL not in topics
    meta = m.decode_metadata(topics[m.TOPIC_METADATA].data[0])
    assert "gnss" not in meta


def _offered_durability(bag, topic):
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        return [q.durability for c in reader.connections if c.topic == topic
                for q in c.ext.offered_qos_profiles]


@pytest.mark.parametrize("gnss, mount, children", [
    (NOISY, {"lever_arm_m": [0.3, -0.1, 0.05], "rpy_deg": [10.0, 5.0, 90.0]},
     ["imu_link", "gnss_link"]),
    (NOISY, None, ["imu_link", "gnss_link"]),
    (None, {"lever_arm_m": [0.3, -0.1, 0.05], "rpy_deg": [10.0, 5.0, 90.0]}, ["imu_link"]),
])
def test_a_generated_bag_holds_the_latched_static_transforms(tmp_path, gnss, mount, children):
    """Offline bags carry the generator's /tf_static (robot_localization needs base_link ->
    imu_link and base_link -> gnss_link from ``trajgen play`` / ``ros2 bag play`` too)."""
    from rosbags.interfaces import QosDurability
    from rosbags.typesys import Stores, get_typestore
    from trajgen_ros.core.sensor import parse_mount
    data = scenario(gnss)
    if mount is not None:
        data["imu_mount"] = mount
    sc = parse_scenario(data, name="gnss_test")
    topics = bag_topics(tmp_path, data, start_time=1700000000.25)
    tf = topics[m.TOPIC_TF_STATIC]
    assert tf.msgtype == "tf2_msgs/msg/TFMessage" and len(tf) == 1
    start = m.start_time_ns(1700000000.25)
    assert tf.timestamps.tolist() == [start]
    assert tf.data == m.encode_tf_static(sc, start_time=1700000000.25).data
    msg = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(tf.data[0], tf.msgtype)
    assert [t.child_frame_id for t in msg.transforms] == children
    for t in msg.transforms:
        assert t.header.frame_id == "base_link"
        assert t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec == start
    imu, tr = msg.transforms[0].transform, msg.transforms[0].transform.translation
    q = [imu.rotation.x, imu.rotation.y, imu.rotation.z, imu.rotation.w]
    if mount is None:
        assert [tr.x, tr.y, tr.z] == [0.0, 0.0, 0.0] and q == [0.0, 0.0, 0.0, 1.0]
    else:
        pm = parse_mount(mount)
        assert [tr.x, tr.y, tr.z] == mount["lever_arm_m"]
        assert q == pm.q_bs.tolist() and q != [0.0, 0.0, 0.0, 1.0]
    if gnss is not None:
        g = msg.transforms[1].transform
        assert [g.translation.x, g.translation.y, g.translation.z] == \
            sc.gnss.lever_arm_b.tolist()
        assert [g.rotation.x, g.rotation.y, g.rotation.z, g.rotation.w] == [0, 0, 0, 1]
    # offered latched, as the generator node offers it
    assert _offered_durability(tmp_path / "bag", m.TOPIC_TF_STATIC) == \
        [QosDurability.TRANSIENT_LOCAL]


def test_a_bag_without_mount_or_receiver_has_no_static_transforms(tmp_path):
    topics = bag_topics(tmp_path, scenario(None))
    assert m.TOPIC_TF_STATIC not in topics


def test_gnss_rate_must_fit_the_imu_rate_after_an_override():
    sc = parse_scenario(scenario({"rate_hz": 20, "latency_s": 0.05}), name="x")
    with pytest.raises(InputError) as err:
        open_stream(sc, imu_rate_hz=30)
    assert str(err.value).startswith("gnss.rate_hz: must divide imu_rate_hz = 30")
    with pytest.raises(InputError) as err:
        open_stream(sc, imu_rate_hz=100 / 1.5, truth_rate_hz=100 / 1.5)
    assert str(err.value).startswith("gnss.rate_hz:")
    with pytest.raises(InputError) as err:          # 20 Hz divides 1000 Hz, 0.05 s does not
        open_stream(parse_scenario(scenario({"rate_hz": 20, "latency_s": 0.0505},
                                            imu_rate_hz=2000), name="x"), imu_rate_hz=1000)
    assert str(err.value).startswith("gnss.latency_s: must be a whole number of IMU periods")
    for rate in (40, 60, 20):                       # 0.05 s = 2, 3, 1 periods: accepted
        assert open_stream(sc, imu_rate_hz=rate, truth_rate_hz=rate).gnss.rate_hz == 20


# --------------------------------------------------------------------------- bad input

BAD = [
    ({"rate_hz": 0.5}, "gnss.rate_hz", "0.5"),
    ({"rate_hz": 25}, "gnss.rate_hz", "25"),
    ({"rate_hz": 3}, "gnss.rate_hz", "3"),                   # 100 / 3 not whole
    ({"rate_hz": "fast"}, "gnss.rate_hz", "fast"),
    ({"latency_s": -0.1}, "gnss.latency_s", "-0.1"),
    ({"latency_s": 0.015}, "gnss.latency_s", "0.015"),       # not whole IMU periods
    ({"position_sigma_h_m": -1}, "gnss.position_sigma_h_m", "-1"),
    ({"position_sigma_v_m": "x"}, "gnss.position_sigma_v_m", "x"),
    ({"position_gm_sigma_h_m": -2}, "gnss.position_gm_sigma_h_m", "-2"),
    ({"position_gm_sigma_v_m": 1e9}, "gnss.position_gm_sigma_v_m", "1000000000.0"),
    ({"position_gm_sigma_h_m": 1.0}, "gnss.position_gm_time_constant_s", "required"),
    ({"position_gm_sigma_h_m": 1.0, "position_gm_time_constant_s": 0},
     "gnss.position_gm_time_constant_s", "0"),
    ({"velocity_sigma_h_mps": -0.1}, "gnss.velocity_sigma_h_mps", "-0.1"),
    ({"velocity_sigma_v_mps": True}, "gnss.velocity_sigma_v_mps", "True"),
    ({"antenna_lever_arm_m": [1, 2]}, "gnss.antenna_lever_arm_m", "[1, 2]"),
    ({"antenna_lever_arm_m": [1, 2, 5000]}, "gnss.antenna_lever_arm_m", "5000"),
    ({"outages": {"start_s": 1}}, "gnss.outages", "start_s"),
    ({"outages": [{"start_s": 5, "end_s": 2}]}, "gnss.outages[0].end_s", "2"),
    ({"outages": [{"start_s": -1, "end_s": 2}]}, "gnss.outages[0].start_s", "-1"),
    ({"outages": [{"start_s": 1}]}, "gnss.outages[0].end_s", "required"),
    ({"outages": [{"start_s": 1, "end_s": 2, "until": 3}]}, "gnss.outages[0].until", "3"),
    ({"status": [{"start_s": 0, "end_s": 2, "status": "rtk"}]}, "gnss.status[0].status", "rtk"),
    ({"status": [{"start_s": 0, "end_s": 2}]}, "gnss.status[0].status", "None"),
    ({"service": ["gps", "beidou"]}, "gnss.service", "beidou"),
    ({"rate_hz": 10, "sigma": 1}, "gnss.sigma", "1"),
    ([1, 2], "gnss", "[1, 2]"),
]


@pytest.mark.parametrize("gnss, field, value", BAD)
def test_bad_gnss_input_names_the_field_and_the_value(gnss, field, value):
    with pytest.raises(InputError) as err:
        parse_scenario(scenario(gnss), name="x")
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(field + ":"), text
    assert value in text, text


@pytest.mark.parametrize("gnss, field, value", [BAD[1], BAD[5], BAD[10], BAD[17], BAD[21]])
def test_bad_gnss_input_via_the_cli_is_one_line(tmp_path, capsys, gnss, field, value):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(scenario(gnss)))
    assert cli.main(["generate", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"trajgen: error: {field}:"), err
    assert value in lines[0]
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- the tools

def test_ins_and_compare_take_a_bag_with_gnss_topics(tmp_path, capsys):
    """A receiver changes nothing else: the truth and IMU topics are the bytes of the same
    run without it, and so are the INS estimate and its errors; the receiver's topics and
    its /tf_static (base_link -> gnss_link) are carried through."""
    results, bags, gens = {}, {}, {}
    for name, section in (("gnss", NOISY), ("plain", None)):
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(scenario(section)))
        gen, ins = tmp_path / f"gen_{name}", tmp_path / f"ins_{name}"
        assert cli.main(["generate", str(path), "-o", str(gen), "--seed", "2"]) == 0
        assert cli.main(["ins", str(gen), "-o", str(ins)]) == 0
        report = tmp_path / f"cmp_{name}.json"
        assert cli.main(["compare", str(ins), "--json", str(report)]) == 0
        results[name] = json.loads(report.read_text())
        bags[name], gens[name] = read_raw(ins), read_raw(gen)
    extra = {m.TOPIC_GNSS_FIX, m.TOPIC_GNSS_VEL, m.TOPIC_TF_STATIC}
    assert set(bags["gnss"]) - set(bags["plain"]) == extra                # carried through
    assert bags["gnss"][m.TOPIC_TF_STATIC].data == gens["gnss"][m.TOPIC_TF_STATIC].data
    for topic in bags["plain"]:
        if topic != m.TOPIC_METADATA:                  # the metadata records the receiver
            assert bags["gnss"][topic].data == bags["plain"][topic].data, topic
    assert results["gnss"] == results["plain"]
    assert results["plain"]["position_error_m"]["max"] > 0.0


# --------------------------------------------------------------------------- README

def _readme_block(marker, lang="yaml"):
    import re
    from conftest import REPO
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(rf"<!-- {marker} -->\s*```{lang}\n(.*?)```", text, re.S)
    assert block, marker
    return block.group(1), text


def test_readme_gnss_example_is_a_valid_section():
    block, _ = _readme_block("gnss-example")
    data = yaml.safe_load(block)
    cfg = parse_gnss(data["gnss"], imu_rate_hz=100.0)
    assert cfg.rate_hz == 10 and cfg.latency_s == 0.05
    np.testing.assert_array_equal(cfg.position_var, [0.3 ** 2 + 1.0 ** 2] * 2 + [0.6 ** 2 + 4.0])
    assert cfg.outages == ((60.0, 90.0),) and cfg.status_windows == ((0.0, 30.0, 1),)
    assert cfg.service == 1 | 8
    # and it runs: the default scenario with it has the GNSS topics
    from trajgen_ros.config import load_scenario
    from dataclasses import replace
    sc = replace(load_scenario("default"), gnss=cfg)
    first = next(open_stream(sc).windows(1.0)).gnss
    np.testing.assert_allclose(first.t, np.arange(10) / 10 + 0.05)     # stamps 0.05 ... 0.95 s


def test_readme_robot_localization_setup_uses_this_package_s_names():
    """The robot_localization YAML parses, names the topics and frames this package publishes,
    and its datum and gravity are the default scenario's."""
    import math
    import shlex
    import re
    from trajgen_ros.config import load_scenario
    from trajgen_ros.ros.generator import PARAMS
    block, text = _readme_block("robot-localization")
    conf = yaml.safe_load(block)
    ekf = conf["ekf_filter_node"]["ros__parameters"]
    nav = conf["navsat_transform_node"]["ros__parameters"]
    assert ekf["imu0"] == m.TOPIC_IMU.lstrip("/")
    assert ekf["imu0_config"][9:15] == [True] * 6 and not any(ekf["imu0_config"][:9])
    assert ekf["odom0"] == "odometry/gps" and ekf["odom0_config"][:3] == [True] * 3
    assert ekf["base_link_frame"] == m.Frames().base
    assert nav["wait_for_datum"] and not nav["use_odometry_yaw"]
    sc = load_scenario("default")
    lat, lon, yaw = nav["datum"]
    assert (lat, lon) == (round(math.degrees(sc.lat0), 6), round(math.degrees(sc.lon0), 6))
    assert yaw == math.pi / 2 + sc.euler0[0]             # ENU yaw: 90 deg + yaw from north
    g = float(earth.gravity_magnitude(sc.lat0, sc.h0))
    assert abs(ekf["gravitational_acceleration"] - g) < 5e-6
    # navsat's manual datum has altitude 0: odometry/gps z is the ellipsoidal height, so the EKF
    # starts at the origin's height (z fused) -- or zeroes it and does not fuse z
    init = ekf["initial_state"]
    assert len(init) == 15 and init[:2] == [0.0, 0.0] and not any(init[3:])
    if nav["zero_altitude"]:
        assert init[2] == 0.0 and not ekf["odom0_config"][2]
    else:
        assert init[2] == sc.h0 and ekf["odom0_config"][2]
    # the commands: the generator's parameters exist, navsat's gps/fix is remapped to gnss/fix,
    # the static transforms are the generator's own /tf_static (no static_transform_publisher,
    # the IMU keeps its imu_link frame) and publish_tf false leaves /tf_static on
    cmds = re.search(r"### GNSS \+ IMU in robot_localization.*?```bash\n(.*?)```", text,
                     re.S).group(1)
    lines = [shlex.split(ln) for ln in cmds.splitlines() if ln.strip()]
    gen = next(ln for ln in lines if ln[2:4] == ["trajgen_ros", "generator"])
    names = {p.name for p in PARAMS}
    for i, tok in enumerate(gen):
        if tok == "-p":
            assert gen[i + 1].split(":=")[0] in names, gen[i + 1]
    navsat = next(ln for ln in lines if "navsat_transform_node" in ln)
    assert f"gps/fix:={m.TOPIC_GNSS_FIX.lstrip('/')}" in navsat
    assert not any("static_transform_publisher" in ln for ln in lines)
    set_params = dict(gen[i + 1].split(":=") for i, tok in enumerate(gen) if tok == "-p")
    assert set_params["publish_tf"] == "false"
    assert "imu_frame" not in set_params and "publish_tf_static" not in set_params
    assert next(p for p in PARAMS if p.name == "publish_tf_static").default is True


def test_start_index_without_noise_computes_only_the_later_measurements():
    quiet = dict(NOISY, position_sigma_h_m=0, position_sigma_v_m=0, position_gm_sigma_h_m=0,
                 position_gm_sigma_v_m=0, velocity_sigma_h_mps=0, velocity_sigma_v_mps=0)
    sc = parse_scenario(scenario(quiet, imu_errors="ideal"), name="gnss_test")
    stream = open_stream(sc, seed=0, block_samples=300)
    full = list(stream.windows(2.0))
    later = list(stream.windows(2.0, start_index=5))
    for a, b in zip(full[5:], later):
        for f in ("t", "lat", "lon", "h", "v_n", "status"):
            np.testing.assert_array_equal(getattr(a.gnss, f), getattr(b.gnss, f))


def test_a_no_fix_status_window_is_an_outage():
    g = {"rate_hz": 5, "position_sigma_h_m": 1.0,
         "status": [{"start_s": 1.0, "end_s": 2.0, "status": "no_fix"}]}
    gn = collect(open_stream(parse_scenario(scenario(g), name="x"), seed=0)).gnss
    inside = (gn.t_meas >= 1.0) & (gn.t_meas < 2.0)
    assert inside.sum() == 5
    assert (gn.status[inside] == -1).all() and (gn.status[~inside] == 0).all()
    assert np.isnan(gn.lat[inside]).all() and np.isnan(gn.v_n[inside]).all()
    assert np.isfinite(gn.lat[~inside]).all()
    fix, vel = m.encode_gnss(gn)
    assert len(vel) == len(fix) - 5
