"""
One Monte Carlo run: the campaign's shared data, the run's seed, the error model applied, the INS,
the errors by component.

Everything here is a pure function of the :class:`Campaign` and the run index, so a run gives the
same numbers bit for bit in any process, thread or cluster worker.
"""

from dataclasses import dataclass

import numpy as np

from trajgen_ros.core.evaluate import errors
from trajgen_ros.core.samples import ImuSamples, NavStates
from trajgen_ros.core.strapdown import run_ins
from trajgen_ros.core.validation import InputError

#: Error components, in column order: (name, unit, figure).  ``tilt_east``/``tilt_north``/
#: ``heading`` are the ENU components of the error rotation (``core.evaluate``), ``tilt`` its
#: horizontal magnitude, ``attitude`` its angle; ``velocity``/``position`` are norms.
COMPONENTS = (
    ("roll_rad", "rad", "attitude"), ("pitch_rad", "rad", "attitude"),
    ("yaw_rad", "rad", "attitude"), ("tilt_east_rad", "rad", "attitude"),
    ("tilt_north_rad", "rad", "attitude"), ("heading_rad", "rad", "attitude"),
    ("tilt_rad", "rad", "attitude"), ("attitude_rad", "rad", "attitude"),
    ("vel_east_mps", "m/s", "velocity"), ("vel_north_mps", "m/s", "velocity"),
    ("vel_up_mps", "m/s", "velocity"), ("velocity_mps", "m/s", "velocity"),
    ("pos_east_m", "m", "position"), ("pos_north_m", "m", "position"),
    ("pos_up_m", "m", "position"), ("position_m", "m", "position"),
)
NAMES = tuple(c[0] for c in COMPONENTS)
#: The statistics of each component in a run's row.
STATS = ("max", "rms", "final")


@dataclass(frozen=True)
class Campaign:
    """
    What every run shares (sent once to each worker).

    Attributes
    ----------
    truth : NavStates, the scenario's truth (also the INS's initial state).
    ideal_imu : ImuSamples, the ideal increments, computed once.
    model : ImuErrorModel, applied per run.
    algorithm : key of ``core.strapdown.ALGORITHMS``.
    gravity_model, earth_rate : the INS's Earth model (the scenario's).
    seed : root seed; run ``i`` draws from ``SeedSequence(seed).spawn(N)[i]``.
    points : number of points of the decimated time grid.
    """

    truth: NavStates
    ideal_imu: ImuSamples
    model: object
    algorithm: str
    gravity_model: str
    earth_rate: bool
    seed: int
    points: int


@dataclass(frozen=True)
class RunResult:
    """
    One run's outcome.

    Attributes
    ----------
    index : run number.
    status : ``"done"`` or ``"failed"``.
    stats : (C, 3) max |x|, RMS and final value of each component of :data:`COMPONENTS`.
    t_grid : (G,) the decimated times [s].
    series : (G, C) each component at ``t_grid``.
    message : why a failed run failed.
    """

    index: int
    status: str
    stats: np.ndarray = None
    t_grid: np.ndarray = None
    series: np.ndarray = None
    message: str = ""


def run_rng(seed, index):
    """
    The generator of run ``index``: ``SeedSequence(seed).spawn(N)[index]`` for any ``N > index``.

    ``spawn`` gives child ``i`` the spawn key ``(i,)``, so the child does not depend on N, on the
    order runs are made in, or on the executor.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(index),)))


def grid_indices(n, points):
    """Indices of ``points`` samples spread evenly over ``n`` (first and last included)."""
    return np.unique(np.round(np.linspace(0, n - 1, min(points, n))).astype(np.int64))


def component_matrix(err, idx=None):
    """(len, C) the components of :data:`COMPONENTS` from an ``ErrorSeries`` (rows ``idx``)."""
    sel = slice(None) if idx is None else idx
    axes = err.attitude_axes_rad[sel]
    v, p = err.velocity_mps[sel], err.position_m[sel]
    cols = [err.euler_rad[sel, 0], err.euler_rad[sel, 1], err.euler_rad[sel, 2],
            axes[:, 0], axes[:, 1], axes[:, 2], np.hypot(axes[:, 0], axes[:, 1]),
            err.attitude_rad[sel], v[:, 0], v[:, 1], v[:, 2], np.linalg.norm(v, axis=1),
            p[:, 0], p[:, 1], p[:, 2], np.linalg.norm(p, axis=1)]
    return np.stack(cols, axis=-1)


def run_one(campaign, index):
    """
    Run ``index`` of a campaign: errors applied with the run's generator, INS, errors.

    Returns
    -------
    RunResult
        ``failed`` (with the message) when the INS rejects the data or its estimate is not
        finite.
    """
    ideal = campaign.ideal_imu
    rng = run_rng(campaign.seed, index)
    dtheta, dv = campaign.model.apply(ideal.dtheta, ideal.dv, dt=ideal.dt, rng=rng)
    imu = ImuSamples(t=ideal.t, dt=ideal.dt, dtheta=dtheta, dv=dv)
    try:
        res = run_ins(imu, initial=campaign.truth, algorithm=campaign.algorithm,
                      gravity_model=campaign.gravity_model, earth_rate=campaign.earth_rate)
        err = errors(res.states, campaign.truth)
    except InputError as exc:
        return RunResult(index=index, status="failed", message=str(exc))
    full = component_matrix(err)
    if not np.all(np.isfinite(full)):
        return RunResult(index=index, status="failed", message="the INS estimate is not finite")
    stats = np.stack([np.max(np.abs(full), axis=0), np.sqrt(np.mean(full * full, axis=0)),
                      full[-1]], axis=-1)
    idx = grid_indices(len(err.t), campaign.points)
    return RunResult(index=index, status="done", stats=stats, t_grid=np.asarray(err.t)[idx],
                     series=full[idx])
