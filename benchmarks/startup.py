"""
Generator node start-up: from the start of its process to the first data message a
subscriber receives, at several durations (quick: 30 s and 480 s; default: 10 min, 1 h and
10 h), 100 Hz, tactical errors, for two scenarios: ``coning`` (10 s of acceleration, then
classical coning: many position cells) and ``hold`` (one straight and level piece).

The subscriber is :mod:`benchmarks.startup_probe`, a process of its own (this process
imports no rclpy) on a domain id of its own; it starts the generator itself with
``wait_for_subscriptions: 1`` (no discovery window), so the latency is process start,
imports, whatever the node computes before its first message, and one DDS discovery.
Each row's ``ours`` is the longest scenario's latency, ``baseline`` the shortest one's
(ratio 1: start-up independent of the duration); the target is <= :data:`TARGET_S` at any
duration.  Each latency is the best of :data:`REPEAT` starts (quick: one), as every timing
of the bench: the machine is shared, and a start-up measured once carries its load.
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

#: Durations [s] (quick / default).
QUICK_DURATIONS_S = (30.0, 480.0)
FULL_DURATIONS_S = (600.0, 3600.0, 36000.0)
#: The scenarios, by name (``coning``: :func:`~benchmarks.scaling.scenario_text`).
KINDS = ("coning", "hold")
TARGET_S = 2.0
#: Starts per scenario and duration (default mode; quick: 1).
REPEAT = 3
_FIRST = re.compile(r"first message after ([0-9.]+) s")


def hold_text(duration_s, imu_rate_hz=100, truth_rate_hz=100, errors="tactical"):
    """A scenario of ``duration_s``: straight and level at 5 m/s (one piece)."""
    return "\n".join([
        "name: startup_hold",
        "origin: {lat_deg: 45.0, lon_deg: 10.0, h_m: 100.0}",
        "initial: {speed_mps: 5.0}",
        f"imu_rate_hz: {imu_rate_hz:g}", f"truth_rate_hz: {truth_rate_hz:g}",
        f"imu_errors: {errors}",
        "segments:",
        f"  - {{type: hold, duration_s: {duration_s:g}}}", ""])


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
    durations = QUICK_DURATIONS_S if quick else FULL_DURATIONS_S
    own = not os.environ.get("ROS_DOMAIN_ID", "").isdigit()
    domain = reserve_domain_id() if own else int(os.environ["ROS_DOMAIN_ID"])
    text = {"coning": scenario_text, "hold": hold_text}
    lat = {k: {} for k in KINDS}
    try:
        with tempfile.TemporaryDirectory(prefix="trajgen_startup_") as tmp:
            for kind in KINDS:
                for d in durations:
                    sc = Path(tmp) / f"startup_{kind}_{d:g}.yaml"
                    sc.write_text(text[kind](d), encoding="utf-8")
                    lat[kind][d] = min(first_message_s(sc, domain)
                                       for _ in range(1 if quick else REPEAT))
    finally:
        if own:
            release(domain)
    short, long_ = durations[0], durations[-1]
    worst = max(v for k in KINDS for v in lat[k].values())
    data["startup"] = {"latency_s": {f"{d:g}": v for d, v in lat["coning"].items()},
                       "latency_by_scenario_s": {k: {f"{d:g}": v for d, v in lat[k].items()}
                                                 for k in KINDS},
                       "target_s": TARGET_S, "target_met": worst <= TARGET_S}
    for kind in KINDS:
        points = ", ".join(f"{d:g} s: {v:.2f} s" for d, v in lat[kind].items())
        print(f"generator start-up, {kind}: {points}; target <= {TARGET_S:g} s: "
              f"{'met' if max(lat[kind].values()) <= TARGET_S else 'NOT met'}")
        name = ("generator first message" + ("" if kind == "coning" else f", {kind}")
                + f", {long_:g} vs {short:g} s scenario")
        rows.append(Row("startup", name, lat[kind][long_], lat[kind][short], "s", False,
                        f"{kind}; process start -> first /imu/data_raw at a subscriber (best of "
                        f"{1 if quick else REPEAT}), 100 Hz, "
                        f"tactical errors, wait_for_subscriptions 1; "
                        + "; ".join(f"{d:g} s scenario {v:.2f} s" for d, v in lat[kind].items())
                        + f"; target <= {TARGET_S:g} s at any duration"))
