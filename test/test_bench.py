"""
The benchmark script runs end to end and reports well-formed results.

No timing assertion here: speed is what ``python -m benchmarks`` prints, as ratios
against baselines measured in the same run; a timed unit test would be flaky on a shared
machine.  What is asserted is deterministic: every row has positive finite numbers, the
ratio is the documented quotient, the JSON parses, and the fairness checks hold (the
baseline encoder's bytes equal ours, both bags hold the same messages, the baseline INS
agrees with run_ins, the exact increments are more accurate than the sampled ones).
"""

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:           # benchmarks/ is a folder of the checkout, not installed
    sys.path.insert(0, str(REPO))

from benchmarks import bench  # noqa: E402

SECTIONS = {"encode", "bag", "imu", "ins", "generate", "montecarlo", "live"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One ``--quick`` run for the whole module."""
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    import io
    from contextlib import redirect_stdout
    buf = io.StringIO()
    with redirect_stdout(buf):
        status = bench.main(["--quick", "--json", str(out)])
    return {"status": status, "stdout": buf.getvalue(), "json": out}


def test_quick_run_succeeds_and_json_parses(quick_run):
    assert quick_run["status"] == 0, quick_run["stdout"]
    doc = json.loads(quick_run["json"].read_text(encoding="utf-8"))
    assert doc["quick"] is True
    assert doc["rows"], "no rows"
    assert {r["section"] for r in doc["rows"]} == SECTIONS


def test_every_row_positive_finite_and_ratio_is_the_documented_quotient(quick_run):
    doc = json.loads(quick_run["json"].read_text(encoding="utf-8"))
    for r in doc["rows"]:
        for key in ("ours", "baseline", "ratio"):
            assert isinstance(r[key], float) and math.isfinite(r[key]) and r[key] > 0, (r, key)
        assert r["unit"] and r["name"]
        expected = r["ours"] / r["baseline"] if r["higher_is_better"] else r["baseline"] / r["ours"]
        assert r["ratio"] == pytest.approx(expected, rel=1e-12), r


def test_fairness_and_agreement_checks_hold(quick_run):
    doc = json.loads(quick_run["json"].read_text(encoding="utf-8"))
    checks = doc["checks"]
    assert set(checks) == {"encode_bytes_identical", "bag_contents_identical",
                           "imu_exact_more_accurate", "ins_agrees_with_baseline",
                           "live_time_scale_0_lossless", "ins_compiled_agrees_with_python",
                           "montecarlo_runs_match_baseline"}
    for name, c in checks.items():
        assert c["ok"] is True, (name, c)
    assert checks["encode_bytes_identical"]["mismatches"] == 0
    assert checks["encode_bytes_identical"]["messages_compared"] > 0
    ins = checks["ins_agrees_with_baseline"]
    assert ins["max_attitude_diff_rad"] <= bench.INS_AGREEMENT
    assert ins["max_velocity_diff_mps"] <= bench.INS_AGREEMENT


def test_table_printed_with_its_columns(quick_run):
    out = quick_run["stdout"]
    header = next(line for line in out.splitlines() if line.startswith("name"))
    assert header.split() == ["name", "ours", "baseline", "ratio", "unit"]
    doc = json.loads(quick_run["json"].read_text(encoding="utf-8"))
    for r in doc["rows"]:
        assert r["name"] in out


def test_the_run_did_not_load_rclpy(tmp_path):
    """A --quick run in a fresh interpreter, where rclpy is not imported yet, leaves it so."""
    code = textwrap.dedent(f"""
        import importlib, sys
        assert "rclpy" not in sys.modules
        bench = importlib.import_module({bench.__name__!r})
        status = bench.main(["--quick", "--json", sys.argv[1]])
        print("rclpy loaded:", "rclpy" in sys.modules)
        sys.exit(status)
    """)
    root = Path(bench.__file__).resolve().parents[bench.__name__.count(".")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root)] + [
        p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "bench.json")],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "rclpy loaded: False" in proc.stdout, proc.stdout


def test_bench_imports_with_rclpy_unavailable():
    """The bench needs core and io only: it imports with rclpy made unimportable."""
    code = textwrap.dedent("""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "rclpy" or name.startswith("rclpy."):
                    raise ImportError("rclpy blocked")
        sys.meta_path.insert(0, Block())
        import benchmarks.bench
        assert "rclpy" not in sys.modules
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60, cwd=str(REPO))


def test_unwritable_json_path_fails_before_running(tmp_path, capsys):
    missing = tmp_path / "no_such_dir" / "out.json"
    assert bench.main(["--quick", "--json", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("trajgen bench: error: json: ")
    # the path is named (its middle elided when it is long: an echo is at most 80 characters)
    assert str(missing) in err or ("..." in err and "no_such_dir/out.json'" in err)
    assert bench.main(["--quick", "--json", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_row_ratio_direction():
    fast = bench.Row("x", "rate", 10.0, 2.0, "msg/s", True)
    cheap = bench.Row("x", "cost", 2.0, 10.0, "us", False)
    assert fast.ratio == 5.0 and cheap.ratio == 5.0
    assert bench.Row("x", "cost", 10.0, 2.0, "us", False).ratio == 0.2


def test_the_readme_command_starts_from_the_checkout():
    """``python -m benchmarks`` (README, Benchmarks) resolves in the checkout: its usage line."""
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--help"], cwd=str(REPO),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: python -m benchmarks [-h] [--quick] [--json FILE]")
