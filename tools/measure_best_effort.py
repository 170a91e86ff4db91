"""
How fast a best-effort Python consumer can follow the generator: a Madgwick IMU filter
(pure Python, gyro + accelerometer update, Madgwick 2010 eq. 25-33) subscribed to
``imu/data_raw`` with ``qos_profile_sensor_data`` (best effort, keep-last 5, as
imu_filter_madgwick subscribes), fed by a generator process at several time scales.

``python tools/measure_best_effort.py [SECONDS [SCALE ...]]`` prints, per time scale, the
share of IMU messages lost and the 50th / 99th percentile of the wall time between two
arrivals (a burst shows as a small p50 with a large p99).
"""

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu

from trajgen_ros.ros.domain import reserve_domain_id

REPO = Path(__file__).resolve().parents[1]
BETA = 0.1


class Madgwick:
    """Madgwick's IMU filter, one update per message (the work a real consumer does)."""

    def __init__(self, ctx, dt):
        self.node = rclpy.create_node("madgwick", context=ctx)
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.dt = dt
        self.stamps, self.arrivals = [], []
        self.node.create_subscription(Imu, "imu/data_raw", self.on_imu, qos_profile_sensor_data)

    def on_imu(self, msg):
        self.arrivals.append(time.monotonic())
        self.stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        w, a = msg.angular_velocity, msg.linear_acceleration
        q0, q1, q2, q3 = self.q
        gx, gy, gz = w.x, w.y, w.z
        qd0 = 0.5 * (-q1 * gx - q2 * gy - q3 * gz)
        qd1 = 0.5 * (q0 * gx + q2 * gz - q3 * gy)
        qd2 = 0.5 * (q0 * gy - q1 * gz + q3 * gx)
        qd3 = 0.5 * (q0 * gz + q1 * gy - q2 * gx)
        n = math.sqrt(a.x * a.x + a.y * a.y + a.z * a.z)
        if n > 0.0:
            ax, ay, az = a.x / n, a.y / n, a.z / n
            f1 = 2 * (q1 * q3 - q0 * q2) - ax
            f2 = 2 * (q0 * q1 + q2 * q3) - ay
            f3 = 2 * (0.5 - q1 * q1 - q2 * q2) - az
            s0 = -2 * q2 * f1 + 2 * q1 * f2
            s1 = 2 * q3 * f1 + 2 * q0 * f2 - 4 * q1 * f3
            s2 = -2 * q0 * f1 + 2 * q3 * f2 - 4 * q2 * f3
            s3 = 2 * q1 * f1 + 2 * q2 * f2
            ns = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2 + s3 * s3) or 1.0
            qd0 -= BETA * s0 / ns
            qd1 -= BETA * s1 / ns
            qd2 -= BETA * s2 / ns
            qd3 -= BETA * s3 / ns
        q = [q0 + qd0 * self.dt, q1 + qd1 * self.dt, q2 + qd2 * self.dt, q3 + qd3 * self.dt]
        nq = math.sqrt(sum(x * x for x in q))
        self.q = [x / nq for x in q]


def measure(seconds, scale, domain):
    folder = Path(tempfile.mkdtemp(prefix="trajgen_be_"))
    scenario = folder / "s.yaml"
    scenario.write_text("name: be\nimu_rate_hz: 100\ntruth_rate_hz: 10\nimu_errors: tactical\n"
                        f"segments:\n  - {{type: coning, duration_s: {seconds}, "
                        "cone_angle_deg: 1.0, frequency_hz: 1.0}\n")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        f = Madgwick(ctx, 0.01)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(f.node)
        gen = subprocess.Popen([sys.executable, "-m", "trajgen_ros.ros.generator", "--ros-args",
                                "-p", f"scenario:={scenario}", "-p", f"time_scale:={scale}",
                                "-p", "wait_for_subscriptions:=1", "-p", "publish_tf:=false"],
                               env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while gen.poll() is None:
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        expected = seconds * 100
        got = len(set(f.stamps))
        gaps = np.diff(f.arrivals) * 1e3 if len(f.arrivals) > 2 else np.zeros(1)
        f.node.destroy_node()
        return 1.0 - got / expected, np.percentile(gaps, 50), np.percentile(gaps, 99)
    finally:
        rclpy.try_shutdown(context=ctx)


def main(argv):
    seconds = float(argv[0]) if argv else 20.0
    scales = [float(x) for x in argv[1:]] or [1.0, 5.0, 10.0, 20.0, 50.0]
    print("time_scale  loss %  arrival gap p50 / p99 [ms]")
    for scale in scales:
        duration = seconds * max(1.0, scale / 5.0)      # >= `seconds` of wall time at 5x
        loss, p50, p99 = measure(duration, scale, reserve_domain_id())
        print(f"{scale:10g}  {100 * loss:6.2f}  {p50:6.2f} / {p99:6.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
