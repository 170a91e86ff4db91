"""
Inputs that cannot hurt: physical plausibility of scenarios and error models, the cost bound,
path arguments (too long, unwritable, a directory, a FIFO), ``--params-file`` garbage and frame
ids -- each one line naming the field, exit 2, before any work; never a traceback or a hang.
"""

import os
import subprocess
import sys

import pytest
import yaml

from trajgen_ros.apps.cli import main
from trajgen_ros.core.cost import DEFAULT_MAX_COST_S, WARN_COST_S
from trajgen_ros.core.errors import parse_error_model
from trajgen_ros.core.scenario import PLAUSIBLE, load_scenario_file, parse_scenario
from trajgen_ros.core.trajectory import Trajectory
from trajgen_ros.core.validation import InputError
from trajgen_ros.io.layouts import Frames

ORIGIN = {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0}


def scenario(segments, **kw):
    data = {"origin": dict(ORIGIN), "segments": segments}
    data.update(kw)
    return parse_scenario(data)


def build(segments, **kw):
    return Trajectory(scenario(segments, **{k: v for k, v in kw.items() if k != "max_cost_s"}),
                      **({"max_cost_s": kw["max_cost_s"]} if "max_cost_s" in kw else {}))


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# --- physical plausibility -------------------------------------------------------------------

def test_a_steep_bank_at_walking_speed_names_bank_deg():
    """Bank 89.9999 deg at 1 m/s turned at 3e8 deg/s and was accepted."""
    with pytest.raises(InputError, match=r"^segments\[0\]\.bank_deg: at 1 m/s this bank turns "
                                         r"at g tan\(bank\) / V = 3\.2\de\+08 deg/s, above"):
        build([{"type": "turn", "bank_deg": 89.9999, "roll_rate_dps": 10,
                "heading_change_deg": 90}], initial={"speed_mps": 1.0})
    # the same bank at a speed where it is a real (if violent) turn is fine
    build([{"type": "turn", "bank_deg": 80, "roll_rate_dps": 10, "heading_change_deg": 90}],
          initial={"speed_mps": 50.0})


def test_speed_altitude_acceleration_and_rate_bounds_name_the_segment():
    with pytest.raises(InputError, match=r"^segments\[1\] \(accelerate.*the speed reaches "
                                         r"1\.5e\+04 m/s, above the plausibility bound 10000 m/s"):
        build([{"type": "hold", "duration_s": 1},
               {"type": "accelerate", "duration_s": 15, "accel_mps2": 1000}])
    with pytest.raises(InputError, match=r"^segments\[0\] \(pitch.*the altitude reaches "
                                         r"1\d{5} m, outside the plausibility bounds \[-10000, 100000\] m"):
        build([{"type": "pitch", "pitch_deg": 80, "pitch_rate_dps": 10,
                "height_change_m": 2e5}], initial={"speed_mps": 300.0})
    with pytest.raises(InputError, match=r"the body rate reaches 6\.2\de\+05 deg/s"):
        build([{"type": "coning", "duration_s": 1, "cone_angle_deg": 1.0,
                "frequency_hz": 1e5}], imu_rate_hz=100)
    # each bound is a number a user can read in the README
    assert PLAUSIBLE["body_rate_dps"] == 20000 and PLAUSIBLE["speed_mps"] == 1e4


def test_error_magnitudes_are_bounded_and_yaml_1_1_exponents_are_numbers():
    """ARW 1e30 was accepted (exit 0); YAML 1.1 reads 1.0e30 as a string."""
    with pytest.raises(InputError, match=r"^imu_errors\.gyro\.arw_deg_rth: is implausible for a "
                                         r"gyro: arw_deg_rth at most 344 .*got '1\.0e30'"):
        parse_error_model({"preset": "tactical", "gyro": {"arw_deg_rth": "1.0e30"}},
                          field="imu_errors")
    with pytest.raises(InputError, match=r"accel\.bias_mg: is implausible for an accelerometer: bias_mg at most 1\.02e\+04"):
        parse_error_model({"accel": {"bias_mg": 2e4}}, field="imu_errors")
    m = parse_error_model({"gyro": {"arw_deg_rth": "1.0e-1"}}, field="imu_errors")
    assert m.gyro.white[0] == pytest.approx(0.1 * 3.141592653589793 / 180 / 60)
    with pytest.raises(InputError, match="the unit goes in the key"):
        parse_error_model({"gyro": {"arw_deg_rth": "0.1 deg/rt-h"}}, field="imu_errors")


def test_numbers_beyond_float_and_int_conversion_limits_are_one_line(tmp_path):
    """duration_s of 5000 nines and an h_m integer of 400 digits were tracebacks."""
    p = write(tmp_path, "origin: {lat_deg: 45, lon_deg: 10, h_m: 100}\n"
              f"segments: [{{type: hold, duration_s: {'9' * 5000}}}]\n")
    with pytest.raises(InputError, match=r"^scenario: a value cannot be read \(Exceeds the limit"):
        load_scenario_file(p)
    p = write(tmp_path, "origin: {lat_deg: 45, lon_deg: 10, h_m: 1" + "0" * 400 + "}\n"
              "segments: [{type: hold, duration_s: 1}]\n", "b.yaml")
    with pytest.raises(InputError, match=r"^origin\.h_m: must be finite \(the integer is beyond"):
        load_scenario_file(p)


# --- cost bound ------------------------------------------------------------------------------

def test_cost_estimate_refuses_before_the_work_and_names_limit_and_segment():
    """A 1e5 Hz coning took minutes and a GB with no warning; now refused in well under a
    second, before its position solution is computed."""
    import time
    segs = [{"type": "hold", "duration_s": 1},
            {"type": "coning", "duration_s": 10, "cone_angle_deg": 0.01, "frequency_hz": 1e5}]
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"^max_cost_s: the scenario would take too long: "
                                         r"estimated \d+ s .*segments\[1\] \d+ s\) so far, "
                                         r"above the limit of 120 s \(raise it"):
        build(segs, imu_rate_hz=100)
    assert time.perf_counter() - t0 < 5.0
    # the estimate grows with the work: ten times the duration, about ten times the cost
    short = build([{"type": "coning", "duration_s": 0.01, "cone_angle_deg": 0.01,
                    "frequency_hz": 1e4}], imu_rate_hz=100).cost.seconds
    long = build([{"type": "coning", "duration_s": 0.1, "cone_angle_deg": 0.01,
                   "frequency_hz": 1e4}], imu_rate_hz=100).cost.seconds
    assert 7 < long / short < 11


def test_cost_model_uses_the_cell_rule_of_the_exact_increments():
    from trajgen_ros.core import cost, imu
    assert (cost.CHEB_POINTS, cost.CHEB_WR, cost.CHEB_MAX_CELL) == (
        imu.CHEB_POINTS, imu.CHEB_WR, imu.CHEB_MAX_CELL)


def test_cost_limit_is_a_parameter_and_many_sines_are_costly():
    sines = [{"amplitude": 0.001, "frequency_hz": 0.1 + 0.01 * i} for i in range(5000)]
    seg = {"type": "custom", "duration_s": 10, "euler_rates_dps": {"roll": {"sines": sines}}}
    traj = build([seg], initial={"speed_mps": 10.0}, max_cost_s=None)
    assert traj.cost.seconds > WARN_COST_S          # the CLI says so before it starts
    with pytest.raises(InputError, match=r"^max_cost_s: .*above the limit of 5 s"):
        build([seg], initial={"speed_mps": 10.0}, max_cost_s=5)
    with pytest.raises(InputError, match=r"^max_cost_s: must be a positive number"):
        build([{"type": "hold", "duration_s": 1}], max_cost_s=-1)
    # the shipped scenarios are far below the default limit
    from conftest import SCENARIOS
    for p in sorted(SCENARIOS.glob("*.yaml")):
        assert Trajectory(load_scenario_file(p)).cost.seconds < DEFAULT_MAX_COST_S / 20, p


# --- paths ------------------------------------------------------------------------------------

@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "fifo.yaml"
    os.mkfifo(p)
    return p


def run(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


@pytest.mark.parametrize("argv_of, expected", [
    (lambda t, f: ["generate", str(f), "-o", str(t / "o")],
     r"scenario: must be a scenario file; it is a FIFO"),
    (lambda t, f: ["generate", "default", "-o", str(t / ("a" * 300))],
     r"--output: has a name of 300 bytes; names are at most 255"),
    (lambda t, f: ["generate", "default", "-o", "/proc/1/bag"],
     r"--output: cannot create a bag: /proc/1 is not writable"),
    (lambda t, f: ["compare", str(f)], r"BAG: must be a bag folder; it is a FIFO"),
    (lambda t, f: ["compare", str(t / "none")], r"BAG: no such bag"),
    (lambda t, f: ["compare", str(t), "--json", str(f)], r"--json: must name a file; it is a FIFO"),
    (lambda t, f: ["compare", str(t), "--json", str(t)], r"--json: must name a file; it is a "
                                                         r"directory"),
    (lambda t, f: ["compare", str(t), "--plot", str(f)], r"--plot: exists and is not a folder \(it is a FIFO\); cannot write there"),
    (lambda t, f: ["paper", "-o", str(t / ("b" * 300))], r"--output: has a name of 300 bytes"),
    (lambda t, f: ["proof", "-o", str(f)], r"--output: exists and is not a folder \(it is a FIFO\)"),
    (lambda t, f: ["ins", str(f), "-o", str(t / "x")], r"IN_BAG: must be a bag folder; it is a "
                                                       r"FIFO"),
    (lambda t, f: ["reindex", str(t / ("c" * 300))], r"BAG: has a name of 300 bytes"),
])
def test_path_arguments_are_checked_before_any_work(tmp_path, fifo, capsys, argv_of, expected):
    """A FIFO hung (--json) or was 'no such scenario'; a 300-character name was a traceback."""
    code, err = run(argv_of(tmp_path, fifo), capsys)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("trajgen: error: ") and __import__("re").search(expected, err[0]), err


def test_frame_ids_follow_the_ros_naming_rules():
    Frames(map="odom", base="robot1/base_link", imu="imu_link")
    for bad in ("/map", "1map", "a b", "map/", "a//b", "x" * 300, "base-link"):
        with pytest.raises(InputError, match=r"^frames\.base: must be a ROS frame id"):
            Frames(base=bad)


@pytest.mark.parametrize("content, expected", [
    ("garbage: [ {\n", r"--params-file: cannot be read as YAML at line 2 \(ParserError\)"),
    ("just a string\n", r"--params-file: must map node names to \{ros__parameters"),
    (b"\x00\x01\x02\xff", r"--params-file: cannot be read as YAML"),
    (None, r"--params-file: must be a file; it is a FIFO"),
])
def test_params_file_garbage_is_one_line_not_a_traceback(tmp_path, content, expected):
    """rcl's parse failure was an RCLError traceback; a FIFO blocked rcl forever."""
    p = tmp_path / "params.yaml"
    if content is None:
        os.mkfifo(p)
    elif isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run([sys.executable, "-m", "trajgen_ros.ros.generator", "--ros-args",
                           "--params-file", str(p)], capture_output=True, text=True, timeout=60,
                          env=env)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and __import__("re").search(expected, lines[0]), proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_system_file_named_as_scenario_is_never_echoed(tmp_path, capsys):
    """`scenario:=` a relative path up to a system account file printed that file's contents."""
    secret = "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n"
    p = write(tmp_path, secret, "passwd")
    code, err = run(["generate", str(p), "-o", str(tmp_path / "o")], capsys)
    assert code == 2 and len(err) == 1
    assert err[0] == ("trajgen: error: scenario: must be a YAML mapping of scenario keys; the "
                      f"file holds text ({len(secret.strip())} characters)")
    assert "root" not in err[0] and "bash" not in err[0]


def test_player_bag_parameter_too_long_or_a_fifo_is_one_line(tmp_path, fifo):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for bag, expected in ((str(tmp_path / ("a" * 300)), r"bag: has a name of 300 bytes"),
                          (str(fifo), r"bag: must be a bag folder; it is a FIFO")):
        proc = subprocess.run([sys.executable, "-m", "trajgen_ros.ros.player", "--ros-args",
                               "-p", f"bag:={bag}"], capture_output=True, text=True, timeout=60,
                              env=env)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert __import__("re").search(expected, lines[0]) and "Traceback" not in proc.stderr


def test_ten_thousand_segments_of_a_millisecond_are_announced():
    """10000 segments of 1 ms took 60-130 s and up to 1 GB with no warning; now about 10 s,
    and the cost estimate (above the 10 s at which trajgen generate says so) tells the user
    before the work."""
    segs = [{"type": "hold", "duration_s": 0.001} for _ in range(10000)]
    traj = build(segs, initial={"speed_mps": 10.0}, max_cost_s=None)
    assert len(traj.pieces) == 10000
    assert WARN_COST_S < traj.cost.seconds < DEFAULT_MAX_COST_S
