"""
The error presets as data: ``trajgen_ros/core/errors/presets.yaml``.

- The file loads to exactly the numbers the presets had as hard-coded Python (the literal
  below is copied verbatim from ``trajgen_ros/core/errors.py`` at commit 6a7f6b5, before the
  presets became data), and the parsed models are equal term by term, bit for bit.
- Every value has a source; the file has no duplicate key; a ``tolerance_3sigma`` is read as
  3 sigma; a malformed file is an InputError naming the path in it.
- PyYAML is imported only when a preset is first used: the core imports with numpy and scipy.
- The file is package data: present in a wheel, an editable install, a colcon install and
  the checkout.
"""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from repo_copy import clean_env, copy_repo
from trajgen_ros.core.errors import PRESETS, parse_error_model, preset_info
from trajgen_ros.core.errors.model import TERMS
from trajgen_ros.core.errors.presets import load_presets, parse_presets, presets_file
from trajgen_ros.core.validation import InputError

REPO = Path(__file__).resolve().parents[1]
YAML_PATH = REPO / "trajgen_ros" / "core" / "errors" / "presets.yaml"
PYVER = f"python{sys.version_info.major}.{sys.version_info.minor}"

# --- verbatim from trajgen_ros/core/errors.py at 6a7f6b5 (comments left out) -------------
_A_IND = 0.05  # [deg] ADIS16495 axis-to-axis misalignment
_A_CON = 20.0 / 3.0  # [mrad] MPU-6000 cross-axis sensitivity +-2 % read as 3 sigma

ORIGINAL_PRESETS = {
    "navigation": {
        "gyro": {
            "turn_on_bias_deg_h": 0.0035,
            "bias_instability_deg_h": 0.003,
            "gm_tau_s": 3600.0,
            "arw_deg_rth": 0.002,
            "scale_factor_ppm": 5.0,
        },
        "accel": {
            "turn_on_bias_ug": 25.0,
            "bias_instability_ug": 5.0,
            "gm_tau_s": 3600.0,
            "vrw_ug_rthz": 5.0,
            "scale_factor_ppm": 100.0,
        },
    },
    "tactical": {
        "gyro": {
            "turn_on_bias_deg_h": 1.0,
            "bias_instability_deg_h": 1.0,
            "gm_tau_s": 1000.0,
            "arw_deg_rth": 0.125,
            "scale_factor_ppm": 150.0,
        },
        "accel": {
            "turn_on_bias_mg": 1.0,
            "bias_instability_ug": 100.0,
            "gm_tau_s": 1000.0,
            "vrw_m_s_rth": 0.0198,
            "scale_factor_ppm": 300.0,
        },
    },
    "industrial_mems": {
        "gyro": {
            "turn_on_bias_deg_h": 10.0,
            "bias_instability_deg_h": 0.8,
            "gm_tau_s": 100.0,
            "arw_deg_rth": 0.09,
            "misalignment_deg": [[0.0, 0.0, 0.0], [_A_IND, 0.0, 0.0], [-_A_IND, _A_IND, 0.0]],
            "range_deg_s": 125.0,
        },
        "accel": {
            "turn_on_bias_mg": 0.5,
            "bias_instability_ug": 3.2,
            "gm_tau_s": 100.0,
            "vrw_m_s_rth": 0.008,
            "misalignment_deg": [[0.0, 0.0, 0.0], [_A_IND, 0.0, 0.0], [-_A_IND, _A_IND, 0.0]],
            "range_g": 8.0,
        },
    },
    "consumer_mems": {
        "gyro": {
            "turn_on_bias_deg_s": 20.0 / 3.0,
            "bias_instability_deg_h": 10.0,
            "gm_tau_s": 100.0,
            "arw_deg_s_rthz": 0.005,
            "scale_factor_pct": 1.0,
            "misalignment_mrad": [[0.0, 0.0, 0.0], [_A_CON, 0.0, 0.0], [-_A_CON, _A_CON, 0.0]],
            "g_sensitivity_deg_s_g": 0.1,
            "range_deg_s": 2000.0,
        },
        "accel": {
            "turn_on_bias_mg": [50.0 / 3.0, 50.0 / 3.0, 80.0 / 3.0],
            "bias_instability_mg": 0.03,
            "gm_tau_s": 100.0,
            "vrw_ug_rthz": 400.0,
            "scale_factor_pct": 1.0,
            "misalignment_mrad": [[0.0, 0.0, 0.0], [_A_CON, 0.0, 0.0], [-_A_CON, _A_CON, 0.0]],
            "range_g": 16.0,
        },
    },
}
# ------------------------------------------------------------------------------------------


def _exact(a, b):
    """Equal values of the same types, floats bit for bit (0.1 != 0.1000000000000001)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_exact(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_exact, a, b))
    return type(a) is type(b) and float(a).hex() == float(b).hex()


def test_presets_file_holds_the_original_numbers_exactly():
    assert list(PRESETS) == list(ORIGINAL_PRESETS)
    for name, original in ORIGINAL_PRESETS.items():
        assert _exact(PRESETS[name], original), name


@pytest.mark.parametrize("name", list(ORIGINAL_PRESETS))
def test_preset_models_equal_the_models_of_the_original_numbers(name):
    ours = parse_error_model(name)
    theirs = parse_error_model(ORIGINAL_PRESETS[name])
    assert ours.name == name and theirs.name == "custom"
    for sensor in ("gyro", "accel"):
        for term in TERMS:
            a = getattr(getattr(ours, sensor), term)
            b = getattr(getattr(theirs, sensor), term)
            assert a.shape == b.shape and a.tobytes() == b.tobytes(), (sensor, term)
    assert ours.config == theirs.config
    # and the same draws from the same seed
    rng = np.random.default_rng(11)
    dth, dv = rng.normal(scale=1e-3, size=(500, 3)), rng.normal(scale=0.1, size=(500, 3))
    out_a = ours.apply(dth, dv, dt=0.01, rng=np.random.default_rng(5))
    out_b = theirs.apply(dth, dv, dt=0.01, rng=np.random.default_rng(5))
    assert all(x.tobytes() == y.tobytes() for x, y in zip(out_a, out_b))


def test_every_value_has_a_source():
    for name in PRESETS:
        info = preset_info(name)
        assert info.name == name and info.description and info.source
        for sensor in ("gyro", "accel"):
            assert list(info.sources[sensor]) == list(info.config[sensor])
            assert all(isinstance(s, str) and s.strip() for s in info.sources[sensor].values())
            # correlation times are not on datasheets: never cited to the preset's datasheet
            assert info.sources[sensor]["gm_tau_s"] != info.source, (name, sensor)
    with pytest.raises(InputError, match="^preset: unknown preset"):
        preset_info("ideal")


def _duplicate_keys(node, path="presets"):
    """Keys given twice in any mapping of a composed YAML node tree."""
    out = []
    if isinstance(node, yaml.MappingNode):
        keys = [k.value for k, _ in node.value]
        out += [f"{path}.{k}" for k in sorted({k for k in keys if keys.count(k) > 1})]
        for k, v in node.value:
            out += _duplicate_keys(v, f"{path}.{k.value}")
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            out += _duplicate_keys(v, f"{path}[{i}]")
    return out


def test_presets_file_has_no_duplicate_key():
    node = yaml.compose(YAML_PATH.read_text(encoding="utf-8"))
    assert isinstance(node, yaml.MappingNode) and len(node.value) == len(PRESETS)
    assert _duplicate_keys(node) == []
    # the check itself finds one
    assert _duplicate_keys(yaml.compose("a: {b: 1, b: 2}")) == ["presets.a.b"]


def _one(gyro, **extra):
    data = {"p": {"description": "d", "source": "datasheet", "gyro": gyro, "accel": {}}}
    data["p"].update(extra)
    return parse_presets(data)["p"]


def test_tolerance_is_read_as_three_sigma_and_sources_are_inherited_or_own():
    p = _one({"turn_on_bias_deg_s": {"tolerance_3sigma": [3.0, 6, 30.0]},
              "misalignment_mrad": {"tolerance_3sigma": [[0, 0, 0], [3, 0, 0], [-3, 3, 0]]},
              "arw_deg_rth": 0.1,
              "gm_tau_s": {"value": 50.0, "source": "assumed"}})
    assert p.config["gyro"] == {"turn_on_bias_deg_s": [1.0, 2.0, 10.0],
                                "misalignment_mrad": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0],
                                                      [-1.0, 1.0, 0.0]],
                                "arw_deg_rth": 0.1, "gm_tau_s": 50.0}
    assert p.sources["gyro"] == {"turn_on_bias_deg_s": "datasheet",
                                 "misalignment_mrad": "datasheet", "arw_deg_rth": "datasheet",
                                 "gm_tau_s": "assumed"}
    assert p.config["accel"] == {} and p.source == "datasheet"


def _p(gyro=None, **preset):
    """{"p": a preset with the given gyro section and top-level keys (None: drop the key)}."""
    data = {"description": "d", "source": "s", "gyro": {} if gyro is None else gyro, "accel": {}}
    data.update(preset)
    return {"p": {k: v for k, v in data.items() if v is not None}}


@pytest.mark.parametrize("data, field", [
    ([1, 2], "presets"),
    ({}, "presets"),
    ({"ideal": {}}, "presets"),
    ({"p": 3}, "presets.p"),
    (_p(description=None), "presets.p"),
    (_p(x=1), "presets.p"),
    (_p(source=" "), "presets.p.source"),
    (_p(gyro=[1]), "presets.p.gyro"),
    (_p({"bias_deg_h": {"value": 1, "tolerance_3sigma": 3}}), "presets.p.gyro.bias_deg_h"),
    (_p({"bias_deg_h": {"source": "x"}}), "presets.p.gyro.bias_deg_h"),
    (_p({"bias_deg_h": {"value": 1, "sourse": "x"}}), "presets.p.gyro.bias_deg_h"),
    (_p({"bias_deg_h": {"value": 1, "source": 7}}), "presets.p.gyro.bias_deg_h.source"),
    (_p({"bias_deg_h": {"tolerance_3sigma": [1, True]}}),
     "presets.p.gyro.bias_deg_h.tolerance_3sigma[1]"),
])
def test_malformed_presets_are_input_errors_naming_the_path(data, field):
    with pytest.raises(InputError) as err:
        parse_presets(data)
    assert err.value.field == field


def test_presets_text_is_loaded_like_the_file():
    assert load_presets(YAML_PATH.read_text(encoding="utf-8")) == {n: preset_info(n) for n in PRESETS}
    text = "p:\n  description: d\n  source: s\n  gyro: {arw_deg_rth: 0.1}\n  accel: {}\n"
    assert load_presets(text)["p"].config == {"gyro": {"arw_deg_rth": 0.1}, "accel": {}}
    with pytest.raises(InputError, match=r"^presets: YAML syntax error at line 2: mapping"):
        load_presets("p:\n  gyro: a: b\n")


_LAZY = r"""
import importlib.abc, sys
BLOCK = sys.argv[1] == "block"

class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "yaml":
            raise ImportError("yaml is blocked")
        return None

if BLOCK:
    sys.meta_path.insert(0, Blocker())
import trajgen_ros.core.errors as errors
assert "yaml" not in sys.modules
assert errors.parse_error_model("ideal").is_ideal
assert errors.parse_error_model({"gyro": {"bias_deg_h": 1.0}}).name == "custom"
assert "yaml" not in sys.modules
if BLOCK:
    try:
        errors.parse_error_model("tactical")
    except ImportError as exc:
        print("blocked:", exc)
else:
    assert errors.parse_error_model("tactical").name == "tactical"
    print("loaded:", "yaml" in sys.modules)
"""


@pytest.mark.parametrize("mode, expected", [("block", "blocked: yaml is blocked"),
                                            ("allow", "loaded: True")])
def test_yaml_is_imported_only_when_a_preset_is_used(mode, expected):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", _LAZY, mode], capture_output=True, text=True,
                          env=env, cwd=str(REPO), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == expected


# --- package data ------------------------------------------------------------------------

_SHOW = ("import json, trajgen_ros\n"
         "from trajgen_ros.core.errors import PRESETS\n"
         "from trajgen_ros.core.errors.presets import presets_file\n"
         "print(trajgen_ros.__file__)\n"
         "print(presets_file())\n"
         "print(json.dumps({k: PRESETS[k] for k in PRESETS}))\n")


def _expected_json():
    return json.loads(json.dumps({k: PRESETS[k] for k in PRESETS}))


def test_the_checkout_reads_its_own_file():
    assert Path(str(presets_file())) == YAML_PATH




def _pip(*args, cwd):
    # --ignore-installed: without it, `pip install --prefix` uninstalls the running
    # environment's own trajgen_ros (the editable install of the checkout) first
    if args[0] == "install":
        args = (*args, "--ignore-installed")
    proc = subprocess.run([sys.executable, "-m", "pip", *args, "--no-deps",
                           "--no-build-isolation", "--no-index", "--quiet"], env=clean_env(),
                          capture_output=True, text=True, timeout=300, cwd=str(cwd))
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _show(site_dir, cwd):
    """
    Run _SHOW with ``site_dir`` as the first site directory (its .pth files processed), then
    the environment's own (numpy, scipy, yaml): so the install under test is found before the
    checkout this environment may have installed in editable mode.
    """
    code = (f"import site; site.addsitedir({str(site_dir)!r})\n"
            "for d in site.getsitepackages():\n    site.addsitedir(d)\n" + _SHOW)
    proc = subprocess.run([sys.executable, "-S", "-c", code], env=clean_env(),
                          capture_output=True, text=True, timeout=60, cwd=str(cwd))
    assert proc.returncode == 0, proc.stderr
    pkg, yaml_file, presets = proc.stdout.strip().splitlines()[-3:]
    return Path(pkg), Path(yaml_file), json.loads(presets)


def test_wheel_ships_the_presets_file(tmp_path):
    src = copy_repo(tmp_path / "src")
    _pip("wheel", "-w", str(tmp_path / "dist"), "./src", cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("trajgen_ros-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        assert zf.read("trajgen_ros/core/errors/presets.yaml") == YAML_PATH.read_bytes()
    shutil.rmtree(src)                       # nothing may come from the source tree
    prefix = tmp_path / "prefix"
    _pip("install", "--prefix", str(prefix), str(wheel), cwd=tmp_path)
    site_dir = prefix / "lib" / PYVER / "site-packages"
    pkg, yaml_file, presets = _show(site_dir, tmp_path)
    assert pkg.is_relative_to(site_dir)
    assert yaml_file == site_dir / "trajgen_ros" / "core" / "errors" / "presets.yaml"
    assert presets == _expected_json()


def test_editable_install_reads_the_file_of_its_checkout(tmp_path):
    src = copy_repo(tmp_path / "src")
    prefix = tmp_path / "prefix"
    _pip("install", "--prefix", str(prefix), "-e", "./src", cwd=tmp_path)
    pkg, yaml_file, presets = _show(prefix / "lib" / PYVER / "site-packages", tmp_path)
    assert pkg.is_relative_to(src)
    assert yaml_file == src / "trajgen_ros" / "core" / "errors" / "presets.yaml"
    assert presets == _expected_json()


def test_colcon_install_ships_the_presets_file(tmp_path):
    """``colcon build`` (ament_python, not symlinked): the file is in the install space."""
    copy_repo(tmp_path / "src" / "trajgen_ros")
    exe = Path(sys.executable).with_name("colcon")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "colcon"]
    proc = subprocess.run(cmd + ["--log-base", str(tmp_path / "log"), "build",
                                 "--base-paths", str(tmp_path / "src"),
                                 "--build-base", str(tmp_path / "build"),
                                 "--install-base", str(tmp_path / "install")],
                          cwd=str(tmp_path), env=clean_env(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    shutil.rmtree(tmp_path / "src")
    site_dir = tmp_path / "install" / "trajgen_ros" / "lib" / PYVER / "site-packages"
    pkg, yaml_file, presets = _show(site_dir, tmp_path)
    assert pkg.is_relative_to(site_dir)
    assert yaml_file == site_dir / "trajgen_ros" / "core" / "errors" / "presets.yaml"
    assert yaml_file.read_bytes() == YAML_PATH.read_bytes()
    assert presets == _expected_json()
