"""Scenario parsing: shipped files load, every kind of bad input is one clear InputError."""

import copy
import math

import numpy as np
import pytest
import yaml
from fuzz_counts import CASES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import PAPER_TABLES, SCENARIOS
from trajgen_ros.core.scenario import parse_scenario, to_float
from trajgen_ros.config import load_scenario
from trajgen_ros.core.trajectory import Trajectory
from trajgen_ros.core.validation import InputError


@pytest.mark.parametrize("name", PAPER_TABLES + ["default"])
def test_shipped_scenarios_load(name):
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    assert sc.segments and Trajectory(sc).duration >= sc.known_duration > 0


def test_shipped_scenario_by_name():
    assert load_scenario("paper_table2").name == "paper_table2"


def test_paper_expressions():
    assert to_float("0.2*pi", "x") == pytest.approx(0.2 * math.pi, rel=1e-15)
    assert to_float("0.5*pi/180*10", "x") == pytest.approx(0.5 * math.pi / 180 * 10, rel=1e-15)
    for bad in ("__import__('os')", "pi()", "2**999999", "a+1", "1/0", ""):
        with pytest.raises(InputError, match="^x: "):
            to_float(bad, "x")


def _err(data):
    with pytest.raises(InputError) as exc:
        Trajectory(parse_scenario(data))
    return str(exc.value)


@pytest.mark.parametrize("mutate, expected", [
    (lambda d: d["segments"][1].update(type="loop"), "segments[1].type: unknown segment type"),
    (lambda d: d["segments"][0].update(colour=3), "segments[0].colour: unknown key"),
    (lambda d: d["segments"][0].pop("accel_mps2"), "segments[0].accel_mps2: is required"),
    (lambda d: d["segments"][0].update(duration_s=-1), "segments[0].duration_s: must be in (0"),
    (lambda d: d["segments"][0].update(duration_s=0), "segments[0].duration_s: must be in (0"),
    (lambda d: d["segments"][1].update(bank_deg=95), "segments[1].bank_deg: must be in (-90, 90), got 95"),
    (lambda d: d["segments"][1].update(bank_deg=90), "segments[1].bank_deg: must be in (-90, 90), got 90"),
    (lambda d: d["segments"][0].update(accel_mps2=0.0), "segments[1]: a turn needs forward speed > 0"),
    (lambda d: d["segments"][0].update(accel_mps2=float("nan")), "segments[0].accel_mps2: must be finite"),
    (lambda d: d["segments"][0].update(accel_mps2=float("inf")), "segments[0].accel_mps2: must be finite"),
    (lambda d: d["segments"][0].update(accel_mps2="fast"), "segments[0].accel_mps2: must be a number"),
    (lambda d: d["segments"][0].update(accel_mps2=True), "segments[0].accel_mps2: must be a number"),
    (lambda d: d.update(imu_rate_hz=0), "imu_rate_hz: must be in [1, 2000], got 0"),
    (lambda d: d.update(imu_rate_hz=5000), "imu_rate_hz: must be in [1, 2000], got 5000"),
    (lambda d: d.update(segments=[]), "segments: must be a non-empty list"),
    (lambda d: d.update(segments="none"), "segments: must be a non-empty list"),
    (lambda d: d["origin"].update(lat_deg="north"), "origin.lat_deg: must be a number"),
    (lambda d: d.update(body_axes="nwu"), "body_axes: must be one of"),
    (lambda d: d["segments"][3].update(frequency_hz=-1), "segments[3].frequency_hz: must be in (0"),
    (lambda d: d["segments"][3].update(omega_rad_s=1), "segments[3]: give exactly one of"),
    (lambda d: d["segments"][2].update(height_change_m=3), "segments[2]: give exactly one of"),
    (lambda d: d.update(truth_rate_hz=30), "truth_rate_hz: must divide imu_rate_hz"),
])
def test_bad_input_names_field_and_value(scenario_dict, mutate, expected):
    mutate(scenario_dict)
    assert expected in _err(scenario_dict)


@pytest.mark.parametrize("section", ["gnss", "imu_mount", "vibration"])
def test_an_empty_optional_section_is_refused_and_braces_give_the_defaults(scenario_dict,
                                                                           section):
    """``gnss:`` with nothing after it (YAML null) is a slip, not "no receiver"; ``{}`` is
    the section with every default."""
    assert _err(dict(scenario_dict, **{section: None})).startswith(f"{section}: is empty")
    sc = parse_scenario(dict(scenario_dict, **{section: {}}))
    assert getattr(sc, section) is not None


def test_yaml_syntax_error_and_missing_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("segments: [ {type: hold, duration_s: 1}\n")
    with pytest.raises(InputError, match=r"^scenario: YAML syntax error at line \d+, column \d+"):
        load_scenario(bad)
    with pytest.raises(InputError, match="^scenario: no such scenario"):
        load_scenario(tmp_path / "missing.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(InputError, match="^scenario: is empty"):
        load_scenario(empty)


def test_pitch_height_too_small(scenario_dict):
    scenario_dict["segments"][2] = {"type": "pitch", "pitch_deg": 10, "pitch_rate_dps": 1,
                                    "height_change_m": 0.01}
    assert "segments[2].height_change_m: is less than" in _err(scenario_dict)


def test_sideslip_before_turn(scenario_dict):
    scenario_dict["initial"] = {"velocity_enu_mps": [3.0, 0.0, 0.0]}  # nose north, moving east
    assert "segments[1]: needs the velocity along the nose" in _err(scenario_dict)


JUNK = [-1, 0, 1e-12, 95, 1e9, float("nan"), float("inf"), "x", "0.2*pi", None, [], {}, True,
        [1, 2, 3], {"a": 1}, "hold"]


@st.composite
def mutated(draw):
    base = {
        "origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0},
        "initial": {"yaw_deg": 10.0, "speed_mps": 5.0},
        "imu_rate_hz": 50,
        "segments": [
            {"type": "accelerate", "duration_s": 1.0, "accel_mps2": 1.0},
            {"type": "turn", "bank_deg": 20, "roll_rate_dps": 10, "heading_change_deg": 30},
            {"type": "flat_turn", "yaw_rate_dps": 10, "duration_s": 1.0},
            {"type": "pitch", "pitch_deg": 5, "pitch_rate_dps": 5, "climb_duration_s": 1.0},
            {"type": "paddling", "duration_s": 1.0, "angle_deg": 1.0, "frequency_hz": 1.0,
             "amplitude_m": 0.01},
            {"type": "custom", "duration_s": 1.0,
             "euler_rates_dps": {"yaw": {"constant": 1.0,
                                         "sines": [{"amplitude": 1.0, "frequency_hz": 1.0}]}},
             "accel_mps2": {"x": 0.1}},
        ],
    }
    d = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        # pick a path into the dict and replace, delete or add
        node = d
        keys = []
        while isinstance(node, (dict, list)) and node and draw(st.booleans()):
            k = draw(st.sampled_from(sorted(node) if isinstance(node, dict) else
                                     list(range(len(node)))))
            keys.append(k)
            if not isinstance(node[k], (dict, list)):
                break
            node = node[k]
        parent = d
        for k in keys[:-1]:
            parent = parent[k]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if not keys:
            if action == "add":
                d[draw(st.sampled_from(["extra", "segments", "imu_rate_hz"]))] = copy.deepcopy(draw(st.sampled_from(JUNK)))
            continue
        last = keys[-1]
        if action == "replace":
            parent[last] = copy.deepcopy(draw(st.sampled_from(JUNK)))
        elif action == "delete":
            del parent[last]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(["bogus", "duration_s", "type"]))] = copy.deepcopy(draw(st.sampled_from(JUNK)))
    return d


@settings(max_examples=150, deadline=10000, suppress_health_check=[HealthCheck.too_slow])  # a loaded 2-core CI box
@given(mutated())
def test_mutated_scenarios_never_traceback(data):
    """Every mutated scenario either builds or raises one InputError (no other exception)."""
    CASES["scenario_mapping"] += 1
    try:
        traj = Trajectory(parse_scenario(data))
    except InputError as exc:
        text = str(exc)
        assert text and "Traceback" not in text
        return
    assert traj.duration > 0
    assert np.all(np.isfinite(traj.evaluate(np.linspace(0, traj.duration, 7)).v_n))


def test_yaml_roundtrip_of_paper_scenarios_is_literal():
    # the paper's numbers are typed literally: 0.2*pi and 1 deg cone
    data = yaml.safe_load((SCENARIOS / "paper_table2.yaml").read_text())
    cone = data["segments"][-1]
    assert cone["omega_rad_s"] == "0.2*pi" and cone["cone_angle_deg"] == 1.0


@pytest.mark.parametrize("seg, expected", [
    ({"type": "pitch", "pitch_deg": 5, "pitch_rate_dps": 5, "climb_duration_s": 1.0},
     "segments[0]: a climb or descent needs forward speed > 0"),
    ({"type": "pitch", "pitch_deg": 5, "pitch_rate_dps": 5, "height_change_m": 10.0},
     "segments[0]: a climb or descent needs forward speed > 0"),
    ({"type": "pitch", "pitch_deg": 5, "pitch_rate_dps": 5, "climb_duration_s": 0},
     "segments[0].climb_duration_s: must be in (0"),
    ({"type": "paddling", "duration_s": 1e5, "angle_deg": 1, "frequency_hz": 1000,
      "amplitude_m": 0.1}, "segments[0].duration_s: segment holds 1e+08 oscillation cycles"),
    ({"type": "paddling", "duration_s": 3000, "angle_deg": 1, "frequency_hz": 10,
      "amplitude_m": 0.1}, "more than 20000 (split it into several segments)"),
])
def test_climb_needs_speed_and_long_oscillations_are_refused(seg, expected):
    assert expected in _err({"segments": [seg]})


def test_duplicate_yaml_key_is_refused(tmp_path):
    f = tmp_path / "dup.yaml"
    f.write_text("imu_rate_hz: 100\nsegments:\n  - {type: hold, duration_s: 1, duration_s: 2}\n")
    with pytest.raises(InputError, match=r"^duration_s: key given twice \(line 3\), got 'duration_s'"):
        load_scenario(f)


def test_yaml_alias_bomb_and_oversize_files_are_refused_before_expansion(tmp_path):
    """A 1 kB "billion laughs" scenario (9 levels of 9 aliases: 9**9 strings) used to run for
    12 s and print a 312 MB error line; the alias expansion is counted on the composed node
    graph first, and a file over 1 MB is not read."""
    levels = ['a: &a ["x","x","x","x","x","x","x","x","x"]']
    names = "abcdefghi"
    for prev, cur in zip(names, names[1:]):
        levels.append(f"{cur}: &{cur} [" + ",".join([f"*{prev}"] * 9) + "]")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(levels + ["segments: *i", ""]))
    assert bomb.stat().st_size < 1100
    with pytest.raises(InputError) as err:
        load_scenario(bomb)
    assert str(err.value).startswith("scenario: document expands (YAML aliases) to more than "
                                     "100000 nodes") and len(str(err.value)) < 200
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * 1_000_001 + "\n")
    with pytest.raises(InputError, match="larger than 1000000 bytes"):
        load_scenario(big)
    # aliases used as YAML intends (a shared block) still load
    ok = tmp_path / "ok.yaml"
    ok.write_text("segments: [&s {type: hold, duration_s: 1.0}, *s]\n")
    assert len(load_scenario(ok).segments) == 2


@pytest.mark.parametrize("seg, expected", [
    ({"type": "custom", "duration_s": 1.0, "euler_rates_dps": {"yaw": 1e9}},
     "segments[0].euler_rates_dps.yaw: peak |constant| + sum |amplitude| is 1e+09 deg/s, above "
     "the plausible 10000 deg/s"),
    ({"type": "custom", "duration_s": 1.0,
      "accel_mps2": {"x": {"constant": 1.0, "sines": [{"amplitude": 2e4, "frequency_hz": 1}]}}},
     "segments[0].accel_mps2.x: peak |constant| + sum |amplitude| is 20001 m/s^2"),
])
def test_implausible_custom_profiles_are_refused_at_once(seg, expected):
    """A custom yaw rate of 1e9 deg/s took 61 s to build (hypothesis found it); the peak of a
    custom profile is bounded, so it is refused before any truth is computed."""
    assert expected in _err({"segments": [seg]})
