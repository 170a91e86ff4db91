"""
The player node: a recorded live run played into the ins node gives the estimate ``trajgen
ins`` computes on that recording (both storages); a foreign bag (written by rosbags, no
metadata) plays with its QoS, cut and rebased as asked; bad parameters end with one line;
``trajgen play`` runs it.  The generator, as a source of the same engine, sends its first
message long before a long run is computed.
"""

import resource
import subprocess
import sys
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Writer

from ros_helpers import (graph, new_domain_id, node_command, node_env, params, same_message,
                         same_messages, wait_for, write_scenario)
from trajgen_ros.apps import cli
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import qos_profile, read_raw, typestore
from trajgen_ros.ros.common import message_class
from trajgen_ros.ros.generator import GeneratorNode
from trajgen_ros.ros.ins import InsNode
from trajgen_ros.ros.player import PlayerNode
from trajgen_ros.ros.recorder import RecorderNode

DATA = ("/ground_truth/odom", "/ground_truth/fix", "/imu/data_raw", "/imu/delta_theta",
        "/imu/delta_velocity")


def _record_live(tmp_path, scenario, storage):
    """A live run recorded by the recorder node (the generator at 20x)."""
    bag = tmp_path / f"live_{storage}"
    with graph() as g:
        rec = g.add(lambda c: RecorderNode(context=c, parameter_overrides=params(
            output=str(bag), storage=storage)))
        gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
            scenario=str(scenario), seed=4, time_scale=20.0, wait_for_subscriptions=5)))
        assert g.join(gen, 60), "generator did not finish"
        assert g.join(rec, 30), "recorder did not stop"
    return bag


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_replayed_recording_into_the_ins_node_equals_trajgen_ins(tmp_path, storage):
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=5.0)
    live = _record_live(tmp_path, scenario, storage)
    replayed = tmp_path / "replayed"
    with graph() as g:
        rec = g.add(lambda c: RecorderNode(context=c, parameter_overrides=params(
            output=str(replayed), storage=storage)))
        ins = g.add(lambda c: InsNode(context=c, parameter_overrides=params(
            algorithm="three_sample")))
        # the recorder's five data topics and /tf, the ins node's four
        player = g.add(lambda c: PlayerNode(context=c, parameter_overrides=params(
            bag=str(live), rate=20.0, wait_for_subscriptions=6 + 4)))
        assert g.join(player, 60), "player did not finish"
        assert g.join(ins, 30), "ins did not finish after the player left"
        assert g.join(rec, 30), "recorder did not stop"
    offline = tmp_path / "offline_ins"
    assert cli.main(["ins", str(live), "-o", str(offline), "--algorithm", "three_sample"]) == 0
    a, b, orig = read_raw(replayed), read_raw(offline), read_raw(live)
    for topic in ("/ins/odom", "/ins/fix"):
        assert len(a[topic]) == len(b[topic]) > 1, topic
        assert same_messages(a[topic].data, b[topic].data), topic
    for topic in DATA + (m.TOPIC_METADATA, "/tf", "/tf_static"):     # played as recorded
        assert len(a[topic]) == len(orig[topic]), topic
        assert same_messages(a[topic].data, orig[topic].data), topic
    assert len(orig["/imu/data_raw"]) == 500


def _imu_bytes(stamp_ns, k):
    ts = typestore()
    Imu = ts.types["sensor_msgs/msg/Imu"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    msg = Imu(header=Header(stamp=Time(sec=stamp_ns // 10 ** 9, nanosec=stamp_ns % 10 ** 9),
                            frame_id="imu"),
              orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
              orientation_covariance=np.zeros(9),
              angular_velocity=Vector3(x=float(k), y=0.5, z=-1.0),
              angular_velocity_covariance=np.zeros(9),
              linear_acceleration=Vector3(x=0.0, y=0.0, z=9.8),
              linear_acceleration_covariance=np.zeros(9))
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/Imu"))


def _string_bytes(text):
    ts = typestore()
    return bytes(ts.serialize_cdr(ts.types["std_msgs/msg/String"](data=text),
                                  "std_msgs/msg/String"))


def foreign_bag(path, *, storage="mcap", t0=1_600_000_000_000_000_000 // 10 ** 9 * 10 ** 9):
    """A bag as another tool writes it: rosbags directly, no /trajgen/metadata; /imu at 50 Hz
    (reliable), /scan_like (best effort, a String), /latched (transient local), 2 s."""
    from trajgen_ros.io.bag import STORAGES
    ts = typestore()
    w = Writer(path, version=9, storage_plugin=STORAGES[storage])
    w.open()
    imu = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=ts,
                           offered_qos_profiles=[qos_profile(depth=10)])
    be = w.add_connection("/scan_like", "std_msgs/msg/String", typestore=ts,
                          offered_qos_profiles=[qos_profile(depth=5, reliability="best_effort")])
    la = w.add_connection("/latched", "std_msgs/msg/String", typestore=ts,
                          offered_qos_profiles=[qos_profile(depth=1,
                                                            durability="transient_local")])
    sent = {"/imu": [], "/scan_like": [], "/latched": []}
    w.write(la, t0, _string_bytes("hello"))
    sent["/latched"].append((t0, _string_bytes("hello")))
    for k in range(100):
        st = t0 + (k + 1) * 20_000_000
        data = _imu_bytes(st, k)
        w.write(imu, st, data)
        sent["/imu"].append((st, data))
        if k % 10 == 0:
            s = _string_bytes(f"scan {k}")
            w.write(be, st, s)
            sent["/scan_like"].append((st, s))
    w.close()
    return sent


class Probe:
    """Raw subscriptions to the foreign bag's topics, with the QoS they were recorded with."""

    def __init__(self, ctx, topics=("/imu", "/scan_like", "/latched")):
        import rclpy
        self.node = rclpy.create_node("probe", context=ctx)
        self.got = {t: [] for t in topics}
        qos = {"/imu": QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
               "/scan_like": QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT),
               "/latched": QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                      durability=DurabilityPolicy.TRANSIENT_LOCAL)}
        for t in topics:
            self.node.create_subscription(
                message_class("sensor_msgs/msg/Imu" if t == "/imu" else "std_msgs/msg/String"),
                t, self.got[t].append, qos[t], raw=True)


def test_foreign_bag_plays_every_topic_with_its_qos(tmp_path):
    bag = tmp_path / "foreign"
    sent = foreign_bag(bag)
    with graph() as g:
        probe = g.add_probe(Probe)
        player = g.add(lambda c: PlayerNode(context=c, parameter_overrides=params(
            bag=str(bag), rate=4.0, wait_for_subscriptions=2)))
        q = {t.name: t.qos for t in player.source.topics}
        assert q["/scan_like"].reliability == ReliabilityPolicy.BEST_EFFORT
        assert q["/latched"].durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert q["/imu"].reliability == ReliabilityPolicy.RELIABLE
        t0 = time.monotonic()
        assert g.join(player, 60)
        wall = time.monotonic() - t0
        assert wait_for(lambda: len(probe.got["/imu"]) >= 100 and probe.got["/latched"], 5.0)
        got = {t: list(v) for t, v in probe.got.items()}
    # reliable: every message, same bytes, in order; the latched one too
    assert same_messages(got["/imu"], [d for _, d in sent["/imu"]])
    assert same_messages(got["/latched"], [d for _, d in sent["/latched"]])
    # best effort at 25 msg/s wall: none lost on one host (subset at worst, never altered)
    assert all(any(same_message(x, d) for _, d in sent["/scan_like"]) for x in got["/scan_like"])
    assert len(got["/scan_like"]) >= 8
    assert wall >= 2.0 / 4.0 * 0.9                  # paced: 2 s of bag at 4x


def test_foreign_bag_cut_selected_and_rebased(tmp_path):
    bag = tmp_path / "foreign"
    sent = foreign_bag(bag)
    t0 = sent["/latched"][0][0]
    with graph() as g:
        probe = g.add_probe(lambda c: Probe(c, topics=("/imu", "/latched")))
        player = g.add(lambda c: PlayerNode(context=c, parameter_overrides=params(
            bag=str(bag), rate=0.0, topics=["/imu", "/latched"], start_offset_s=0.5,
            duration_s=1.0, rebase_stamps=True, start_time=100.0,
            wait_for_subscriptions=1)))
        assert [t.name for t in player.source.topics] == ["/imu", "/latched"]
        assert g.join(player, 60)
        assert wait_for(lambda: len(probe.got["/imu"]) >= 51 and probe.got["/latched"], 5.0)
        got = {t: list(v) for t, v in probe.got.items()}
    # bag times in [t0 + 0.5 s, t0 + 1.5 s]: IMU samples 25 .. 75 (stamps t0 + 20 ms * (k+1))
    want = [(st, d) for st, d in sent["/imu"] if t0 + 500_000_000 <= st <= t0 + 1_500_000_000]
    assert len(got["/imu"]) == len(want) == 51
    offset = 100 * 10 ** 9 - (t0 + 500_000_000)
    for raw, (st, d) in zip(got["/imu"], want):
        sec, nsec = np.frombuffer(bytes(raw)[4:12], dtype="<i4,<u4")[0]
        assert int(sec) * 10 ** 9 + int(nsec) == st + offset       # header stamp rebased
        assert bytes(raw)[12:len(d)] == d[12:]                      # the rest as recorded
    # the latched message recorded before the cut still goes out (at the start)
    assert same_messages(got["/latched"], [d for _, d in sent["/latched"]])


@pytest.mark.parametrize("ros_params, expect", [
    (dict(), "bag: must not be empty"),
    (dict(bag="NOPE"), "bag: no such bag, got 'NOPE'"),
    (dict(bag="AFILE"), "bag: not a readable rosbag2 bag"),
    (dict(bag="."), "bag: is not a rosbag2 bag (no metadata.yaml)"),
    (dict(bag="BAG", rate=-1.0), "rate: must be >= 0, got -1.0"),
    (dict(bag="BAG", topics="[/nope]"), "topics: not in the bag (it has: /imu, /latched"),
    (dict(bag="BAG", start_offset_s=5.0), "start_offset_s: is past the bag's end"),
])
def test_bad_player_parameters_exit_2_with_one_clear_line(tmp_path, ros_params, expect):
    foreign_bag(tmp_path / "BAG")
    (tmp_path / "AFILE").write_text("not a bag")
    proc = subprocess.run(node_command("player", **ros_params), env=node_env(new_domain_id()),
                          cwd=tmp_path, capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert "Traceback" not in out, out
    errors = [line for line in out.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1 and expect in errors[0], out


def test_trajgen_play_plays_a_bag_and_rejects_bad_options(tmp_path):
    bag = tmp_path / "foreign"
    foreign_bag(bag)
    env = node_env(new_domain_id())
    cmd = [sys.executable, "-m", "trajgen_ros.apps.cli", "play"]
    ok = subprocess.run(cmd + [str(bag), "--rate", "20", "--discovery", "0", "--clock",
                               "--remap", "/imu:=/imu2", "--topics", "/imu"],
                        env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "done: 100 messages" in ok.stdout + ok.stderr, ok.stdout + ok.stderr
    for args, text in (([str(tmp_path / "nope")], "trajgen: error: BAG: no such bag"),
                       ([str(bag), "--rate", "-2"], "trajgen: error: --rate: must be a finite "
                                                    "number >= 0")):
        bad = subprocess.run(cmd + args, env=env, cwd=tmp_path, capture_output=True, text=True,
                             timeout=60)
        assert bad.returncode == 2 and text in bad.stderr, bad.stdout + bad.stderr
        assert "Traceback" not in bad.stderr


class FirstData:
    def __init__(self, ctx):
        import rclpy
        from geometry_msgs.msg import Vector3Stamped
        self.node = rclpy.create_node("first", context=ctx)
        self.first = []
        self.node.create_subscription(Vector3Stamped, "imu/delta_theta",
                                      lambda msg: self.first or self.first.append(
                                          time.monotonic()), QoSProfile(depth=10))


def test_generator_first_message_of_a_long_run_within_2_s(tmp_path):
    """2 h at 100 Hz, discovery_s 0: the first data message leaves <= 2 s after the node
    starts (the run is encoded window by window ahead of playback, not whole; computing and
    the node used to compute
    and encode all 720 000 samples before its first message)."""
    scenario = write_scenario(tmp_path / "long.yaml", imu_errors="tactical", segments=[
        "  - {type: accelerate, duration_s: 60.0, accel_mps2: 0.1}",
        "  - {type: hold, duration_s: 7140.0}"])
    with graph() as g:
        probe = g.add_probe(FirstData)
        t0 = time.monotonic()
        gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
            scenario=str(scenario), time_scale=1.0, discovery_s=0.0, publish_tf=False)))
        assert wait_for(lambda: probe.first, 30.0), "no message within 30 s"
        latency = probe.first[0] - t0
        print(f"first data message {latency:.2f} s after the start; peak RSS "
              f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
        g.remove(gen)
    assert latency <= 2.0, latency


def split_bag(path, parts):
    """A bag split into ``len(parts)`` storage files, as ``ros2 bag record --max-bag-size``
    leaves it: each file written by rosbags (``parts``: lists of (topic, stamp, bytes) in time
    order), then one metadata.yaml listing them all."""
    import shutil

    import yaml
    from trajgen_ros.io.bag import STORAGES
    ts = typestore()
    infos = []
    for k, msgs in enumerate(parts):
        part = path.parent / f"{path.name}_part{k}"
        w = Writer(part, version=9, storage_plugin=STORAGES["mcap"])
        w.open()
        conn = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=ts,
                                offered_qos_profiles=[qos_profile(depth=10)])
        for _, st, data in msgs:
            w.write(conn, st, data)
        w.close()
        infos.append(yaml.safe_load((part / "metadata.yaml").read_text())
                     ["rosbag2_bagfile_information"])
        path.mkdir(exist_ok=True)
        name = f"{path.name}_{k}.mcap"
        shutil.copy(part / f"{part.name}.mcap", path / name)
        infos[-1]["files"][0]["path"] = name
    meta = infos[0]
    meta["files"] = [i["files"][0] for i in infos]
    meta["relative_file_paths"] = [f["path"] for f in meta["files"]]
    meta["message_count"] = sum(i["message_count"] for i in infos)
    meta["duration"]["nanoseconds"] = (infos[-1]["starting_time"]["nanoseconds_since_epoch"]
                                       + infos[-1]["duration"]["nanoseconds"]
                                       - meta["starting_time"]["nanoseconds_since_epoch"])
    meta["topics_with_message_count"][0]["message_count"] = meta["message_count"]
    (path / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}))


def test_split_bag_plays_every_file_in_time_order(tmp_path):
    t0 = 1_000_000_000_000
    msgs = [("/imu", t0 + k * 10_000_000, _imu_bytes(t0 + k * 10_000_000, k)) for k in range(90)]
    bag = tmp_path / "split"
    split_bag(bag, [msgs[:30], msgs[30:60], msgs[60:]])
    assert sorted(p.name for p in bag.glob("*.mcap")) == [f"split_{k}.mcap" for k in range(3)]
    with graph() as g:
        probe = g.add_probe(lambda c: Probe(c, topics=("/imu",)))
        player = g.add(lambda c: PlayerNode(context=c, parameter_overrides=params(
            bag=str(bag), rate=0.0, wait_for_subscriptions=1)))
        assert g.join(player, 60)
        assert wait_for(lambda: len(probe.got["/imu"]) >= 90, 5.0)
        got = list(probe.got["/imu"])
    assert same_messages(got, [d for _, _, d in msgs])


def test_loop_plays_again_later_by_the_length_of_the_part(tmp_path):
    """Pass k is moved by k * ceil(length + /clock step) s -- bag times and header stamps --
    so time never runs backwards; the recorded stamps themselves are kept in pass 0."""
    bag = tmp_path / "foreign"
    sent = foreign_bag(bag)
    stamps = [st for st, _ in sent["/imu"]]
    with graph() as g:
        probe = g.add_probe(lambda c: Probe(c, topics=("/imu",)))
        g.add(lambda c: PlayerNode(context=c, parameter_overrides=params(
            bag=str(bag), rate=20.0, loop=True, topics=["/imu"], wait_for_subscriptions=1)))
        assert wait_for(lambda: len(probe.got["/imu"]) >= 250, 30.0)
        got = [bytes(raw) for raw in probe.got["/imu"][:250]]
    heads = [int(s) * 10 ** 9 + int(n) for s, n in
             (np.frombuffer(raw[4:12], dtype="<i4,<u4")[0] for raw in got)]
    # the bag spans 2 s (latched message at t0, IMU t0 + 0.02 ... t0 + 2.0 s): period 3 s
    period = 3 * 10 ** 9
    expect = [st + k * period for k in range(3) for st in stamps][:250]
    assert heads == expect


def test_a_bag_cut_short_plays_from_a_recovered_copy(tmp_path):
    """A killed recorder's bag (flushed chunks on disk, no summary) used to be refused ("File
    end magic is invalid"); the player plays what it holds from a reindexed copy and leaves
    the bag as it was."""
    import shutil
    from trajgen_ros.io.writer import BagWriter
    live, bag = tmp_path / "live", tmp_path / "killed"
    writer = BagWriter(live, storage="mcap", flush_interval_s=1000.0).open()
    writer.add_topic("/imu", "sensor_msgs/msg/Imu")
    t0 = 1_600_000_000 * 10 ** 9
    sent = []
    for k in range(60):
        data = _imu_bytes(t0 + 10 ** 7 * k, k)
        writer.write("/imu", t0 + 10 ** 7 * k, data)
        sent.append(data)
        if k % 10 == 9:
            writer.flush()                       # a complete chunk on disk every 10 messages
    shutil.copytree(live, bag)                   # what a SIGKILL leaves: no summary
    writer.close()
    before = sorted((p.name, p.stat().st_size) for p in bag.iterdir())
    with graph() as g:
        probe = g.add_probe(lambda c: Probe(c, topics=("/imu",)))
        player = g.add(lambda c: PlayerNode(context=c, parameter_overrides=params(
            bag=str(bag), rate=0.0, wait_for_subscriptions=1)))
        copy = player._copy
        assert copy is not None and copy.exists()
        assert g.join(player, 60)
        assert wait_for(lambda: len(probe.got["/imu"]) >= 60, 5.0)
        got = list(probe.got["/imu"])
    # every flushed message, same bytes, in order; the copy is gone, the bag untouched
    assert same_messages(got, sent)
    assert not copy.exists()
    assert sorted((p.name, p.stat().st_size) for p in bag.iterdir()) == before
