"""
The mounted IMU (``imu_mount``, :mod:`trajgen_ros.core.sensor`) and the INS that compensates
it (:mod:`trajgen_ros.core.mount_ins`).

- Pointwise: the specific force at imu_link equals the base-link specific force plus
  omega x (omega x r) + alpha x r, in imu_link axes, to 1e-12 relative, on a turning, rolling
  trajectory; alpha independently by an 8th-order central difference of omega in
  double-double local time (not the code under test).
- Increments: the exact increments of the mounted IMU equal (a) a double-double
  Gauss-Legendre reference of the smooth integrand plus the boundary term, at the level of
  ``test_imu`` (2e-15 of full scale), and (b) Gauss-Legendre quadrature of the pointwise
  specific force with the finite-difference alpha (no use of the boundary identity).
- Frames: the lever arm and rotation are FLU / REP-103 (a hand-made FLU check).
- The INS with compensation navigates base_link as accurately as with r = 0.
- Absent mount = identity mount = the old pipeline, bit for bit; bad input is one line.
"""

import json
import math

import numpy as np
import pytest

from test_imu import dd_gauss_nodes
from trajgen_ros.core import imu, sensor
from trajgen_ros.core.ddouble import two_sum
from trajgen_ros.core.generate import collect, generate, open_stream
from trajgen_ros.core.mount_ins import MountedIns
from trajgen_ros.core.rotation import rotation_angle_between
from trajgen_ros.core.scenario import parse_scenario
from trajgen_ros.core.strapdown import _concat_states, run_ins
from trajgen_ros.core.trajectory import Trajectory, rfu_to_flu
from trajgen_ros.core.validation import InputError
from trajgen_ros.core import earth

DEG = math.pi / 180
MOUNT = {"lever_arm_m": [0.8, -0.5, 0.3], "rpy_deg": [10.0, -20.0, 135.0]}
#: turning and rolling: a coordinated turn, then roll oscillating under a steady yaw rate
SC = {"joins": "smooth", "imu_rate_hz": 100, "initial": {"speed_mps": 20.0},
      "origin": {"lat_deg": 48.0, "lon_deg": 11.0, "h_m": 500.0},
      "segments": [{"type": "turn", "bank_deg": 30, "roll_rate_dps": 15,
                    "heading_change_deg": 120},
                   {"type": "custom", "duration_s": 10.0,
                    "euler_rates_dps": {"roll": {"sines": [{"amplitude": 20.0,
                                                            "frequency_hz": 0.5}]},
                                        "pitch": {"sines": [{"amplitude": 5.0,
                                                             "frequency_hz": 0.3}]},
                                        "yaw": {"constant": 5.0}}}]}
#: 8th-order central difference weights, offsets -4 ... 4
FD8 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])
FD_H = 0.01


def mounted(data=SC, mount=MOUNT):
    return parse_scenario(dict(data, imu_mount=mount))


def fd_alpha_flu(traj, t, h=FD_H):
    """
    alpha_ib^b (FLU) by the 8th-order central difference of omega_ib^b, stencil times in
    double-double in each time's piece (a stencil must lie inside its piece).  Error:
    truncation ~ h^8 |omega^(9)| / 630 and rounding ~ 1.5 eps |omega| / h.
    """
    k = traj.piece_index(t)
    tau, lo = two_sum(t, -traj.starts[k])
    rows = []
    for j in range(-4, 5):
        tj, lj = two_sum(tau, j * h)
        om, _, _ = traj.rates_and_force(tj, k, local=True, tau_lo=lj + lo)
        rows.append(rfu_to_flu(om))
    return np.einsum("j,jni->ni", FD8, np.stack(rows)) / h


def inner_times(traj, n, margin=0.06):
    """``n`` times spread over the run, each at least ``margin`` from a piece boundary."""
    t = np.linspace(0.0, traj.duration, 40 * n)
    d = np.min(np.abs(t[:, None] - traj.breakpoints[None, :]), axis=1)
    t = t[d > margin]
    return t[np.linspace(0, len(t) - 1, n).astype(int)]


def base_flu(traj, t, piece=None):
    om, f, _ = traj.rates_and_force(t, piece)
    return rfu_to_flu(om), rfu_to_flu(f)


def test_rpy_convention_is_rep103_fixed_axes():
    """rpy = (0, 0, 90 deg): imu_link x is base_link y (C_s^b = R_z(yaw)); roll then pitch
    then yaw about fixed axes, the tf2 setRPY order; q_bs its quaternion (x, y, z, w)."""
    m = sensor.parse_mount({"rpy_deg": [0, 0, 90]})
    assert np.allclose(m.mat_bs @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    r, p, y = 0.3, -0.2, 1.1
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    assert np.allclose(sensor.mat_from_rpy(r, p, y), rz @ ry @ rx, atol=1e-15)
    m = sensor.parse_mount({"rpy_deg": [10, -20, 135]})
    # tf2 setRPY: q = q_z(yaw) q_y(pitch) q_x(roll)
    from trajgen_ros.core.rotation import quat_multiply
    def qa(axis, a):
        q = np.zeros(4)
        q[axis], q[3] = math.sin(a / 2), math.cos(a / 2)
        return q
    rr, pp, yy = (x * DEG for x in (10, -20, 135))
    q = quat_multiply(quat_multiply(qa(2, yy)[None], qa(1, pp)[None]), qa(0, rr)[None])[0]
    assert np.allclose(m.q_bs * np.sign(m.q_bs[3]), q * np.sign(q[3]), atol=1e-15)


def test_specific_force_at_imu_link_closed_form():
    """
    f^s = C_b^s (f^b + alpha x r + omega x (omega x r)) and omega_is^s = C_b^s omega_ib^b,
    FLU, to 1e-12 relative, alpha from the test's own finite difference; the lever-arm terms
    are a visible part of f^s (not lost in the tolerance).
    """
    sc = mounted()
    traj = Trajectory(sc)
    model = sensor.sensor_model(sc)
    t = inner_times(traj, 400)
    om_s, f_s = (rfu_to_flu(x) for x in model.rates_and_force(traj, t))
    om_b, f_b = base_flu(traj, t)
    alpha = fd_alpha_flu(traj, t)
    r = np.array(MOUNT["lever_arm_m"])
    c_sb = sensor.parse_mount(MOUNT).mat_sb
    want_f = (f_b + np.cross(alpha, r) + np.cross(om_b, np.cross(om_b, r))) @ c_sb.T
    want_w = om_b @ c_sb.T
    rel_f = np.linalg.norm(f_s - want_f, axis=1) / np.linalg.norm(want_f, axis=1)
    rel_w = np.linalg.norm(om_s - want_w, axis=1) / np.linalg.norm(want_w, axis=1)
    lever = np.linalg.norm(np.cross(alpha, r) + np.cross(om_b, np.cross(om_b, r)), axis=1)
    print("f^s max relative error", rel_f.max(), "omega", rel_w.max(),
          "lever-arm term up to", lever.max(), "m/s^2")
    assert rel_f.max() <= 1e-12
    assert rel_w.max() <= 1e-14
    assert lever.max() > 0.05


def test_angular_acceleration_against_finite_difference():
    """The code's alpha (Chebyshev derivative) against the 8th-order difference: within
    2e-12 of the largest |alpha| (the difference's own rounding is ~1.5 eps |omega| / h)."""
    traj = Trajectory(mounted())
    t = inner_times(traj, 300)
    got = rfu_to_flu(sensor.angular_acceleration_rfu(traj, t))
    want = fd_alpha_flu(traj, t)
    err = np.abs(got - want).max() / np.abs(want).max()
    print("alpha relative to its peak", err)
    assert err <= 2e-12


def dd_sensor_reference(traj, a, t, mount, n_gl=40):
    """
    The smooth integrand (S3) C (f + omega x (omega x r)) by double-double Gauss-Legendre
    (as ``test_imu.dd_gauss_reference``), plus the boundary term C (omega x r) at the ends,
    all computed here from the base-link truth, FLU; intervals ``(a, t]`` (the sample times
    themselves: ``t - dt`` would change the interval length by its rounding).
    """
    om, f, w, rad = dd_gauss_nodes(traj, a, t, n_gl)
    om, f = rfu_to_flu(om), rfu_to_flu(f)
    r = np.asarray(mount.lever_arm)
    g = np.hstack([om, f + np.cross(om, np.cross(om, r))]) @ np.kron(np.eye(2), mount.mat_sb).T
    v = g.reshape(len(t), n_gl, 6).astype(np.longdouble)
    out = (rad[:, None, None].astype(np.longdouble) * w[None, :, None] * v).sum(axis=1)
    out = out.astype(float)
    om_a, _ = base_flu(traj, a)
    om_b, _ = base_flu(traj, t)
    out[:, 3:] += (np.cross(om_b, r) - np.cross(om_a, r)) @ mount.mat_sb.T
    return out[:, :3], out[:, 3:]


def test_mounted_increments_exact_against_references():
    """
    Inside each piece (intervals not crossing a boundary): the exact increments (FLU, the
    pipeline's ``imu.increments``) within 2e-15 of full scale of the double-double reference
    (the level of ``test_imu.test_exact_increments_at_rounding_on_every_piece_type``), and
    within 5e-14 of the Gauss-Legendre integral of the pointwise f^s with the
    finite-difference alpha (the difference's rounding, ~2e-13 of |alpha|, times |r| dt).
    The lever-arm part is far above both levels.
    """
    sc = mounted()
    traj = Trajectory(sc)
    mount = sc.imu_mount
    t_all = traj.sample_times(100, include_zero=False)
    th, dv = imu.increments(traj, t_all, 0.01)
    d = np.min(np.abs(t_all[:, None] - 0.005 - traj.breakpoints[None, :]), axis=1)
    inside = (d > 0.06)
    inside[0] = False
    t = t_all[inside]
    ref = dd_sensor_reference(traj, t_all[np.flatnonzero(inside) - 1], t, mount)
    worst = 0.0
    for got, want in zip((th[inside], dv[inside]), ref):
        e = np.abs(got - want).max() / np.linalg.norm(want, axis=1).max()
        worst = max(worst, e)
    # (b) GL-8 of the pointwise f^s, alpha by finite differences
    x, w = np.polynomial.legendre.leggauss(8)
    a = t_all[np.flatnonzero(inside) - 1]
    nodes = (0.5 * (a + t)[:, None] + 0.5 * (t - a)[:, None] * x[None, :]).ravel()
    om_b, f_b = base_flu(traj, nodes)
    alpha = fd_alpha_flu(traj, nodes)
    r = np.asarray(mount.lever_arm)
    f_s = (f_b + np.cross(alpha, r) + np.cross(om_b, np.cross(om_b, r))) @ mount.mat_sb.T
    dv_gl = 0.5 * (t - a)[:, None] * np.einsum("j,njc->nc", w, f_s.reshape(len(t), 8, 3))
    e_fd = np.abs(dv[inside] - dv_gl).max() / np.linalg.norm(dv_gl, axis=1).max()
    base = imu.increments(Trajectory(parse_scenario(SC)), t_all, 0.01)[1][inside]
    lever = np.abs(dv[inside] - base @ mount.mat_sb.T).max() / np.linalg.norm(dv_gl, axis=1).max()
    print("exact vs dd reference", worst, "vs GL of pointwise f^s", e_fd, "lever part", lever)
    assert worst <= 2e-15
    assert e_fd <= 5e-14
    assert lever > 1e-3


def test_mounted_quadrature_converged_and_additive():
    """The code's Gauss-Legendre route (8 and 16 points) agrees with the Chebyshev
    increments to 1e-14 of full scale on the whole run (piece boundaries included), and the
    velocity increments telescope: their sum over the run is the same at 100 and 50 Hz."""
    sc = mounted()
    traj = Trajectory(sc)
    model = sensor.sensor_model(sc)
    t = traj.sample_times(100, include_zero=False)
    ex = imu.exact_increments_rfu(traj, t, 0.01, sensor=model)
    q = imu.quadrature_increments_rfu(traj, t, 0.01, sensor=model, n_gl=16, panel_rad=0.25)
    for a, b in zip(ex, q):
        assert np.abs(a - b).max() / np.linalg.norm(b, axis=1).max() <= 1e-14
    t2 = traj.sample_times(50, include_zero=False)
    ex2 = imu.exact_increments_rfu(traj, t2, 0.02, sensor=model)
    n = len(t2) * 2
    for a, b in zip(ex, ex2):
        scale = np.abs(b).sum(axis=0).max()
        assert np.abs(a[:n].sum(axis=0) - b.sum(axis=0)).max() <= 1e-12 * scale


def test_rate_step_puts_the_velocity_step_into_its_interval():
    """joins: instant -- the roll rate steps at the turn's start; the IMU point's velocity
    steps by C_b^s (d omega x r) there: the increments differ from the base increments
    rotated by exactly that (plus the smooth terms, small over one interval)."""
    data = {"imu_rate_hz": 100, "initial": {"speed_mps": 20.0},
            "segments": [{"type": "hold", "duration_s": 1.005},
                         {"type": "turn", "bank_deg": 20, "roll_rate_dps": 20,
                          "heading_change_deg": 30}]}
    mount = {"lever_arm_m": [0.0, 2.0, 0.0]}
    sc = mounted(data, mount)
    traj = Trajectory(sc)
    t = traj.sample_times(100, include_zero=False)
    _, dv = imu.increments(traj, t, 0.01)
    _, dv0 = imu.increments(Trajectory(parse_scenario(data)), t, 0.01)
    k = np.searchsorted(t, 1.005)           # the interval (1.0, 1.01] holds the step
    jump = 20 * DEG * np.cross([1.0, 0.0, 0.0], [0.0, 2.0, 0.0])   # roll about x (FLU)
    diff = dv - dv0
    assert np.linalg.norm(diff[k] - jump) < 0.02 * np.linalg.norm(jump)
    # before it only the Earth and transport rates' lever-arm terms, ~1e-10 m/s
    assert np.abs(diff[k - 5:k]).max() < 1e-8 * np.linalg.norm(jump)


def test_identity_mount_and_no_mount_are_bit_identical():
    """An absent or identity mount leaves every increment bit for bit, and the metadata
    records imu_mount only when the scenario has the section."""
    from trajgen_ros.io import messages as m
    g0 = generate(parse_scenario(SC), seed=3)
    g1 = generate(mounted(SC, {"lever_arm_m": [0, 0, 0], "rpy_deg": [0, 0, 0]}), seed=3)
    for a, b in ((g0.imu.dtheta, g1.imu.dtheta), (g0.imu.dv, g1.imu.dv)):
        assert np.array_equal(a, b)
    meta0 = json.loads(m.decode_string(m.encode_generated(g0)[0].data[0]))
    meta1 = json.loads(m.decode_string(m.encode_generated(g1)[0].data[0]))
    assert "imu_mount" not in meta0
    assert meta1["imu_mount"] == {"lever_arm_m": [0.0, 0.0, 0.0], "rpy_deg": [0.0, 0.0, 0.0]}


def test_mounted_windows_are_window_size_invariant():
    """The stream with a mount: every window size gives the same arrays bit for bit."""
    sc = mounted()
    a = collect(open_stream(sc, seed=2), window_s=None)
    b = collect(open_stream(sc, seed=2, block_samples=777), window_s=0.37)
    c = collect(open_stream(sc, seed=2), window_s=1.3)
    assert np.array_equal(a.imu.dv, c.imu.dv) and np.array_equal(a.imu.dtheta, c.imu.dtheta)
    # another block size moves the Chebyshev cells: rounding level only
    assert np.abs(a.imu.dv - b.imu.dv).max() <= 1e-15 * 20


def _errors(states, truth):
    i = np.searchsorted(truth.t, states.t)
    i = np.clip(i, 0, len(truth.t) - 1)
    ok = np.abs(truth.t[i] - states.t) < 1e-9
    i = i[ok]
    p = (earth.geodetic_to_ecef(states.lat[ok], states.lon[ok], states.h[ok])
         - earth.geodetic_to_ecef(truth.lat[i], truth.lon[i], truth.h[i]))
    v = states.v_n[ok] - truth.v_n[i]
    a = rotation_angle_between(states.q_nb[ok], truth.q_nb[i])
    return (np.linalg.norm(p, axis=1).max(), np.linalg.norm(v, axis=1).max(),
            np.abs(a).max())


def _mounted_run(g, algorithm, mount):
    from trajgen_ros.core.strapdown import _select_initial
    init = _select_initial(g.truth, g.imu.t[0] - g.imu.dt, g.imu.dt)
    ins = MountedIns(initial=init, dt=g.imu.dt, mount=mount, algorithm=algorithm)
    half = len(g.imu.t) // 2      # two chunks: the rate history crosses the feed boundary
    parts = [init, ins.feed(g.imu.t[:half], g.imu.dtheta[:half], g.imu.dv[:half]),
             ins.feed(g.imu.t[half:], g.imu.dtheta[half:], g.imu.dv[half:]), ins.finish()]
    return _concat_states(parts)


@pytest.mark.parametrize("algorithm", ["single_sample", "two_sample", "one_plus_previous"])
def test_ins_with_compensation_navigates_base_link(algorithm):
    """
    Ideal data, 100 Hz, the turning and rolling scenario (27 s): the INS over the mounted
    IMU's increments, compensated, has base_link position, velocity and attitude errors
    within 25 % of the same INS over an IMU at base_link (r = 0).  Why 25 %: the navigation
    is of the IMU point, whose motion differs from base_link's by the lever-arm terms, so
    the algorithm's own coning/sculling error differs by their relative size (here up to
    ~10 % measured); the lever-arm conversion itself (M1 exact, M2 O(dt^3) |r|) is far
    below those errors.  Without compensation the errors are of the lever arm's size.
    A rotation-only mount navigates as r = 0 to rounding.
    """
    g0 = generate(parse_scenario(SC), ideal=True)
    e0 = _errors(run_ins(g0.imu, initial=g0.truth, algorithm=algorithm).states, g0.truth)
    g1 = generate(mounted(), ideal=True)
    e1 = _errors(_mounted_run(g1, algorithm, g1.scenario.imu_mount), g1.truth)
    raw = _errors(run_ins(g1.imu, initial=g1.truth, algorithm=algorithm).states, g1.truth)
    print(algorithm, "r=0", e0, "compensated", e1, "uncompensated", raw)
    for a, b in zip(e1, e0):
        assert a <= 1.25 * b
    assert raw[0] > 0.5 and raw[2] > 0.1
    g2 = generate(mounted(SC, {"rpy_deg": [30, 40, -100]}), ideal=True)
    e2 = _errors(_mounted_run(g2, algorithm, g2.scenario.imu_mount), g2.truth)
    for a, b in zip(e2, e0):
        assert abs(a - b) <= 1e-6 * b + 1e-12


def test_imu_point_round_trip_is_exact():
    """base -> IMU point -> base with the exact rate gives back the state (position to
    1e-8 m, velocity to 1e-12 m/s, attitude to 1e-15 rad)."""
    from trajgen_ros.core.mount_ins import base_to_imu_point, imu_point_to_base
    sc = mounted()
    traj = Trajectory(sc)
    t = inner_times(traj, 50)
    st = traj.states(t)
    om, _, _ = traj.rates_and_force(t)
    s = base_to_imu_point(st, sc.imu_mount)
    back = imu_point_to_base(s, sc.imu_mount, rfu_to_flu(om))
    p = (earth.geodetic_to_ecef(back.lat, back.lon, back.h)
         - earth.geodetic_to_ecef(st.lat, st.lon, st.h))
    assert np.abs(p).max() < 1e-8
    assert np.abs(back.v_n - st.v_n).max() < 1e-12
    assert np.abs(rotation_angle_between(back.q_nb, st.q_nb)).max() < 1e-14
    moved = earth.geodetic_to_ecef(s.lat, s.lon, s.h) - earth.geodetic_to_ecef(st.lat, st.lon, st.h)
    assert np.allclose(np.linalg.norm(moved, axis=1), np.linalg.norm(MOUNT["lever_arm_m"]),
                       atol=1e-8)


BAD_MOUNTS = [
    ([1, 2, 3], "imu_mount", "must be a mapping"),
    ({"lever_arm": [0, 0, 0]}, "imu_mount.lever_arm", "unknown"),
    ({"lever_arm_m": [0, 0]}, "imu_mount.lever_arm_m", "3 numbers"),
    ({"lever_arm_m": [0, "x", 0]}, "imu_mount.lever_arm_m[1]", ""),
    ({"lever_arm_m": [0, 0, 101]}, "imu_mount.lever_arm_m[2]", "100"),
    ({"lever_arm_m": [".nan", 0, 0]}, "imu_mount.lever_arm_m[0]", ""),
    ({"rpy_deg": [181, 0, 0]}, "imu_mount.rpy_deg[0]", "roll"),
    ({"rpy_deg": [0, 90.5, 0]}, "imu_mount.rpy_deg[1]", "pitch"),
    ({"rpy_deg": [0, 0, -200]}, "imu_mount.rpy_deg[2]", "yaw"),
    ({"rpy_deg": 5}, "imu_mount.rpy_deg", "3 numbers"),
]


@pytest.mark.parametrize("raw,field,text", BAD_MOUNTS)
def test_bad_mount_is_one_line_naming_field_and_value(raw, field, text):
    with pytest.raises(InputError) as exc:
        mounted(SC, raw)
    msg = str(exc.value)
    assert exc.value.field.lower() == field.lower() or exc.value.field.startswith(field), msg
    assert "\n" not in msg and text in msg, msg


def test_one_plus_previous_refuses_a_mount():
    with pytest.raises(InputError) as exc:
        open_stream(mounted(), inversion="one_plus_previous")
    assert exc.value.field == "inversion" and "imu_mount" in str(exc.value)


def test_traditional_with_mount_is_the_pointwise_model():
    """The traditional inversion samples the pointwise mounted model: it agrees with the
    exact increments to first order (O(dt) relative, as without a mount)."""
    sc = mounted()
    traj = Trajectory(sc)
    t = traj.sample_times(100, include_zero=False)
    trad = imu.increments(traj, t, 0.01, inversion="traditional")
    ex = imu.increments(traj, t, 0.01)
    base = Trajectory(parse_scenario(SC))
    trad0 = imu.increments(base, t, 0.01, inversion="traditional")
    ex0 = imu.increments(base, t, 0.01)
    for a, b, a0, b0 in zip(trad, ex, trad0, ex0):
        err = np.abs(a - b).max() / np.linalg.norm(b, axis=1).max()
        err0 = np.abs(a0 - b0).max() / np.linalg.norm(b0, axis=1).max()
        print("traditional vs exact, mounted", err, "at base_link", err0)
        assert 1e-6 < err < 3.0 * err0
