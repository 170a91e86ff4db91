"""
Packaging: package.xml / setup.py / setup.cfg agree; ``colcon build`` installs every console
script where ``ros2 run`` looks for it and ships the config; a wheel install ships the config
too; ``trajgen_ros.config`` finds it in every layout and resolves scenario names.

The colcon build runs once per session (module fixture) on a copy of the repository, with
build, install and log folders in a temporary directory: the checkout is never written to.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import trajgen_ros
from repo_copy import clean_env, copy_repo
from trajgen_ros import config
from trajgen_ros.core.validation import InputError

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "trajgen_ros"
EXECUTABLES = ["trajgen", "generator", "ins", "recorder", "player"]
PYVER = f"python{sys.version_info.major}.{sys.version_info.minor}"




def _shipped_scenarios():
    return sorted(p.name for p in (REPO / "config" / "scenarios").glob("*.yaml"))


# --- static metadata ---------------------------------------------------------------

def test_package_xml_is_format_3_ament_python_with_the_dependencies():
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(REPO / "package.xml"))   # validates the format-3 schema rules
    assert pkg.package_format == 3 and pkg.name == PACKAGE
    assert pkg.get_build_type() == "ament_python"
    exec_deps = {d.name for d in pkg.exec_depends}
    assert {"rclpy", "sensor_msgs", "nav_msgs", "geometry_msgs", "rosgraph_msgs", "tf2_msgs",
            "python3-numpy", "python3-scipy", "python3-yaml"} <= exec_deps
    assert "python3-pytest" in {d.name for d in pkg.test_depends}
    # one version everywhere
    assert pkg.version == trajgen_ros.__version__


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    text = (REPO / "setup.cfg").read_text()
    assert re.search(r"\[develop\]\s*\nscript_dir\s*=\s*\$base/lib/trajgen_ros", text)
    assert re.search(r"\[install\]\s*\ninstall_scripts\s*=\s*\$base/lib/trajgen_ros", text)
    assert (REPO / "resource" / PACKAGE).is_file()


# --- config lookup -----------------------------------------------------------------

def test_config_dir_of_the_checkout_and_scenario_resolution(tmp_path):
    assert config.config_dir() == REPO / "config"
    names = config.shipped_scenarios()
    assert names == [n[:-5] for n in _shipped_scenarios()] and "default" in names
    by_name = config.scenario_path("default")
    assert by_name == REPO / "config" / "scenarios" / "default.yaml"
    assert config.scenario_path("default.yaml") == by_name
    own = tmp_path / "mine.yaml"
    own.write_text("x: 1\n")
    assert config.scenario_path(str(own)) == own
    assert config.scenario_path(own) == own


@pytest.mark.parametrize("bad", ["no_such_scenario", "dir/no_such.yaml", "", "   ", 3, None])
def test_unknown_scenario_is_an_input_error_listing_the_shipped_ones(bad):
    with pytest.raises(InputError) as err:
        config.scenario_path(bad)
    assert err.value.field == "scenario"
    if isinstance(bad, str) and bad.strip():
        assert "shipped: " in str(err.value) and "default" in str(err.value)
        assert err.value.value == bad


def test_scenario_directory_is_not_a_scenario(tmp_path):
    with pytest.raises(InputError, match="scenario: must be a scenario file; it is a directory"):
        config.scenario_path(str(tmp_path))


# --- builds ------------------------------------------------------------------------

def _colcon():
    exe = Path(sys.executable).with_name("colcon")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "colcon"]


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    """``colcon build`` of a copy of the checkout; returns the package's install prefix."""
    ws = tmp_path_factory.mktemp("colcon_ws")
    copy_repo(ws / "src" / PACKAGE)
    cmd = _colcon() + ["--log-base", str(ws / "log"), "build",
                       "--base-paths", str(ws / "src"),
                       "--build-base", str(ws / "build"), "--install-base", str(ws / "install")]
    proc = subprocess.run(cmd, cwd=str(ws), env=clean_env(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / "install" / PACKAGE


def _installed_env(prefix):
    """What ``source install/setup.bash`` sets for this package."""
    return clean_env(AMENT_PREFIX_PATH=prefix,
                      PYTHONPATH=prefix / "lib" / PYVER / "site-packages")


def _ros2_run_path(prefix, exe):
    """Resolve ``ros2 run trajgen_ros <exe>`` exactly as ros2run does (ament index lookup)."""
    code = ("import os, sys\n"
            "from ament_index_python.packages import get_package_prefix\n"
            f"d = os.path.join(get_package_prefix({PACKAGE!r}), 'lib', {PACKAGE!r})\n"
            f"p = os.path.join(d, {exe!r})\n"
            "assert os.path.isfile(p) and os.access(p, os.X_OK), p\n"
            "print(p)\n")
    proc = subprocess.run([sys.executable, "-c", code], env=_installed_env(prefix),
                          capture_output=True, text=True, timeout=60, cwd=str(prefix))
    assert proc.returncode == 0, proc.stderr
    return Path(proc.stdout.strip().splitlines()[-1])


def test_colcon_installs_package_marker_and_data(colcon_install):
    share = colcon_install / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").read_text() == (REPO / "package.xml").read_text()
    assert sorted(p.name for p in (share / PACKAGE / "config" / "scenarios").glob("*.yaml")) \
        == _shipped_scenarios()
    assert sorted(p.name for p in (share / PACKAGE / "config").glob("*.yaml")) \
        == sorted(p.name for p in (REPO / "config").glob("*.yaml"))


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_colcon_executable_resolves_like_ros2_run_and_starts(colcon_install, exe, tmp_path):
    path = _ros2_run_path(colcon_install, exe)
    assert path == colcon_install / "lib" / PACKAGE / exe
    # `--help` prints usage and exits 0 at once (a node must not start spinning or recording)
    proc = subprocess.run([str(path), "--help"], env=_installed_env(colcon_install),
                          capture_output=True, text=True, timeout=30, cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip(), proc.stderr
    assert list(tmp_path.iterdir()) == []                 # and writes nothing


_WHERE = ("import trajgen_ros, trajgen_ros.config as c\n"
          "print(trajgen_ros.__file__)\n"
          "print(c.config_dir())\n"
          "print(c.scenario_path('default'))\n")


@pytest.mark.parametrize("with_ament", [True, False])
def test_config_dir_from_the_colcon_install(colcon_install, with_ament):
    env = _installed_env(colcon_install)
    if not with_ament:
        del env["AMENT_PREFIX_PATH"]
    proc = subprocess.run([sys.executable, "-c", _WHERE], env=env, capture_output=True,
                          text=True, timeout=60, cwd=str(colcon_install))
    assert proc.returncode == 0, proc.stderr
    pkg_file, cfg, default = proc.stdout.strip().splitlines()[-3:]
    assert Path(pkg_file).is_relative_to(colcon_install)      # the installed copy, not the repo
    assert Path(cfg) == colcon_install / "share" / PACKAGE / "config"
    assert Path(default) == Path(cfg) / "scenarios" / "default.yaml"


def test_wheel_install_ships_scripts_and_config(tmp_path):
    """``pip install .`` (a wheel, non-editable): data files land under <prefix>/share."""
    src = copy_repo(tmp_path / "src")
    prefix = tmp_path / "prefix"
    # --ignore-installed: without it, `pip install --prefix` uninstalls the running
    # environment's own trajgen_ros (the editable install of the checkout) first
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps",
                           "--no-build-isolation", "--no-index", "--quiet", "--ignore-installed",
                           "--prefix", str(prefix), str(src)],
                          env=clean_env(), capture_output=True, text=True, timeout=300,
                          cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for exe in EXECUTABLES:
        assert (prefix / "bin" / exe).is_file()
    site = prefix / "lib" / PYVER / "site-packages"
    proc = subprocess.run([sys.executable, "-c", _WHERE], env=clean_env(PYTHONPATH=site),
                          capture_output=True, text=True, timeout=60, cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    pkg_file, cfg, _ = proc.stdout.strip().splitlines()[-3:]
    assert Path(pkg_file).is_relative_to(site)
    assert Path(cfg) == prefix / "share" / PACKAGE / "config"
    assert sorted(p.name for p in (Path(cfg) / "scenarios").glob("*.yaml")) \
        == _shipped_scenarios()


def test_wheel_ships_the_package_and_no_benchmark_code(tmp_path):
    """
    ``pip install .`` installs the wheel: it holds every module of ``trajgen_ros`` (with the
    applications under ``trajgen_ros/apps``) and nothing of the ``benchmarks`` folder.
    """
    import zipfile
    src = copy_repo(tmp_path / "src")
    out = tmp_path / "wheel"
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                           "--no-build-isolation", "--no-index", "--quiet", "-w", str(out),
                           str(src)],
                          env=clean_env(), capture_output=True, text=True, timeout=300,
                          cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    wheels = list(out.glob(f"{PACKAGE}-*.whl"))
    assert len(wheels) == 1, wheels
    names = zipfile.ZipFile(wheels[0]).namelist()
    modules = {n for n in names if n.endswith(".py")}
    expected = {str(p.relative_to(REPO)) for p in (REPO / PACKAGE).rglob("*.py")}
    assert modules == expected                 # every module of the package, nothing else
    assert f"{PACKAGE}/apps/cli.py" in modules and f"{PACKAGE}/apps/paper/runner.py" in modules
    assert (REPO / "benchmarks" / "bench.py").is_file()     # the folder exists in the checkout
    assert [n for n in names if n.split("/")[0] == "benchmarks" or "bench" in n.split("/")[-1]] \
        == []
    entry = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "trajgen = trajgen_ros.apps.cli:main" in zipfile.ZipFile(wheels[0]).read(entry).decode()


def test_colcon_installed_generator_plays_and_rejects_bad_parameters(colcon_install, tmp_path):
    """The installed node really runs: a 2 s scenario at 50x exits 0; time_scale -1 exits 2."""
    scen = tmp_path / "tiny.yaml"
    scen.write_text("imu_rate_hz: 50\nsegments:\n  - {type: accelerate, duration_s: 2.0, accel_mps2: 1.0}\n")
    path = _ros2_run_path(colcon_install, "generator")
    env = _installed_env(colcon_install)
    env.update(ROS_DOMAIN_ID=str(150 + os.getpid() % 50), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    ok = subprocess.run([str(path), "--ros-args", "-p", f"scenario:={scen}", "-p", "time_scale:=50.0"],
                        env=env, capture_output=True, text=True, timeout=120, cwd=str(tmp_path))
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "done" in ok.stdout + ok.stderr
    bad = subprocess.run([str(path), "--ros-args", "-p", f"scenario:={scen}", "-p", "time_scale:=-1.0"],
                         env=env, capture_output=True, text=True, timeout=120, cwd=str(tmp_path))
    assert bad.returncode == 2 and "time_scale" in bad.stdout + bad.stderr
    assert "Traceback" not in bad.stdout + bad.stderr


def test_colcon_installed_player_plays_a_bag_and_rejects_bad_parameters(colcon_install, tmp_path):
    """``ros2 run trajgen_ros player -p bag:=PATH`` from the install: a 2 s bag at 50x exits 0
    having played every message; a negative rate exits 2 with one line."""
    from trajgen_ros.apps import cli
    scen = tmp_path / "tiny.yaml"
    scen.write_text("imu_rate_hz: 50\nsegments:\n  - {type: accelerate, duration_s: 2.0, accel_mps2: 1.0}\n")
    bag = tmp_path / "bag"
    assert cli.main(["generate", str(scen), "-o", str(bag)]) == 0
    path = _ros2_run_path(colcon_install, "player")
    env = _installed_env(colcon_install)
    env.update(ROS_DOMAIN_ID=str(150 + (os.getpid() + 7) % 50),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    ok = subprocess.run([str(path), "--ros-args", "-p", f"bag:={bag}", "-p", "rate:=50.0",
                         "-p", "discovery_s:=0.0"],
                        env=env, capture_output=True, text=True, timeout=120, cwd=str(tmp_path))
    out = ok.stdout + ok.stderr
    assert ok.returncode == 0, out
    from trajgen_ros.io.bag import read_raw
    total = sum(len(e) for e in read_raw(bag).values())
    assert total > 300 and f"done: {total} messages" in out, out      # every message of it
    bad = subprocess.run([str(path), "--ros-args", "-p", f"bag:={bag}", "-p", "rate:=-1.0"],
                         env=env, capture_output=True, text=True, timeout=120, cwd=str(tmp_path))
    out = bad.stdout + bad.stderr
    assert bad.returncode == 2 and "rate: must be >= 0, got -1.0" in out, out
    assert "Traceback" not in out and len([x for x in out.splitlines() if "[ERROR]" in x]) == 1


def test_editable_pip_install_puts_the_scripts_in_bin(tmp_path):
    """
    README line 1 runs ``.venv/bin/trajgen`` after ``pip install -e``: the console scripts must
    land in the venv's bin/.  Without pyproject.toml, pip runs ``setup.py develop`` whenever
    ``wheel`` is installed (as it is once the test extra is: line 2, then line 1 on the same
    venv), which obeys setup.cfg's [develop] script_dir, meant for colcon, and puts the scripts
    in <prefix>/lib/trajgen_ros -- and line 1 fails.
    """
    import venv
    root = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(root)
    work = tmp_path / "src"
    copy_repo(work)
    pre = subprocess.run([str(root / "bin" / "pip"), "install", "-q", "wheel"], env=clean_env(),
                         capture_output=True, text=True, timeout=300)
    assert pre.returncode == 0, pre.stdout + pre.stderr
    proc = subprocess.run([str(root / "bin" / "pip"), "install", "-q", "--no-deps", "-e", str(work)],
                          env=clean_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for exe in EXECUTABLES:
        assert (root / "bin" / exe).is_file(), f"{exe} not in bin/"
        assert not (root / "lib" / PACKAGE / exe).exists()
