"""
Fault injection on the recorder process (fed by a generator, in-process or a process of its
own, watched by an in-process witness subscriber that notes when each message arrived):

- SIGKILL mid-stream (mcap, sqlite3): after ``trajgen reindex`` the bag holds every message
  the witness received more than ``flush_interval_s`` before the kill, and nothing else but
  the stream's next messages, in order;
- a full disk (a 2 MiB tmpfs): one ``[ERROR] output: ...`` line, exit status 1, a complete
  bag whose metadata counts what it holds;
- SIGINT at ``time_scale`` 0 (back-pressure): every message received is written.
"""

import re
import signal
import subprocess
import time

import pytest
import yaml

from ros_helpers import (graph, new_domain_id, node_command, node_env, params, same_messages,
                         wait_for, write_scenario)
from trajgen_ros.apps.cli import main
from trajgen_ros.config import load_scenario
from trajgen_ros.core.generate import generate
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import read_raw
from trajgen_ros.ros.generator import GeneratorNode, encode_run

WATCHED = ("/imu/data_raw", "/ground_truth/odom")


class Witness:
    """Reliable keep-all raw subscriptions on :data:`WATCHED`; ``arrivals[topic]`` is the
    list of monotonic times [s] at which the messages arrived, in order."""

    def __init__(self, ctx):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from trajgen_ros.ros.common import message_class
        self.node = rclpy.create_node("witness", context=ctx)
        self.arrivals = {t: [] for t in WATCHED}
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE)
        for topic in WATCHED:
            cls = message_class(m.MSGTYPES[topic])
            self.node.create_subscription(cls, topic, self._on(topic), qos, raw=True)

    def _on(self, topic):
        times = self.arrivals[topic]

        def on_message(_data):
            times.append(time.monotonic())
        return on_message

    def before(self, t):
        """Messages per topic that arrived before monotonic time ``t``."""
        return {topic: sum(1 for x in times if x < t) for topic, times in self.arrivals.items()}


def _offline(scenario):
    return {e.topic: e for e in encode_run(generate(load_scenario(scenario)), start_time=0.0,
                                           frames=m.Frames())}


def _start_recorder(tmp_path, domain, **ros_params):
    return subprocess.Popen(node_command("recorder", **ros_params), env=node_env(domain),
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def _stop(proc):
    if proc.poll() is None:
        proc.kill()
    return proc.communicate(timeout=30)[0]


def _assert_prefixes(got, offline):
    """Every topic of the bag holds the first messages of the stream, none missing between
    (DDS pads messages crossing a process boundary, see same_message); TF is not in the
    offline encoding."""
    assert set(WATCHED) <= set(got)
    for topic, enc in got.items():
        if topic in ("/tf", "/tf_static"):
            continue
        assert same_messages(enc.data, offline[topic].data[:len(enc)]), topic


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_loses_at_most_flush_interval_and_reindex_completes_the_bag(tmp_path,
                                                                            storage):
    flush_s = 1.0
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=40.0)
    bag = tmp_path / "bag"
    domain = new_domain_id()
    proc = _start_recorder(tmp_path, domain, output=str(bag), storage=storage,
                           flush_interval_s=flush_s)
    try:
        with graph() as g:
            g.domain_id = domain
            witness = g.add_probe(Witness)
            # 5 recorder subscriptions on the data topics + the witness's 2
            gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
                scenario=str(scenario), time_scale=2.0, wait_for_subscriptions=7,
                wait_timeout_s=30.0)))
            assert wait_for(lambda: gen.sent > 2500, 60.0), "generator never started"
            t_kill = time.monotonic()
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            old = witness.before(t_kill - flush_s)
            seen = witness.before(t_kill + 0.5)
    finally:
        out = _stop(proc)
    assert proc.returncode == -signal.SIGKILL, out
    # what the kill left: metadata.yaml (from the first flush on) and a storage file that the
    # package's readers open, saying that it is not complete
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy" and info["version"] == 9
    left = read_raw(bag)
    assert left.recovery is not None
    assert main(["reindex", str(bag)]) == 0
    got = read_raw(bag)
    assert got.recovery is None
    offline = _offline(scenario)
    _assert_prefixes(got, offline)
    assert old["/imu/data_raw"] > 200, "the kill came too early to test anything"
    for topic in WATCHED:
        n = len(got[topic]) if topic in got else 0
        print(f"{storage} {topic}: bag {n}, witness {old[topic]} older than {flush_s} s "
              f"before the kill, {seen[topic]} in all")
        assert n >= old[topic], topic            # nothing older than flush_interval_s lost
        assert n == len(left[topic])             # reindex keeps what the readers saw
    assert len(got["/imu/data_raw"]) < len(offline["/imu/data_raw"])   # killed mid-run
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == sum(len(e) for e in got.values())


@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs (the test needs root to mount it, as CI has)."""
    path = tmp_path / "small"
    path.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here ({proc.stderr.strip()}); the "
                    "disk-full test needs it (CI runs as root)")
    yield path
    subprocess.run(["umount", "-l", str(path)], check=False)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_disk_full_one_error_line_and_a_complete_bag(tmp_path, small_disk, storage):
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=300.0)
    bag = small_disk / "bag"
    domain = new_domain_id()
    proc = _start_recorder(tmp_path, domain, output=str(bag), storage=storage)
    try:
        with graph() as g:
            g.domain_id = domain
            gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
                scenario=str(scenario), time_scale=10.0, wait_for_subscriptions=5,
                wait_timeout_s=30.0)))
            proc.wait(timeout=120)                      # the recorder ends by itself
            assert gen.sent > 0
    finally:
        out = _stop(proc)
    assert proc.returncode == 1, out
    assert "Traceback" not in out, out
    errors = [line for line in out.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1, out
    assert re.search(r"\[ERROR\] .*output: cannot write the bag \((No space left on device|"
                     r"database or disk is full)\); closed it with the \d+ messages", errors[0])
    closed = re.search(r"closed .*: (\d+) messages", out)
    assert closed, out
    got = read_raw(bag)
    assert got.recovery is None                          # complete: summary, metadata
    total = sum(len(e) for e in got.values())
    assert total == int(closed.group(1)) > 1000
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == total                # truthful
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in info["topics_with_message_count"]} == {t: len(e) for t, e in got.items()}
    _assert_prefixes(got, _offline(scenario))


#: How far the recorder process may trail the test's in-process witness on one topic at
#: time_scale 0 on a loaded 2-core machine (measured: up to 2.1 s; on other runs it led by
#: 3 s): a message the witness had this long before the stop may still have been in flight
#: to the recorder, which is not a message lost after receipt (that is the
#: ``received = written`` assertion).
RECORDER_LAG_S = 4.0


def test_sigint_at_time_scale_0_writes_every_message_received(tmp_path):
    """The generator runs as a process here too: at time_scale 0 its blocking publish holds
    the GIL, which would starve a witness living in the same process."""
    flush_s = 1.0
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=1200.0)
    bag = tmp_path / "bag"
    domain = new_domain_id()
    proc = _start_recorder(tmp_path, domain, output=str(bag), flush_interval_s=flush_s)
    gen = None
    out2 = ""
    try:
        with graph() as g:
            g.domain_id = domain
            witness = g.add_probe(Witness)
            gen = subprocess.Popen(node_command("generator", scenario=str(scenario),
                                                time_scale=0.0, wait_for_subscriptions=7,
                                                wait_timeout_s=30.0),
                                   env=node_env(domain), cwd=tmp_path, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
            first = witness.arrivals["/imu/data_raw"]
            assert wait_for(lambda: first, 60.0), "generator never started"
            # mid-stream, with more than flush_interval_s (and the lag allowance) behind
            assert wait_for(lambda: time.monotonic() - first[0]
                            > 2.5 * flush_s + RECORDER_LAG_S, 30.0)
            t_stop = time.monotonic()
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=60)
            old = witness.before(t_stop - flush_s - RECORDER_LAG_S)
            seen = witness.before(t_stop + 60)
            gen.send_signal(signal.SIGINT)
            out2 = gen.communicate(timeout=60)[0]
    finally:
        out2 = out2 or (_stop(gen) if gen is not None else "")
        if proc.returncode is None:
            out = _stop(proc)
    assert proc.returncode == 0, out + out2
    assert "SIGINT received; stopping" in out, out
    closed = re.search(r"closed .*: (\d+) messages", out)
    assert closed, out
    got = read_raw(bag)
    assert got.recovery is None
    assert sum(len(e) for e in got.values()) == int(closed.group(1))   # received = written
    offline = _offline(scenario)
    _assert_prefixes(got, offline)
    assert old["/imu/data_raw"] > 200, "stopped too early to test anything"
    for topic in WATCHED:
        n = len(got[topic])
        arr = witness.arrivals[topic]
        lag = t_stop - arr[n - 1] if 0 < n <= len(arr) else float("nan")
        print(f"time_scale 0 {topic}: bag {n}, witness {old[topic]} before the stop - "
              f"{flush_s + RECORDER_LAG_S} s, {seen[topic]} in all; the bag's last is the "
              f"witness's at stop - {lag:.2f} s")
        assert n >= old[topic], topic
    assert len(got["/imu/data_raw"]) < len(offline["/imu/data_raw"])   # stopped mid-run


@pytest.mark.parametrize("value, text", [("0.0", "flush_interval_s: must be > 0 s, got 0.0"),
                                         ("-1.0", "flush_interval_s: must be > 0 s, got -1.0"),
                                         ("5000.0", "flush_interval_s: must be <= 3600 s")])
def test_bad_flush_interval_is_one_line_exit_2(tmp_path, value, text):
    proc = subprocess.run(node_command("recorder", output=str(tmp_path / "bag"),
                                       flush_interval_s=value),
                          env=node_env(new_domain_id()), cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    out = proc.stdout + proc.stderr
    errors = [line for line in out.splitlines() if "[ERROR]" in line]
    assert proc.returncode == 2 and len(errors) == 1 and text in errors[0], out
    assert not (tmp_path / "bag").exists()
