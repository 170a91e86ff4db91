"""
Shared test fixtures and helpers, and the markers of what each test needs.

Every test gets exactly one of the markers ``core`` (numpy and scipy only), ``io`` (rosbags as
well) or ``ros`` (rclpy), registered in ``pytest.ini``: from :data:`NEEDS` if its module or
test is listed there (its needs come through a subprocess), else from what its module imports
(:func:`module_needs`); and ``slow`` if it is listed in :data:`SLOW`.  With ``-m``, a module
none of whose tests can match is not even imported, so ``pytest -m core`` runs with rclpy and
rosbags absent (test_core_isolation proves it).  The ROS helpers are in ``ros_helpers.py``.
"""

import ast
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

SCENARIOS = REPO / "config" / "scenarios"
PAPER_TABLES = [f"paper_table{i}" for i in range(1, 9)]


def traj_of(segments, **kw):
    """The truth of an inline scenario at 45 deg N, 10 deg E, 100 m (kw: top-level keys)."""
    from trajgen_ros.core.scenario import parse_scenario
    from trajgen_ros.core.trajectory import Trajectory
    data = {"origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0}, "segments": segments}
    data.update(kw)
    return Trajectory(parse_scenario(data))


@pytest.fixture
def scenario_dict():
    """A small valid scenario mapping that tests mutate."""
    return {
        "origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0},
        "imu_rate_hz": 100,
        "segments": [
            {"type": "accelerate", "duration_s": 2.0, "accel_mps2": 1.0},
            {"type": "turn", "bank_deg": 20, "roll_rate_dps": 10, "heading_change_deg": 30},
            {"type": "pitch", "pitch_deg": 5, "pitch_rate_dps": 5, "climb_duration_s": 1.0},
            {"type": "coning", "duration_s": 2.0, "cone_angle_deg": 1.0, "frequency_hz": 1.0},
        ],
    }


# --- markers: what a test needs --------------------------------------------------------------

#: Layers in order: a test needs the highest layer any of its imports needs.
LAYERS = ("core", "io", "ros")
#: Top-level imports that need rclpy (ROS message packages come with it).
ROS_IMPORTS = {"rclpy", "ros_helpers", "sensor_msgs", "geometry_msgs", "nav_msgs", "std_msgs",
               "rosgraph_msgs", "tf2_msgs", "builtin_interfaces", "launch", "launch_ros"}
#: Top-level imports that need rosbags (the benchmarks write bags with it).
IO_IMPORTS = {"rosbags", "benchmarks", "bench"}
#: Parts of trajgen_ros that import with rclpy and rosbags absent.
CORE_PACKAGES = ("trajgen_ros.core", "trajgen_ros.config")
#: Modules or single tests whose needs come through a subprocess, not an import.
NEEDS = {
    "test_core_isolation.py": "io",      # its probes import trajgen_ros.io in a subprocess
    "test_packaging.py": "ros",          # colcon builds; the installed nodes run
    "test_error_presets.py::test_colcon_install_ships_the_presets_file": "ros",
}
#: Single tests (or modules) that take more than about 10 s on a loaded two-core machine.
SLOW = {
    "test_inputs_bounds.py::test_ten_thousand_segments_of_a_millisecond_are_announced":
        "10000 pieces",
    "test_core_isolation.py::test_pytest_m_core_runs_without_rclpy_and_rosbags": "core tests",
    "test_imu.py::test_exact_increments_reproduce_truth_at_1khz": "1 kHz quadrature",
    "test_imu.py::test_quadrature_converged": "quadrature",
    "test_strapdown.py::test_stationary_one_hour_45_deg": "an hour at 100 Hz",
    "test_ins_stream.py::test_ins_and_compare_memory_does_not_grow_with_the_bag":
        "five trajgen processes, 100 000 samples",
    "test_packaging.py::test_editable_pip_install_puts_the_scripts_in_bin": "a venv",
    "test_ros_demo.py::test_demo_default_scenario_end_to_end": "three node processes",
    "test_ros_generator.py::test_time_scale_paces_simulation_time": "real-time pacing",
    "test_ros_recorder.py::test_sim_time_recorder_closes_by_itself_when_the_generator_leaves":
        "waits for the publishers to leave",
}


def _imported_names(tree):
    """Absolute dotted names a module imports (``from a import b`` gives ``a.b``)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield from (f"{node.module}.{a.name}" for a in node.names)


def _layer_of_import(name):
    top = name.split(".")[0]
    if top in ROS_IMPORTS or name.startswith("trajgen_ros.ros"):
        return "ros"
    if top in IO_IMPORTS:
        return "io"
    if top == "trajgen_ros" and name != "trajgen_ros" and not name.startswith(CORE_PACKAGES):
        return "io"            # trajgen_ros.io and the applications above it
    return "core"


def module_needs(path):
    """``core``, ``io`` or ``ros``: the highest layer that the imports of a test module need."""
    path = Path(path)
    if path.name.startswith("test_ros_"):
        return "ros"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return max((_layer_of_import(n) for n in _imported_names(tree)), key=LAYERS.index,
               default="core")


def _listed(table, path, name=None):
    """The entry of ``table`` for a module (``file.py``) or a test (``file.py::name``)."""
    if name is not None and f"{path.name}::{name}" in table:
        return table[f"{path.name}::{name}"]
    return table.get(path.name)


def _could_match(expr, path):
    """
    False when no test of the module at ``path`` can match the ``-m`` expression: each
    test has one layer marker (the module's or a listed one) and may or may not be ``slow``.
    """
    try:
        from _pytest.mark.expression import Expression
        compiled = Expression.compile(expr)
    except (ImportError, SyntaxError, ValueError, pytest.UsageError):
        return True        # pytest without this class, or an expression pytest will report
    if not set(compiled.idents()) <= set(LAYERS) | {"slow"}:
        return True        # other markers: pytest decides test by test
    prefix = path.name + "::"
    layers = {NEEDS.get(path.name) or module_needs(path)}
    layers |= {v for k, v in NEEDS.items() if k.startswith(prefix)}
    return any(compiled.evaluate(lambda name, **kw: name in (layer, "slow" if slow else ""))
               for layer in layers for slow in (False, True))


def pytest_ignore_collect(collection_path, config):
    """With ``-m``: skip importing a test module none of whose tests could be selected."""
    expr = config.getoption("markexpr", "")
    path = Path(collection_path)
    if (expr and path.suffix == ".py" and path.name.startswith("test_")
            and path.parent == Path(__file__).parent and not _could_match(expr, path)):
        return True
    return None


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark every test with its layer (and ``slow``) before ``-m`` selects."""
    layers = {}
    for item in items:
        path = Path(item.path)
        name = getattr(item, "originalname", item.name)
        if path not in layers:
            layers[path] = NEEDS.get(path.name) or module_needs(path)
        item.add_marker(getattr(pytest.mark, _listed(NEEDS, path, name) or layers[path]))
        if _listed(SLOW, path, name):
            item.add_marker(pytest.mark.slow)


def pytest_terminal_summary(terminalreporter):
    """Print how many cases each property-based surface tried (test_fuzz, test_scenario)."""
    from fuzz_counts import CASES
    if CASES:
        terminalreporter.write_line("property-based cases tried: " + ", ".join(
            f"{k} {v}" for k, v in sorted(CASES.items())))
