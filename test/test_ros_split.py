"""
The recorder splits its bag (``max_bag_duration_s`` / ``max_bag_size_mb``): a recorder
process fed by an in-process generator and stopped with SIGINT mid-run leaves files
``<output>_<i>``, each readable alone, one metadata.yaml listing them, and together every
message received, in stream order.
"""

import re
import signal
import subprocess

import pytest
import yaml
from rosbags.rosbag2 import Reader

from ros_helpers import (graph, new_domain_id, node_command, node_env, params, same_messages,
                         wait_for, write_scenario)
from trajgen_ros.config import load_scenario
from trajgen_ros.core.generate import generate
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import read_raw
from trajgen_ros.ros.generator import GeneratorNode, encode_run

EXT = {"mcap": ".mcap", "sqlite3": ".db3"}


@pytest.mark.parametrize("storage, bound", [("mcap", {"max_bag_duration_s": 1.5}),
                                            ("sqlite3", {"max_bag_size_mb": 0.25})])
def test_recorder_splits_into_complete_files_listed_in_one_metadata(tmp_path, storage, bound):
    scenario = write_scenario(tmp_path / "tiny.yaml", duration_s=30.0)
    bag = tmp_path / "bag"
    domain = new_domain_id()
    proc = subprocess.Popen(node_command("recorder", output=str(bag), storage=storage,
                                         **bound),
                            env=node_env(domain), cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        with graph() as g:
            g.domain_id = domain
            gen = g.add(lambda c: GeneratorNode(context=c, parameter_overrides=params(
                scenario=str(scenario), time_scale=2.0, wait_for_subscriptions=5,
                wait_timeout_s=30.0)))
            assert wait_for(lambda: gen.sent > 3000, 60.0), "generator never started"
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert "Traceback" not in out, out
    closed = re.search(r"closed .*: (\d+) messages", out)
    assert closed, out
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    names = info["relative_file_paths"]
    assert len(names) >= 3, names
    assert names == [f"bag_{i}{EXT[storage]}" for i in range(len(names))]
    assert sorted(p.name for p in bag.iterdir()) == sorted(names + ["metadata.yaml"])
    total = 0
    for name, entry in zip(names, info["files"]):
        with Reader(bag / name) as r:                 # each file complete on its own
            stamps = [t for _, t, _ in r.messages()]
        assert len(stamps) == entry["message_count"], name
        total += len(stamps)
        if "max_bag_duration_s" in bound and name != names[-1]:
            assert stamps[-1] - stamps[0] < 1.5e9, name
        if "max_bag_size_mb" in bound and name != names[-1]:
            assert (bag / name).stat().st_size >= 0.25e6, name
    assert total == info["message_count"] == int(closed.group(1)) > 0
    got = read_raw(bag)                                # the package's reader: one bag
    assert got.recovery is None
    assert sum(len(e) for e in got.values()) == total
    offline = {e.topic: e for e in encode_run(generate(load_scenario(scenario)),
                                              start_time=0.0, frames=m.Frames())}
    for topic, enc in got.items():
        if topic in offline:
            assert same_messages(enc.data, offline[topic].data[:len(enc)]), topic
    assert len(got["/imu/data_raw"]) < len(offline["/imu/data_raw"])     # stopped mid-run
