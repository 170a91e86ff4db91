"""
Throughput at the scale navigation engineers run: the strapdown INS per algorithm on an hour
of 1 kHz increments, and generation per segment type at 1 kHz.

INS: ``core.strapdown.run_ins`` with its compiled loop (numba) against the same steps in
plain Python (``kernel="python"``), both on exact classical-coning increments (1 deg, 1 Hz,
+g along the cone axis) at 1 kHz, at 0.7 rad latitude, Earth rate on.  ``ours`` runs the whole
hour (``--quick``: 2 minutes); the Python loop, whose cost per update is constant, runs the
first 2 minutes and is scaled to the hour.  Both are reported as seconds per hour of 1 kHz
data, and their states on the common first 2 minutes must agree to 1e-12 (a check).

Generation: ``core.generate.generate`` of one segment of each type (the default scenario's
first of that type) at 1 kHz, exact increments against ``inversion="traditional"``, in
microseconds per IMU sample.
"""

import dataclasses
import math

import numpy as np

from benchmarks.common import Row, best_of, bench_scenario
from trajgen_ros.core.coning import classical_coning_increments
from trajgen_ros.core.generate import generate
from trajgen_ros.core.rotation import nose_n, rotation_angle_between
from trajgen_ros.core.samples import ImuSamples, NavStates
from trajgen_ros.core.strapdown import ALGORITHMS, prepare_kernel, run_ins
from trajgen_ros.core.validation import InputError

HOUR_S = 3600.0
RATE_HZ = 1000.0
PYTHON_SPAN_S = 120.0
AGREEMENT = 1e-12


def _stream(seconds):
    h = 1.0 / RATE_HZ
    n = int(round(seconds * RATE_HZ))
    imu = classical_coning_increments(math.radians(1.0), 2 * math.pi, h, n,
                                      specific_force_up=9.80665)
    init = NavStates(t=np.array([0.0]), q_nb=np.array([[0.0, 0.0, 0.0, 1.0]]),
                     v_n=np.zeros((1, 3)), lat=np.array([0.7]), lon=np.array([0.2]),
                     h=np.array([100.0]))
    return imu, init


def _head(imu, seconds):
    n = int(round(seconds * RATE_HZ))
    return ImuSamples(t=imu.t[:n], dt=imu.dt, dtheta=imu.dtheta[:n], dv=imu.dv[:n])


def bench_ins_algorithms(quick, rows, checks):
    """
    One row per algorithm: seconds per hour of 1 kHz data, compiled against Python.

    Returns
    -------
    dict
        Algorithm name -> ours [s per hour of 1 kHz data] (the peer rows reuse it).
    """
    span = 2 * 60.0 if quick else HOUR_S
    imu, init = _stream(span)
    head = _head(imu, PYTHON_SPAN_S)
    kernel = prepare_kernel("auto")
    worst = 0.0
    ours = {}
    for name in ALGORITHMS:
        t_ours, res = best_of(lambda: run_ins(imu, initial=init, algorithm=name, kernel=kernel),
                              1)
        t_py, ref = best_of(lambda: run_ins(head, initial=init, algorithm=name,
                                            kernel="python"), 1)
        k = len(ref.states)
        worst = max(worst, float(np.max(rotation_angle_between(res.states.q_nb[:k],
                                                               ref.states.q_nb))),
                    float(np.max(np.abs(res.states.v_n[:k] - ref.states.v_n))))
        ours[name] = t_ours * HOUR_S / span
        rows.append(Row("ins", f"INS {name}, 1 h at 1 kHz", ours[name],
                        t_py * HOUR_S / PYTHON_SPAN_S, "s/h", False,
                        f"{kernel} loop on {span:g} s of coning at 1 kHz, scaled to 1 h; "
                        f"baseline: the same steps in Python on {PYTHON_SPAN_S:g} s, scaled"))
    checks["ins_compiled_agrees_with_python"] = {"ok": worst <= AGREEMENT, "kernel": kernel,
                                                 "tolerance": AGREEMENT, "max_diff": worst}
    return ours


def bench_generate_per_type(quick, rows):
    """One row per segment type of the default scenario: us per 1 kHz sample."""
    sc, _, _ = bench_scenario(quick)
    seen = {}
    for seg in sc.segments:
        seen.setdefault(seg.type, seg)
    psi, theta, _ = sc.euler0
    moving = nose_n(np.array([psi]), np.array([theta]))[0] * 50.0    # 50 m/s along the nose
    for kind, seg in seen.items():
        one = dataclasses.replace(sc, segments=(seg,), name=f"{sc.name}_{kind}")
        try:
            t_ours, g = best_of(lambda: generate(one, imu_rate_hz=RATE_HZ, ideal=True), 2)
        except InputError:            # a turn or climb needs forward speed at its start
            one = dataclasses.replace(one, v0_n=moving)
            try:
                t_ours, g = best_of(lambda: generate(one, imu_rate_hz=RATE_HZ, ideal=True), 2)
            except InputError as err:
                print(f"generate {kind}: skipped alone ({err})")
                continue
        t_base, _ = best_of(lambda: generate(one, imu_rate_hz=RATE_HZ, ideal=True,
                                             inversion="traditional"), 2)
        n = len(g.imu)
        rows.append(Row("generate", f"generate {kind} at 1 kHz", 1e6 * t_ours / n,
                        1e6 * t_base / n, "us/sample", False,
                        f"{n} samples, ideal, exact increments; baseline: "
                        "inversion='traditional'"))
