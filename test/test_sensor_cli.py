"""
``imu_mount`` through the command line: ``trajgen generate`` records the mount in the bag's
metadata, ``trajgen ins`` compensates it from there (or from ``--lever-arm`` /
``--mount-rpy-deg``) so that ``trajgen compare`` sees base_link errors as small as with the IMU
at base_link, and every bad mount option or scenario field is one error line, exit 2.  With
``vibration``, ``trajgen ins`` starts at the vibrating IMU's state: the errors stay at the
vibration's bounded oscillation, no ramp.
"""

import json
import math

import numpy as np
import pytest
import yaml

from test_cli import assert_one_error, call
from trajgen_ros.io.bag import read_bag

SCENARIO = {
    "name": "mounted", "joins": "smooth", "imu_rate_hz": 100, "truth_rate_hz": 10,
    "initial": {"speed_mps": 15.0},
    "imu_mount": {"lever_arm_m": [1.2, 0.4, -0.3], "rpy_deg": [0.0, 0.0, 90.0]},
    "segments": [{"type": "turn", "bank_deg": 25, "roll_rate_dps": 15,
                  "heading_change_deg": 60}],
}


def write(path, data):
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    work = tmp_path_factory.mktemp("mount_cli")
    src = work / "mounted"
    flat = work / "flat"
    sc = write(work / "mounted.yaml", SCENARIO)
    sc0 = write(work / "flat.yaml", {k: v for k, v in SCENARIO.items() if k != "imu_mount"})
    from trajgen_ros.apps import cli
    assert cli.main(["generate", str(sc), "-o", str(src), "--ideal"]) == 0
    assert cli.main(["generate", str(sc0), "-o", str(flat), "--ideal"]) == 0
    return work, src, flat


def _errors(work, capsys, bag, name, *extra):
    est, js = work / f"ins_{name}", work / f"{name}.json"
    rc, out, err = call(["ins", bag, "-o", est, "--algorithm", "two_sample", *extra], capsys)
    assert rc == 0, err
    rc, _, err = call(["compare", est, "--json", js], capsys)
    assert rc == 0, err
    s = json.loads(js.read_text())
    return out, {k: s[k]["max"] for k in ("attitude_error_rad", "velocity_error_mps",
                                           "position_error_m")}


def test_metadata_records_the_mount(bags):
    _, src, flat = bags
    assert read_bag(src).metadata["imu_mount"] == {"lever_arm_m": [1.2, 0.4, -0.3],
                                                   "rpy_deg": [0.0, 0.0, 90.0]}
    assert "imu_mount" not in read_bag(flat).metadata


def test_ins_compensates_the_bag_mount(bags, capsys):
    """
    Base_link errors of ``trajgen ins`` on the mounted bag (compensated from the metadata,
    then from the options, the same) within 25 % of those on the bag with the IMU at
    base_link (see ``test_sensor.test_ins_with_compensation_navigates_base_link`` for why
    25 %); without compensation the position error is of the lever arm's size.
    """
    work, src, flat = bags
    _, e0 = _errors(work, capsys, flat, "flat")
    out, e1 = _errors(work, capsys, src, "meta")
    assert "IMU mount from the metadata" in out
    _, e2 = _errors(work, capsys, src, "opts", "--lever-arm", "1.2", "0.4", "-0.3",
                    "--mount-rpy-deg", "0", "0", "90")
    out3, e3 = _errors(work, capsys, src, "none", "--no-mount-compensation")
    assert "not compensated" in out3
    print("flat", e0, "compensated", e1, "uncompensated", e3)
    assert e1 == e2
    for key in e0:
        assert e1[key] <= 1.25 * e0[key] + 1e-12
    assert e3["position_error_m"] > 0.5


@pytest.mark.parametrize("extra,field,text", [
    (["--lever-arm", "0", "0", "1000"], "--lever-arm[2]", "100 m"),
    (["--mount-rpy-deg", "0", "100", "0"], "--mount-rpy-deg[1]", "pitch"),
    (["--mount-rpy-deg", "200", "0", "0"], "--mount-rpy-deg[0]", "roll"),
    (["--lever-arm", "x", "0", "0"], "--lever-arm", "got 'x'"),
    (["--no-mount-compensation", "--lever-arm", "1", "0", "0"], "--no-mount-compensation",
     "cannot be combined"),
])
def test_bad_mount_options(bags, capsys, tmp_path, extra, field, text):
    _, src, _ = bags
    out = tmp_path / "out"
    rc, _, err = call(["ins", src, "-o", out, *extra], capsys)
    assert_one_error(rc, err, field, text)
    assert not out.exists()


@pytest.mark.parametrize("mount,argv,field,text", [
    ({"lever_arm_m": [0, 0, 1e3]}, [], "imu_mount.lever_arm_m[2]", "got 1000"),
    ({"lever_arm_m": "up"}, [], "imu_mount.lever_arm_m", "3 numbers"),
    ({"rpy_deg": [0, -91, 0]}, [], "imu_mount.rpy_deg[1]", "got -91"),
    ({"lever": [0, 0, 1]}, [], "imu_mount.lever", ""),
    ({"lever_arm_m": [0, 0, 1]}, ["--inversion", "one_plus_previous"], "inversion",
     "imu_mount"),
])
def test_bad_mount_scenario_through_generate(tmp_path, capsys, mount, argv, field, text):
    sc = write(tmp_path / "bad.yaml", dict(SCENARIO, imu_mount=mount))
    out = tmp_path / "out"
    rc, _, err = call(["generate", sc, "-o", out, *argv], capsys)
    assert_one_error(rc, err, field, text)
    assert not out.exists()


def test_the_truth_topics_stay_base_link(tmp_path):
    """A mount and a vibration move the IMU, not the vehicle: the ground-truth topics are the
    bytes of the run without them, while the IMU topics differ."""
    from trajgen_ros.apps import cli
    from trajgen_ros.io import messages as m
    from trajgen_ros.io.bag import read_raw
    vibrating = dict(SCENARIO, vibration={"sinusoidal": [
        {"axis": "x", "kind": "angular", "frequency_hz": 5, "amplitude_deg": 0.5},
        {"axis": "z", "kind": "linear", "frequency_hz": 20, "amplitude_m": 1e-4}]})
    plain = {k: v for k, v in SCENARIO.items() if k != "imu_mount"}
    raw = {}
    for name, data in (("vibrating", vibrating), ("plain", plain)):
        out = tmp_path / name
        assert cli.main(["generate", str(write(tmp_path / f"{name}.yaml", data)), "-o", str(out),
                         "--seed", "4"]) == 0
        raw[name] = read_raw(out)
    for topic in (m.TOPIC_TRUTH_ODOM, m.TOPIC_TRUTH_FIX):
        assert raw["vibrating"][topic].data == raw["plain"][topic].data, topic
    assert raw["vibrating"][m.TOPIC_DTHETA].data != raw["plain"][m.TOPIC_DTHETA].data


VIB_HOLD = {"name": "vibrating_hold", "imu_rate_hz": 400, "truth_rate_hz": 10,
            "imu_mount": {"lever_arm_m": [0.5, -0.3, 0.2], "rpy_deg": [0.0, 0.0, 90.0]},
            "vibration": {"sinusoidal": [
                {"axis": "x", "kind": "angular", "frequency_hz": 5.0, "amplitude_deg": 0.5,
                 "phase_deg": 90.0},
                {"axis": "y", "kind": "angular", "frequency_hz": 5.0, "amplitude_deg": 0.5},
                {"axis": "z", "kind": "linear", "frequency_hz": 30.0, "amplitude_m": 1e-4,
                 "phase_deg": 30.0}]}}


def _ins_errors(tmp_path, capsys, duration_s):
    work = tmp_path / f"hold{duration_s:g}"
    work.mkdir()
    sc = dict(VIB_HOLD, segments=[{"type": "hold", "duration_s": duration_s}])
    (work / "s.yaml").write_text(yaml.safe_dump(sc), encoding="utf-8")
    for argv in (["generate", work / "s.yaml", "-o", work / "bag", "--ideal"],
                 ["ins", work / "bag", "-o", work / "est", "--algorithm", "two_sample"],
                 ["compare", work / "est", "--json", work / "c.json"]):
        rc, out, err = call(argv, capsys)
        assert rc == 0, err
    s = json.loads((work / "c.json").read_text())
    return {k: s[k]["max"] for k in ("attitude_error_rad", "velocity_error_mps",
                                     "position_error_m")}


def test_trajgen_ins_starts_at_the_vibrating_imu(tmp_path, capsys):
    """
    ``trajgen ins`` on a vibrating, mounted IMU (stationary base, a two-axis angular line:
    coning, and a linear line) starts the INS at the IMU's vibrating state at t0, so its
    base_link errors are the vibration the nominal-mount output conversion leaves, bounded,
    ``theta_max`` in attitude, ``|r| theta_max + d_max`` in position,
    ``omega_a |r| theta_max + omega_l d_max`` in velocity (``theta_max``: the cone's
    half-angle), plus the algorithm's own error: at 400 Hz (two_sample) the position error
    stays within twice the oscillation bound after 15 s and after 30 s (no ramp).  Started
    at the nominal mount instead, d'(0) and theta(0) x gravity ramp the position (38 m after
    30 s, at 100 Hz as at 400 Hz: an initialisation error, not the algorithm's).
    """
    r = np.linalg.norm(VIB_HOLD["imu_mount"]["lever_arm_m"])
    theta, d = math.radians(0.5), 1e-4
    w_a, w_l = 2.0 * math.pi * 5.0, 2.0 * math.pi * 30.0
    bound_p = r * theta + d
    bound_v = w_a * r * theta + w_l * d
    e1 = _ins_errors(tmp_path, capsys, 15.0)
    e2 = _ins_errors(tmp_path, capsys, 30.0)
    print("15 s", e1, "30 s", e2, "bounds", bound_p, bound_v, theta)
    for e in (e1, e2):
        assert e["attitude_error_rad"] <= 1.01 * theta
        assert e["velocity_error_mps"] <= bound_v
        assert e["position_error_m"] <= 2.0 * bound_p
    # no growth beyond the algorithm's: the excess over the oscillation bound at 2x the
    # duration stays within the bound itself
    assert e2["position_error_m"] - e1["position_error_m"] <= bound_p


def test_vibration_from_metadata_is_the_generators(tmp_path, capsys):
    """The INS rebuilds the generator's vibration from the bag's metadata (section and
    seed, the random phases' stream), line for line, bit for bit; another seed differs."""
    from trajgen_ros.core.mount_ins import vibration_from_metadata
    from trajgen_ros.core.scenario import parse_scenario
    from trajgen_ros.core.sensor import sensor_model
    sc = dict(VIB_HOLD, imu_rate_hz=100, segments=[{"type": "hold", "duration_s": 1.0}])
    sc["vibration"] = dict(sc["vibration"], random={
        "f_lo_hz": 10, "f_hi_hz": 20, "resolution_hz": 1.0,
        "linear_psd_g2_hz": [0, 2e-4, 0], "angular_psd_rad2_s2_hz": [1e-5, 0, 0]})
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(sc), encoding="utf-8")
    rc, _, err = call(["generate", tmp_path / "s.yaml", "-o", tmp_path / "bag", "--ideal",
                       "--seed", "7"], capsys)
    assert rc == 0, err
    meta = read_bag(tmp_path / "bag").metadata
    assert meta["seed"] == 7
    got = vibration_from_metadata(meta)
    want = sensor_model(parse_scenario(sc), 7).vibration
    other = sensor_model(parse_scenario(sc), 8).vibration
    for name in ("kind", "axis", "amplitude", "omega", "phase"):
        assert np.array_equal(getattr(got, name), getattr(want, name)), name
    assert not np.array_equal(got.phase, other.phase)
    assert vibration_from_metadata({"seed": 7}) is None
