"""
Exact truth: analytic checks of every motion of the paper, continuity, convergence.

Attitude and velocity are closed form, so they are checked to ~1e-12 (double rounding of
angles of order 1 evaluated through trigonometric functions).  Position (Picard iteration
on Chebyshev cells, ``core.position``) is checked against an independent ECEF ODE to 1e-12
of the distance travelled.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from conftest import SCENARIOS, traj_of
from trajgen_ros.core import MAT_FLU_RFU, earth
from trajgen_ros.core.rotation import (euler_from_mat_bn, mat_bn_from_euler, mat_to_quat,
                                       omega_nb_b_from_euler_rates, quat_to_mat)
from trajgen_ros.core.scenario import parse_scenario
from trajgen_ros.config import load_scenario
from trajgen_ros.core.trajectory import Trajectory

DEG = math.pi / 180


def test_table1_speed_and_distance():
    traj = Trajectory(load_scenario(SCENARIOS / "paper_table1.yaml"))
    tr = traj.evaluate(np.array([0.0, 100.0, 150.0]))
    assert np.allclose(tr.v_n[1], [0.0, 10.0, 0.0], atol=1e-12)
    assert np.allclose(tr.v_n[2], [0.0, 10.0, 0.0], atol=1e-12)
    # distance along the meridian, independently: integral of (R_M + h) dlat
    h = traj.scenario.h0
    arc = lambda a, b: quad(lambda lat: earth.radii(lat)[0] + h, a, b, epsabs=1e-13, epsrel=1e-13)[0]
    # 500 m to 1e-12 relative; quad's own error at epsrel 1e-13 is 5e-11 m
    assert arc(tr.lat[0], tr.lat[1]) == pytest.approx(500.0, abs=5e-10)
    assert arc(tr.lat[1], tr.lat[2]) == pytest.approx(500.0, abs=5e-10)
    assert np.allclose(tr.h, h, atol=1e-9) and np.allclose(tr.lon, tr.lon[0], atol=1e-15)


@pytest.mark.parametrize("bank, heading", [(20.0, 90.0), (-30.0, 45.0), (5.0, 180.0)])
def test_turn_heading_speed_bank(bank, heading):
    traj = traj_of([{"type": "accelerate", "duration_s": 10, "accel_mps2": 2.0},
                    {"type": "turn", "bank_deg": bank, "roll_rate_dps": 5, "heading_change_deg": heading}])
    t = np.linspace(10.0, traj.duration, 2001)
    tr = traj.evaluate(t)
    psi, theta, gamma = euler_from_mat_bn(tr.mat_bn)
    dpsi = math.remainder(psi[-1] - psi[0], 2 * math.pi)
    # toward the lowered wing: right wing down (bank > 0) turns clockwise (psi decreases)
    expected = -math.copysign(heading * DEG, bank)
    if abs(heading) == 180.0:
        assert abs(abs(dpsi) - math.pi) < 1e-12
    else:
        assert dpsi == pytest.approx(expected, abs=1e-12)
    assert np.allclose(np.linalg.norm(tr.v_n, axis=1), 20.0, rtol=1e-13)
    assert abs(gamma[-1]) < 1e-12 and np.max(np.abs(gamma)) == pytest.approx(abs(bank) * DEG, abs=1e-12)
    # coordinated: the constant-bank phase has psi' = -g tan(bank)/V
    g = earth.gravity_magnitude(traj.scenario.lat0, traj.scenario.h0, "wgs84")
    mid = np.argmin(np.abs(t - (10 + abs(bank) / 5 + 0.5)))
    w = tr.omega_nb_b[mid]
    assert w[2] == pytest.approx(-g * math.tan(bank * DEG) / 20.0 * math.cos(bank * DEG), rel=1e-4)


def test_climb_height():
    v, pitch, rate, tc = 20.0, 8.0 * DEG, 2.0 * DEG, 15.0
    traj = traj_of([{"type": "accelerate", "duration_s": 10, "accel_mps2": 2.0},
                    {"type": "pitch", "pitch_deg": 8, "pitch_rate_dps": 2, "climb_duration_s": tc}])
    tr = traj.evaluate(np.array([10.0, traj.duration]))
    dh = 2 * v * (1 - math.cos(pitch)) / rate + v * math.sin(pitch) * tc
    assert tr.h[1] - tr.h[0] == pytest.approx(dh, abs=1e-8)
    psi, theta, gamma = euler_from_mat_bn(tr.mat_bn[1:])
    assert abs(theta[0]) < 1e-14
    traj2 = traj_of([{"type": "accelerate", "duration_s": 10, "accel_mps2": 2.0},
                     {"type": "pitch", "pitch_deg": -8, "pitch_rate_dps": 2, "height_change_m": -50}])
    tr2 = traj2.evaluate(np.array([10.0, traj2.duration]))
    assert tr2.h[1] - tr2.h[0] == pytest.approx(-50.0, abs=1e-8)


@pytest.mark.parametrize("kind", ["coning", "paddling", "coning_precession"])
def test_oscillation_attitudes_closed_form(kind):
    a, w, c = 1.0 * DEG, 0.2 * math.pi, 0.001
    seg = {"type": kind, "duration_s": 30.0, "omega_rad_s": "0.2*pi"}
    if kind == "paddling":
        seg.update(angle_deg=1.0, amplitude_m=0.001)
    else:
        seg["cone_angle_deg"] = 1.0
    if kind == "coning_precession":
        seg["precession_rate_rad_s"] = c
    traj = traj_of([seg])
    t = np.linspace(0, 30, 1501)
    psi, theta, gamma = euler_from_mat_bn(traj.evaluate(t).mat_bn)
    th_ref = a * np.sin(w * t) + (c * t if kind == "coning_precession" else 0.0)   # eq. 9-11
    ga_ref = np.zeros_like(t) if kind == "paddling" else a * (1 - np.cos(w * t))
    assert np.max(np.abs(theta - th_ref)) < 1e-13
    assert np.max(np.abs(gamma - ga_ref)) < 1e-13
    assert np.max(np.abs(psi)) < 1e-13
    if kind == "paddling":  # body forward acceleration p w^2 sin(w t), eq. 10
        tr = traj.evaluate(t)
        a_b = np.einsum("nij,nj->ni", tr.mat_bn, tr.a_n)
        assert np.allclose(a_b[:, 1], 0.001 * w * w * np.sin(w * t), atol=1e-15)
        assert np.allclose(a_b[:, [0, 2]], 0.0, atol=1e-15)


def test_classical_coning_closed_form():
    a, f = 5.0 * DEG, 2.0
    traj = traj_of([{"type": "coning", "model": "classical", "duration_s": 3.0,
                     "cone_angle_deg": 5.0, "frequency_hz": f}], body_axes="rfu")
    t = np.linspace(0, 3, 301)
    tr = traj.evaluate(t)
    W = 2 * math.pi * f
    # the body z axis (cone axis) stays on a cone of half-angle a about its start direction
    z_n = tr.mat_bn[:, 2, :]
    s = math.sin(a / 2)
    q = np.stack([s * np.cos(W * t), s * np.sin(W * t), 0 * t, math.cos(a / 2) + 0 * t], -1)
    m = quat_to_mat(np.array([s, 0, 0, math.cos(a / 2)])).T @ quat_to_mat(q)
    assert np.allclose(tr.mat_bn, np.transpose(m, (0, 2, 1)), atol=1e-15)
    assert np.allclose(np.linalg.norm(tr.omega_nb_b[:, :2], axis=1), W * math.sin(a), rtol=1e-14)
    assert np.allclose(tr.omega_nb_b[:, 2], -2 * W * s * s, rtol=1e-14)
    assert z_n.shape == (301, 3)


@pytest.mark.parametrize("name", ["default", "route_duxford", "route instant"])
def test_continuity_at_every_boundary(name):
    if name == "route instant":     # a route with instant joins, between two holds
        from test_route import ROUTE_SMALL
        traj = Trajectory(parse_scenario(ROUTE_SMALL["instant"]))
    else:
        traj = Trajectory(load_scenario(SCENARIOS / f"{name}.yaml"))
    for j in range(1, len(traj.pieces)):
        tb = traj.pieces[j].t0
        left = traj.evaluate(np.array([tb]), piece=np.array([j - 1]))
        right = traj.evaluate(np.array([tb]), piece=np.array([j]))
        assert np.allclose(left.mat_bn, right.mat_bn, atol=1e-12), j
        assert np.allclose(left.v_n, right.v_n, atol=1e-11), j
        assert abs(left.lat[0] - right.lat[0]) < 1e-15 and abs(left.h[0] - right.h[0]) < 1e-9


def test_stationary_stays_put():
    traj = traj_of([{"type": "hold", "duration_s": 3600.0}])
    tr = traj.evaluate(np.linspace(0, 3600, 11))
    assert np.all(tr.v_n == 0.0) and np.all(tr.a_n == 0.0) and np.all(tr.omega_nb_b == 0.0)
    assert np.all(tr.lat == tr.lat[0]) and np.all(tr.lon == tr.lon[0]) and np.all(tr.h == 100.0)


def ecef_reference(traj, times):
    """
    Positions by a different formulation: ``r_e' = C_n^e(r_e) v_n(t)`` integrated in ECEF
    (DOP853 on the displacement from each piece start, rtol 3e-14), with the same closed-form
    velocity; converted to geodetic only to compare.  Returns ECEF positions at ``times``.
    """
    from scipy.integrate import solve_ivp
    out = np.empty((len(times), 3))
    r0 = earth.geodetic_to_ecef(traj.scenario.lat0, traj.scenario.lon0, traj.scenario.h0)
    for k, pc in enumerate(traj.pieces):
        base = r0.copy()

        def rhs(tau, d):
            lat, lon, _ = earth.ecef_to_geodetic(base + d)
            v, _ = pc.velocity(np.array([tau]))
            return earth.mat_ne(lat, lon).T @ v[0]
        w = max(pc.max_omega, getattr(pc.velocity_model, "max_omega", 0.0))
        sol = solve_ivp(rhs, (0.0, pc.T), np.zeros(3), method="DOP853", rtol=3e-14,
                        atol=1e-12, dense_output=True,
                        max_step=np.inf if w == 0 else 2 * np.pi / w / 8)
        sel = (times >= pc.t0) & (times <= pc.t0 + pc.T)
        if np.any(sel):     # a piece shorter than the spacing of the times may hold none
            out[sel] = base + sol.sol(times[sel] - pc.t0).T
        r0 = base + sol.y[:, -1]
    return out


@pytest.mark.parametrize("name", ["default", "paper_table5", "route_duxford"])
def test_position_against_an_independent_formulation(name):
    """Geodetic ODE vs ECEF ODE: error <= 1e-12 of the distance travelled."""
    traj = Trajectory(load_scenario(SCENARIOS / f"{name}.yaml"))
    t = np.linspace(0.0, traj.duration, 301)
    tr = traj.evaluate(t)
    ours = earth.geodetic_to_ecef(tr.lat, tr.lon, tr.h)
    ref = ecef_reference(traj, t)
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ref, axis=0), axis=1))])
    err = np.linalg.norm(ours - ref, axis=1)
    print(name, "max position error", err.max(), "m over", travelled[-1], "m")
    # ECEF coordinates are ~6.4e6 m: their rounding (~1e-9 m) is the floor of the comparison
    assert np.all(err <= 1e-12 * travelled + 5e-9)


def test_rfu_flu_and_euler_roundtrip():
    rng = np.random.default_rng(12345)
    n = 2000
    psi = rng.uniform(-math.pi, math.pi, n)
    theta = rng.uniform(-1.5, 1.5, n)
    gamma = rng.uniform(-math.pi, math.pi, n)
    m = mat_bn_from_euler(psi, theta, gamma)
    assert np.allclose(np.einsum("nij,nkj->nik", m, m), np.eye(3), atol=1e-14)
    p2, t2, g2 = euler_from_mat_bn(m)
    assert np.allclose(np.remainder(p2 - psi + math.pi, 2 * math.pi) - math.pi, 0, atol=1e-12)
    assert np.allclose(t2, theta, atol=1e-12)
    assert np.allclose(np.remainder(g2 - gamma + math.pi, 2 * math.pi) - math.pi, 0, atol=1e-12)
    v = rng.normal(size=(n, 3))
    flu = v @ MAT_FLU_RFU.T
    assert np.array_equal(flu, np.stack([v[:, 1], -v[:, 0], v[:, 2]], -1))
    q = mat_to_quat(np.transpose(m, (0, 2, 1)))
    assert np.allclose(quat_to_mat(q), np.transpose(m, (0, 2, 1)), atol=1e-14)
    # eq. 13 against a numerical derivative of eq. 12: [w x] = -C' C^T ... (C = C_n^b)
    rates = rng.normal(size=(3,)) * 0.3
    h = 1e-6
    c0 = mat_bn_from_euler(psi[0], theta[0], gamma[0])
    c1 = mat_bn_from_euler(psi[0] + h * rates[0], theta[0] + h * rates[1], gamma[0] + h * rates[2])
    cm = mat_bn_from_euler(psi[0] - h * rates[0], theta[0] - h * rates[1], gamma[0] - h * rates[2])
    wx = -(c1 - cm) / (2 * h) @ c0.T
    w = omega_nb_b_from_euler_rates(theta[0], gamma[0], *rates)
    assert np.allclose([wx[2, 1], wx[0, 2], wx[1, 0]], w, atol=1e-8)
