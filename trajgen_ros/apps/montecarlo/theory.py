"""
Predicted mean and sigma of the INS errors for an IMU error model: closed forms and the linear
error model they come from.

Closed forms (static, level, ``t`` much shorter than the Schuler period 2 pi sqrt(R/g) = 84.4 min)
-------------------------------------------------------------------------------------------------
With the gyro white-noise density ``N_g`` [rad/sqrt(s)] (the angle random walk, ARW), the
accelerometer white-noise density ``N_a`` [m/s/sqrt(s)] (the velocity random walk, VRW), a gyro
bias ``b_g`` [rad/s] and an accelerometer bias ``b_a`` [m/s^2] constant over the run, and gravity
``g``, the open-loop error equations (below) integrate to, per axis::

    attitude, ARW        sigma_phi(t) = N_g sqrt(t)                          (a random walk)
    velocity, VRW        sigma_v(t)   = N_a sqrt(t)
    velocity, ARW        sigma_v,h(t) = g N_g sqrt(t^3 / 3)   (horizontal: the tilt phi tips g)
    position, ARW        sigma_p,h(t) = g N_g sqrt(t^5 / 20)
    position, VRW        sigma_p(t)   = N_a sqrt(t^3 / 3)
    attitude, bias       phi(t)       = b_g t
    velocity, gyro bias  dv_h(t)      = g b_g t^2 / 2         (horizontal, through the tilt)
    velocity, acc. bias  dv(t)        = b_a t,   position dp(t) = b_a t^2 / 2

the last three for the mean when the bias is fixed (``bias_*``) and for sigma when it is drawn per
run (``turn_on_bias_*``, sigma_b in place of b).  The horizontal velocity from ARW follows from
``dv_E' = g phi_N``: ``dv_E(t) = g int_0^t phi_N(s) ds`` whose variance is
``g^2 N_g^2 int int min(s, s') ds ds' = g^2 N_g^2 t^3 / 3``; one more integral gives
``t^5 / 20`` for the position.  Independent terms add in variance.
(Titterton & Weston 2004, *Strapdown Inertial Navigation Technology*, 2nd ed., ch. 12, the
single-channel error forms; Groves 2013, *Principles of GNSS, Inertial, and Multisensor
Integrated Navigation Systems*, 2nd ed., ch. 14, the short-term error growth of each sensor term.)

The linear error model
----------------------
:func:`predict` evaluates the same physics along the scenario's truth, so a moving vehicle,
Earth rate and the Schuler coupling are included.  With ``phi`` the error rotation in ENU
(``C_est = (I + [phi x]) C_true``, the convention of ``core.evaluate``), ``dv`` and ``dp`` the
ENU velocity and position errors and ``eps_g``, ``eps_a`` the body-frame sensor errors::

    phi' = -omega_in^n x phi - d omega_in^n(dv, dp) + C_b^n eps_g
    dv'  = -[f^n x] phi - (2 omega_ie^n + omega_en^n) x dv + dg^n(dp_up) + C_b^n eps_a
    dp'  = dv

(the phi-angle form of Titterton & Weston 2004 ch. 12 written in ENU; ``d omega_in`` is the
transport- and Earth-rate error from ``dv`` and the latitude error, ``dg`` the vertical gravity
gradient ``2 g / R``.)  The sensor errors are states: constant bias (mean: the fixed bias,
variance: the turn-on bias), first-order Gauss-Markov (``b' = -b / tau + w``,
``E[w w] = 2 sigma^2 / tau``), random walk (``b' = w``, ``E[w w] = K^2``) and the white noise
``N`` as process noise; scale factor, misalignment and g-sensitivity are deterministic and force
the mean through the ideal rates.  Quantization (bounded by the carry, no growth) and saturation
are not modelled, nor are second-order terms: the tilt shortens the vertical specific force by
``g |phi|^2 / 2`` (always downward), which shows in the vertical channel once the tilt reaches
about 10 mrad (an hour of a tactical-grade IMU).  Mean and covariance are propagated exactly
for piecewise-constant ``F`` (``Phi = exp(F h)``) with the process noise by the trapezoid rule.
The Euler-angle errors are the linear map of ``phi`` at the true attitude (differentiated
numerically).
"""

from dataclasses import dataclass

import numpy as np

from trajgen_ros.core import earth
from trajgen_ros.core.evaluate import euler_differences
from trajgen_ros.core.rotation import quat_from_rotvec, quat_multiply, quat_to_mat

#: State layout: attitude, velocity, position, then the body-frame sensor error states.
_PHI, _DV, _DP = slice(0, 3), slice(3, 6), slice(6, 9)
_BIAS = {"gyro": slice(9, 12), "accel": slice(12, 15)}
_GM = {"gyro": slice(15, 18), "accel": slice(18, 21)}
_RW = {"gyro": slice(21, 24), "accel": slice(24, 27)}
_N_STATES = 27
#: Most propagation steps over a run (the step is a whole number of truth samples).
MAX_STEPS = 600


@dataclass(frozen=True)
class Prediction:
    """
    Predicted error statistics at times ``t``.

    Attributes
    ----------
    t : (G,) [s].
    mean, std : dict component name -> (G,) array, the components of
        :data:`trajgen_ros.apps.montecarlo.PREDICTED` (rad, m/s, m).
    """

    t: np.ndarray
    mean: dict
    std: dict


def closed_form_static(model, t, g):
    """
    The closed forms of the module docstring, per axis of a static level IMU (body = nav axes).

    Parameters
    ----------
    model : ImuErrorModel
    t : (G,) times since the start [s].
    g : gravity magnitude [m/s^2].

    Returns
    -------
    dict
        ``attitude_std`` (G, 3) [rad], ``velocity_std`` (G, 3) [m/s] (E, N, U, with the body
        x, y, z axes taken along E, N, U) from the white noise and the turn-on biases.
    """
    t = np.asarray(t, dtype=float)[:, None]
    gy, ac = model.gyro, model.accel
    var_phi = gy.white ** 2 * t + (gy.turn_on_bias * t) ** 2
    var_v = ac.white ** 2 * t + (ac.turn_on_bias * t) ** 2
    # horizontal velocity through the tilt: dv_E' = g phi_N, dv_N' = -g phi_E
    s = t[:, 0]
    for vel_axis, tilt_axis in ((0, 1), (1, 0)):
        var_v[:, vel_axis] += g * g * (gy.white[tilt_axis] ** 2 * s ** 3 / 3.0
                                       + (gy.turn_on_bias[tilt_axis] * s * s / 2.0) ** 2)
    return {"attitude_std": np.sqrt(var_phi), "velocity_std": np.sqrt(var_v)}


def _sensor_inputs(sensor):
    """Initial mean / variance and noise density of the error states of one sensor triad."""
    gm_tau = np.where(np.isfinite(sensor.gm_tau), sensor.gm_tau, np.inf)
    gm_var = np.array(sensor.gm_sigma) ** 2
    return {"bias_mean": np.array(sensor.bias), "bias_var": np.array(sensor.turn_on_bias) ** 2,
            "gm_var": gm_var, "gm_tau": gm_tau,
            "gm_q": np.where(np.isfinite(gm_tau), 2.0 * gm_var / gm_tau, 0.0),
            "rw_q": np.array(sensor.rw) ** 2, "white_q": np.array(sensor.white) ** 2,
            "gain": sensor.gain_matrix, "g_sens": np.array(sensor.g_sensitivity)}


def _expm(A, order=12):
    """
    exp(A) of a stack (K, n, n) by scaling and squaring of the Taylor series (order 12 at a
    scaled norm <= 1/2: truncation below 1e-16 relative).
    """
    norm = np.max(np.sum(np.abs(A), axis=-1), axis=-1)
    s = int(max(0, np.ceil(np.log2(max(float(np.max(norm)), 1e-300) / 0.5))))
    X = A / 2.0 ** s
    E = np.broadcast_to(np.eye(A.shape[-1]), A.shape).copy()
    term = E.copy()
    for k in range(1, order + 1):
        term = term @ X / k
        E += term
    for _ in range(s):
        E = E @ E
    return E


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _f_matrix(lat, r_m, r_n, w_ie, w_en, f_n, mat_nb, grav, base):
    """
    The error-state dynamics matrix F (27, 27) at one time (module docstring).

    ``r_m``, ``r_n``: radii plus height [m]; ``w_ie``, ``w_en``: Earth and transport rate
    (ENU, zero Earth rate when it is off); ``base``: the constant part (sensor-state blocks).
    """
    F = base.copy()
    F[_PHI, _PHI] = -_skew(w_ie + w_en)
    F[_PHI, _DV] = [[0.0, 1.0 / r_m, 0.0], [-1.0 / r_n, 0.0, 0.0], [-np.tan(lat) / r_n, 0.0, 0.0]]
    # the Earth rate seen at the wrong latitude: -(d omega_ie / d lat) dlat, dlat = dp_N / R_M
    F[_PHI, 7] = -np.array([0.0, -w_ie[2], w_ie[1]]) / r_m
    F[_DV, _PHI] = -_skew(f_n)
    F[_DV, _DV] = -_skew(2.0 * w_ie + w_en)
    F[5, 8] = 2.0 * grav / r_n                 # vertical gravity gradient
    for rows, sensor in ((_PHI, "gyro"), (_DV, "accel")):
        F[rows, _BIAS[sensor]] = mat_nb
        F[rows, _GM[sensor]] = mat_nb
        F[rows, _RW[sensor]] = mat_nb
    return F


def predict(model, truth, ideal_imu, *, earth_rate, gravity_model, t_out):
    """
    Mean and sigma of every predicted error component at ``t_out`` (module docstring).

    Parameters
    ----------
    model : ImuErrorModel
    truth : NavStates
        The scenario's truth; the propagation steps are whole numbers of its samples.
    ideal_imu : ImuSamples
        The ideal increments (the deterministic errors' forcing).
    earth_rate : bool
    gravity_model : str
    t_out : (G,) output times [s] within the truth's span.

    Returns
    -------
    Prediction
        Components ``tilt_east_rad``, ``tilt_north_rad``, ``heading_rad``, ``roll_rad``,
        ``pitch_rad``, ``yaw_rad``, ``vel_{east,north,up}_mps``, ``pos_{east,north,up}_m``.
    """
    t_truth = np.asarray(truth.t, dtype=float)
    step = max(1, int(np.ceil((len(t_truth) - 1) / MAX_STEPS)))
    nodes = np.arange(0, len(t_truth), step)
    if nodes[-1] != len(t_truth) - 1:
        nodes = np.append(nodes, len(t_truth) - 1)
    inputs = {"gyro": _sensor_inputs(model.gyro), "accel": _sensor_inputs(model.accel)}
    mean = np.zeros(_N_STATES)
    P = np.zeros((_N_STATES, _N_STATES))
    Qc = np.zeros(_N_STATES)
    for sensor, rows in (("gyro", _PHI), ("accel", _DV)):
        s = inputs[sensor]
        mean[_BIAS[sensor]] = s["bias_mean"]
        P[_BIAS[sensor], _BIAS[sensor]] = np.diag(s["bias_var"])
        P[_GM[sensor], _GM[sensor]] = np.diag(s["gm_var"])
        Qc[_GM[sensor]] = s["gm_q"]
        Qc[_RW[sensor]] = s["rw_q"]
        Qc[rows] = 0.0
    lat, h, v_n = truth.lat, truth.h, truth.v_n
    mats = quat_to_mat(truth.q_nb[nodes])                   # body FLU -> ENU
    grav = earth.gravity_magnitude(lat[nodes], h[nodes], gravity_model)
    w_ie = earth.earth_rate_n(lat[nodes]) if earth_rate else np.zeros((len(nodes), 3))
    w_en = earth.transport_rate_n(lat[nodes], h[nodes], v_n[nodes])
    g_n = np.zeros((len(nodes), 3))
    g_n[:, 2] = -grav
    f_n = truth.a_n[nodes] - g_n + np.cross(2.0 * w_ie + w_en, v_n[nodes])
    r_m, r_n = earth.radii(lat[nodes])
    r_m, r_n = r_m + h[nodes], r_n + h[nodes]
    base = np.zeros((_N_STATES, _N_STATES))
    base[_DP, _DV] = np.eye(3)
    for sensor in ("gyro", "accel"):
        tau = inputs[sensor]["gm_tau"]
        base[_GM[sensor], _GM[sensor]] = np.diag(np.where(np.isfinite(tau), -1.0 / tau, 0.0))
    Q = np.diag(Qc)
    for sensor, rows in (("gyro", _PHI), ("accel", _DV)):
        Q[rows, rows] = np.diag(inputs[sensor]["white_q"])
    imu_t = np.asarray(ideal_imu.t)
    cum_th = np.vstack([np.zeros(3), np.cumsum(ideal_imu.dtheta, axis=0)])
    cum_v = np.vstack([np.zeros(3), np.cumsum(ideal_imu.dv, axis=0)])
    eps = 1e-9 * float(ideal_imu.dt)
    steps = len(nodes) - 1
    dts = np.diff(t_truth[nodes])
    Fs = np.array([_f_matrix(lat[nodes[k]], r_m[k], r_n[k], w_ie[k], w_en[k], f_n[k], mats[k],
                             grav[k], base) for k in range(steps)])
    phis = _expm(Fs * dts[:, None, None])                 # exact for F constant over the step
    # deterministic forcing: (gain - I) x rate (+ G f for the gyro), mean over each step
    i0 = np.searchsorted(imu_t, t_truth[nodes[:-1]] + eps)
    i1 = np.searchsorted(imu_t, t_truth[nodes[1:]] + eps)
    rate = (cum_th[i1] - cum_th[i0]) / dts[:, None]
    force = (cum_v[i1] - cum_v[i0]) / dts[:, None]
    eye3 = np.eye(3)
    u = np.zeros((steps, _N_STATES))
    u[:, _PHI] = np.einsum("kij,kj->ki", mats[:-1], rate @ (inputs["gyro"]["gain"] - eye3).T
                           + force @ inputs["gyro"]["g_sens"].T)
    u[:, _DV] = np.einsum("kij,kj->ki", mats[:-1], force @ (inputs["accel"]["gain"] - eye3).T)
    Fu = np.einsum("kij,kj->ki", Fs, u)
    FFu = np.einsum("kij,kj->ki", Fs, Fu)
    drive = u * dts[:, None] + Fu * (dts ** 2 / 2.0)[:, None] + FFu * (dts ** 3 / 6.0)[:, None]
    Gs = np.broadcast_to(np.eye(_N_STATES), (steps, _N_STATES, _N_STATES)).copy()
    Gs[:, _PHI, _PHI] = mats[:-1]
    Gs[:, _DV, _DV] = mats[:-1]
    GQG = Gs @ Q @ np.swapaxes(Gs, 1, 2)
    Qd = 0.5 * (phis @ GQG @ np.swapaxes(phis, 1, 2) + GQG) * dts[:, None, None]   # trapezoid
    out_means, out_covs = [mean.copy()], [P.copy()]
    for k in range(steps):
        mean = phis[k] @ mean + drive[k]
        P = phis[k] @ P @ phis[k].T + Qd[k]
        out_means.append(mean)
        out_covs.append(P)
    t_nodes = t_truth[nodes]
    means = np.array(out_means)
    covs = np.array(out_covs)
    t_out = np.asarray(t_out, dtype=float)
    m_out = np.stack([np.interp(t_out, t_nodes, means[:, j]) for j in range(9)], axis=-1)
    c_flat = covs[:, :9, :9].reshape(len(t_nodes), 81)
    c_out = np.stack([np.interp(t_out, t_nodes, c_flat[:, j]) for j in range(81)],
                     axis=-1).reshape(len(t_out), 9, 9)
    std = np.sqrt(np.maximum(np.diagonal(c_out, axis1=1, axis2=2), 0.0))
    names = ("tilt_east_rad", "tilt_north_rad", "heading_rad", "vel_east_mps", "vel_north_mps",
             "vel_up_mps", "pos_east_m", "pos_north_m", "pos_up_m")
    pred_mean = {n: m_out[:, j] for j, n in enumerate(names)}
    pred_std = {n: std[:, j] for j, n in enumerate(names)}
    J = _euler_jacobian(truth, t_out)
    p_phi = c_out[:, :3, :3]
    e_cov = np.einsum("gij,gjk,glk->gil", J, p_phi, J)
    e_mean = np.einsum("gij,gj->gi", J, m_out[:, :3])
    for j, n in enumerate(("roll_rad", "pitch_rad", "yaw_rad")):
        pred_mean[n] = e_mean[:, j]
        pred_std[n] = np.sqrt(np.maximum(e_cov[:, j, j], 0.0))
    return Prediction(t=t_out, mean=pred_mean, std=pred_std)


def _euler_jacobian(truth, t_out, step=1e-6):
    """
    (G, 3, 3) derivative of (roll, pitch, yaw) errors by the ENU error rotation phi at ``t_out``.

    Central differences of ``core.evaluate.euler_differences`` of ``exp(+-step e_k) q_true``
    against ``q_true`` (exact to O(step^2) away from the pitch +-90 deg singularity).
    """
    idx = np.clip(np.searchsorted(truth.t, t_out - 1e-9), 0, len(truth.t) - 1)
    q = truth.q_nb[idx]
    J = np.zeros((len(idx), 3, 3))
    for k in range(3):
        e = np.zeros((len(idx), 3))
        e[:, k] = step
        plus = euler_differences(quat_multiply(quat_from_rotvec(e), q), q)
        minus = euler_differences(quat_multiply(quat_from_rotvec(-e), q), q)
        J[:, :, k] = (plus - minus) / (2.0 * step)
    return J
