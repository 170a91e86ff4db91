"""
A campaign's folder: the per-run rows, the running per-time statistics, the manifest.

Files
-----
``runs.csv``
    One row per finished run: ``run``, ``status``, then ``<component>_<stat>`` for every
    component of :data:`~.runs.COMPONENTS` and stat ``max`` (of the magnitude), ``rms``,
    ``final`` (signed).  Appended as each run finishes (completion order); sorted by run when
    the campaign completes.  ``runs.parquet`` beside it when pyarrow is installed.
``summary.csv``
    One row per time of the decimated grid: ``t_s``, ``runs``, then ``<component>_mean``,
    ``<component>_std`` (sample sigma over the runs), ``<component>_pred_mean``,
    ``<component>_pred_std`` (the linear error model of :mod:`.theory`; empty where there is
    no prediction, for the norms).  Rewritten every few seconds during a campaign and at its
    end.
``state.npz``
    The running sums: Welford mean and M2 over the runs ``0 .. next-1`` (added in run order,
    so the numbers do not depend on which run finished first), and the series of runs
    finished beyond ``next``.  This file is the commit point of a run.
``manifest.json``
    The campaign (scenario, algorithm, seed, N, error model, rates, version) and the status of
    each run.

Every file is replaced atomically (written beside, flushed, ``os.replace``), so a campaign
stopped at any moment resumes from its last committed run; a row appended to ``runs.csv``
after the last commit is dropped on resume.
"""

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from trajgen_ros.core.validation import InputError, ProgrammingError

from .runs import NAMES, STATS

ROWS, SUMMARY, STATE, MANIFEST = "runs.csv", "summary.csv", "state.npz", "manifest.json"
ROW_HEADER = ["run", "status"] + [f"{n}_{s}" for n in NAMES for s in STATS]


def _atomic_write(path, data):
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _row(result):
    cells = [str(result.index), result.status]
    if result.status == "done":
        cells += [repr(float(x)) for x in result.stats.reshape(-1)]
    else:
        cells += [""] * (len(ROW_HEADER) - 2)
    return cells


def _csv_text(rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


class Store:
    """
    The folder of one campaign (module docstring).

    Parameters
    ----------
    out : Path
    identity : dict, what makes two campaigns the same (checked on resume).
    runs : N.
    """

    def __init__(self, out, identity, runs):
        self.out = Path(out)
        self.identity = identity
        self.runs = int(runs)
        self.status = {}          # run -> "done" / "failed"
        self.messages = {}        # failed run -> message
        self.next = 0             # runs 0 .. next-1 are in the running sums
        self.pending = {}         # finished run beyond next -> series (None: failed)
        self.t_grid = None
        self.count = self.mean = self.m2 = None

    # ----------------------------------------------------------------- create / resume

    def create(self):
        """Start a new campaign in an empty (or missing) folder."""
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            _atomic_write(self.out / ROWS, _csv_text([ROW_HEADER]).encode())
            self._write_manifest()
        except OSError as exc:
            raise InputError("--output", "cannot write there "
                             f"({exc.strerror or type(exc).__name__})", str(self.out)) from None

    def resume(self, field):
        """
        Load a stopped campaign; the rows not committed in ``state.npz`` are dropped.

        Raises
        ------
        InputError
            No campaign in the folder, or a different one (names the first difference).
        """
        try:
            manifest = json.loads((self.out / MANIFEST).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise InputError(field, "holds no campaign to resume (no readable "
                             f"{MANIFEST})", str(self.out)) from None
        theirs = manifest.get("campaign", {})
        for key, ours in self.identity.items():
            if theirs.get(key) != ours:
                raise InputError(field, f"holds a different campaign ({key} "
                                 f"{theirs.get(key)!r} there, {ours!r} here)", str(self.out))
        self.messages = {int(k): v for k, v in manifest.get("failures", {}).items()}
        if (self.out / STATE).exists():
            with np.load(self.out / STATE) as z:
                self.next = int(z["next"])
                self.t_grid = z["t_grid"] if z["t_grid"].size else None
                if self.t_grid is not None:
                    self.count, self.mean, self.m2 = z["count"], z["mean"], z["m2"]
                status = dict(zip(z["runs"].tolist(), z["done"].tolist()))
                for i, s in zip(z["pending_runs"].tolist(), range(len(z["pending_runs"]))):
                    self.pending[i] = z["pending_series"][s] if z["pending_ok"][s] else None
            self.status = {i: ("done" if ok else "failed") for i, ok in status.items()}
        if self.status and max(self.status) >= self.runs:
            raise InputError("--runs", f"is smaller than the {max(self.status) + 1} runs "
                             f"already in {self.out}", self.runs)
        kept = [ROW_HEADER]
        with open(self.out / ROWS, newline="") as fh:
            for row in csv.reader(fh):
                if len(row) == len(ROW_HEADER) and row[0].isdigit() and int(row[0]) in self.status:
                    if row[1] == self.status[int(row[0])]:
                        kept.append(row)
        seen = {int(r[0]) for r in kept[1:]}
        if seen != set(self.status):
            raise InputError(field, f"{ROWS} lacks rows of committed runs "
                             f"{sorted(set(self.status) - seen)[:5]}", str(self.out))
        _atomic_write(self.out / ROWS, _csv_text(kept).encode())
        self.messages = {i: m for i, m in self.messages.items() if self.status.get(i) == "failed"}

    @property
    def finished(self):
        """The set of committed runs."""
        return set(self.status)

    # ----------------------------------------------------------------- commit

    def commit(self, result):
        """Append the run's row, add it to the sums (in run order), write the state and manifest."""
        with open(self.out / ROWS, "a", newline="") as fh:
            fh.write(_csv_text([_row(result)]))
            fh.flush()
            os.fsync(fh.fileno())
        self.status[result.index] = result.status
        if result.status == "done":
            if self.t_grid is None:
                self.t_grid = result.t_grid
                shape = result.series.shape
                self.count = np.zeros(shape[0])
                self.mean, self.m2 = np.zeros(shape), np.zeros(shape)
            elif not np.array_equal(self.t_grid, result.t_grid):
                raise ProgrammingError(f"run {result.index}: time grid differs from the "
                                       "campaign's (runs must share their stamps)")
            self.pending[result.index] = result.series
        else:
            self.pending[result.index] = None
            self.messages[result.index] = result.message
        while self.next in self.pending:
            x = self.pending.pop(self.next)
            if x is not None:                        # Welford's update
                self.count += 1.0
                d = x - self.mean
                self.mean += d / self.count[:, None]
                self.m2 += d * (x - self.mean)
            self.next += 1
        self._write_state()
        self._write_manifest()

    def _write_state(self):
        runs = sorted(self.status)
        pend = sorted(self.pending)
        shape = (0,) if self.mean is None else self.mean.shape
        series = np.array([self.pending[i] if self.pending[i] is not None else np.zeros(shape)
                           for i in pend]).reshape((len(pend),) + shape)
        buf = io.BytesIO()
        empty = np.zeros(0)
        np.savez(buf, next=np.int64(self.next), runs=np.array(runs, dtype=np.int64),
                 done=np.array([self.status[i] == "done" for i in runs], dtype=bool),
                 t_grid=empty if self.t_grid is None else self.t_grid,
                 count=empty if self.count is None else self.count,
                 mean=empty if self.mean is None else self.mean,
                 m2=empty if self.m2 is None else self.m2,
                 pending_runs=np.array(pend, dtype=np.int64),
                 pending_ok=np.array([self.pending[i] is not None for i in pend], dtype=bool),
                 pending_series=series)
        _atomic_write(self.out / STATE, buf.getvalue())

    def _write_manifest(self, extra=None):
        status = {str(i): self.status[i] for i in sorted(self.status)}
        doc = {"campaign": self.identity, "runs": self.runs,
               "done": sum(s == "done" for s in self.status.values()),
               "failed": sum(s == "failed" for s in self.status.values()),
               "pending": self.runs - len(self.status),
               "complete": len(self.status) == self.runs,
               "status": status,
               "failures": {str(i): m for i, m in sorted(self.messages.items())},
               "files": {"rows": ROWS, "summary": SUMMARY, "state": STATE}}
        if extra:
            doc.update(extra)
        _atomic_write(self.out / MANIFEST, (json.dumps(doc, indent=1) + "\n").encode())

    # ----------------------------------------------------------------- outputs

    def envelopes(self):
        """(t, count, mean, std) over the runs in the sums (std: sample sigma, ddof 1)."""
        if self.t_grid is None:
            return None
        n = self.count[:, None]
        std = np.sqrt(np.where(n > 1, self.m2 / np.maximum(n - 1.0, 1.0), np.nan))
        return self.t_grid, self.count, self.mean, std

    def write_summary(self, prediction):
        """Write ``summary.csv`` from the sums and the prediction (see the module docstring)."""
        env = self.envelopes()
        if env is None:
            return None
        t, count, mean, std = env
        header = ["t_s", "runs"]
        for n in NAMES:
            header += [f"{n}_mean", f"{n}_std", f"{n}_pred_mean", f"{n}_pred_std"]
        rows = [header]
        for g in range(len(t)):
            r = [repr(float(t[g])), str(int(count[g]))]
            for c, n in enumerate(NAMES):
                r += [repr(float(mean[g, c])), repr(float(std[g, c]))]
                if prediction is not None and n in prediction.std:
                    r += [repr(float(prediction.mean[n][g])), repr(float(prediction.std[n][g]))]
                else:
                    r += ["", ""]
            rows.append(r)
        path = self.out / SUMMARY
        _atomic_write(path, _csv_text(rows).encode())
        return path

    def finish(self, extra=None):
        """Sort ``runs.csv`` by run, write ``runs.parquet`` if pyarrow is there, the manifest."""
        with open(self.out / ROWS, newline="") as fh:
            rows = list(csv.reader(fh))
        body = sorted(rows[1:], key=lambda r: int(r[0]))
        _atomic_write(self.out / ROWS, _csv_text([ROW_HEADER] + body).encode())
        paths = [self.out / ROWS]
        try:
            import pyarrow
            import pyarrow.parquet as pq
        except ImportError:
            pass
        else:
            cols = {"run": pyarrow.array([int(r[0]) for r in body], pyarrow.int64()),
                    "status": pyarrow.array([r[1] for r in body])}
            for j, name in enumerate(ROW_HEADER[2:], start=2):
                cols[name] = pyarrow.array([float(r[j]) if r[j] else None for r in body],
                                           pyarrow.float64())
            pq.write_table(pyarrow.table(cols), self.out / "runs.parquet")
            paths.append(self.out / "runs.parquet")
        self._write_manifest(extra)
        return paths
