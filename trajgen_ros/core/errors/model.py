"""
The parsed IMU error model and its application to ideal increments.

Model and order of application
------------------------------
On each interval ``(t_{k-1}, t_k]`` of length ``dt``, per sensor, with ``x`` the ideal increment
(dtheta or dv, FLU body frame)::

  1. y = diag(1 + s) M x  (+ G dv_true for the gyro)     scale factor, misalignment, g-sens.
  2. y += (b + b_on) dt + w_k + I_gm,k + I_rw,k          biases and noises (eq. 23, 28)
  3. y = clip(y, -R dt, +R dt)                             saturation of the interval's mean
  4. output = quantized y with the residual carried        rate / specific force

The stochastic terms ``w``, ``I_gm``, ``I_rw`` and the quantization are the exact
discretizations of :mod:`.discretize`; the turn-on bias ``b_on ~ N(0, sigma_on^2)`` is drawn
per axis once per run (one call of :meth:`ImuErrorModel.apply`, or one
:meth:`ImuErrorModel.stream`).

Streaming
---------
:meth:`ImuErrorModel.stream` returns an :class:`ErrorStream` whose ``apply`` takes the run
block by block: the turn-on bias is drawn once, the Gauss-Markov and random-walk states and
the quantization carry go from block to block, and every term's random stream continues.
Consecutive blocks of any sizes give, bit for bit, what one :meth:`ImuErrorModel.apply`
call over the whole run gives (``apply`` is the one-block case).

Randomness
----------
All draws come from the injected ``numpy.random.Generator``: :meth:`ImuErrorModel.apply`
(or :meth:`ImuErrorModel.stream`) takes a fixed number of integers from it to seed a
``SeedSequence`` and spawns one child
stream per (sensor, term).  So the same configuration and generator state give
byte-identical output; switching a term on or off does not change the draws of the other
terms; and the first n samples of a longer run equal a run of n samples.  An ideal model
draws nothing.

Errors
------
Bad arguments a user can cause (a period, increment arrays of the wrong shape) raise
:class:`~trajgen_ros.core.validation.InputError` naming the argument; an ``rng`` that is not
a ``numpy.random.Generator`` is a programming error and raises ``TypeError``.
"""

import math
from dataclasses import dataclass

import numpy as np

from trajgen_ros.core.validation import InputError, ProgrammingError

from .discretize import GaussMarkovState, QuantizerState, RandomWalkState, white_increments

__all__ = ["ErrorStream", "ImuErrorModel", "SENSORS", "SensorErrors", "TERMS"]

#: The two sensor triads, in the order of their random streams.
SENSORS = ("gyro", "accel")
#: The error terms of one sensor, the fields of :class:`SensorErrors`.
TERMS = ("bias", "turn_on_bias", "white", "gm_sigma", "gm_tau", "rw", "scale_factor",
         "misalignment", "g_sensitivity", "range", "quantum")


@dataclass(frozen=True, eq=False)
class SensorErrors:
    """
    Error terms of one sensor triad, SI units, per FLU axis.

    Attributes
    ----------
    bias : (3,) constant bias [rad/s | m/s^2].
    turn_on_bias : (3,) 1-sigma of the bias drawn once per run [rad/s | m/s^2].
    white : (3,) white-noise density N [rad/s/sqrt(Hz) = rad/sqrt(s) | m/s^2/sqrt(Hz)].
    gm_sigma : (3,) Gauss-Markov 1-sigma [rad/s | m/s^2].
    gm_tau : (3,) Gauss-Markov correlation time [s] (inf where unused).
    rw : (3,) random-walk density K [rad/s^1.5 | m/s^2.5].
    scale_factor : (3,) scale-factor error [-].
    misalignment : (3, 3) sensor axes in the body frame (identity: none).
    g_sensitivity : (3, 3) gyro error rate per specific force [rad/s / (m/s^2)] (zeros).
    range : (3,) saturation of the mean rate / specific force [rad/s | m/s^2] (inf: none).
    quantum : (3,) increment quantum [rad | m/s] (0: none).
    """

    bias: np.ndarray
    turn_on_bias: np.ndarray
    white: np.ndarray
    gm_sigma: np.ndarray
    gm_tau: np.ndarray
    rw: np.ndarray
    scale_factor: np.ndarray
    misalignment: np.ndarray
    g_sensitivity: np.ndarray
    range: np.ndarray
    quantum: np.ndarray

    def __post_init__(self):
        for name in TERMS:
            arr = np.array(getattr(self, name), dtype=np.float64)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @classmethod
    def ideal(cls) -> "SensorErrors":
        """A sensor without any error (every term at its neutral value)."""
        z = np.zeros(3)
        return cls(bias=z.copy(), turn_on_bias=z.copy(), white=z.copy(),
                   gm_sigma=z.copy(), gm_tau=np.full(3, np.inf), rw=z.copy(),
                   scale_factor=z.copy(), misalignment=np.eye(3),
                   g_sensitivity=np.zeros((3, 3)), range=np.full(3, np.inf),
                   quantum=z.copy())

    @property
    def gain_matrix(self) -> np.ndarray:
        """(3, 3) ``diag(1 + scale_factor) @ misalignment``."""
        return (1.0 + self.scale_factor)[:, None] * self.misalignment

    @property
    def is_ideal(self) -> bool:
        """True when the sensor adds no error at all."""
        return (not np.any(self.bias) and not np.any(self.turn_on_bias)
                and not np.any(self.white) and not np.any(self.gm_sigma)
                and not np.any(self.rw) and not np.any(self.scale_factor)
                and np.array_equal(self.misalignment, np.eye(3))
                and not np.any(self.g_sensitivity)
                and bool(np.all(np.isinf(self.range))) and not np.any(self.quantum))

    def white_variance(self, dt: float) -> np.ndarray:
        """
        (3,) variance of the white part of the mean rate / specific force over ``dt``.

        ``N^2 / dt`` from the white noise plus ``q^2 / (6 dt^2)`` from quantization with
        carry (the output error ``(r_{k-1} - r_k) / dt`` of residuals uniform on one quantum).
        """
        return self.white ** 2 / dt + self.quantum ** 2 / (6.0 * dt * dt)


# child-stream indices of SeedSequence.spawn, fixed so that terms do not share draws
_STREAM = {(s, t): 5 * i + j for i, s in enumerate(SENSORS)
           for j, t in enumerate(("turn_on_bias", "white", "gm", "rw", "quantum"))}
_N_STREAMS = 10


@dataclass(frozen=True, eq=False)
class ImuErrorModel:
    """
    Gyro and accelerometer error model, built by :func:`~.units.parse_error_model`.

    Attributes
    ----------
    name : preset name, ``"ideal"``, ``"custom"``, or ``"<preset> (modified)"``.
    gyro, accel : :class:`SensorErrors`, SI units.
    config : the effective configuration in primary datasheet keys (a dict that
        ``parse_error_model`` accepts and that reproduces this model).
    """

    name: str
    gyro: SensorErrors
    accel: SensorErrors
    config: dict

    @property
    def is_ideal(self) -> bool:
        """True when neither sensor adds any error (``apply`` is then the identity)."""
        return self.gyro.is_ideal and self.accel.is_ideal

    def rate_variance(self, dt: float) -> np.ndarray:
        """
        Per-axis variance of the gyro white noise as seen in ``dtheta / dt``.

        Parameters
        ----------
        dt : sample period [s].

        Returns
        -------
        (3,) [rad^2/s^2]: ``N^2 / dt + q^2 / (6 dt^2)`` (white noise and carried
        quantization; biases, Gauss-Markov and random walk are not white and are left out).
        Zero only if the gyro has neither white noise nor quantization.

        Raises
        ------
        InputError
            ``dt`` not a positive finite number.
        """
        return self.gyro.white_variance(_check_dt(dt))

    def accel_variance(self, dt: float) -> np.ndarray:
        """
        Per-axis variance of the accelerometer white noise as seen in ``dv / dt``.

        Same definition and errors as :meth:`rate_variance`, [m^2/s^4].
        """
        return self.accel.white_variance(_check_dt(dt))

    def describe(self) -> str:
        """One-line summary: name and the non-zero terms in their primary datasheet keys."""
        parts = [self.name]
        for sensor in SENSORS:
            items = self.config.get(sensor, {})
            if items:
                text = ", ".join(f"{k}={_fmt(v)}" for k, v in items.items())
                parts.append(f"{sensor}: {text}")
        return "; ".join(parts)

    def output_variance(self, dtheta: np.ndarray, dv: np.ndarray, *,
                        dt: float) -> tuple[np.ndarray, np.ndarray]:
        """
        Per-axis expected mean-square error of the output rate and specific force over a run.

        This is what ``sensor_msgs/Imu`` carries as ``angular_velocity_covariance`` and
        ``linear_acceleration_covariance`` (diagonal): the white part of
        :meth:`rate_variance` / :meth:`accel_variance` plus the mean square of every other
        term over the run of ``N = len(dtheta)`` samples: ``bias^2 + sigma_turn_on^2 +
        sigma_GM^2 + K^2 N dt / 2`` (random walk, mean of ``K^2 t``) and the run mean of the
        squared deterministic error ``((diag(1+s) M - I) y + G f)`` of the ideal signal ``y``
        (scale factor, misalignment, g-sensitivity).  Saturation is left out.  Non-zero on
        every axis a non-ideal term acts on.  :meth:`output_variance_from_rates` is the same
        with the ideal signal given as samples of the rate and specific force.

        Parameters
        ----------
        dtheta, dv : (N, 3) ideal increments, FLU [rad], [m/s].
        dt : sample period [s].

        Returns
        -------
        (gyro_var [rad^2/s^2], accel_var [m^2/s^4]), each (3,).

        Raises
        ------
        InputError
            ``dt`` not a positive finite number, or an array not of shape (N, 3).
        """
        dt = _check_dt(dt)
        dtheta = _check_increments(dtheta, "dtheta")
        dv = _check_increments(dv, "dv")
        return self._output_variance(dtheta / dt, dv / dt, dt, dtheta.shape[0] * dt)

    def output_variance_from_rates(self, rate: np.ndarray, force: np.ndarray, *, dt: float,
                                   duration: float) -> tuple[np.ndarray, np.ndarray]:
        """
        :meth:`output_variance` with the run mean of the deterministic error taken over
        samples of the ideal signal instead of the whole run's increments.

        The white, bias, turn-on, Gauss-Markov and random-walk parts are exact as in
        :meth:`output_variance` (the random walk's from ``duration``); the mean square of
        ``(diag(1+s) M - I) omega + G f`` (gyro) and ``(diag(1+s) M - I) f`` (accelerometer)
        is the mean over the M given samples.  With the samples at evenly spaced interval
        midpoints this estimates the mean over the increments ``y / dt``: each mean
        increment differs from the midpoint value by ``dt^2 x'' / 24`` (midpoint rule, x the
        rate or specific force), and fewer samples than intervals add the error of an
        M-point rule for the run mean.

        Parameters
        ----------
        rate : (M, 3) ideal rate omega_ib^b, FLU [rad/s].
        force : (M, 3) ideal specific force f^b, FLU [m/s^2].
        dt : sample period [s].
        duration : run length N dt [s] (random-walk part).

        Returns
        -------
        (gyro_var [rad^2/s^2], accel_var [m^2/s^4]), each (3,).

        Raises
        ------
        InputError
            ``dt`` not a positive finite number, ``duration`` negative or not finite, or an
            array not of shape (M, 3).
        """
        dt = _check_dt(dt)
        rate = _check_increments(rate, "rate")
        force = _check_increments(force, "force")
        try:
            duration = float(duration)
        except (TypeError, ValueError):
            raise InputError("duration", "must be a number >= 0 [s]", duration) from None
        if not (duration >= 0.0 and math.isfinite(duration)):
            raise InputError("duration", "must be a finite number >= 0 [s]", duration)
        return self._output_variance(rate, force, dt, duration)

    def _output_variance(self, rate, force, dt, duration):
        out = []
        for s, x, f in ((self.gyro, rate, force), (self.accel, force, None)):
            var = (s.white_variance(dt) + s.bias ** 2 + s.turn_on_bias ** 2 + s.gm_sigma ** 2
                   + s.rw ** 2 * duration / 2.0)
            if x.shape[0]:
                det = x @ (s.gain_matrix - np.eye(3)).T
                if f is not None:
                    det = det + f @ s.g_sensitivity.T
                var = var + np.mean(det * det, axis=0)
            out.append(var)
        return out[0], out[1]

    def apply(self, dtheta: np.ndarray, dv: np.ndarray, *, dt: float,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """
        Add the sensor errors to ideal increments (the whole run as one block of
        :meth:`stream`).

        Parameters
        ----------
        dtheta : (N, 3) ideal angular increments, FLU [rad].
        dv : (N, 3) ideal velocity increments (integral of specific force), FLU [m/s].
        dt : sample period [s] (the interval of every sample).
        rng : numpy.random.Generator, the only source of randomness (not used by an ideal
            model, nor for N = 0).

        Returns
        -------
        (dtheta_out, dv_out) : (N, 3) float64 increments as the IMU outputs them, with the
        terms applied in the order of the module docstring.

        Raises
        ------
        InputError
            An array not of shape (N, 3), ``dv`` not of the shape of ``dtheta``, or ``dt``
            not a positive finite number.
        ProgrammingError
            ``rng`` is not a ``numpy.random.Generator``.
        """
        dtheta, dv = _check_pair(dtheta, dv)
        dt = _check_dt(dt)
        if self.is_ideal or dtheta.shape[0] == 0:
            return dtheta.copy(), dv.copy()
        return self.stream(dt=dt, rng=rng).apply(dtheta, dv)

    def stream(self, *, dt: float, rng: np.random.Generator) -> "ErrorStream":
        """
        A stateful applier of this model to a run taken block by block.

        Parameters
        ----------
        dt : sample period [s].
        rng : numpy.random.Generator; a non-ideal model takes the seeds of its child streams
            from it here (the same draws as :meth:`apply`), an ideal one draws nothing.

        Returns
        -------
        ErrorStream
            ``apply(dtheta, dv)`` per block; consecutive blocks give what one
            :meth:`apply` over their concatenation gives, bit for bit.

        Raises
        ------
        InputError
            ``dt`` not a positive finite number.
        ProgrammingError
            ``rng`` is not a ``numpy.random.Generator`` (non-ideal model).
        """
        return ErrorStream(self, _check_dt(dt), rng)


class ErrorStream:
    """
    An :class:`ImuErrorModel` applied to consecutive blocks of one run
    (:meth:`ImuErrorModel.stream`): the turn-on bias drawn once, the Gauss-Markov and
    random-walk states and the quantization carry carried, every term's stream continued.

    Attributes
    ----------
    model : ImuErrorModel
    dt : sample period [s].
    carries_state : bool
        True when a block's output depends on the earlier blocks (white noise, Gauss-Markov,
        random walk or quantization on): such a run cannot be resumed in the middle without
        applying the earlier blocks.
    """

    def __init__(self, model, dt, rng):
        self.model = model
        self.dt = dt
        self._sensors = None
        self.carries_state = False
        if model.is_ideal:
            return
        if not isinstance(rng, np.random.Generator):
            raise ProgrammingError("rng must be a numpy.random.Generator, "
                                   f"got {type(rng).__name__}")
        entropy = [int(v) for v in rng.integers(0, 2 ** 32, size=4, dtype=np.uint64)]
        streams = np.random.SeedSequence(entropy).spawn(_N_STREAMS)
        gens = {key: np.random.Generator(np.random.PCG64(streams[i]))
                for key, i in _STREAM.items()}
        self._sensors = (_SensorStream(model.gyro, dt, gens, "gyro"),
                         _SensorStream(model.accel, dt, gens, "accel"))
        self.carries_state = any(s.carries_state for s in self._sensors)

    def apply(self, dtheta: np.ndarray, dv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Add the sensor errors to the next block of ideal increments.

        Parameters
        ----------
        dtheta, dv : (n, 3) ideal increments of the block, FLU [rad], [m/s].

        Returns
        -------
        (dtheta_out, dv_out) : (n, 3) float64, as :meth:`ImuErrorModel.apply`.

        Raises
        ------
        InputError
            An array not of shape (n, 3), or ``dv`` not of the shape of ``dtheta``.
        """
        dtheta, dv = _check_pair(dtheta, dv)
        if self._sensors is None or dtheta.shape[0] == 0:
            return dtheta.copy(), dv.copy()
        gyro, accel = self._sensors
        return gyro.apply(dtheta, dv), accel.apply(dv, None)


class _SensorStream:
    """Steps 1-4 of the module docstring for one sensor, block by block."""

    def __init__(self, s, dt, gens, sensor):
        self.s = s
        self.dt = dt
        self.ideal = s.is_ideal
        self.carries_state = False
        if self.ideal:
            return
        gain = s.gain_matrix
        self.gain_t = None if np.array_equal(gain, np.eye(3)) else gain.T
        self.gsens_t = (s.g_sensitivity.T if sensor == "gyro" and np.any(s.g_sensitivity)
                        else None)
        bias = s.bias.copy()
        if np.any(s.turn_on_bias):
            bias = bias + s.turn_on_bias * gens[(sensor, "turn_on_bias")].standard_normal(3)
        self.bias = bias
        self.white_gen = gens[(sensor, "white")] if np.any(s.white) else None
        self.gm = (GaussMarkovState(s.gm_sigma, s.gm_tau, dt, gens[(sensor, "gm")])
                   if np.any(s.gm_sigma) else None)
        self.rw = RandomWalkState(s.rw, dt, gens[(sensor, "rw")]) if np.any(s.rw) else None
        self.lim = None if np.all(np.isinf(s.range)) else s.range * dt
        self.quant = (QuantizerState(s.quantum, gens[(sensor, "quantum")])
                      if np.any(s.quantum) else None)
        self.carries_state = any(x is not None for x in (self.white_gen, self.gm, self.rw,
                                                          self.quant))

    def apply(self, x, dv_true):
        if self.ideal:
            return x.copy()
        n = x.shape[0]
        # matrix products as in the one-call model (a row's result does not depend on the
        # number of rows: test_generate_stream cuts runs into blocks of 1, 2, ... rows)
        y = x.copy() if self.gain_t is None else x @ self.gain_t
        if dv_true is not None and self.gsens_t is not None:
            y = y + dv_true @ self.gsens_t
        y = y + self.bias * self.dt  # (eq. 23), (eq. 28): constant part of the bias
        if self.white_gen is not None:
            y = y + white_increments(self.s.white, self.dt, n, self.white_gen)
        if self.gm is not None:
            y = y + self.gm.increments(n)
        if self.rw is not None:
            y = y + self.rw.increments(n)
        if self.lim is not None:
            y = np.clip(y, -self.lim, self.lim)
        if self.quant is not None:
            y = self.quant.apply(y)
        return y


def _fmt(v):
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return f"{v:.6g}"


def _check_dt(dt):
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise InputError("dt", "must be a positive number [s]", dt) from None
    if not (dt > 0.0 and math.isfinite(dt)):
        raise InputError("dt", "must be a positive finite number [s]", dt)
    return dt


def _check_pair(dtheta, dv):
    dtheta = _check_increments(dtheta, "dtheta")
    dv = _check_increments(dv, "dv")
    if dtheta.shape != dv.shape:
        raise InputError("dv", f"must have the shape of dtheta {dtheta.shape}", dv.shape)
    return dtheta, dv


def _check_increments(x, name):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise InputError(name, "must have shape (N, 3)", x.shape)
    return x
