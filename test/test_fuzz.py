"""
Property-based tests over the surfaces a user hands the package: scenario YAML text, bag
bytes (the storage file and metadata.yaml of a real bag, corrupted), and IMU error-model
sections.  Every case ends in a result or one InputError -- never another exception, a hang
(hypothesis deadlines) or a silent NaN.  The number of cases each surface tried is printed at
the end of the session (conftest ``pytest_terminal_summary``) and asserted here.
"""

import math
import shutil

import numpy as np
import pytest
from fuzz_counts import CASES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SCENARIOS
from trajgen_ros.core.errors import parse_error_model
from trajgen_ros.core.generate import generate
from trajgen_ros.core.scenario import load_scenario_file, parse_scenario
from trajgen_ros.core.trajectory import Trajectory
from trajgen_ros.core.validation import InputError
from trajgen_ros.io import bag as bagio
from trajgen_ros.io import messages

#: derandomize: the suite's cases are the same on every run (CI must not fail by chance);
#: explore further with ``pytest test/test_fuzz.py --hypothesis-seed=N`` and other settings.
SETTINGS = dict(deadline=20000, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
#: Cost limit of the fuzzed scenarios [s]: a case is a parse, not a run.
FUZZ_COST_S = 2.0

YAML_TEXT = (SCENARIOS / "default.yaml").read_text()
JUNK_TEXT = ["1e999", "-1", "0", "nan", ".inf", "*a", "&a [1]", "{", "]", "\t", "'", "\"",
             "9" * 5000, "- ", ": ", "0x10", "1_000", "~", "!!python/object:os.system", "\x00"]


@st.composite
def yaml_texts(draw):
    """The default scenario's text with a few lines or tokens replaced, cut or repeated."""
    lines = YAML_TEXT.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["token", "delete", "repeat", "truncate"]))
        if action == "token":
            words = lines[i].split(" ")
            j = draw(st.integers(0, len(words) - 1))
            words[j] = draw(st.sampled_from(JUNK_TEXT) | st.text(max_size=8))
            lines[i] = " ".join(words)
        elif action == "delete":
            del lines[i]
        elif action == "repeat":
            lines.insert(i, lines[i])
        else:
            lines[i] = lines[i][:draw(st.integers(0, len(lines[i])))]
        if not lines:
            break
    return "\n".join(lines) + "\n"


@settings(max_examples=120, **SETTINGS)
@given(yaml_texts())
def test_scenario_yaml_text_never_tracebacks(tmp_path_factory, text):
    CASES["scenario_yaml_text"] += 1
    path = tmp_path_factory.mktemp("fz") / "scenario.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        traj = Trajectory(load_scenario_file(path), max_cost_s=FUZZ_COST_S)
    except InputError as exc:
        assert str(exc) and len(str(exc)) < 2000
        return
    assert traj.duration > 0 and math.isfinite(traj.duration)


ERROR_KEYS = ["bias_deg_h", "arw_deg_rth", "gm_sigma_deg_h", "gm_tau_s", "rrw_deg_h_rth",
              "scale_factor_ppm", "misalignment_mrad", "range_deg_s", "quantization_urad",
              "vrw_m_s_rth", "bias_mg", "no_such_key"]
VALUES = (st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10 ** 30, 10 ** 30)
          | st.sampled_from(["1.0e30", "0.5 deg/h", "", "1e-3", None, True, [1, 2], [1, 2, 3]])
          | st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3))


@settings(max_examples=150, **SETTINGS)
@given(st.sampled_from(["tactical", "navigation", "consumer_mems", None]),
       st.dictionaries(st.sampled_from(["gyro", "accel"]),
                       st.dictionaries(st.sampled_from(ERROR_KEYS), VALUES, max_size=3),
                       max_size=2))
def test_error_model_sections_never_traceback(preset, sections):
    """Every parsed model is finite and within the plausibility bounds, or an InputError."""
    CASES["imu_error_sections"] += 1
    cfg = dict(sections)
    if preset:
        cfg["preset"] = preset
    try:
        model = parse_error_model(cfg, field="imu_errors")
    except InputError as exc:
        assert str(exc).startswith("imu_errors")
        return
    for s in (model.gyro, model.accel):
        for term in ("bias", "white", "gm_sigma", "rw", "quantum"):
            assert np.all(np.isfinite(getattr(s, term)))


@pytest.fixture(scope="module")
def small_bags(tmp_path_factory):
    """A short ideal run written to an mcap and a sqlite3 bag."""
    sc = parse_scenario({"origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0},
                         "initial": {"speed_mps": 5.0}, "imu_rate_hz": 50,
                         "segments": [{"type": "hold", "duration_s": 2.0}]})
    topics = messages.encode_generated(generate(sc, ideal=True))
    out = {}
    for storage in ("mcap", "sqlite3"):
        path = tmp_path_factory.mktemp("bags") / storage
        bagio.write_bag(path, topics, storage=storage)
        out[storage] = path
    return out


@st.composite
def corruptions(draw):
    """(storage, which file, kind, position in [0, 1), bytes)."""
    return (draw(st.sampled_from(["mcap", "sqlite3"])),
            draw(st.sampled_from(["data", "data", "metadata"])),
            draw(st.sampled_from(["flip", "overwrite", "truncate", "insert"])),
            draw(st.floats(0.0, 0.999)), draw(st.binary(min_size=1, max_size=64)))


@settings(max_examples=150, **SETTINGS)
@given(corruptions())
def test_corrupted_bag_bytes_never_traceback(small_bags, tmp_path_factory, case):
    """A corrupted bag reads (with finite values) or is one InputError naming the bag."""
    CASES["bag_bytes"] += 1
    storage, which, kind, where, data = case
    path = tmp_path_factory.mktemp("fz") / "bag"
    shutil.copytree(small_bags[storage], path)
    target = (path / "metadata.yaml" if which == "metadata"
              else next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3")))
    raw = bytearray(target.read_bytes())
    pos = int(where * len(raw))
    if kind == "flip":
        for k, b in enumerate(data):
            if pos + k < len(raw):
                raw[pos + k] ^= b | 1
    elif kind == "overwrite":
        raw[pos:pos + len(data)] = data
    elif kind == "truncate":
        del raw[pos:]
    else:
        raw[pos:pos] = data
    target.write_bytes(bytes(raw))
    try:
        got = bagio.read_bag(path, require=("truth", "imu"))
    except InputError as exc:
        assert str(exc)
        return
    for arr in (got.truth.v_n, got.truth.lat, got.imu.dtheta, got.imu.dv):
        assert np.all(np.isfinite(arr))


def test_every_surface_tried_its_cases():
    """Runs after the property tests of this module (file order): each surface ran."""
    for surface, least in (("scenario_yaml_text", 100), ("imu_error_sections", 100),
                           ("bag_bytes", 100)):
        assert CASES[surface] >= least, (surface, CASES[surface])
