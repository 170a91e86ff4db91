"""
Start-up latency and peak memory of the generator node on a long run.

``python tools/measure_generator_start.py [HOURS [IMU_RATE_HZ [PLAY_S [SEGMENT]]]]`` starts the
generator as a process (``discovery_s 0``, real time) on a scenario of HOURS hours (default 10)
at IMU_RATE_HZ (default 100) -- a short acceleration, then SEGMENT (``coning``, default, or
``hold``) --, subscribes to ``imu/delta_theta``, and prints the wall time from
the process start to the first data message and the process's peak RSS (``VmHWM``) after
PLAY_S seconds (default 10) of playback.
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile

from trajgen_ros.ros.domain import reserve_domain_id

REPO = Path(__file__).resolve().parents[1]


def peak_rss_mb(pid):
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv):
    hours = float(argv[0]) if argv else 10.0
    rate = float(argv[1]) if len(argv) > 1 else 100.0
    play_s = float(argv[2]) if len(argv) > 2 else 10.0
    segment = argv[3] if len(argv) > 3 else "coning"
    rest = ("cone_angle_deg: 1.0, frequency_hz: 1.0" if segment == "coning" else "").strip()
    seconds = hours * 3600.0
    scenario = Path(tempfile.mkdtemp(prefix="trajgen_start_")) / "long.yaml"
    scenario.write_text(
        "name: long\norigin: {lat_deg: 45.0, lon_deg: 10.0, h_m: 100.0}\n"
        f"initial: {{speed_mps: 5.0}}\nimu_rate_hz: {rate:g}\ntruth_rate_hz: 10\n"
        "imu_errors: tactical\nsegments:\n"
        f"  - {{type: accelerate, duration_s: {seconds * 0.001!r}, accel_mps2: 0.1}}\n"
        f"  - {{type: {segment}, duration_s: {seconds * 0.999!r}"
        + (f", {rest}" if rest else "") + "}\n")
    domain = reserve_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("first", context=ctx)
    first = []
    node.create_subscription(Vector3Stamped, "imu/delta_theta",
                             lambda m: first or first.append(time.monotonic()),
                             QoSProfile(depth=100))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    t0 = time.monotonic()
    gen = subprocess.Popen([sys.executable, "-m", "trajgen_ros.ros.generator", "--ros-args",
                            "-p", f"scenario:={scenario}", "-p", "discovery_s:=0.0",
                            "-p", "time_scale:=1.0"], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        while not first and gen.poll() is None and time.monotonic() - t0 < 1800:
            ex.spin_once(timeout_sec=0.01)
        latency = first[0] - t0 if first else float("nan")
        end = time.monotonic() + play_s
        while time.monotonic() < end and gen.poll() is None:
            ex.spin_once(timeout_sec=0.05)
        rss = peak_rss_mb(gen.pid)
    finally:
        gen.terminate()
        gen.wait(30)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    print(f"{hours:g} h at {rate:g} Hz ({segment}): first data message {latency:.2f} s after start, "
          f"peak RSS {rss:.0f} MB after {play_s:g} s of playback")


if __name__ == "__main__":
    main(sys.argv[1:])
