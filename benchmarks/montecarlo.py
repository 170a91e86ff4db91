"""
Monte Carlo throughput: runs per minute of ``trajgen montecarlo`` on an hour at 100 Hz with the
tactical preset.

The scenario: the default scenario's motion (``--quick``: its quick subset) followed by a hold
to one hour (``--quick``: to 2 minutes, the runs per minute scaled to the hour: a run's cost is
linear in its length).  ``ours``: :func:`trajgen_ros.apps.montecarlo.run` with one worker process
per CPU, the ideal increments generated once, the whole call timed (setup included, figures
off).  ``baseline``: the straightforward loop in one process, each run generating its ideal
increments again, then the same error model, INS (three_sample) and errors.  The baseline's
runs use the campaign's generators (``run_rng``), so their final errors must equal the
campaign's rows bit for bit (a check).
"""

import csv
import io
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import Row, bench_scenario, bench_scenario_data
from trajgen_ros.apps import montecarlo
from trajgen_ros.apps.montecarlo.runs import NAMES, component_matrix, run_rng
from trajgen_ros.core.errors import parse_error_model
from trajgen_ros.core.evaluate import errors
from trajgen_ros.core.generate import generate
from trajgen_ros.core.samples import ImuSamples
from trajgen_ros.core.strapdown import run_ins
from trajgen_ros.core.trajectory import Trajectory

HOUR_S = 3600.0
QUICK_SPAN_S = 120.0
RATE_HZ = 100.0
ALGORITHM = "three_sample"
SEED = 1


def _scenario_file(quick, folder):
    """The bench scenario as a YAML file (the campaign identity hashes a file)."""
    import yaml

    sc, label, _ = bench_scenario(quick)
    span = QUICK_SPAN_S if quick else HOUR_S
    pad = span - Trajectory(sc).duration
    data, _ = bench_scenario_data(quick)
    data["segments"].append({"type": "hold", "duration_s": float(pad)})
    data["name"] = "bench_montecarlo"
    data["imu_rate_hz"] = RATE_HZ
    data["truth_rate_hz"] = RATE_HZ
    data["imu_errors"] = "tactical"
    path = Path(folder) / "bench_montecarlo.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path, span, label


def _baseline_run(path, index):
    """One run the straightforward way: generate again, errors, INS, final error components."""
    from trajgen_ros.config import load_scenario
    sc = load_scenario(str(path))
    gen = generate(sc, ideal=True)
    model = parse_error_model(sc.imu_errors)
    ideal = gen.ideal_imu
    dth, dv = model.apply(ideal.dtheta, ideal.dv, dt=ideal.dt, rng=run_rng(SEED, index))
    res = run_ins(ImuSamples(t=ideal.t, dt=ideal.dt, dtheta=dth, dv=dv), initial=gen.truth,
                  algorithm=ALGORITHM, gravity_model=sc.gravity_model, earth_rate=sc.earth_rate)
    return component_matrix(errors(res.states, gen.truth))[-1]


def bench_montecarlo(quick, rows, checks):
    """The row ``montecarlo``: runs per minute, 1 h at 100 Hz, tactical preset."""
    n_runs = 12 if quick else 8
    n_base = 2
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="trajgen_bench_mc_") as tmp:
        path, span, label = _scenario_file(quick, tmp)
        out = Path(tmp) / "campaign"
        t0 = time.perf_counter()
        status = montecarlo.run(str(path), runs=n_runs, algorithm=ALGORITHM, output=out,
                                workers=workers, seed=SEED, plots=False, out=io.StringIO(),
                                err_out=io.StringIO())
        t_ours = time.perf_counter() - t0
        with open(out / "runs.csv", newline="") as fh:
            table = list(csv.DictReader(fh))
        t0 = time.perf_counter()
        base = [_baseline_run(path, i) for i in range(n_base)]
        t_base = time.perf_counter() - t0
    scale = span / HOUR_S                   # runs of `span` -> runs of one hour
    ours = n_runs / t_ours * 60.0 * scale
    baseline = n_base / t_base * 60.0 * scale
    ours_final = [np.array([float(table[i][f"{n}_final"]) for n in NAMES]) for i in range(n_base)]
    same = status == 0 and all(np.array_equal(a, b) for a, b in zip(ours_final, base))
    checks["montecarlo_runs_match_baseline"] = {
        "ok": bool(same), "runs_compared": n_base, "status": status,
        "max_diff": float(max(np.max(np.abs(a - b)) for a, b in zip(ours_final, base)))}
    rows.append(Row("montecarlo", "Monte Carlo, 1 h at 100 Hz, tactical", ours, baseline,
                    "runs/min", True,
                    f"{n_runs} runs of {span:g} s ({label} + hold) with {workers} worker "
                    f"process(es), setup included, scaled to 1 h; baseline: generate + errors + "
                    f"INS per run in one process ({n_base} runs)"))
