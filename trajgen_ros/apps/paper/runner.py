"""
``trajgen paper -o DIR``: the experiments run in table groups, in parallel, then reported.

The tables that share data (2/6 and 3/7 are the same motions; the flattery table reuses
Table 2's data) run together in one job; the jobs are spread over forked worker processes,
each returning its runs without their arrays (and an :class:`InputError`'s parts, which do
not pickle).  :func:`run` then computes the findings and writes ``README.md`` (findings with
their numbers, the tables), ``inversion.csv``, ``ins.csv``, ``flattery.csv`` and the PNG
figures into the output folder, and prints the tables.
"""

import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from trajgen_ros.apps.paper.experiments import (FLATTERY_RATES_HZ, FLATTERY_TABLE, INS_TABLES,
                                                INVERSION_TABLES, Cache, check_tables,
                                                flattery_experiment, ins_experiment,
                                                inversion_experiment)
from trajgen_ros.apps.paper.findings import findings, predictions
from trajgen_ros.apps.paper.report import plot_flattery, plot_tables, pyplot, write_report
from trajgen_ros.core.scenario import MAX_RATE_HZ, MIN_RATE_HZ
from trajgen_ros.core.validation import InputError


def _prepare_output(output_dir, field_name="output"):
    try:
        out = Path(output_dir)
    except TypeError:
        raise InputError(field_name, "must be a path", output_dir) from None
    if out.exists() and not out.is_dir():
        raise InputError(field_name, "exists and is not a folder", str(out))
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise InputError(field_name, f"cannot write there ({exc.strerror or type(exc).__name__})",
                         str(out)) from None
    return out


def _check_rate(x, name):
    if isinstance(x, bool):
        raise InputError(name, "must be a number", x)
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError(name, "must be a number", x) from None
    if not (math.isfinite(v) and MIN_RATE_HZ <= v <= MAX_RATE_HZ):
        raise InputError(name, f"must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz", x)
    return v


#: Tables computed together (2/6 and 3/7 share their exact data; the flattery table goes
#: with Table 2, whose 100 Hz data it reuses), longest first.
_GROUPS = ((3, 7), (2, 6), (4, 8), (1, 5))


@dataclass
class _Part:
    """What one worker returns (runs without their arrays)."""

    inv_runs: list
    ins_runs: list
    flat_rows: list
    preds: dict
    files: list
    error: tuple = None   #: (field, message, value, text) of an InputError


def _strip(r):
    return replace(r, series=None, states=None)


def _work(tables, rate, flat_rates, out, plots):
    """One group of tables: runs, predictions and figures (in a worker process or not)."""
    try:
        cache = Cache()
        inv = inversion_experiment(tables=[t for t in tables if t in INVERSION_TABLES],
                                   imu_rate_hz=rate, cache=cache)
        ins = ins_experiment(tables=[t for t in tables if t in INS_TABLES], imu_rate_hz=rate,
                             cache=cache)
        flat = flattery_experiment(rates_hz=flat_rates, cache=cache)
        preds = predictions(inv, ins, cache)
        files = []
        if plots:
            files = plot_tables(out, rate, inv, ins)
            if flat_rates:
                files.append(plot_flattery(out / "flattery.png", cache, min(flat_rates)))
        return _Part([_strip(r) for r in inv], [_strip(r) for r in ins], flat, preds, files)
    except InputError as exc:   # InputError does not pickle; carry its parts
        return _Part([], [], [], {}, [], error=(exc.field, exc.message, exc.value, str(exc)))


def _merge_preds(parts):
    out = {"traditional": {}, "paddling_residual": {}}
    for p in parts:
        out["traditional"].update(p.preds.get("traditional", {}))
        out["paddling_residual"].update(p.preds.get("paddling_residual", {}))
        if "turning_disagreement" in p.preds:
            out["turning_disagreement"] = p.preds["turning_disagreement"]
    return out


def _run_parts(jobs, workers, progress=None):
    """
    Run ``_work`` for every job, in up to ``workers`` forked processes; the parts in the
    order of ``jobs``.  ``progress(n, total)``: 0 of ``len(jobs)`` first, then 1 per job done.
    """
    import multiprocessing as mp
    step = progress if progress is not None else (lambda n, total=None: None)
    step(0, len(jobs))
    if workers > 1 and len(jobs) > 1 and "fork" in mp.get_all_start_methods():
        from concurrent.futures import ProcessPoolExecutor, as_completed
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)),
                                 mp_context=mp.get_context("fork")) as pool:
            futures = [pool.submit(_work, *job) for job in jobs]
            for _ in as_completed(futures):
                step(1, len(jobs))
            parts = [f.result() for f in futures]
    else:
        parts = []
        for job in jobs:
            parts.append(_work(*job))
            step(1, len(jobs))
    for p in parts:
        if p.error:
            exc = InputError(p.error[0], p.error[1], p.error[2], show_value=False)
            exc.args = (p.error[3],)
            raise exc
    return parts


def run(output_dir, *, imu_rate_hz=100.0, tables=INVERSION_TABLES + INS_TABLES,
        flattery_rates_hz=None, plots=True, workers=None, stream=None, progress=None):
    """
    Reproduce the paper's experiments into ``output_dir``.

    Parameters
    ----------
    output_dir : str or Path
        Output folder; created if missing.  An existing folder is written into (files of
        the same names are replaced); an existing file or a folder that cannot be written
        is an InputError, raised before any work.
    imu_rate_hz : float
        IMU rate of experiments (a) and (b), 1..2000 Hz (the paper gives none; 100 Hz).
    tables : iterable of int
        Paper tables to run (a subset of 1..8, for quick runs).
    flattery_rates_hz : iterable of float, optional
        IMU rates of the flattery table (c); default ``imu_rate_hz`` and the lower
        :data:`FLATTERY_RATES_HZ`.  Empty: no flattery table.
    plots : bool
        Write the PNG figures (needs matplotlib).
    workers : int, optional
        Processes (forked) the table groups are spread over; default ``min(2, cpu count)``.
        1: everything in this process.
    stream : file, optional
        Where the tables and paths are printed (default stdout).
    progress : callable, optional
        ``progress(n, total)``: called with 0 and the number of table groups (jobs) before
        the work, then with 1 as each job is done (``apps.progress.Progress``).

    Returns
    -------
    int
        0.
    """
    t_start = time.perf_counter()
    stream = stream or sys.stdout
    rate = _check_rate(imu_rate_hz, "imu_rate_hz")
    tables = check_tables(tables, INVERSION_TABLES + INS_TABLES, "tables")
    if flattery_rates_hz is None:
        flattery_rates_hz = (rate,) + tuple(r for r in FLATTERY_RATES_HZ if r < rate)
    flat_rates = tuple(_check_rate(r, "flattery_rates_hz") for r in flattery_rates_hz)
    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError("workers", "must be an integer >= 1", workers)
    if plots:
        pyplot()
    out = _prepare_output(output_dir)

    jobs = []
    for group in _GROUPS:
        sel = tuple(t for t in group if t in tables)
        fl = flat_rates if FLATTERY_TABLE in group else ()
        if sel or fl:
            jobs.append((sel, rate, fl, out, plots))
    parts = _run_parts(jobs, int(workers), progress)
    order = {t: i for i, t in enumerate(INVERSION_TABLES + INS_TABLES)}
    inv_runs = sorted((r for p in parts for r in p.inv_runs), key=lambda r: order[r.table])
    ins_runs = sorted((r for p in parts for r in p.ins_runs), key=lambda r: order[r.table])
    flat_rows = sorted((r for p in parts for r in p.flat_rows), key=lambda r: -r.imu_rate_hz)
    found = findings(inv_runs, ins_runs, flat_rows, _merge_preds(parts))
    figures = sorted((f for p in parts for f in p.files), key=lambda f: f.name)

    write_report(out, rate, tables, inv_runs, ins_runs, flat_rows, found, figures, t_start,
                 stream)
    print(f"time       {time.perf_counter() - t_start:.1f} s ({len(jobs)} job(s), "
          f"{min(int(workers), len(jobs))} process(es))", file=stream)
    return 0
