"""
The peers: other Python packages that make IMU data from a trajectory, or integrate it.

Both come from the optional ``bench`` extra (``pip install -e '.[bench]'``): ``inu`` is on
PyPI; pyins is not, so its rows say how to install it (:data:`PYINS_INSTALL`) and are
skipped with that message when ``import pyins`` fails.

Generation (one row per segment type and peer, microseconds per 1 kHz sample): ours is
``core.generate.generate`` of one segment of each type (as in :mod:`benchmarks.throughput`)
with the truth at the IMU rate, ideal, exact increments; the same truth (position and
attitude at every IMU sample, converted untimed to the peer's frames: NED / FRD, degrees for
pyins) is fed to

- inu ``mech_inv(llh, rpy, T)``: rates by forward-Euler differences of the pose (approximate
  rates, not exact increments: the row says so);
- pyins ``sim.generate_imu(time, lla, rph, velocity_n, sensor_type='increment')``: spline
  fits of the pose, increments from the spline coefficients.

Only the peer's call is timed; ours includes the truth and the increments.

INS (one row per algorithm, seconds per hour of 1 kHz data): ours is the compiled
``run_ins`` of :mod:`benchmarks.throughput` (its measured time is passed in); pyins
``strapdown.Integrator(pva).integrate(increments)`` (numba) runs on the same coning stream
(FRD/NED, its increments from ``compute_increments_from_imu(imu, 'increment')``, untimed),
its time per hour the same way scaled.
"""

import dataclasses
import importlib

import numpy as np

from benchmarks.common import Row, best_of, bench_scenario
from benchmarks.throughput import HOUR_S, RATE_HZ, _stream
from trajgen_ros.core.generate import generate
from trajgen_ros.core.rotation import nose_n, quat_to_mat
from trajgen_ros.core.validation import InputError

#: How to install pyins (not on PyPI); the message of its skipped rows.
PYINS_INSTALL = ("pyins is not on PyPI: pip install git+https://github.com/nmayorov/pyins "
                 "(rows vs pyins skipped)")
INU_INSTALL = "inu is not installed: pip install -e '.[bench]' (rows vs inu skipped)"
#: ENU -> NED (a swap of east and north, down = -up) and FLU -> FRD.
_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def import_peer(name):
    """The peer module, or None if it cannot be imported (any error on import)."""
    try:
        return importlib.import_module(name)
    except Exception:           # noqa: BLE001 -- a broken install is an absent peer
        return None


def skip(data, message):
    """Record and print a skipped row group."""
    data.setdefault("skipped", []).append(message)
    print(f"skipped: {message}")


def ned_pose(truth):
    """
    The truth in the peers' frames.

    Returns
    -------
    llh : (N, 3) lat, lon [rad], h [m]
    rpy : (N, 3) roll, pitch, yaw [rad] of FRD body in NED (zyx)
    v_ned : (N, 3) [m/s]
    """
    c_nb = _ENU_TO_NED @ quat_to_mat(truth.q_nb) @ _FLU_TO_FRD
    roll = np.arctan2(c_nb[:, 2, 1], c_nb[:, 2, 2])
    pitch = -np.arcsin(np.clip(c_nb[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(c_nb[:, 1, 0], c_nb[:, 0, 0])
    llh = np.stack([truth.lat, truth.lon, truth.h], axis=1)
    return llh, np.stack([roll, pitch, yaw], axis=1), truth.v_n @ _ENU_TO_NED.T


def bench_peers_generate(quick, rows, data):
    """Generation per segment type, ours vs inu ``mech_inv`` and pyins ``generate_imu``."""
    inu, pyins = import_peer("inu"), import_peer("pyins")
    if inu is None:
        skip(data, INU_INSTALL)
    if pyins is None:
        skip(data, PYINS_INSTALL)
    if inu is None and pyins is None:
        return
    sc, _, _ = bench_scenario(quick)
    seen = {}
    for seg in sc.segments:
        seen.setdefault(seg.type, seg)
    psi, theta, _ = sc.euler0
    moving = nose_n(np.array([psi]), np.array([theta]))[0] * 50.0    # 50 m/s along the nose
    T = 1.0 / RATE_HZ
    for kind, seg in seen.items():
        one = dataclasses.replace(sc, segments=(seg,), name=f"{sc.name}_{kind}")

        def ours(s=one):
            return generate(s, imu_rate_hz=RATE_HZ, truth_rate_hz=RATE_HZ, ideal=True)
        try:
            t_ours, g = best_of(ours, 2)
        except InputError:            # a turn or climb needs forward speed at its start
            one = dataclasses.replace(one, v0_n=moving)
            try:
                t_ours, g = best_of(lambda: ours(one), 2)
            except InputError as err:
                print(f"peers {kind}: skipped alone ({err})")
                continue
        n = len(g.imu)
        llh, rpy, v_ned = ned_pose(g.truth)
        us_ours = 1e6 * t_ours / n
        if inu is not None:
            t_inu, (f, w) = best_of(lambda: inu.mech_inv(llh, rpy, T), 2)
            k = len(np.asarray(f))
            rows.append(Row("peers", f"generate {kind} vs inu mech_inv", us_ours,
                            1e6 * t_inu / k, "us/sample", False,
                            f"{n} samples at 1 kHz, truth at 1 kHz; ours: exact increments + "
                            "truth; inu: forward-Euler rates from the same pose (approximate, "
                            "not exact)"))
        if pyins is not None:
            t = g.truth.t
            lla = np.column_stack([np.degrees(llh[:, 0]), np.degrees(llh[:, 1]), llh[:, 2]])
            t_py, _ = best_of(lambda: pyins.sim.generate_imu(t, lla, np.degrees(rpy), v_ned,
                                                             sensor_type="increment"), 2)
            rows.append(Row("peers", f"generate {kind} vs pyins generate_imu", us_ours,
                            1e6 * t_py / len(t), "us/sample", False,
                            f"{n} samples at 1 kHz; pyins: spline increments from the same "
                            "pose, velocity and attitude"))


def pyins_integrator_seconds(pyins, span_s):
    """Wall time [s] of pyins ``Integrator.integrate`` on ``span_s`` of the coning stream."""
    import pandas as pd
    imu, init = _stream(span_s)
    n = len(imu)
    t = np.arange(n + 1) * float(imu.dt)
    # increments in FRD; pyins wants a 'before' sample first (it duplicates one itself)
    th = np.vstack([imu.dtheta[:1], imu.dtheta]) @ _FLU_TO_FRD
    dv = np.vstack([imu.dv[:1], imu.dv]) @ _FLU_TO_FRD
    frame = pd.DataFrame(np.hstack([th, dv]), index=pd.Index(t, name="time"),
                         columns=["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y",
                                  "accel_z"])
    increments = pyins.strapdown.compute_increments_from_imu(frame, "increment")
    llh, rpy, v_ned = ned_pose(init)
    pva = pd.Series({"lat": np.degrees(llh[0, 0]), "lon": np.degrees(llh[0, 1]),
                     "alt": llh[0, 2], "VN": v_ned[0, 0], "VE": v_ned[0, 1],
                     "VD": v_ned[0, 2], "roll": np.degrees(rpy[0, 0]),
                     "pitch": np.degrees(rpy[0, 1]), "heading": np.degrees(rpy[0, 2])})
    pyins.strapdown.Integrator(pva).integrate(increments.iloc[:10])    # numba compile, untimed
    t_py, _ = best_of(lambda: pyins.strapdown.Integrator(pva).integrate(increments), 1)
    return t_py


def bench_peers_ins(quick, ours_s_per_hour, rows, data):
    """INS per algorithm: ours (seconds per hour, measured by the throughput rows) vs pyins."""
    pyins = import_peer("pyins")
    if pyins is None:
        skip(data, PYINS_INSTALL.replace("rows vs pyins", "INS rows vs pyins Integrator"))
        return
    span = 2 * 60.0 if quick else HOUR_S
    t_py = pyins_integrator_seconds(pyins, span) * HOUR_S / span
    for name, s_per_hour in ours_s_per_hour.items():
        rows.append(Row("peers", f"INS {name} vs pyins Integrator", s_per_hour, t_py, "s/h",
                        False, f"{span:g} s of coning at 1 kHz scaled to 1 h; pyins: numba "
                        "Integrator on the same increments (FRD/NED)"))
