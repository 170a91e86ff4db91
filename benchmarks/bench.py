"""
Benchmarks, each against a baseline measured in the same run on the same data.

Run ``python -m benchmarks [--quick] [--json FILE]`` in a checkout (this folder is not part
of the installed package).  Every row compares the package's way of doing one job ("ours")
with the straightforward way ("baseline") on the same input, timed in the same process a
moment apart, so the **ratio** is the result; the absolute numbers only describe this machine
at this moment.

``ratio`` is always "how many times better ours is": ``ours / baseline`` for rates
(higher is better), ``baseline / ours`` for costs and errors (lower is better).  A ratio
below 1 means ours costs more -- the exact IMU increments do, on purpose, and the table
shows what that buys.

Rows
----
1. encode: ``io.messages.encode_truth`` + ``encode_imu`` (vectorized CDR) against building
   the same messages as rosbags typestore dataclasses and ``serialize_cdr`` one by one.  The
   baseline gets every field value precomputed (untimed) while ours includes the frame
   algebra from NavStates, so the ratio is conservative.  Every baseline message is checked
   byte for byte against ours.
2. bag write (mcap): encode + ``io.bag.write_bag`` against a plain rosbags ``Writer`` loop
   that builds and serializes each message before writing it, in the same time order (the
   order precomputed, untimed), with the same offered-QoS metadata; and the write alone from
   the same pre-serialized bytes (ratio about 1: the speed is in the encoding, not in the
   writer).  Both bags are read back and compared message for message.
3. IMU synthesis: ``core.imu.exact_increments_rfu`` (Chebyshev cells) against the
   traditional sampled method (rate times period) in cost, and both against a 64-point
   Gauss-Legendre reference on panels four times shorter in accuracy (RMS error over the
   stream relative to the RMS increment; the worst sample is in the checks -- the sampled
   method's worst is at the rate steps between segments); and downstream, the attitude and
   velocity error of the reference INS (three_sample) fed each kind of data, against the
   truth.  The reference checks the quadrature, not the integrand (same
   ``Trajectory.rates_and_force``; ``test/test_imu.py`` checks that against the truth).
4. strapdown INS: ``core.strapdown.run_ins`` (three_sample) against a per-update numpy
   implementation of the same mechanization (:func:`benchmarks.baselines.baseline_ins`: no
   vectorized pre-compensation, numpy vectors and quaternions per update); the two must
   agree (attitude, velocity to 1e-9).
5. generate: ``core.generate.generate`` on ``config/scenarios/default.yaml`` at 100 Hz and
   1 kHz (samples/s) against the same call with ``inversion="traditional"``.

6. throughput (:mod:`benchmarks.throughput`): the INS per algorithm on an hour of 1 kHz data,
   compiled loop against the same steps in Python; generation per segment type at 1 kHz.
7. montecarlo (:mod:`benchmarks.montecarlo`): ``trajgen montecarlo`` runs per minute on an hour
   at 100 Hz with the tactical preset (the ideal increments generated once, one worker process
   per CPU) against a loop that generates each run again in one process; the runs' final
   errors must be equal bit for bit.
8. peers (:mod:`benchmarks.peers`, the ``bench`` extra): generation per segment type against
   inu ``mech_inv`` (forward-Euler rates, not exact) and pyins ``generate_imu``, the INS per
   algorithm against pyins ``Integrator``; pyins is not on PyPI, its rows are skipped with
   the line that installs it.
9. scaling (:mod:`benchmarks.scaling`): peak RSS and time of ``trajgen generate --ideal``,
   ``ins`` and ``compare`` at durations spanning 16x, with the fitted growth exponents; e2e:
   ``trajgen generate`` at 1 kHz to mcap against rosbags writing as many pre-serialized
   messages.
10. startup (:mod:`benchmarks.startup`): the generator node's first message at a subscriber
    after its process starts, a short and a 16x longer scenario.
11. live: the generator at ``time_scale: 0`` against the fastest fixed time scale that the same
    subscribers (recorder and ins node, as processes) follow without loss
    (:mod:`benchmarks.live`); skipped with a message without rclpy.

``--only GROUPS`` runs some row groups (:data:`GROUPS`).  ``--quick`` runs a short subset of
the default scenario (one segment of each dynamic motion type, 3 s each) and shorter scaling,
end-to-end and start-up runs, with fewer repeats.  Timings are the best of the repeats
(``time.perf_counter``); the output ends with the time the run took, the JSON has each
section's.

No rclpy in this process: the bench imports core and io; the live row starts the nodes as
processes.
"""

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import INS_AGREEMENT, RATIO_MEANING, Row, bench_scenario
from benchmarks.live import bench_live
from benchmarks.montecarlo import bench_montecarlo
from benchmarks.peers import bench_peers_generate, bench_peers_ins
from benchmarks.scaling import bench_end_to_end, bench_scaling
from benchmarks.startup import bench_startup
from benchmarks.throughput import bench_generate_per_type, bench_ins_algorithms
from benchmarks.report import format_table, summary
from benchmarks.rows import bench_bag, bench_encoding, bench_generate, bench_imu, bench_strapdown
from trajgen_ros.core.generate import generate
from trajgen_ros.core.validation import InputError

__all__ = ["GROUPS", "INS_AGREEMENT", "RATIO_MEANING", "Row", "run", "main"]

def _check_json_path(path):
    """Fail before the run, not after it, when ``--json FILE`` cannot be written."""
    if path is None:
        return
    out = Path(path)
    if out.is_dir():
        raise InputError("json", "is a directory, not a file", str(path))
    parent = out.parent
    if not parent.is_dir():
        raise InputError("json", f"directory {parent} does not exist", str(path))
    if not os.access(parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise InputError("json", "is not writable", str(path))


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Benchmarks of trajgen_ros against baselines measured in the same run on "
                    "the same data; prints ratios (" + RATIO_MEANING + ").")
    p.add_argument("--quick", action="store_true",
                   help="a short subset of the default scenario, fewer repeats")
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON to FILE")
    p.add_argument("--only", metavar="SECTIONS", type=_sections, default=None,
                   help="run only these row groups, comma separated (" + ", ".join(GROUPS)
                   + "; default: all)")
    return p.parse_args(argv)


#: The row groups, in run order (``--only`` picks some).
GROUPS = ("encode", "imu", "ins", "generate", "ins_algorithms", "peers", "montecarlo", "scaling",
          "e2e", "startup", "live")


def _sections(text):
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in GROUPS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown row group {bad[0] if bad else text!r}; "
                                         f"one of {', '.join(GROUPS)}")
    return tuple(names)


def run(quick=False, only=None):
    """
    Run every benchmark (or the row groups in ``only``, see :data:`GROUPS`).

    Returns
    -------
    dict
        ``rows`` (list of :class:`Row`), ``checks`` (name -> dict with ``ok``), ``data``.
    """
    repeat = 2 if quick else 4
    sc, label, short = bench_scenario(quick)
    want = set(GROUPS if only is None else only)
    rows, checks, section_s = [], {}, {}
    clock = time.perf_counter()

    def lap(name):
        nonlocal clock
        now = time.perf_counter()
        section_s[name] = now - clock
        clock = now

    gen = generate(sc, imu_rate_hz=100.0)
    data = {"scenario": label, "duration_s": float(gen.trajectory.duration),
            "imu_samples_100hz": len(gen.imu), "truth_samples": len(gen.truth),
            "repeat": repeat, "section_s": section_s, "groups": sorted(want)}
    lap("setup")
    if "encode" in want:
        with tempfile.TemporaryDirectory(prefix="trajgen_bench_") as tmp:
            encoded, builder = bench_encoding(gen, repeat, rows, checks)
            lap("encode")
            bench_bag(gen, encoded, builder, repeat, Path(tmp), rows, checks)
            lap("bag")
    if "imu" in want:
        bench_imu(gen, repeat, rows, checks)
        lap("imu")
    if "ins" in want:
        bench_strapdown(gen, repeat, rows, checks)
        lap("ins")
    if "generate" in want:
        bench_generate(sc, short, (100.0, 1000.0), 1 if quick else 2, rows)
        bench_generate_per_type(quick, rows)
        lap("generate")
    ins_hour = None
    if "ins_algorithms" in want:
        ins_hour = bench_ins_algorithms(quick, rows, checks)
        lap("ins_algorithms")
    if "peers" in want:
        bench_peers_generate(quick, rows, data)
        if ins_hour is None:
            ins_hour = bench_ins_algorithms(quick, [], {})
        bench_peers_ins(quick, ins_hour, rows, data)
        lap("peers")
    if "montecarlo" in want:
        bench_montecarlo(quick, rows, checks)
        lap("montecarlo")
    if "scaling" in want:
        bench_scaling(quick, rows, data)
        lap("scaling")
    if "e2e" in want:
        bench_end_to_end(quick, rows, data)
        lap("e2e")
    if "startup" in want:
        bench_startup(quick, rows, data)
        lap("startup")
    if "live" in want:
        bench_live(quick, rows, checks, data)
        lap("live")
    return {"rows": rows, "checks": checks, "data": data}


def main(argv=None):
    """Entry point; returns the exit status (1 if a fairness or agreement check failed)."""
    args = parse_args(argv)
    try:
        _check_json_path(args.json)
    except InputError as err:
        print(f"trajgen bench: error: {err}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    result = run(args.quick, args.only)
    elapsed = time.perf_counter() - t0
    rows, checks = result["rows"], result["checks"]
    print(f"trajgen_ros bench ({'quick' if args.quick else 'default'}): "
          f"{result['data']['scenario']}, {result['data']['duration_s']:.4g} s of motion")
    print(RATIO_MEANING)
    print()
    print(format_table(rows))
    print()
    print(summary(rows, checks, result["data"]))
    print(f"elapsed {elapsed:.1f} s")
    if args.json:
        doc = {"benchmark": "benchmarks", "quick": bool(args.quick),
               "ratio_meaning": RATIO_MEANING, "rows": [r.as_dict() for r in rows],
               "checks": checks, "data": result["data"], "elapsed_s": elapsed,
               "environment": {"python": platform.python_version(),
                               "numpy": np.__version__, "machine": platform.machine(),
                               "platform": platform.platform()}}
        Path(args.json).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n",
                                   encoding="utf-8")
    return 0 if all(c["ok"] for c in checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
