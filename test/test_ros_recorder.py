"""
The recorder node: SIGINT / SIGTERM mid-run leave a readable bag holding every message
received (a recorder process fed by an in-process generator), and the topic list.
"""

import re
import signal
import subprocess

import pytest

from ros_helpers import (graph, new_domain_id, node_command, node_env, params, same_messages,
                         wait_for, write_scenario)
from trajgen_ros.core.generate import generate
from trajgen_ros.config import load_scenario
from trajgen_ros.core.validation import InputError
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import read_raw
from trajgen_ros.ros.generator import GeneratorNode, encode_run
from trajgen_ros.ros.recorder import DEFAULT_TOPICS, parse_topics


@pytest.mark.parametrize("sig, storage", [(signal.SIGINT, "mcap"), (signal.SIGTERM, "sqlite3")])
def test_signal_mid_run_leaves_a_readable_bag_with_every_message(tmp_path, sig, storage,
                                                                 capsys):
    """At 10x (the speed at which 4 of 5 stopped bags were once rejected by ins / compare for
    truth topics ending unevenly) the bag holds every message received, and both commands
    take it."""
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=60.0)
    bag = tmp_path / "bag"
    domain = new_domain_id()
    proc = subprocess.Popen(node_command("recorder", output=str(bag), storage=storage),
                            env=node_env(domain), cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        with graph() as g:
            g.domain_id = domain
            gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
                scenario=str(scenario), time_scale=10.0, wait_for_subscriptions=5,
                wait_timeout_s=30.0)))
            # mid-run: a few seconds of simulation sent, the scenario far from its end
            assert wait_for(lambda: gen.sent > 1200, 40.0), "generator never started"
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert "Traceback" not in out, out
    assert f"{signal.Signals(sig).name} received; stopping" in out, out
    closed = re.search(r"closed .*: (\d+) messages", out)
    assert closed, out
    got = read_raw(bag)
    total = sum(len(e) for e in got.values())
    assert total == int(closed.group(1)) > 0          # every message received is in the bag
    # ... and they are the first messages of each topic, none missing in between (the
    # recorder is another process: DDS pads messages to 4 bytes, see same_message)
    offline = {e.topic: e for e in encode_run(generate(load_scenario(scenario)),
                                              start_time=0.0, frames=m.Frames())}
    assert set(got) - set(offline) <= {"/tf", "/tf_static"}     # TF: the generator's, not io's
    for topic, enc in got.items():
        if topic in offline:
            n = len(enc)
            assert same_messages(enc.data, offline[topic].data[:n]), topic
    assert len(got["/imu/data_raw"]) < len(offline["/imu/data_raw"])   # stopped mid-run
    # the stopped bag goes through the offline tools (topics paired by stamp, never rejected)
    from trajgen_ros.apps import cli
    assert cli.main(["ins", str(bag), "-o", str(tmp_path / "ins"), "--storage", storage]) == 0
    assert cli.main(["compare", str(tmp_path / "ins"), "--json", str(tmp_path / "e.json")]) == 0
    capsys.readouterr()
    summary = __import__("json").loads((tmp_path / "e.json").read_text())
    assert summary["samples"] > 10                                  # the common interval
    assert 0.0 < summary["attitude_error_rad"]["max"] < 0.01       # tactical IMU, seconds


def test_topics_parameter():
    names = parse_topics(list(DEFAULT_TOPICS), lambda t: t if t.startswith("/") else "/" + t)
    assert ("/imu/data_raw", "sensor_msgs/msg/Imu") in names
    assert ("/trajgen/metadata", "std_msgs/msg/String") in names
    assert parse_topics(["chat:std_msgs/msg/String"], lambda t: "/" + t) == \
        [("/chat", "std_msgs/msg/String")]
    for bad in ([], ["what"], ["x:std_msgs/String"], ["imu/data_raw", "/imu/data_raw"]):
        with pytest.raises(InputError) as err:
            parse_topics(bad, lambda t: t if t.startswith("/") else "/" + t)
        assert err.value.field == "topics"


def test_sim_time_recorder_closes_by_itself_when_the_generator_leaves(tmp_path):
    """With use_sim_time the node's ROS time stops with /clock: the end-of-stream check
    must still run (on wall time) and close the bag with every message."""
    from trajgen_ros.ros.recorder import RecorderNode
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=2.0)
    bag = tmp_path / "bag"
    with graph() as g:
        rec = g.add(lambda c: RecorderNode(context=c, parameter_overrides=params(
            output=str(bag), use_sim_time=True)))
        gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
            scenario=str(scenario), time_scale=20.0, publish_clock=True,
            wait_for_subscriptions=6)))
        assert g.join(gen, 60), "generator did not finish"
        assert g.join(rec, 20), "the sim-time recorder did not close after the generator left"
        assert rec.writer.closed
    got = read_raw(bag)
    offline = {e.topic: e for e in encode_run(generate(load_scenario(scenario)),
                                              start_time=0.0, frames=m.Frames())}
    for topic in ("/imu/data_raw", "/ground_truth/odom"):
        assert same_messages(got[topic].data, offline[topic].data), topic
    # the bag times are simulation time (the recorder's clock followed /clock)
    assert got["/imu/data_raw"].timestamps.max() <= offline["/imu/data_raw"].timestamps.max()
