"""
The generator node with a GNSS receiver, live, in-process: the recorded ``gnss/fix`` and
``gnss/vel`` (and every other topic) are the bytes of ``trajgen generate``, and the latched
``/tf_static`` holds ``base_link -> gnss_link`` with the antenna lever arm next to
``base_link -> imu_link`` with the IMU mount, in one latched message.
"""

import numpy as np
from rosbags.typesys import Stores, get_typestore

from ros_helpers import graph, params, same_messages
from trajgen_ros.apps import cli
from trajgen_ros.core.sensor import parse_mount
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import read_raw
from trajgen_ros.ros.generator import GeneratorNode
from trajgen_ros.ros.recorder import RecorderNode

#: The generator's data topics with a receiver: the five of every run and gnss/fix, gnss/vel.
DATA_TOPICS = 7

GNSS = ("gnss:\n"
        "  rate_hz: 5\n"
        "  latency_s: 0.07\n"
        "  position_sigma_h_m: 0.4\n"
        "  position_gm_sigma_v_m: 1.5\n"
        "  position_gm_time_constant_s: 20\n"
        "  velocity_sigma_h_mps: 0.05\n"
        "  antenna_lever_arm_m: [0.8, -0.2, 1.1]\n"
        "  outages: [{start_s: 1.0, end_s: 1.6}]\n"
        "  status: [{start_s: 2.0, end_s: 3.0, status: sbas_fix}]\n")
#: An IMU mount beside the receiver: both transforms share the one latched /tf_static message.
MOUNT = {"lever_arm_m": [0.3, -0.1, 0.05], "rpy_deg": [0.0, 5.0, 90.0]}


def write_gnss_scenario(path):
    text = "\n".join([
        "name: tiny_gnss",
        "origin: {lat_deg: 45.0, lon_deg: 10.0, h_m: 100.0}",
        "initial: {speed_mps: 5.0}",
        "imu_rate_hz: 100",
        "truth_rate_hz: 10",
        "imu_errors: tactical",
        "segments:",
        "  - {type: accelerate, duration_s: 2.0, accel_mps2: 1.0}",
        "  - {type: turn, bank_deg: 20, roll_rate_dps: 20, heading_change_deg: 20}",
        f"imu_mount: {{lever_arm_m: {MOUNT['lever_arm_m']}, rpy_deg: {MOUNT['rpy_deg']}}}",
        GNSS])
    path.write_text(text, encoding="utf-8")
    return path


def test_live_gnss_topics_equal_the_offline_bag(tmp_path):
    scenario = write_gnss_scenario(tmp_path / "tiny_gnss.yaml")
    live, offline = tmp_path / "live", tmp_path / "offline"
    assert cli.main(["generate", str(scenario), "-o", str(offline), "--seed", "3"]) == 0
    with graph() as g:
        rec = g.add(lambda c: RecorderNode(context=c, parameter_overrides=params(
            output=str(live))))
        gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
            scenario=str(scenario), seed=3, time_scale=0.0,
            wait_for_subscriptions=DATA_TOPICS)))
        assert g.join(gen, 60), "generator did not finish"
        assert g.join(rec, 30), "recorder did not stop after the generator left"
    a, b = read_raw(live), read_raw(offline)
    assert {m.TOPIC_GNSS_FIX, m.TOPIC_GNSS_VEL, m.TOPIC_TF_STATIC} <= set(b)
    assert set(a) == set(b) | {"/tf"}         # /tf_static: offline too, the same message
    assert len(a[m.TOPIC_TF_STATIC]) == len(b[m.TOPIC_TF_STATIC]) == 1
    for topic in b:
        assert a[topic].msgtype == b[topic].msgtype, topic
        assert len(a[topic]) == len(b[topic]), topic
        assert same_messages(a[topic].data, b[topic].data), topic
    fix = m.decode_gnss_fix(b[m.TOPIC_GNSS_FIX].data)
    assert (fix["status"] == -1).sum() == 3                 # t_meas 1.0, 1.2, 1.4
    assert len(b[m.TOPIC_GNSS_VEL]) == len(fix["status"]) - 3
    # /tf_static: base_link -> imu_link (the mount) and base_link -> gnss_link (the lever arm)
    ts = get_typestore(Stores.ROS2_JAZZY)
    static = [ts.deserialize_cdr(d, "tf2_msgs/msg/TFMessage") for d in a["/tf_static"].data]
    transforms = {t.child_frame_id: t for msg in static for t in msg.transforms}
    assert set(transforms) == {"imu_link", "gnss_link"}
    for t in transforms.values():                          # stamped at the start time
        assert (t.header.stamp.sec, t.header.stamp.nanosec) == (0, 0)
    tr = transforms["gnss_link"].transform
    assert transforms["gnss_link"].header.frame_id == "base_link"
    np.testing.assert_array_equal([tr.translation.x, tr.translation.y, tr.translation.z],
                                  [0.8, -0.2, 1.1])
    assert (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w) == (0, 0, 0, 1)
    mount = parse_mount(MOUNT)
    ti = transforms["imu_link"].transform
    assert transforms["imu_link"].header.frame_id == "base_link"
    np.testing.assert_array_equal([ti.translation.x, ti.translation.y, ti.translation.z],
                                  MOUNT["lever_arm_m"])
    np.testing.assert_array_equal([ti.rotation.x, ti.rotation.y, ti.rotation.z, ti.rotation.w],
                                  mount.q_bs)
    assert not np.array_equal(mount.q_bs, [0.0, 0.0, 0.0, 1.0])


def test_player_plays_the_gnss_topics_as_recorded(tmp_path):
    from trajgen_ros.ros.player import PlayerNode
    scenario = write_gnss_scenario(tmp_path / "tiny_gnss.yaml")
    offline, replayed = tmp_path / "offline", tmp_path / "replayed"
    assert cli.main(["generate", str(scenario), "-o", str(offline), "--seed", "5"]) == 0
    with graph() as g:
        rec = g.add(lambda c: RecorderNode(context=c, parameter_overrides=params(
            output=str(replayed))))
        player = g.add(lambda c: PlayerNode(context=c, parameter_overrides=params(
            bag=str(offline), rate=0.0, wait_for_subscriptions=DATA_TOPICS)))
        assert g.join(player, 60), "player did not finish"
        assert g.join(rec, 30), "recorder did not stop"
    a, b = read_raw(replayed), read_raw(offline)
    # the bag's latched /tf_static is played: a robot_localization user gets both transforms
    assert len(a[m.TOPIC_TF_STATIC]) == len(b[m.TOPIC_TF_STATIC]) == 1
    assert same_messages(a[m.TOPIC_TF_STATIC].data, b[m.TOPIC_TF_STATIC].data)
    for topic in (m.TOPIC_GNSS_FIX, m.TOPIC_GNSS_VEL):
        assert a[topic].msgtype == b[topic].msgtype
        assert len(a[topic]) == len(b[topic]) > 10, topic
        assert same_messages(a[topic].data, b[topic].data), topic
