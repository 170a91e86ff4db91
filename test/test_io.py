"""
Tests of trajgen_ros.io: CDR encoding (byte-identical to rosbags), message semantics, bag round
trips in both storages, the incremental writer and its signal-safe close, bad bags.

Tolerances
----------
Every quantity goes through a handful of float64 operations on the way into the messages and
back (degrees <-> radians, one quaternion product with the map rotation and its conjugate,
one 3x3 rotation of velocity and rate), each exact to a few ulp, so round trips are compared
at 1e-12 relative (about 5000 ulp of slack), except what is copied and must be exact
(height, increments, variances).  Times are carried as integer nanoseconds; the synthetic
times lie on the 1 ns grid, so they come back to 1e-12 s.
"""

import json
import signal
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability

from trajgen_ros.core import earth
from trajgen_ros.core.rotation import (quat_from_rotvec, quat_multiply, quat_to_mat,
                                       quat_to_rotvec, quat_conj, rotation_angle_between,
                                       mat_to_quat)
from trajgen_ros.core.samples import ImuSamples, NavStates, Origin
from trajgen_ros.core.validation import InputError
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import (BagWriter, DEFAULT_QOS_DEPTH, check_output_path, qos_profile,
                                read_bag, read_raw, typestore, write_bag)

STORAGES = ["mcap", "sqlite3"]
ORIGIN = Origin(np.radians(34.25), np.radians(108.91), 412.5)
START = 1_700_000_000.25   # a Unix-epoch start time: float64 cannot hold it to the ns
TS = typestore()


def _states(rng, n=200, dt=0.01):
    """Random but valid navigation states within ~60 km of the origin (curvature visible)."""
    return NavStates(
        t=np.arange(n) * dt,
        q_nb=quat_from_rotvec(rng.normal(size=(n, 3))),
        v_n=rng.normal(size=(n, 3)) * 80.0,
        lat=ORIGIN.lat + rng.uniform(-1e-2, 1e-2, n),
        lon=ORIGIN.lon + rng.uniform(-1e-2, 1e-2, n),
        h=ORIGIN.h + rng.normal(size=n) * 300.0,
        omega_nb_b=rng.normal(size=(n, 3)) * 0.5,
    )


def _imu(rng, n=300, dt=0.005):
    return ImuSamples(t=np.arange(1, n + 1) * dt, dt=dt,
                      dtheta=rng.normal(size=(n, 3)) * 1e-3, dv=rng.normal(size=(n, 3)) * 0.05,
                      gyro_var=np.array([1e-8, 2e-8, 3e-8]),
                      accel_var=np.array([1e-5, 2e-5, 3e-5]))


@pytest.fixture
def rng():
    return np.random.default_rng(20250601)


# --- encoding ------------------------------------------------------------------------

def _header(ns, frame):
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return TS.types["std_msgs/msg/Header"](
        stamp=TS.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)


def _vec3(v):
    return TS.types["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2])


def test_stamps_are_exact_integer_nanoseconds():
    # START * 1e9 in float64 would be off by up to 128 ns.
    assert m.start_time_ns(START) == 1_700_000_000_250_000_000
    assert m.stamps_ns([0.0, 0.01, 2.5e-9], START).tolist() == [
        1_700_000_000_250_000_000, 1_700_000_000_260_000_000, 1_700_000_000_250_000_002]
    for bad in (-1.0, float("nan"), float("inf"), 2.0 ** 31, "1", True):
        with pytest.raises(InputError, match="start_time"):
            m.start_time_ns(bad)


def test_imu_and_vector_messages_byte_identical_to_typestore(rng):
    imu = _imu(rng, n=20)
    frames = m.Frames(imu="imu_frame_x")          # a frame id of another length: other padding
    raw, dth, dv = m.encode_imu(imu, start_time=START, frames=frames)
    ns = m.stamps_ns(imu.t, START)
    imu_t = TS.types["sensor_msgs/msg/Imu"]
    for k in range(len(imu.t)):
        msg = imu_t(
            header=_header(ns[k], "imu_frame_x"),
            # the identity, not (0, 0, 0, 0): consumers normalize every quaternion
            orientation=TS.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.array([-1.0] + [0.0] * 8),
            angular_velocity=_vec3(imu.dtheta[k] / imu.dt),
            angular_velocity_covariance=np.diag(imu.gyro_var).ravel(),
            linear_acceleration=_vec3(imu.dv[k] / imu.dt),
            linear_acceleration_covariance=np.diag(imu.accel_var).ravel())
        assert bytes(TS.serialize_cdr(msg, m.IMU)) == raw.data[k]
        for enc, vec in ((dth, imu.dtheta[k]), (dv, imu.dv[k])):
            msg = TS.types[m.VECTOR3STAMPED](header=_header(ns[k], "imu_frame_x"),
                                             vector=_vec3(vec))
            assert bytes(TS.serialize_cdr(msg, m.VECTOR3STAMPED)) == enc.data[k]
    assert raw.timestamps.tolist() == ns.tolist()
    clock = m.encode_clock(imu.t, start_time=START)
    msg = TS.types[m.CLOCK](clock=TS.types["builtin_interfaces/msg/Time"](
        sec=int(ns[3] // 10 ** 9), nanosec=int(ns[3] % 10 ** 9)))
    assert bytes(TS.serialize_cdr(msg, m.CLOCK)) == clock.data[3]


def test_fix_byte_identical_to_typestore(rng):
    st = _states(rng, n=10)
    ns = m.stamps_ns(st.t, START)
    fix_t, status_t = TS.types[m.NAVSATFIX], TS.types["sensor_msgs/msg/NavSatStatus"]
    for var, cov_type in ((None, 0), (np.array([1.0, 2.0, 4.0]), 2)):
        enc = m.encode_navsatfix(st, start_time=START, position_var=var)
        for k in range(len(st)):
            msg = fix_t(header=_header(ns[k], "base_link"),
                        status=status_t(status=status_t.STATUS_FIX, service=status_t.SERVICE_GPS),
                        latitude=np.degrees(st.lat[k]), longitude=np.degrees(st.lon[k]),
                        altitude=st.h[k],
                        position_covariance=np.zeros(9) if var is None else np.diag(var).ravel(),
                        position_covariance_type=cov_type)
            assert bytes(TS.serialize_cdr(msg, m.NAVSATFIX)) == enc.data[k]


def test_decoders_accept_dds_padding_to_four_bytes(rng):
    """Across processes Fast DDS pads a message to a multiple of 4 (NavSatFix: 133 -> 136)."""
    st = _states(rng, n=5)
    enc = m.encode_navsatfix(st, start_time=START)
    assert len(enc.data[0]) % 4 != 0
    padded = [b + b"\x00" * ((-len(b)) % 4) for b in enc.data]
    a, b = m.decode_navsatfix(enc.data), m.decode_navsatfix(padded)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    with pytest.raises(Exception):
        m.decode_navsatfix([enc.data[0] + b"\x00" * 4])      # more than padding: rejected


def test_odometry_bytes_canonical_and_fields_mean_what_design_says(rng):
    st = _states(rng, n=50)
    enc = m.encode_odometry(st, ORIGIN, start_time=START, pose_var=np.arange(1.0, 7.0))
    mat_nb = quat_to_mat(st.q_nb)
    mat_map_b = np.einsum("ij,nkj,nkl->nil", earth.mat_ne(ORIGIN.lat, ORIGIN.lon),
                          earth.mat_ne(st.lat, st.lon), mat_nb)
    omega_en_n = earth.transport_rate_n(st.lat, st.h, st.v_n)
    for k in range(len(st)):
        msg = TS.deserialize_cdr(enc.data[k], m.ODOMETRY)
        # byte layout: rosbags re-serializes the decoded message to the very same bytes
        assert bytes(TS.serialize_cdr(msg, m.ODOMETRY)) == enc.data[k]
        assert msg.header.frame_id == "map" and msg.child_frame_id == "base_link"
        sec, nsec = divmod(int(enc.timestamps[k]), 10 ** 9)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nsec)
        p = msg.pose.pose.position
        # through ECEF (coordinates ~6.4e6 m, ulp ~1e-9 m): 1e-8 m is ~10 ulp
        lat, lon, h = earth.enu_to_geodetic(np.array([p.x, p.y, p.z]), ORIGIN.lat, ORIGIN.lon,
                                            ORIGIN.h)
        assert abs(lat - st.lat[k]) < 1e-14 and abs(lon - st.lon[k]) < 1e-14
        assert abs(h - st.h[k]) < 1e-8
        o = msg.pose.pose.orientation
        q = np.array([o.x, o.y, o.z, o.w])
        # attitude relative to the map frame: the curvature angle (up to ~1e-2 rad here) is in it
        assert rotation_angle_between(q, mat_to_quat(mat_map_b[k])) < 1e-14
        assert rotation_angle_between(q, st.q_nb[k]) > 1e-5
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        np.testing.assert_allclose([lin.x, lin.y, lin.z], mat_nb[k].T @ st.v_n[k],
                                   rtol=0, atol=1e-12 * 80)
        np.testing.assert_allclose([ang.x, ang.y, ang.z],
                                   st.omega_nb_b[k] + mat_nb[k].T @ omega_en_n[k],
                                   rtol=0, atol=1e-15)
        assert msg.pose.covariance.reshape(6, 6).diagonal().tolist() == [1, 2, 3, 4, 5, 6]
        assert not np.any(msg.twist.covariance)


def test_odometry_twist_is_the_rate_of_the_map_frame_pose():
    """
    Finite differences of the emitted pose reproduce the emitted twist (REP-105 semantics):
    d(p_map)/dt = mat_map_b @ linear and, for the attitude, the body-frame rate relative to
    the Earth-fixed map.  Vehicle: 300 m/s due east along a parallel at constant height,
    constant pitch 0.2 rad, yaw rate 0.05 rad/s.  Central differences with delta = 0.01 s:
    truncation (v^2/R) delta^2 / 6 ~ 2e-7 m/s and ~1e-10 rad/s, round-off ~1e-9 m / 0.02 s.
    """
    v, r, theta, delta = 300.0, 0.05, 0.2, 0.01
    lat0, h = ORIGIN.lat, 2000.0
    _, r_n = earth.radii(lat0)
    t = np.array([5.0 - delta, 5.0, 5.0 + delta])
    q_c = quat_from_rotvec([0.0, -theta, 0.0])
    q_nb = quat_multiply(quat_from_rotvec(np.outer(0.3 + r * t, [0.0, 0.0, 1.0])), q_c)
    v_n = np.tile([v, 0.0, 0.0], (3, 1))
    omega_nb_b = np.tile(quat_to_mat(q_c).T @ [0.0, 0.0, r], (3, 1))
    st = NavStates(t=t, q_nb=q_nb, v_n=v_n, lat=np.full(3, lat0),
                   lon=ORIGIN.lon + v * t / ((r_n + h) * np.cos(lat0)), h=np.full(3, h),
                   omega_nb_b=omega_nb_b)
    recs = [TS.deserialize_cdr(b, m.ODOMETRY) for b in m.encode_odometry(st, ORIGIN).data]
    pos = np.array([[x.pose.pose.position.x, x.pose.pose.position.y, x.pose.pose.position.z]
                    for x in recs])
    q = np.array([[x.pose.pose.orientation.x, x.pose.pose.orientation.y,
                   x.pose.pose.orientation.z, x.pose.pose.orientation.w] for x in recs])
    lin = recs[1].twist.twist.linear
    ang = recs[1].twist.twist.angular
    np.testing.assert_allclose((pos[2] - pos[0]) / (2 * delta),
                               quat_to_mat(q[1]) @ [lin.x, lin.y, lin.z], rtol=0, atol=1e-6)
    rate = quat_to_rotvec(quat_multiply(quat_conj(q[0]), q[2])) / (2 * delta)
    np.testing.assert_allclose(rate, [ang.x, ang.y, ang.z], rtol=0, atol=1e-9)
    # and the transport-rate term is really there (v / R ~ 5e-5 rad/s is far above 1e-9)
    assert np.linalg.norm(np.array([ang.x, ang.y, ang.z]) - omega_nb_b[1]) > 4e-5


def test_metadata_message_and_canonical_cdr(rng):
    enc = m.encode_metadata(ORIGIN, start_time=START, imu_dt=0.005, scenario="default",
                            seed=7, inversion="exact", extra={"ideal": False})
    msg = TS.deserialize_cdr(enc.data[0], m.STRING)
    info = json.loads(msg.data)
    assert info["origin"] == {"lat_rad": ORIGIN.lat, "lon_rad": ORIGIN.lon, "h_m": ORIGIN.h}
    assert info["start_time_ns"] == enc.timestamps[0] == m.start_time_ns(START)
    assert (info["scenario"], info["seed"], info["inversion"], info["ideal"]) == (
        "default", 7, "exact", False)
    assert m.decode_metadata(enc.data[0]) == info
    # Fast-CDR leaves padding bytes unset; canonical_cdr zeroes them and keeps the values
    blob = bytearray(m.encode_imu(_imu(rng, n=1))[0].data[0])
    assert blob[25:28] == b"\x00\x00\x00"     # padding after "imu_link\0" up to 8-alignment
    dirty = bytes(blob[:25]) + b"xyz" + bytes(blob[28:])
    assert m.canonical_cdr(m.IMU, dirty) == bytes(blob)


def test_frames_validated():
    with pytest.raises(InputError, match="frames.map"):
        m.Frames(map="")
    with pytest.raises(InputError, match="frames.imu"):
        m.Frames(imu=3)


def test_encoding_speed(rng):
    """Report the vectorized encoder's speed; it must beat per-message serialization."""
    st, imu = _states(rng, n=20000), _imu(rng, n=20000)
    t0 = time.perf_counter()
    encs = m.encode_truth(st, ORIGIN, start_time=START) + m.encode_imu(imu, start_time=START)
    t_vec = time.perf_counter() - t0
    n_msgs = sum(len(e) for e in encs)
    odom = TS.deserialize_cdr(encs[0].data[0], m.ODOMETRY)
    t0 = time.perf_counter()
    for _ in range(2000):
        TS.serialize_cdr(odom, m.ODOMETRY)
    t_one = (time.perf_counter() - t0) / 2000
    print(f"\nvectorized: {n_msgs / t_vec:.3g} msg/s (odom+fix+imu x3, geodesy included); "
          f"rosbags serialize_cdr of a prebuilt Odometry alone: {1 / t_one:.3g} msg/s")
    assert n_msgs / t_vec > 1e5


# --- bags ---------------------------------------------------------------------------

def _all_topics(st, ins, imu):
    return ([m.encode_metadata(ORIGIN, start_time=START, imu_dt=imu.dt, scenario="synthetic",
                               seed=1)]
            + m.encode_truth(st, ORIGIN, start_time=START)
            + m.encode_ins(ins, ORIGIN, start_time=START, position_var=np.ones(3))
            + m.encode_imu(imu, start_time=START)
            + [m.encode_clock(imu.t, start_time=START)])


def _assert_nav_equal(a, b):
    np.testing.assert_allclose(b.t, a.t, rtol=0, atol=1e-12)
    assert np.max(rotation_angle_between(a.q_nb, b.q_nb)) < 1e-14
    np.testing.assert_allclose(b.q_nb, a.q_nb, rtol=0, atol=1e-14)   # same sign, too
    for name in ("v_n", "lat", "lon", "omega_nb_b"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-12 * np.max(np.abs(x)))
    assert np.array_equal(b.h, a.h)


@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip(tmp_path, rng, storage):
    st, ins, imu = _states(rng), _states(rng), _imu(rng)
    path = write_bag(tmp_path / "bag", _all_topics(st, ins, imu), storage=storage)
    c = read_bag(path, require=("truth", "ins", "imu"))
    _assert_nav_equal(st, c.truth)
    _assert_nav_equal(ins, c.ins)
    assert c.origin == ORIGIN
    assert c.start_time_ns == m.start_time_ns(START)
    assert c.metadata["scenario"] == "synthetic" and c.metadata["seed"] == 1
    assert c.imu_source == "increments" and c.imu.dt == imu.dt
    np.testing.assert_allclose(c.imu.t, imu.t, rtol=0, atol=1e-12)
    for name in ("dtheta", "dv", "gyro_var", "accel_var"):
        assert np.array_equal(getattr(c.imu, name), getattr(imu, name)), name
    assert c.frames == m.Frames()
    assert c.clock_ns.tolist() == m.stamps_ns(imu.t, START).tolist()
    assert c.topics[m.TOPIC_TRUTH_ODOM] == (m.ODOMETRY, len(st))
    assert c.topics[m.TOPIC_IMU] == (m.IMU, len(imu))
    # the same samples through sensor_msgs/Imu: rate x the metadata's exact period
    d = read_bag(path, prefer_data_raw=True)
    assert d.imu_source == "data_raw" and d.imu.dt == imu.dt
    np.testing.assert_allclose(d.imu.dtheta, imu.dtheta, rtol=1e-12, atol=0)
    np.testing.assert_allclose(d.imu.dv, imu.dv, rtol=1e-12, atol=0)

    # raw bytes come back untouched; messages interleaved in time order; QoS in the metadata
    raw = read_raw(path)
    for enc in _all_topics(st, ins, imu):
        assert raw[enc.topic].data == enc.data
        assert raw[enc.topic].timestamps.tolist() == enc.timestamps.tolist()
    with Reader(path) as reader:
        stamps = [ts for _, ts, _ in reader.messages()]
        assert stamps == sorted(stamps) and len(stamps) == sum(len(e) for e in raw.values())
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    for topic, profiles in qos.items():
        (p,) = profiles
        assert p.reliability == QosReliability.RELIABLE
        if topic == m.TOPIC_METADATA:
            assert p.durability == QosDurability.TRANSIENT_LOCAL and p.depth == 1
            assert p.history == QosHistory.KEEP_LAST
        else:               # what the generator offers by default: keep all
            assert p.durability == QosDurability.VOLATILE and p.depth == DEFAULT_QOS_DEPTH == 0
            assert p.history == QosHistory.KEEP_ALL
    text = (path / "metadata.yaml").read_text()
    assert "version: 9" in text and "reliability: reliable" in text
    assert f"storage_identifier: {storage}" in text
    # the distribution, as rosbag2 writes it (not the writing library's name), everywhere the
    # bag names it: metadata.yaml, the storage file's embedded metadata, sqlite3's schema table
    assert "ros_distro: jazzy" in text and "rosbags" not in text
    with Reader(path) as reader:
        assert reader.ros_distro == "jazzy"
    (db,) = path.glob("*.db3") if storage == "sqlite3" else path.glob("*.mcap")
    if storage == "sqlite3":
        import sqlite3
        con = sqlite3.connect(db)
        try:
            assert con.execute("SELECT ros_distro FROM schema").fetchall() == [("jazzy",)]
            (embedded,), = con.execute("SELECT metadata FROM metadata").fetchall()
        finally:
            con.close()
    else:
        embedded = db.read_bytes().decode("latin-1")
    assert "ros_distro: jazzy" in embedded and "ros_distro: rosbags" not in embedded


@pytest.mark.parametrize("storage", STORAGES)
def test_without_metadata_origin_and_period_are_recovered(tmp_path, rng, storage):
    st, imu = _states(rng, n=40), _imu(rng, n=50)
    topics = m.encode_truth(st, ORIGIN, start_time=START) + m.encode_imu(imu, start_time=START)[:1]
    c = read_bag(write_bag(tmp_path / "bag", topics, storage=storage), require=("truth", "imu"))
    assert c.metadata == {}
    # fixed point |p|/R per step, converged to ~1e-16 rad; h from ECEF at ~1e-9 m
    assert abs(c.origin.lat - ORIGIN.lat) < 1e-13 and abs(c.origin.lon - ORIGIN.lon) < 1e-13
    assert abs(c.origin.h - ORIGIN.h) < 1e-6
    assert c.start_time_ns == m.start_time_ns(START)          # first truth stamp = t 0
    np.testing.assert_allclose(c.truth.lat, st.lat, rtol=1e-12)
    # IMU from data_raw times the period inferred from the stamps (5 ms, exact in ns)
    assert c.imu_source == "data_raw" and c.imu.dt == imu.dt
    np.testing.assert_allclose(c.imu.dtheta, imu.dtheta, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(c.imu.dv, imu.dv, rtol=1e-12, atol=1e-16)
    assert np.array_equal(c.imu.gyro_var, imu.gyro_var)


def test_custom_qos_and_relative_topic_names(tmp_path, rng):
    st = _states(rng, n=3)
    odom = m.encode_odometry(st, ORIGIN)
    odom = m.EncodedTopic("ground_truth/odom", odom.msgtype, odom.timestamps, odom.data)
    best = qos_profile(depth=5, reliability="best_effort")
    path = write_bag(tmp_path / "bag", [odom], qos={"/ground_truth/odom": [best]})
    with Reader(path) as reader:
        (conn,) = reader.connections
    assert conn.topic == "/ground_truth/odom" and conn.ext.offered_qos_profiles == [best]
    with pytest.raises(InputError, match="qos.reliability"):
        qos_profile(reliability="sometimes")


# --- the incremental writer -----------------------------------------------------------

def test_bag_writer_close_deferred_inside_write(tmp_path, rng):
    """A close arriving in the middle of a write (a signal handler) waits for that write."""
    imu = m.encode_imu(_imu(rng, n=10))[1]
    w = BagWriter(tmp_path / "bag", storage="mcap").open()
    w.add_topic(imu.topic, imu.msgtype)
    inner = w._writer.write
    results = []

    def write_then_signal(*args):
        inner(*args)
        results.append(w.close())          # what a SIGINT handler would do, mid-write

    w._writer.write = write_then_signal
    assert w.write(imu.topic, imu.timestamps[0], imu.data[0]) is True
    assert results == [False] and w.closed               # deferred, then done after the write
    assert w.write(imu.topic, imu.timestamps[1], imu.data[1]) is False and w.dropped == 1
    assert w.close() is True                             # idempotent
    assert read_raw(tmp_path / "bag")[imu.topic].data == imu.data[:1]


@pytest.mark.parametrize("storage", STORAGES)
def test_bag_writer_closed_by_a_real_signal_keeps_every_accepted_message(tmp_path, rng,
                                                                         storage):
    imu = m.encode_imu(_imu(rng, n=1))[0]
    w = BagWriter(tmp_path / "bag", storage=storage).open()
    w.add_topic(imu.topic, imu.msgtype, qos=[qos_profile(depth=10)])
    old = signal.signal(signal.SIGALRM, lambda *_: w.close())
    accepted = 0
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            if not w.write(imu.topic, accepted, imu.data[0]):
                break
            accepted += 1
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert w.closed and accepted > 0
    assert len(read_raw(tmp_path / "bag")[imu.topic].data) == accepted == w.counts[imu.topic]


# --- bad input ------------------------------------------------------------------------

def test_existing_output_is_never_overwritten(tmp_path, rng):
    out = tmp_path / "bag"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    topics = m.encode_truth(_states(rng, n=2), ORIGIN)
    with pytest.raises(InputError, match="--output: already exists"):
        check_output_path(out, "--output")
    assert check_output_path(tmp_path / "new" / "bag") == tmp_path / "new" / "bag"
    with pytest.raises(InputError, match="output: already exists") as err:
        write_bag(out, topics)
    assert err.value.value == str(out) and (out / "keep.txt").read_text() == "mine"
    with pytest.raises(InputError, match="output: already exists"):
        BagWriter(out)
    with pytest.raises(InputError, match="storage"):
        write_bag(tmp_path / "other", topics, storage="rosbag1")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        write_bag(tmp_path / "file" / "bag", topics)


def test_missing_topics_named(tmp_path, rng):
    path = write_bag(tmp_path / "bag", m.encode_truth(_states(rng, n=3), ORIGIN)[:1])
    with pytest.raises(InputError, match="/ground_truth/fix") as err:
        read_bag(path, require=("truth",))
    assert str(path) in str(err.value)
    with pytest.raises(InputError, match="/imu/delta_theta"):
        read_bag(path, require=("imu",))
    with pytest.raises(InputError, match="/ins/odom"):
        read_bag(path, require=("ins",))
    assert read_bag(path).truth is None          # nothing required: just absent


def test_unpaired_odom_and_fix_are_paired_by_stamp_and_reported(rng):
    """Topics that end unevenly (a recorder stopped between the two messages of one instant)
    or lost a message: paired by stamp, the rest skipped and said -- never a rejection."""
    st = _states(rng, n=6)
    odom, fix = m.encode_truth(st, ORIGIN)
    dodom = m.decode_odometry(odom.data)
    dfix = m.decode_navsatfix([fix.data[k] for k in (0, 1, 3, 4)])     # 2 lost, 5 cut off
    notes = []
    nav = m.nav_states(dodom, dfix, ORIGIN, 0, notes=notes)
    full = m.nav_states(dodom, m.decode_navsatfix(fix.data), ORIGIN, 0)
    keep = [0, 1, 3, 4]
    assert np.array_equal(nav.t, full.t[keep]) and np.array_equal(nav.q_nb, full.q_nb[keep])
    assert np.array_equal(nav.v_n, full.v_n[keep]) and np.array_equal(nav.lat, full.lat[keep])
    assert notes == ["/ground_truth/odom: 2 message(s) without a /ground_truth/fix message of "
                     "the same stamp; skipped"]
    with pytest.raises(InputError, match="no message shares a stamp"):
        m.nav_states(dodom, {**dfix, "stamp": dfix["stamp"] + 1}, ORIGIN, 0)
    # increments likewise: a delta_theta without its delta_velocity is skipped (the INS then
    # sees a gap), and said
    imu = _imu(rng, n=10)
    _, dth, dv = m.encode_imu(imu)
    notes = []
    got = m.imu_samples(0, dtheta=m.decode_vector3stamped(dth.data),
                        dv=m.decode_vector3stamped(dv.data[:4] + dv.data[5:8]),
                        dt=imu.dt, notes=notes)
    keep = [0, 1, 2, 3, 5, 6, 7]
    assert np.array_equal(got.dtheta, imu.dtheta[keep]) and np.array_equal(got.dv, imu.dv[keep])
    assert notes == ["/imu/delta_theta: 3 message(s) without a /imu/delta_velocity message of "
                     "the same stamp; skipped"]


def test_odom_and_fix_of_another_type(tmp_path, rng):
    st = _states(rng, n=5)
    odom, fix = m.encode_truth(st, ORIGIN)
    wrong = m.encode_odometry(st, ORIGIN, topic=m.TOPIC_TRUTH_FIX)
    with pytest.raises(InputError, match="has type nav_msgs/msg/Odometry, expected"):
        read_bag(write_bag(tmp_path / "b", [odom, wrong]))


@pytest.mark.parametrize("storage", STORAGES)
def test_bad_bags(tmp_path, rng, storage):
    with pytest.raises(InputError, match="bag: no such bag"):
        read_bag(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="not a rosbag2 bag"):
        read_bag(tmp_path / "empty")
    (tmp_path / "text.mcap").write_text("hello, not a bag")
    with pytest.raises(InputError, match="bag:"):
        read_bag(tmp_path / "text.mcap")
    with pytest.raises(InputError, match="IN_BAG:"):
        read_bag(tmp_path / "text.txt", field="IN_BAG")
    # a real bag whose storage file is then damaged
    path = write_bag(tmp_path / "bag", m.encode_truth(_states(rng, n=300), ORIGIN),
                     storage=storage)
    (data_file,) = [p for p in path.iterdir() if p.name != "metadata.yaml"]
    blob = bytearray(data_file.read_bytes())
    blob[len(blob) // 3:] = b"\xa5" * (len(blob) - len(blob) // 3)
    data_file.write_bytes(bytes(blob))
    with pytest.raises(InputError, match=f"bag: .*{path}"):
        read_bag(path)
    (path / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed")
    with pytest.raises(InputError, match="not a readable rosbag2 bag"):
        read_bag(path)


def test_corrupt_message_named(tmp_path, rng):
    odom, fix = m.encode_truth(_states(rng, n=3), ORIGIN)
    bad = list(odom.data)
    bad[1] = bad[1][:40]
    odom = m.EncodedTopic(odom.topic, odom.msgtype, odom.timestamps, bad)
    with pytest.raises(InputError, match="/ground_truth/odom: message 1 is not a valid"):
        read_bag(write_bag(tmp_path / "bag", [odom, fix]))


def test_decode_stream_drops_a_bad_message_alone(rng):
    """A live batch with a garbage message and one holding a NaN: both are reported (one call
    each) and dropped; every other message of the batch is decoded, in order."""
    imu = _imu(rng, n=8)
    _, dth, _ = m.encode_imu(imu)
    ts = typestore()
    nan = ts.deserialize_cdr(dth.data[5], m.VECTOR3STAMPED)
    nan.vector.y = float("nan")
    blobs = list(dth.data)
    blobs[2] = b"\x00\x01\x00\x00garbage"
    blobs[5] = bytes(ts.serialize_cdr(nan, m.VECTOR3STAMPED))
    bad = []
    stamps, vec = m.decode_stream("increment", blobs, m.TOPIC_DTHETA, bad.append)
    keep = [0, 1, 3, 4, 6, 7]
    assert stamps.tolist() == dth.timestamps[keep].tolist()
    assert np.array_equal(vec, imu.dtheta[keep])
    assert len(bad) == 2 and all(isinstance(e, InputError) for e in bad)
    assert bad[1].field == "/imu/delta_theta.vector[0]"          # the NaN, named
    assert m.decode_stream("increment", [blobs[2]], m.TOPIC_DTHETA, bad.append) is None


def test_navsatfix_longitude_is_wrapped_into_its_range():
    """A 10 h INS solution drifted past +180 deg of longitude and compare rejected the bag."""
    from trajgen_ros.core.samples import NavStates
    from trajgen_ros.io import decode, messages
    lon = np.radians(np.array([10.0, 179.5, 181.0, 540.5, -190.0]))
    n = len(lon)
    states = NavStates(t=np.arange(n, dtype=float), q_nb=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                       v_n=np.zeros((n, 3)), lat=np.full(n, 0.7), lon=lon, h=np.zeros(n))
    enc = messages.encode_navsatfix(states)
    fix = decode.decode_navsatfix(enc.data)
    got = fix["longitude"]
    assert np.allclose(got, [10.0, 179.5, -179.0, -179.5, 170.0], rtol=0, atol=1e-9)
    # inside the range the value is untouched, bit for bit
    assert got[0] == np.degrees(lon[0]) and got[1] == np.degrees(lon[1])


def test_a_damaged_orientation_is_named_not_normalised_into_nan():
    """Corrupted bag bytes (the fuzz test) made a near-zero quaternion that became NaN."""
    from trajgen_ros.core.samples import NavStates, Origin
    from trajgen_ros.core.validation import InputError
    from trajgen_ros.io import decode, messages
    n = 3
    states = NavStates(t=np.arange(n, dtype=float), q_nb=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                       v_n=np.ones((n, 3)), lat=np.full(n, 0.7), lon=np.full(n, 0.2),
                       h=np.zeros(n))
    enc = messages.encode_odometry(states, Origin(0.7, 0.2, 0.0))
    rec = decode.decode_odometry(enc.data)
    assert np.allclose(np.linalg.norm(rec["orientation"], axis=1), 1.0)
    # message 2's orientation w, scaled down to 1e-22 in its bytes
    blob = bytearray(enc.data[2])
    qw = bytes(blob).find(np.float64(rec["orientation"][2][3]).tobytes())
    assert qw > 0
    blob[qw:qw + 8] = np.float64(1e-22).tobytes()
    with pytest.raises(InputError, match=r"^/ground_truth/odom\.orientation\[2\]: is not a unit "
                                         r"quaternion \(norm 1e-22\)"):
        decode.decode_odometry(enc.data[:2] + [bytes(blob)])
