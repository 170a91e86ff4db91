"""
Vibration of the IMU on its mount (``vibration:``, :mod:`trajgen_ros.core.vibration`).

- Kinematics: the sensor rate omega_ms^s of the rotation-vector vibration (V2) is the
  derivative of its closed-form attitude (8th-order difference of the quaternion, here).
- Exactness: the increments of a vibrating, mounted IMU (linear and angular lines, lever
  arm, rotation, on a turning flight) equal double-double Gauss-Legendre quadrature of the
  pointwise specific force (S5, alpha x r and 2 omega x r' + r'' written out) -- the
  integration by parts (S6 + S4) is not used by the reference.
- Coning from vibration: angular vibration about two axes, 90 deg apart, on a stationary
  base is classical coning; single_sample (and two_sample) drift as ``core.coning`` predicts,
  within 3 %.
- A mounted, linearly vibrating IMU at rest against its closed form written from the
  scenario numbers alone (independent of the code's mount and vibration model).
- The truth stays base_link; window-size invariance; bad input is one line.
"""

import math

import numpy as np
import pytest

from trajgen_ros.core import coning, imu, sensor
from trajgen_ros.core.ddouble import two_sum
from trajgen_ros.core.generate import collect, generate, open_stream
from trajgen_ros.core.rotation import (quat_conj, quat_from_rotvec, quat_multiply,
                                       quat_to_mat, quat_to_rotvec)
from trajgen_ros.core.samples import NavStates
from trajgen_ros.core.scenario import parse_scenario
from trajgen_ros.core.strapdown import run_ins
from trajgen_ros.core.trajectory import Trajectory, rfu_to_flu
from trajgen_ros.core.validation import InputError

DEG = math.pi / 180


def cone_vibration(amplitude_deg, f_hz):
    return {"sinusoidal": [
        {"axis": "x", "kind": "angular", "frequency_hz": f_hz, "amplitude_deg": amplitude_deg,
         "phase_deg": 90.0},
        {"axis": "y", "kind": "angular", "frequency_hz": f_hz, "amplitude_deg": amplitude_deg}]}


MIXED = {"sinusoidal": [
    {"axis": "x", "kind": "angular", "frequency_hz": 7.0, "amplitude_deg": 0.5, "phase_deg": 30},
    {"axis": "z", "kind": "angular", "frequency_hz": 3.1, "amplitude_rad": 0.004},
    {"axis": "y", "kind": "linear", "frequency_hz": 11.0, "amplitude_m": 2e-4, "phase_deg": -45},
    {"axis": "z", "kind": "linear", "frequency_hz": 4.0, "amplitude_m": 1e-3}]}
FLIGHT = {"joins": "smooth", "imu_rate_hz": 100, "initial": {"speed_mps": 20.0},
          "imu_mount": {"lever_arm_m": [0.6, 0.2, -0.4], "rpy_deg": [5.0, 10.0, -30.0]},
          "vibration": MIXED,
          "segments": [{"type": "turn", "bank_deg": 30, "roll_rate_dps": 15,
                        "heading_change_deg": 40}]}


def test_vibration_rate_is_the_derivative_of_its_attitude():
    """omega_ms^s (V2) against an 8th-order central difference of q(theta(t)):
    ``omega = 2 Im(q^* q')``, within 1e-11 of the peak rate."""
    from trajgen_ros.core.vibration import parse_vibration
    v = parse_vibration({"sinusoidal": MIXED["sinusoidal"][:2] + [
        {"axis": "y", "kind": "angular", "frequency_hz": 2.0, "amplitude_deg": 8.0}]})
    model = sensor.SensorModel(None, v)
    t = np.linspace(0.3, 2.7, 97)
    _, _, _, _, w_rfu = model.motion(t)
    w = rfu_to_flu(w_rfu)
    fd = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])
    h = 1e-3
    qs = []
    for j in range(-4, 5):
        th = v.evaluate(t + j * h)[3]
        qs.append(quat_from_rotvec(th))
    q0 = qs[4]
    dq = np.einsum("j,jni->ni", fd, np.stack([q * np.sign(np.sum(q * q0, axis=1))[:, None]
                                              for q in qs])) / h
    want = 2.0 * quat_multiply(quat_conj(q0), dq)[:, :3]
    err = np.abs(w - want).max() / np.abs(want).max()
    print("omega_ms^s vs difference of the attitude", err)
    assert err < 1e-11


def dd_pointwise_reference(traj, model, t_prev, t, n_gl=24):
    """GL quadrature (n_gl nodes per interval, node times in double-double, sum in long
    double) of the pointwise mounted, vibrating specific force and rate (S5)."""
    x, w = np.polynomial.legendre.leggauss(n_gl)
    rad = 0.5 * (t - t_prev)
    mid, mid_lo = two_sum(t_prev, rad)
    nodes, lo = two_sum(mid[:, None], rad[:, None] * x[None, :])
    nodes = nodes + (lo + mid_lo[:, None])     # node times to double (the vibration phases
    # then carry the node's rounding, ~1e-16 s x omega: below the tolerance)
    om, f = model.rates_and_force(traj, nodes.ravel())
    v = np.hstack([om, f]).reshape(len(t), n_gl, 6).astype(np.longdouble)
    out = (rad[:, None, None].astype(np.longdouble) * w[None, :, None] * v).sum(axis=1)
    out = out.astype(float)
    return out[:, :3], out[:, 3:]


def test_vibrating_mounted_increments_equal_quadrature_of_the_pointwise_model():
    """
    Exact increments (S6 + S4 on Chebyshev cells) against GL quadrature of the pointwise
    (S5) model, inside the piece: within 5e-13 of full scale (alpha's Chebyshev derivative,
    ~2e-13 of |alpha|, times |r|, dominates the reference's error); the vibration's
    contribution is far above it.
    """
    sc = parse_scenario(FLIGHT)
    traj = Trajectory(sc)
    model = sensor.sensor_model(sc)
    t_all = traj.sample_times(100, include_zero=False)
    th, dv = imu.exact_increments_rfu(traj, t_all, 0.01, sensor=model)
    d = np.min(np.abs(t_all[:, None] - 0.005 - traj.breakpoints[None, :]), axis=1)
    inside = np.flatnonzero(d > 0.06)[1:]
    ref = dd_pointwise_reference(traj, model, t_all[inside - 1], t_all[inside])
    still = sensor.SensorModel(sc.imu_mount)
    th0, dv0 = imu.exact_increments_rfu(traj, t_all, 0.01, sensor=still)
    for got, want, without in zip((th[inside], dv[inside]), ref, (th0[inside], dv0[inside])):
        scale = np.linalg.norm(want, axis=1).max()
        err = np.abs(got - want).max() / scale
        vib = np.abs(got - without).max() / scale
        print("vibrating increments vs pointwise quadrature", err, "vibration part", vib)
        assert err <= 5e-13
        assert vib > 1e-3


def _coning_run(algorithm, amplitude_deg, f_hz, rate_hz=100.0, duration_s=20.0):
    sc = parse_scenario({"imu_rate_hz": rate_hz, "earth_rate": False,
                         "vibration": cone_vibration(amplitude_deg, f_hz),
                         "segments": [{"type": "hold", "duration_s": duration_s}]})
    g = generate(sc, ideal=True)
    alpha, w = amplitude_deg * DEG, 2.0 * math.pi * f_hz

    def q_truth(t):      # the sensor's attitude: base_link's (truth) times the cone's
        th = alpha * np.stack([np.cos(w * t), np.sin(w * t), np.zeros_like(t)], axis=1)
        return quat_multiply(g.trajectory.states(t).q_nb, quat_from_rotvec(th))

    t0 = np.zeros(1)
    tr0 = g.trajectory.states(t0)
    init = NavStates(t=t0, q_nb=q_truth(t0), v_n=tr0.v_n, lat=tr0.lat, lon=tr0.lon, h=tr0.h)
    st = run_ins(g.imu, initial=init, algorithm=algorithm, earth_rate=False).states
    e = quat_to_rotvec(quat_multiply(st.q_nb, quat_conj(q_truth(st.t))))
    axis = quat_to_mat(tr0.q_nb)[0] @ np.array([0.0, 0.0, 1.0])   # mount z = the cone axis
    slope = np.polyfit(st.t[2:], e[2:] @ axis, 1)[0]
    return slope, coning.coning_drift_o2(algorithm, alpha, w, 1.0 / rate_hz), g


@pytest.mark.parametrize("algorithm,amplitude_deg,f_hz", [
    ("single_sample", 1.0, 5.0), ("single_sample", 0.5, 12.0), ("two_sample", 1.0, 5.0)])
def test_two_axis_angular_vibration_is_coning_with_the_predicted_drift(algorithm, amplitude_deg,
                                                                       f_hz):
    """
    A stationary base, angular vibration about x and y of equal amplitude and frequency,
    90 deg apart: the attitude error of the INS about the cone axis (the mount's z) grows at
    the drift ``coning.coning_drift_o2`` predicts, within 3 % (measured within 0.02 %:
    the O(alpha^4) terms are ~alpha^2 ~ 3e-4 relative).
    """
    slope, theory, g = _coning_run(algorithm, amplitude_deg, f_hz)
    print(algorithm, amplitude_deg, f_hz, "measured drift", slope, "theory", theory)
    assert slope == pytest.approx(theory, rel=0.03)
    # the truth is base_link's, at rest: vibration is a sensor effect only
    assert np.abs(g.truth.v_n).max() == 0.0


def test_vibration_windows_invariant_and_absent_is_bit_identical():
    sc = parse_scenario(FLIGHT)
    a = collect(open_stream(sc, seed=4), window_s=None)
    b = collect(open_stream(sc, seed=4), window_s=0.77)
    assert np.array_equal(a.imu.dv, b.imu.dv) and np.array_equal(a.imu.dtheta, b.imu.dtheta)
    plain = dict(FLIGHT)
    plain.pop("vibration")
    c = generate(parse_scenario(plain), seed=4)
    d = generate(parse_scenario(dict(plain, vibration={"sinusoidal": []})), seed=4)
    assert np.array_equal(c.imu.dv, d.imu.dv) and np.array_equal(c.imu.dtheta, d.imu.dtheta)
    # the truth topics stay base_link's
    assert np.array_equal(a.truth.q_nb, c.truth.q_nb) and np.array_equal(a.truth.v_n, c.truth.v_n)


BAD = [
    ({"sinusoidal": {}}, "vibration.sinusoidal", "list"),
    ({"sinusoidal": [{"axis": "w", "kind": "linear", "frequency_hz": 1, "amplitude_m": 1e-3}]},
     "vibration.sinusoidal[0].axis", "one of"),
    ({"sinusoidal": [{"axis": "x", "kind": "spin", "frequency_hz": 1, "amplitude_m": 1e-3}]},
     "vibration.sinusoidal[0].kind", "one of"),
    ({"sinusoidal": [{"axis": "x", "kind": "linear", "frequency_hz": 0, "amplitude_m": 1e-3}]},
     "vibration.sinusoidal[0].frequency_hz", ""),
    ({"sinusoidal": [{"axis": "x", "kind": "linear", "frequency_hz": 1, "amplitude_m": 1.0}]},
     "vibration.sinusoidal[0].amplitude_m", ""),
    ({"sinusoidal": [{"axis": "x", "kind": "angular", "frequency_hz": 1}]},
     "vibration.sinusoidal[0]", "amplitude_deg"),
    ({"sinusoidal": [{"axis": "x", "kind": "angular", "frequency_hz": 1, "amplitude_deg": 20}]},
     "vibration.sinusoidal[0].amplitude_deg", ""),
    ({"sinusoidal": [{"axis": "x", "kind": "linear", "frequency_hz": 1, "amplitude_m": 1e-3,
                      "phase": 3}]}, "vibration.sinusoidal[0].phase", ""),
    ({"shake": []}, "vibration.shake", ""),
]


@pytest.mark.parametrize("raw,field,text", BAD)
def test_bad_vibration_is_one_line(raw, field, text):
    with pytest.raises(InputError) as exc:
        parse_scenario(dict(FLIGHT, vibration=raw))
    msg = str(exc.value)
    assert exc.value.field == field, msg
    assert "\n" not in msg and text in msg


def test_one_plus_previous_refuses_vibration():
    sc = {"segments": [{"type": "hold", "duration_s": 1.0}], "vibration": cone_vibration(1, 5)}
    with pytest.raises(InputError) as exc:
        open_stream(parse_scenario(sc), inversion="one_plus_previous")
    assert exc.value.field == "inversion"


# --------------------------------------------------------------------- band-limited random

RANDOM = {"f_lo_hz": 10.0, "f_hi_hz": 40.0, "resolution_hz": 0.01,
          "linear_psd_g2_hz": [0.0, 0.0, 2e-4], "angular_psd_rad2_s2_hz": [1e-5, 0.0, 0.0]}


def test_random_vibration_psd_matches_the_configured_psd():
    """
    The realization's acceleration (z) and angular rate (x, the rotation-vector rate),
    sampled at 100 Hz over one period of the multisine (1 / df = 100 s), Welch with K = 100
    non-overlapping Hann segments of 1 s: each PSD bin estimate is S chi^2_{2K} / (2K)
    (about 100 random-phase lines per bin, so a segment's periodogram is exponential),
    relative spread 1 / sqrt(K) = 10 %.  Every bin inside the band (its two edge bins
    aside, Hann leakage) within 4 sigma; the band mean within 3 sigma / sqrt(bins); out of
    band, below 1e-3 of S.
    """
    from scipy.signal import welch
    from trajgen_ros.core.vibration import G0, parse_vibration
    v = parse_vibration({"random": RANDOM}, seed=11)
    fs, dur, seg = 100.0, 100.0, 100
    t = np.arange(int(dur * fs)) / fs
    _, _, acc, _, rate = v.evaluate(t)
    k = int(dur * fs) // seg
    for x, s_cfg, what in ((acc[:, 2] / G0, RANDOM["linear_psd_g2_hz"][2], "g^2/Hz"),
                           (rate[:, 0], RANDOM["angular_psd_rad2_s2_hz"][0], "(rad/s)^2/Hz")):
        f, p = welch(x, fs=fs, window="hann", nperseg=seg, noverlap=0, detrend=False)
        inside = (f >= RANDOM["f_lo_hz"] + 2.0) & (f <= RANDOM["f_hi_hz"] - 2.0)
        outside = (f < RANDOM["f_lo_hz"] - 2.0) | (f > RANDOM["f_hi_hz"] + 2.0)
        rel = p[inside] / s_cfg - 1.0
        sigma = 1.0 / math.sqrt(k)
        print(what, "bins", int(inside.sum()), "worst", np.abs(rel).max(), "mean", rel.mean(),
              "sigma", sigma)
        assert np.abs(rel).max() <= 4.0 * sigma
        assert abs(rel.mean()) <= 3.0 * sigma / math.sqrt(inside.sum())
        assert p[outside].max() <= 1e-3 * s_cfg
    # the other axes are still
    assert np.abs(acc[:, :2]).max() == 0.0 and np.abs(rate[:, 1:]).max() == 0.0


def test_random_vibration_seeding():
    """Phases from the run seed on their own stream: the same seed, the same lines; another
    seed, other phases; the IMU error draws are those of the run without vibration (white
    noise only: out - ideal equal bit for bit)."""
    from trajgen_ros.core.vibration import parse_vibration
    a, b = parse_vibration({"random": RANDOM}, seed=3), parse_vibration({"random": RANDOM}, seed=3)
    c = parse_vibration({"random": RANDOM}, seed=4)
    assert np.array_equal(a.phase, b.phase) and not np.array_equal(a.phase, c.phase)
    assert np.array_equal(a.amplitude, c.amplitude)
    errors = {"gyro": {"arw_deg_rth": 0.1}, "accel": {"vrw_ug_rthz": 100.0}}
    small = dict(RANDOM, resolution_hz=1.0)
    base = {"imu_rate_hz": 100, "imu_errors": errors,
            "segments": [{"type": "hold", "duration_s": 2.0}]}
    g0 = generate(parse_scenario(base), seed=9)
    g1 = generate(parse_scenario(dict(base, vibration={"random": small})), seed=9)
    assert not np.array_equal(g0.imu.dv, g1.imu.dv)
    for out0, ideal0, out1, ideal1 in ((g0.imu.dv, g0.ideal_imu.dv, g1.imu.dv, g1.ideal_imu.dv),
                                       (g0.imu.dtheta, g0.ideal_imu.dtheta, g1.imu.dtheta,
                                        g1.ideal_imu.dtheta)):
        noise0, noise1 = out0 - ideal0, out1 - ideal1
        # the same draws: equal up to the rounding of adding them to other ideal values
        # (other draws would differ by the noise itself, ~1e-4 of it here)
        tol = 4 * np.finfo(float).eps * max(np.abs(out0).max(), np.abs(out1).max())
        assert np.abs(noise0 - noise1).max() <= tol
        assert np.abs(noise0).max() > 1e6 * tol
    # window-size invariance with the random part (exact increments of the realization)
    sc = parse_scenario(dict(base, vibration={"random": small}))
    x = collect(open_stream(sc, seed=9), window_s=None)
    y = collect(open_stream(sc, seed=9), window_s=0.3)
    assert np.array_equal(x.imu.dv, y.imu.dv)


def test_random_vibration_increments_are_exact_for_the_realization():
    """The random part is a sum of sinusoids: its increments equal the pointwise-model
    quadrature as the sinusoidal part's do (within 5e-13 of full scale)."""
    sc = parse_scenario({"imu_rate_hz": 100, "earth_rate": True,
                         "imu_mount": {"lever_arm_m": [0.3, 0.0, 0.1]},
                         "vibration": {"random": dict(RANDOM, resolution_hz=0.5)},
                         "segments": [{"type": "hold", "duration_s": 1.0}]})
    traj = Trajectory(sc)
    model = sensor.sensor_model(sc, seed=2)
    t = traj.sample_times(100, include_zero=False)
    th, dv = imu.exact_increments_rfu(traj, t, 0.01, sensor=model)
    ref = dd_pointwise_reference(traj, model, t[:-1], t[1:])
    for got, want in zip((th[1:], dv[1:]), ref):
        err = np.abs(got - want).max() / np.linalg.norm(want, axis=1).max()
        print("random vibration increments vs quadrature", err)
        assert err <= 5e-13


BAD_RANDOM = [
    ({"f_lo_hz": 10.0}, "vibration.random.f_hi_hz", "required"),
    ({"f_lo_hz": 10.0, "f_hi_hz": 5.0}, "vibration.random.f_hi_hz", "above"),
    ({"f_lo_hz": 1.0, "f_hi_hz": 5.0, "linear_psd_g2_hz": [0, -1, 0]},
     "vibration.random.linear_psd_g2_hz[1]", ""),
    ({"f_lo_hz": 1.0, "f_hi_hz": 500.0, "resolution_hz": 0.001,
      "linear_psd_g2_hz": [1e-4, 1e-4, 1e-4]}, "vibration.random.resolution_hz", "lines"),
    ({"f_lo_hz": 1.0, "f_hi_hz": 5.0, "psd": 1}, "vibration.random.psd", ""),
    # a band reaching down to 1 mHz: km of displacement, radians of rotation
    ({"f_lo_hz": 0.001, "f_hi_hz": 5.0, "resolution_hz": 0.01,
      "linear_psd_g2_hz": [10, 10, 10]}, "vibration.random.linear_psd_g2_hz[0]", "m of displ"),
    ({"f_lo_hz": 0.001, "f_hi_hz": 5.0, "resolution_hz": 0.01,
      "angular_psd_rad2_s2_hz": [0, 0, 1]}, "vibration.random.angular_psd_rad2_s2_hz[2]",
     "deg of rotation"),
]


@pytest.mark.parametrize("raw,field,text", BAD_RANDOM)
def test_bad_random_vibration_is_one_line(raw, field, text):
    with pytest.raises(InputError) as exc:
        parse_scenario(dict(FLIGHT, vibration={"random": raw}))
    assert exc.value.field == field, str(exc.value)
    assert "\n" not in str(exc.value) and text in str(exc.value)


def test_costly_vibration_is_refused_before_the_work():
    """A random vibration whose exact increments would take too long is one line naming
    ``vibration`` and the estimate, before any increment is computed."""
    sc = parse_scenario({"imu_rate_hz": 100,
                         "vibration": {"random": dict(RANDOM, resolution_hz=0.01)},
                         "segments": [{"type": "hold", "duration_s": 600.0}]})
    with pytest.raises(InputError) as exc:
        open_stream(sc, max_cost_s=120.0)
    assert exc.value.field == "vibration" and "max_cost_s" in str(exc.value)
    assert "\n" not in str(exc.value)
    open_stream(sc, max_cost_s=None)      # no limit: accepted (not run here)


def test_linear_vibration_of_a_mounted_imu_at_rest_against_its_closed_form():
    """At rest without Earth rate (omega_ib = 0) the mounted, linearly vibrating IMU measures
    ``f^s = C_b^s f^b + d''(t)`` (d in imu_link axes), whatever the lever arm: its velocity
    increments are ``C_b^s dv^b + d'(t_k) - d'(t_(k-1))``, ``d' = A w cos(w t + phi)``
    per line -- written here from the scenario's numbers alone (the rotation as tf2's
    setRPY, Rz Ry Rx), not from the code's vibration or mount model."""
    lines = [{"axis": "z", "kind": "linear", "frequency_hz": 20.0, "amplitude_m": 1e-4,
              "phase_deg": 30.0},
             {"axis": "x", "kind": "linear", "frequency_hz": 7.0, "amplitude_m": 5e-4}]
    rpy = [10.0, -20.0, 135.0]
    base = {"imu_rate_hz": 200, "earth_rate": False, "gravity_model": "paper",
            "segments": [{"type": "hold", "duration_s": 3.0}]}
    plain = generate(parse_scenario(base), ideal=True).ideal_imu
    mounted = generate(parse_scenario(dict(
        base, imu_mount={"lever_arm_m": [0.7, -0.3, 0.2], "rpy_deg": rpy},
        vibration={"sinusoidal": lines})), ideal=True).ideal_imu
    r, p, y = (math.radians(a) for a in rpy)
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    c_sb = (rz @ ry @ rx).T                                   # base_link -> imu_link axes
    t = mounted.t
    want = plain.dv @ c_sb.T
    # the reference's own rounding: cos of a phase w t rounded to eps (w t), per line end
    tol = 4.0 * np.finfo(float).eps * np.abs(want).max()
    for ln in lines:
        w, a = 2 * math.pi * ln["frequency_hz"], ln["amplitude_m"]
        ph = math.radians(ln.get("phase_deg", 0.0))
        axis = "xyz".index(ln["axis"])
        want[:, axis] += a * w * (np.cos(w * t + ph) - np.cos(w * (t - mounted.dt) + ph))
        tol += 2.0 * 2.0 * np.finfo(float).eps * (w * t[-1] + abs(ph)) * a * w
    err = np.abs(mounted.dv - want).max()
    print("mounted linear vibration at rest: dv error", err, "tolerance", tol)
    assert err <= tol
    assert np.abs(mounted.dtheta).max() == 0.0 and np.abs(plain.dtheta).max() == 0.0
