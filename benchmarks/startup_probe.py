"""
The subscriber of the start-up row (:mod:`benchmarks.startup`), a process of its own (rclpy).

``python -m benchmarks.startup_probe SCENARIO TIMEOUT_S`` subscribes to ``/imu/data_raw``,
then starts the generator node on SCENARIO (``wait_for_subscriptions: 1``, so playback
begins as soon as this subscription has matched, without the discovery window) and prints
``first message after X s``: from just before the generator's process is started to the first
message received here.  The generator is then stopped.  Exit status 1 if nothing came within
TIMEOUT_S.
"""

import signal
import subprocess
import sys
import time


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    scenario, timeout_s = argv[0], float(argv[1])
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from trajgen_ros.apps.demo import _ros_args, node_command

    rclpy.init()
    node = rclpy.create_node("startup_probe")
    got = []
    node.create_subscription(Imu, "imu/data_raw", lambda msg: got.append(time.monotonic()),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                             raw=True)
    params = dict(scenario=scenario, time_scale=1.0, wait_for_subscriptions=1,
                  wait_timeout_s=timeout_s, discovery_s=0.0, publish_tf=False)
    t0 = time.monotonic()
    gen = subprocess.Popen(node_command("generator") + _ros_args(**params),
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           stdin=subprocess.DEVNULL)
    try:
        while not got and time.monotonic() - t0 < timeout_s and gen.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        if gen.poll() is None:
            gen.send_signal(signal.SIGINT)
            try:
                gen.wait(5.0)
            except subprocess.TimeoutExpired:
                gen.kill()
                gen.wait()
        node.destroy_node()
        rclpy.try_shutdown()
    if not got:
        print(f"no message within {timeout_s:g} s (generator status {gen.returncode})")
        return 1
    print(f"first message after {got[0] - t0:.6f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
