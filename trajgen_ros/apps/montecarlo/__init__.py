"""
``trajgen montecarlo``: N runs of one scenario under an IMU error model, through one INS algorithm.

The ideal increments and the truth are computed once (``core.generate.generate`` with
``ideal=True``); each run applies the error model with its own generator
(``SeedSequence(seed).spawn(N)[i]``, which does not depend on N or on the executor), runs the INS
from the true initial state (``core.strapdown.run_ins``) and takes the errors by component
(``core.evaluate``).  Runs go to local worker processes, or with ``--scheduler`` to a Dask
cluster (:mod:`.executors`); each finished run is committed to the output folder at once
(:mod:`.store`), so Ctrl-C keeps every finished run and ``--resume`` continues without
recomputing them, to the same numbers as an uninterrupted campaign.  The predicted envelopes
come from :mod:`.theory`, the figures from :mod:`.plots`.

Modules: :mod:`.runs` (one run), :mod:`.store` (the folder), :mod:`.executors`, :mod:`.theory`,
:mod:`.plots`.
"""

import hashlib
import json
import shlex
import signal
import sys
import time
from pathlib import Path

import numpy as np

from trajgen_ros.core.validation import InputError

from .runs import COMPONENTS, NAMES, Campaign, run_rng
from .store import Store

__all__ = ["COMPONENTS", "DEFAULT_POINTS", "NAMES", "PREDICTED", "campaign_identity",
           "run", "run_rng"]

#: Points of the decimated time grid of the summaries and figures.
DEFAULT_POINTS = 201
#: Components with a predicted mean and sigma (the linear ones; the norms have none).
PREDICTED = ("roll_rad", "pitch_rad", "yaw_rad", "tilt_east_rad", "tilt_north_rad", "heading_rad",
             "vel_east_mps", "vel_north_mps", "vel_up_mps", "pos_east_m", "pos_north_m",
             "pos_up_m")
_POLL_S = 0.2
#: Seconds between two rewrites of summary.csv during a campaign.
_SUMMARY_EVERY_S = 5.0


def _version():
    try:
        from importlib.metadata import version
        return version("trajgen_ros")
    except Exception:  # noqa: BLE001 - not installed (a bare checkout): say so, do not fail
        return "unknown"


def campaign_identity(sc, model, *, algorithm, seed, points):
    """
    What makes two campaigns the same (``--resume`` refuses a folder whose identity differs).

    The scenario's name, the SHA-256 of its file, its rates, the error model's name and
    configuration, the algorithm, the root seed, the grid and the package version.  N is not in
    it: run ``i`` does not depend on N, so a resumed campaign may grow.
    """
    try:
        digest = hashlib.sha256(Path(sc.source).read_bytes()).hexdigest() if sc.source else ""
    except OSError:
        digest = ""
    ident = {"scenario": sc.name, "scenario_sha256": digest, "imu_rate_hz": float(sc.imu_rate_hz),
             "truth_rate_hz": float(sc.truth_rate_hz), "errors": model.name,
             "error_config": model.config, "algorithm": algorithm, "seed": int(seed),
             "points": int(points), "version": _version()}
    return json.loads(json.dumps(ident))


def _check_output(out, resume):
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("--output", "exists and is not a folder", str(out))
    if resume:
        if not out.is_dir():
            raise InputError("--resume", "no campaign to resume: the folder does not exist",
                             str(out))
    elif out.is_dir() and any(out.iterdir()):
        raise InputError("--output", "exists and is not empty (--resume continues the campaign "
                         "in it)", str(out))
    return out


def _resume_command(a):
    parts = ["trajgen", "montecarlo", a["scenario"], "--runs", str(a["runs"]),
             "--algorithm", a["algorithm"], "--seed", str(a["seed"])]
    if a.get("errors"):
        parts += ["--errors", a["errors"]]
    if a.get("imu_rate"):
        parts += ["--imu-rate", f"{a['imu_rate']:g}"]
    if a.get("points") != DEFAULT_POINTS:
        parts += ["--points", str(a["points"])]
    if a.get("scheduler"):
        parts += ["--scheduler", a["scheduler"]]
    elif a.get("workers"):
        parts += ["--workers", str(a["workers"])]
    return shlex.join(parts + ["--resume", "-o", str(a["output"])])


class _Stop:
    """SIGINT handler: the first Ctrl-C asks the campaign to stop, a second one interrupts."""

    def __init__(self):
        self.requested = False
        self._old = None

    def __call__(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self)
        except ValueError:          # not the main thread: no handler, Ctrl-C is the caller's
            self._old = None
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def _progress(total, initial, out):
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, unit="run", file=out, disable=None,
                dynamic_ncols=True, desc="montecarlo")


def run(scenario, *, runs, algorithm, output, workers=None, scheduler=None, seed=0,
        resume=False, errors=None, imu_rate_hz=None, points=DEFAULT_POINTS, plots=True,
        out=None, err_out=None):
    """
    Run (or resume) a Monte Carlo campaign.

    Parameters
    ----------
    scenario : str
        Scenario YAML file or shipped scenario name.
    runs : int
        N > 0.
    algorithm : str
        Key of ``core.strapdown.ALGORITHMS``.
    output : str or Path
        The campaign folder (empty or new; with ``resume`` an earlier campaign's).
    workers : int, optional
        Local worker processes (default ``os.cpu_count()``).
    scheduler : str, optional
        Address of a Dask scheduler; the runs go there instead.
    seed : int
        Root seed.
    resume : bool
        Continue the campaign in ``output``.
    errors : str, optional
        Error preset instead of the scenario's ``imu_errors``.
    imu_rate_hz : float, optional
        Override of the scenario's IMU rate.
    points : int
        Points of the decimated time grid.
    plots : bool
        Write the PNG envelopes (needs matplotlib).
    out, err_out : file, optional
        Report (stdout) and progress / interruption (stderr) streams.

    Returns
    -------
    int
        0 when every run is finished, 130 when stopped by Ctrl-C (finished runs kept).

    Raises
    ------
    InputError
        Bad N, workers or points, an unknown algorithm or preset, a non-empty folder without
        ``resume``, a folder of another campaign, an unreachable scheduler.
    """
    from trajgen_ros.config import load_scenario
    from trajgen_ros.core.errors import parse_error_model
    from trajgen_ros.core.generate import generate
    from trajgen_ros.core.strapdown import ALGORITHMS

    from . import theory
    from .executors import make_executor

    out = out or sys.stdout
    err_out = err_out or sys.stderr
    t_start = time.perf_counter()
    for name, value in (("--runs", runs), ("--workers", workers), ("--points", points)):
        if value is None and name == "--workers":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
            raise InputError(name, "must be an integer > 0", value)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("--seed", "must be an integer >= 0", seed)
    if points < 2:
        raise InputError("--points", "must be at least 2", points)
    if algorithm not in ALGORITHMS:
        raise InputError("--algorithm", f"must be one of {list(ALGORITHMS)}", algorithm)
    folder = _check_output(output, resume)
    sc = load_scenario(scenario)
    model = parse_error_model(errors if errors is not None else sc.imu_errors,
                              field="--errors" if errors is not None else "imu_errors")
    executor = make_executor(workers=workers, scheduler=scheduler)   # fails fast when unreachable
    try:
        gen = generate(sc, ideal=True, imu_rate_hz=imu_rate_hz)
        sc = gen.scenario
        identity = campaign_identity(sc, model, algorithm=algorithm, seed=seed, points=points)
        store = Store(folder, identity, runs)
        if resume:
            store.resume("--resume")
        else:
            store.create()
        campaign = Campaign(truth=gen.truth, ideal_imu=gen.ideal_imu, model=model,
                            algorithm=algorithm, gravity_model=sc.gravity_model,
                            earth_rate=bool(sc.earth_rate), seed=int(seed), points=int(points))
        print(f"scenario   {sc.name} ({sc.source or 'inline'}): {gen.trajectory.duration:.6g} s, "
              f"IMU {sc.imu_rate_hz:g} Hz, truth {sc.truth_rate_hz:g} Hz", file=out)
        print(f"errors     {model.describe()}", file=out)
        print(f"campaign   {runs} runs of {algorithm}, seed {seed}, on {executor.describe()}"
              + (f"; {len(store.finished)} already finished" if resume else ""), file=out)
        predicted = {}

        def on_commit(force=False):
            """Keep summary.csv current (at most every few seconds); predict once."""
            if store.t_grid is None:
                return
            if "p" not in predicted:
                predicted["p"] = theory.predict(model, gen.truth, gen.ideal_imu,
                                                earth_rate=sc.earth_rate,
                                                gravity_model=sc.gravity_model,
                                                t_out=store.t_grid)
                predicted["at"] = -np.inf
            now = time.monotonic()
            if force or now - predicted["at"] >= _SUMMARY_EVERY_S:
                predicted["at"] = now
                return store.write_summary(predicted["p"])

        stopped = _execute(executor, campaign, store, runs, err_out, on_commit)
    finally:
        executor.close(wait=True)
    summary = on_commit(force=True)
    prediction = predicted.get("p")
    figures = []
    if plots and summary is not None:
        from .plots import plot_envelopes
        t, count, mean, std = store.envelopes()
        figures = plot_envelopes(folder, t, count, mean, std, prediction,
                                 f"{sc.name}, {algorithm}, {model.name}")
    files = store.finish({"elapsed_s_last_session": time.perf_counter() - t_start})
    n_done = sum(s == "done" for s in store.status.values())
    n_failed = len(store.status) - n_done
    print(f"runs       {n_done} done, {n_failed} failed, {runs - len(store.status)} not run",
          file=out)
    env = store.envelopes()
    if env is not None and env[1][-1] > 1:
        t, count, mean, std = env
        parts = []
        for name in ("tilt_east_rad", "tilt_north_rad", "heading_rad"):
            c = NAMES.index(name)
            pred = prediction.std[name][-1] if prediction is not None else float("nan")
            parts.append(f"{name[:-4]} {std[-1, c]:.4g} (predicted {pred:.4g})")
        print(f"sigma      at t = {t[-1]:.6g} s [rad]: " + ", ".join(parts), file=out)
    listed = [p.name for p in files] + ([summary.name] if summary else []) \
        + [p.name for p in figures] + ["manifest.json"]
    print(f"files      {folder}: {', '.join(listed)}", file=out)
    if stopped:
        cmd = _resume_command({"scenario": scenario, "runs": runs, "algorithm": algorithm,
                               "seed": seed, "errors": errors, "imu_rate": imu_rate_hz,
                               "points": points, "scheduler": scheduler, "workers": workers,
                               "output": folder})
        print(f"trajgen: interrupted: {len(store.status)} of {runs} runs kept in {folder}; "
              f"resume with: {cmd}", file=err_out)
        return 130
    return 0


def _execute(executor, campaign, store, runs, err_out, on_commit):
    """Run every run not yet finished; True if stopped by Ctrl-C before the end."""
    todo = iter([i for i in range(runs) if i not in store.finished])
    bar = None
    inflight = {}
    with _Stop() as stop:
        try:
            executor.start(campaign)

            def fill():
                while not stop.requested and len(inflight) < executor.slots:
                    i = next(todo, None)
                    if i is None:
                        return
                    inflight[executor.submit(i)] = i

            fill()        # the workers start here: before the progress bar's thread exists
            bar = _progress(runs, len(store.finished), err_out)
            while inflight:
                if stop.requested:   # the queued runs are dropped, the started ones finish
                    for f in [f for f in inflight if executor.cancel(f)]:
                        del inflight[f]
                    if not inflight:
                        break
                for f in executor.wait(list(inflight), _POLL_S):
                    inflight.pop(f)
                    store.commit(executor.result(f))
                    on_commit()
                    if bar is not None:
                        bar.update(1)
                fill()
        except KeyboardInterrupt:            # a second Ctrl-C: leave the started runs
            stop.requested = True
            for f in inflight:
                executor.cancel(f)
        finally:
            if bar is not None:
                bar.close()
    return stop.requested and len(store.finished) < runs
