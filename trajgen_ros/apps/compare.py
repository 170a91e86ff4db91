"""
``trajgen compare``: the errors of a bag's ``/ins/*`` against its ``/ground_truth/*``.

One function, :func:`compare_bag`, that both the ``compare`` command and ``trajgen demo`` call:
it prints the error table (by axis and norms, ``core.evaluate``), and optionally writes the
summary as JSON and per-axis error plots.
"""

import json
import sys
from pathlib import Path

import numpy as np

from trajgen_ros.core.evaluate import ErrorAccumulator, StreamMatcher
from trajgen_ros.core.frames import nav_from_map
from trajgen_ros.core.stream import (PERIOD_SPACINGS, ImuInput, StampPairer, imu_period_ns,
                                     order_notes, unpaired_notes)
from trajgen_ros.core.validation import InputError
from trajgen_ros.io import messages as m
from trajgen_ros.io.bag import WINDOW_MESSAGES, BagStream, WindowDecoder, stream_setup


def compare_bag(bag_path, *, json_file=None, plot_dir=None, out=None,
                window=WINDOW_MESSAGES):
    """
    Print the errors of the INS estimate in a bag against its truth; write JSON and plots.

    The bag is read in windows (bounded memory): truth and estimate are paired (odom + fix)
    and matched by stamp as they come (``core.evaluate.StreamMatcher``), and the summary is
    accumulated (``core.evaluate.ErrorAccumulator``), equal bit for bit to
    ``core.evaluate.errors(...).summary()`` of the whole run; the plots show a decimated copy
    of the series (at most ``core.evaluate.PLOT_POINTS`` samples, every one of a shorter run).

    Parameters
    ----------
    bag_path : str or Path
        A bag holding ``/ground_truth/*`` and ``/ins/*``.
    json_file : str or Path, optional
        Where to write the summary (``ErrorSeries.summary()``) as JSON.
    plot_dir : str or Path, optional
        Folder for the attitude, velocity and position error plots (PNG, needs matplotlib).
    out : file, optional
        Where to print (default ``sys.stdout``).
    window : int
        Messages read per window (the result does not depend on it).

    Returns
    -------
    int
        0.

    Raises
    ------
    InputError
        The bag lacks the topics (field ``BAG``), or the JSON file or the plots cannot be
        written (fields ``--json``, ``--plot``).
    """
    from trajgen_ros.core.evaluate import format_table

    out = out or sys.stdout
    acc, notes = accumulate_errors(bag_path, window=window)
    summary = acc.summary()
    if notes:                           # what the reader skipped (unpaired messages)
        summary["reader_notes"] = list(notes)
        for note in notes:
            print(f"note       {note}", file=out)
    print(format_table(summary, title=f"errors of /ins/* against /ground_truth/* in {bag_path}"),
          file=out)
    if json_file:
        try:
            Path(json_file).write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        except OSError as exc:
            raise InputError("--json", "cannot write the file "
                             f"({exc.strerror or type(exc).__name__})", json_file) from None
        print(f"json       {json_file}", file=out)
    if plot_dir:
        try:
            paths = plot_errors(acc.series(), plot_dir)
        except OSError as exc:
            raise InputError("--plot", "cannot write the plots "
                             f"({exc.strerror or type(exc).__name__})", plot_dir) from None
        for path in paths:
            print(f"plot       {path}", file=out)
    return 0


def _check_finite(err):
    """InputError at the first sample whose error is not finite (a diverged INS)."""
    for name in ("attitude_rad", "velocity_mps", "position_m"):
        bad = ~np.isfinite(np.asarray(getattr(err, name)))
        if bad.any():
            k = int(np.argwhere(bad)[0][0])
            raise InputError("/ins/odom", f"the estimate is not finite from t = {err.t[k]:.9g} s "
                             "(the INS diverged)", float(err.t[k]))


class _NavStream:
    """odom + fix of one group (truth or ins) paired by stamp as windows come -> NavStates."""

    def __init__(self, odom_topic, fix_topic, setup, decode):
        self.topics = (odom_topic, fix_topic)
        self.pairer = StampPairer(("odom", "fix"), (10, 3), {"odom": odom_topic,
                                                            "fix": fix_topic})
        self.setup, self.decode = setup, decode

    def add(self, by_topic):
        for key, topic in zip(("odom", "fix"), self.topics):
            if topic in by_topic:
                d = self.decode(topic, by_topic[topic])
                if key == "odom":
                    vals = np.hstack([d["orientation"], d["linear"], d["angular"]])
                else:
                    vals = np.stack([d["latitude"], d["longitude"], d["altitude"]], axis=1)
                self.pairer.add(key, d["stamp"], vals)
        stamps, odom, fix = self.pairer.take()
        if not len(stamps):
            return None
        return nav_from_map((stamps - self.setup.start_time_ns) / 1e9, odom[:, 0:4],
                            odom[:, 4:7], odom[:, 7:10], np.radians(fix[:, 0]),
                            np.radians(fix[:, 1]), fix[:, 2], self.setup.origin)

    def notes(self):
        self.pairer.close()
        odom, fix = self.topics
        return (unpaired_notes(self.pairer.counts, {"odom": (odom, fix), "fix": (fix, odom)})
                + order_notes(self.pairer.counts, self.pairer.topics))


class _ImuNotes:
    """What ``io.bag.read_bag`` says about the IMU topics of a bag (pairing, the period)."""

    def __init__(self, setup, firsts, decode):
        self.decode = decode
        self.increments = m.TOPIC_DTHETA in firsts and m.TOPIC_DV in firsts
        self.topics = ({"dtheta": m.TOPIC_DTHETA, "dv": m.TOPIC_DV} if self.increments
                       else {"imu": m.TOPIC_IMU} if m.TOPIC_IMU in firsts else {})
        self.input = ImuInput(source="increments" if self.increments else "imu",
                              topics=self.topics)
        self.want_dt = not (setup.metadata or {}).get("imu_dt")
        self.stamps = []
        self.n = 0

    def add(self, by_topic):
        for key, topic in self.topics.items():
            if topic in by_topic:
                d = self.decode(topic, by_topic[topic])   # checked as read_bag checks it
                vals = d["vector"] if key != "imu" else np.hstack(
                    [d["angular_velocity"], d["linear_acceleration"]])
                self.input.add(key, d["stamp"], vals)
        got = self.input.take()[0]
        if self.want_dt and self.n <= PERIOD_SPACINGS:
            self.stamps.append(got[:PERIOD_SPACINGS + 1 - self.n])
            self.n += len(self.stamps[-1])

    def notes(self):
        out = []
        if self.increments:
            self.input.close()
            out += unpaired_notes(self.input.counts, {"dtheta": (m.TOPIC_DTHETA, m.TOPIC_DV),
                                                      "dv": (m.TOPIC_DV, m.TOPIC_DTHETA)})
        out += order_notes(self.input.counts, self.input.topics)
        if self.topics and self.want_dt and self.n >= 2:
            dt = imu_period_ns(np.concatenate(self.stamps)) / 1e9
            out.append(f"IMU period {dt!r} s assumed from the median stamp spacing (the bag "
                       "does not say; --imu-rate sets it)")
        return out


def accumulate_errors(bag_path, *, window=WINDOW_MESSAGES, plot_points=None):
    """
    The errors of a bag's ``/ins/*`` against its ``/ground_truth/*``, read in windows.

    Returns
    -------
    (ErrorAccumulator, list of str)
        The accumulated summary and plot series, and the reader's notes (as
        ``io.bag.read_bag`` gives them: no metadata, unpaired messages, the IMU period).
    """
    kw = {} if plot_points is None else {"plot_points": plot_points}
    acc = ErrorAccumulator(**kw)
    matcher = StreamMatcher()
    with BagStream(bag_path, field="BAG") as stream:
        setup, firsts = stream_setup(stream, ("truth", "ins"), "BAG")
        decode = WindowDecoder()
        truth = _NavStream(m.TOPIC_TRUTH_ODOM, m.TOPIC_TRUTH_FIX, setup, decode)
        ins = _NavStream(m.TOPIC_INS_ODOM, m.TOPIC_INS_FIX, setup, decode)
        imu = _ImuNotes(setup, firsts, decode)
        for msgs in stream.windows(size=window):
            by_topic = {}
            for topic, _, data in msgs:
                by_topic.setdefault(topic, []).append(data)
            matcher.add(truth=truth.add(by_topic), estimate=ins.add(by_topic))
            imu.add(by_topic)
            err = matcher.errors()
            if err is not None:
                _check_finite(err)
                acc.add(err)
        err = matcher.errors(final=True)
        if err is not None:
            _check_finite(err)
            acc.add(err)
    notes = list(setup.notes) + truth.notes() + ins.notes() + imu.notes()
    return acc, notes


def plot_errors(err, out_dir, title=""):
    """
    Per-axis attitude, velocity and position error plots (PNG).

    Parameters
    ----------
    err : ErrorSeries
        ``core.evaluate.errors(...)``.
    out_dir : str or Path
        Folder (created if missing).
    title : str
        Prefix of each plot's title.

    Returns
    -------
    list of Path
        ``attitude_error.png`` (the ENU error rotation: tilt East/North, heading Up),
        ``attitude_euler_error.png`` (roll, pitch, yaw), ``velocity_error.png``,
        ``position_error.png`` (East, North, Up).
    """
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("--plot", "needs matplotlib (pip install 'trajgen_ros[plot]')",
                         str(out_dir)) from None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    enu = ("east (tilt)", "north (tilt)", "up (heading)")
    figures = [("attitude", err.attitude_axes_rad, "rad", enu, "error rotation, ENU")]
    if err.euler_rad is not None:
        figures.append(("attitude_euler", err.euler_rad, "rad", ("roll", "pitch", "yaw"),
                        "Euler angles"))
    figures += [("velocity", err.velocity_mps, "m/s", ("east", "north", "up"), "ENU"),
                ("position", err.position_m, "m", ("east", "north", "up"), "ENU")]
    for name, data, unit, labels, what in figures:
        fig, ax = plt.subplots(figsize=(8, 4))
        for k, lab in enumerate(labels):
            ax.plot(err.t, data[:, k], label=lab)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{name.replace('_', ' ')} error [{unit}]")
        ax.set_title(f"{title} {name.split('_')[0]} error, {what} (estimate - truth)".strip())
        ax.grid(True)
        ax.legend()
        fig.tight_layout()
        path = out / f"{name}_error.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths
