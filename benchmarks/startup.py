"""
Generator node start-up: from the start of its process to the first data message a
subscriber receives, for a short scenario and one 16x longer (100 Hz, tactical errors).

The subscriber is :mod:`benchmarks.startup_probe`, a process of its own (this process
imports no rclpy) on a domain id of its own; it starts the generator itself with
``wait_for_subscriptions: 1`` (no discovery window), so the latency is process start,
imports, whatever the node computes before its first message, and one DDS discovery.
``ours`` is the long scenario's latency, ``baseline`` the short one's (ratio 1: start-up
independent of the duration); the target is <= :data:`TARGET_S` at any duration.
Skipped with a message without rclpy.
"""

import importlib.util
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.common import Row
from benchmarks.scaling import scenario_text

#: Short scenario [s] (quick / default); the long one is 16x.
QUICK_SHORT_S = 30.0
FULL_SHORT_S = 120.0
SPAN = 16
TARGET_S = 2.0
_FIRST = re.compile(r"first message after ([0-9.]+) s")


def first_message_s(scenario, domain_id, timeout_s=600.0):
    """Latency [s] of one generator start on ``scenario`` (the probe's measurement)."""
    from trajgen_ros.apps.demo import _env
    env = _env(domain_id)
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + os.pathsep + env["PYTHONPATH"]
    proc = subprocess.run([sys.executable, "-m", "benchmarks.startup_probe", str(scenario),
                           str(timeout_s)], env=env, capture_output=True, text=True,
                          timeout=timeout_s + 60.0, cwd=root)
    found = _FIRST.search(proc.stdout)
    if proc.returncode != 0 or not found:
        raise RuntimeError(f"start-up probe failed ({proc.returncode}): "
                           f"{(proc.stdout + proc.stderr)[-1500:]}")
    return float(found.group(1))


def bench_startup(quick, rows, data):
    """Append the start-up row (or say why it is skipped in ``data``)."""
    if importlib.util.find_spec("rclpy") is None:
        msg = "rclpy is not installed: pip install -e '.[ros]' (the start-up row is skipped)"
        data.setdefault("skipped", []).append(msg)
        print(f"skipped: {msg}")
        return
    from trajgen_ros.ros.domain import release, reserve_domain_id
    short = QUICK_SHORT_S if quick else FULL_SHORT_S
    own = not os.environ.get("ROS_DOMAIN_ID", "").isdigit()
    domain = reserve_domain_id() if own else int(os.environ["ROS_DOMAIN_ID"])
    try:
        with tempfile.TemporaryDirectory(prefix="trajgen_startup_") as tmp:
            lat = {}
            for d in (short, SPAN * short):
                sc = Path(tmp) / f"startup_{d:g}.yaml"
                sc.write_text(scenario_text(d), encoding="utf-8")
                lat[d] = first_message_s(sc, domain)
    finally:
        if own:
            release(domain)
    long_ = SPAN * short
    worst = max(lat.values())
    data["startup"] = {"latency_s": {f"{d:g}": v for d, v in lat.items()},
                       "target_s": TARGET_S, "target_met": worst <= TARGET_S}
    print(f"generator start-up: {lat[short]:.2f} s ({short:g} s scenario), "
          f"{lat[long_]:.2f} s ({long_:g} s); target <= {TARGET_S:g} s: "
          f"{'met' if worst <= TARGET_S else 'NOT met'}")
    rows.append(Row("startup", f"generator first message, {long_:g} vs {short:g} s scenario",
                    lat[long_], lat[short], "s", False,
                    f"process start -> first /imu/data_raw at a subscriber, 100 Hz, "
                    f"wait_for_subscriptions 1; target <= {TARGET_S:g} s at any duration"))
