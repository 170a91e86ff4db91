"""
``generator`` node: plays a scenario as IMU, ground-truth, /clock and TF topics, in real or
accelerated time.

``ros2 run trajgen_ros generator --ros-args -p scenario:=paper_table1 -p time_scale:=20.0``

The node is "a scenario as a source" of the playback engine (:mod:`trajgen_ros.ros.playback`):
a producer thread pulls the run window by window from ``core.generate.open_stream`` and
serializes each window with :mod:`trajgen_ros.io.messages` -- the very functions ``trajgen
generate`` writes its bag with -- into a bounded queue ahead of playback, and the node
publishes those CDR bytes (``Publisher.publish(bytes)``), so a bag recorded live holds the
bytes of the offline bag.  The first message leaves once the first window is encoded, at any
duration, and memory does not grow with it.

Time
----
Simulation time runs ``time_scale`` times as fast as the steady wall clock from the moment
playback starts; each message leaves when simulation time reaches its stamp, spread evenly
within each 5 ms timer tick (messages of equal stamps leave together).
``time_scale: 0`` plays as fast as the subscribers keep up without loss: the publishers keep
all their messages, and a reliable keep-all publisher blocks in ``publish`` while its
reliable subscribers have not acknowledged (the recorder and the ins node subscribe reliable
with keep-all history), so the stream runs at the pace of the slowest of them.  Stamps are
simulation time, ``start_time + t``.  With ``publish_clock`` the node publishes ``/clock``
on the grid ``start_time + j * max(IMU period, 10 ms)``, each value before the messages it
covers (stamps <= it), so no message is ever ahead of the clock of a ``use_sim_time``
consumer, at every time scale.

Topics and QoS
--------------
``imu/data_raw``, ``imu/delta_theta``, ``imu/delta_velocity``, ``ground_truth/odom``,
``ground_truth/fix`` (and ``gnss/fix``, ``gnss/vel`` when the scenario has a ``gnss:``
receiver; ``/tf_static`` then also holds ``base_link -> gnss_link``, the lever arm)
(reliable, volatile, keep-all -- or keep-last ``qos_depth`` -- so
reliable and best-effort subscribers such as imu_filter_madgwick's sensor-data QoS both
connect; with keep-all, a reliable subscriber that falls behind slows the stream rather than
losing messages, and one that acknowledges nothing for 10 s has messages dropped, counted and
logged once), the latched
``trajgen/metadata`` (transient local) describing the run, ``/clock``, and, when the
``tf2_msgs`` Python package is installed, ``/tf`` (``map -> base_link`` at the truth rate;
``publish_tf``) and the latched ``/tf_static`` (``base_link -> imu_link``, the scenario's
``imu_mount``; ``publish_tf_static``, independent of ``publish_tf``: a robot_localization
EKF that publishes ``odom -> base_link`` itself needs the static transforms without the
truth's ``map -> base_link``).  ``/tf_static`` is the message ``trajgen generate`` writes
(``io.messages.encode_tf_static``), the same bytes.  Without ``tf2_msgs`` (e.g. the PyPI
ROS wheels) the node says so once and publishes no TF.

The end
-------
When the scenario ends the node logs one line; with ``loop`` it plays it again, each pass
``k`` stamped from ``start_time + k * ceil(duration + 1/imu_rate_hz)`` s so time never runs
backwards (the motion jumps back to the start).  Otherwise, with ``exit_when_done``, it
waits (bounded) until the reliable subscribers acknowledged everything and exits 0.

The start
---------
Nothing is lost by a subscriber that exists when the generator starts: playback begins once
the discovery window (``discovery_s`` from the node's start; Fast DDS may take a few seconds
to discover a participant) has passed and every subscription the ROS graph shows on the data
topics has matched, the graph unchanged for a moment; the node logs when.
``wait_for_subscriptions`` instead holds playback until that many subscriptions (summed over
the five data topics) have matched -- the ``trajgen demo`` knows its count.  Either wait ends
after ``wait_timeout_s`` with a warning naming what did not match.
"""


import math
import time
from dataclasses import replace

import numpy as np

from trajgen_ros.io import messages as m
from trajgen_ros.core.cost import DEFAULT_MAX_COST_S
from trajgen_ros.core.generate import open_stream
from trajgen_ros.io.cdr import Layout, to_bytes_list
from trajgen_ros.ros.common import (Param, TrajgenNode, latched_qos, ros_name, run_node,
                                    stream_qos)
from trajgen_ros.ros.playback import Chunk, Playback, Topic

#: Largest step of ``/clock`` [s of simulation time], unless one IMU period is longer.
CLOCK_STEP_S = 0.01
#: Simulation time encoded per window [s] (the producer thread keeps a few windows ahead).
WINDOW_S = 1.0
#: tf2_msgs/TFMessage's type name.
TF_MESSAGE = "tf2_msgs/msg/TFMessage"


def _inversions():
    from trajgen_ros.core.imu import INVERSIONS
    return tuple(INVERSIONS)


def _presets():
    from trajgen_ros.core.errors import PRESETS
    return ("", "ideal") + tuple(PRESETS)


PARAMS = (
    Param("scenario", "default", "Scenario file path, or the name of a scenario shipped in "
          "config/scenarios/", allow_empty=False),
    Param("imu_rate_hz", 0.0, "IMU sample rate; 0: the scenario's", unit="Hz", lo=0.0, hi=2000.0),
    Param("truth_rate_hz", 0.0, "Ground-truth rate (must divide the IMU rate); 0: the "
          "scenario's", unit="Hz", lo=0.0, hi=2000.0),
    Param("time_scale", 1.0, "Simulation seconds per wall second (dimensionless); 0: as fast "
          "as the subscribers keep up without loss", lo=0.0, hi=10000.0),
    Param("publish_clock", False, "Publish rosgraph_msgs/Clock on /clock"),
    Param("start_time", 0.0, "ROS time of the scenario start (stamps are start_time + t)",
          unit="s", lo=0.0, hi=2.0 ** 31 - 1.0),
    Param("loop", False, "Play the scenario again and again"),
    Param("exit_when_done", True, "Exit (status 0) when the scenario has been played"),
    Param("inversion", "exact", "IMU increments: exact integrals, or the paper's "
          "one_plus_previous / traditional constructions (as trajgen generate --inversion)",
          choices=("exact", "one_plus_previous", "traditional")),
    Param("ideal", False, "Switch every sensor error off (like trajgen generate --ideal)"),
    Param("imu_errors", "", "Sensor error preset overriding the scenario's imu_errors; empty: "
          "the scenario's", choices=("",)),   # choices filled in from core.errors at import
    Param("seed", 0, "Seed of the error model's random generator", lo=0, hi=2 ** 63 - 1),
    Param("max_cost_s", DEFAULT_MAX_COST_S, "Refuse a scenario whose estimated computation "
          "exceeds this (seconds on the reference machine)", unit="s", lo=0.0, lo_open=True, hi=1e9),
    Param("map_frame", "map", "Frame of ground_truth/odom (ENU plane at the origin)",
          allow_empty=False),
    Param("base_frame", "base_link", "Body frame (FLU), child frame of the odometry",
          allow_empty=False),
    Param("imu_frame", "imu_link", "Frame of the IMU messages", allow_empty=False),
    Param("gnss_frame", "gnss_link", "Frame of gnss/fix and gnss/vel (the antenna; only "
          "with a scenario gnss section)", allow_empty=False),
    Param("qos_depth", 0, "History of the stream publishers: 0 keeps all (a reliable "
          "subscriber that falls behind slows the stream, nothing is lost); N keeps the last N "
          "(it then loses the oldest instead; time_scale 0 always keeps all)",
          unit="messages", lo=0, hi=1_000_000),
    Param("publish_tf", True, "Publish /tf map->base_link, the ground truth (needs the "
          "tf2_msgs package)"),
    Param("publish_tf_static", True, "Publish the latched /tf_static base_link->imu_link (the "
          "IMU mount) and, with a receiver, base_link->gnss_link (needs the tf2_msgs package; "
          "independent of publish_tf)"),
    Param("discovery_s", 3.0, "With wait_for_subscriptions 0: discovery window from the node's "
          "start; playback begins after it, once every subscription the ROS graph shows on the "
          "data topics has matched (Fast DDS may take up to ~3 s to discover a participant); 0: "
          "only wait for the subscriptions already discovered", unit="s", lo=0.0, hi=600.0),
    Param("wait_for_subscriptions", 0, "Start playing once this many subscriptions, summed "
          "over the five data topics, have matched (instead of the discovery window)",
          unit="subscriptions", lo=0, hi=10000),
    Param("wait_timeout_s", 30.0, "Longest wait for those subscriptions, then play anyway; 0: "
          "wait forever", unit="s", lo=0.0, hi=1e6),
)

PARAMS = tuple(replace(p, choices=_presets()) if p.name == "imu_errors" else p for p in PARAMS)


def encode_run(gen, *, start_time, frames, metadata=True):
    """
    Every message of a generation run, exactly as ``trajgen generate`` writes them: the one
    definition shared with the CLI (``io.messages.encode_generated``).

    Returns
    -------
    list of EncodedTopic
        ``[/trajgen/metadata,] [/tf_static,] /ground_truth/odom, /ground_truth/fix,
        /imu/data_raw, /imu/delta_theta, /imu/delta_velocity`` and the GNSS topics (the
        metadata only with ``metadata``; ``/tf_static`` with an ``imu_mount`` or a receiver).
    """
    topics = list(m.encode_generated(gen, start_time=start_time, frames=frames))
    if not metadata:
        topics = [e for e in topics if e.topic != m.TOPIC_METADATA]
    return topics


def encode_window(stream, window, *, start_time, frames, metadata):
    """
    The messages of one stream window: ``io.messages.encode_window`` (the one definition
    ``trajgen generate`` writes), without the metadata topic unless ``metadata``, and
    without ``/tf_static`` (the node publishes it once, latched, at its start).
    """
    topics = m.encode_window(stream, window, start_time=start_time, frames=frames)
    drop = {m.TOPIC_TF_STATIC} | (set() if metadata else {m.TOPIC_METADATA})
    return [e for e in topics if e.topic not in drop]


def tf_layout(frames):
    """CDR layout of a tf2_msgs/TFMessage holding one TransformStamped map -> base."""
    lay = Layout()
    lay.field("count", "u4")                 # sequence<TransformStamped> length
    lay.header(frames.map)
    lay.string(frames.base)                  # child_frame_id
    lay.field("translation", "f8", 3)
    lay.field("rotation", "f8", 4)           # (x, y, z, w)
    return lay


def encode_tf(odom, frames):
    """
    ``/tf`` (tf2_msgs/TFMessage, map -> base_link) of encoded truth odometry: the pose of
    each odometry message, same stamp.

    Returns
    -------
    EncodedTopic
    """
    rows = m.decode_odometry(odom.data) if len(odom) else None
    rec = tf_layout(frames).empty(len(odom))
    if len(odom):
        rec["count"] = 1
        rec["sec"] = rows["stamp"] // 1_000_000_000
        rec["nanosec"] = rows["stamp"] % 1_000_000_000
        rec["translation"] = rows["position"]
        rec["rotation"] = rows["orientation"]
    return m.EncodedTopic("/tf", TF_MESSAGE, odom.timestamps, to_bytes_list(rec))


class ScenarioSource:
    """
    A scenario as a playback source: pass ``k`` is the run stamped from ``start_time + k *
    pass_period_s``, window by window; topics ``/trajgen/metadata`` (latched, first pass
    only), the five data topics and, with ``tf``, ``/tf``.
    """

    def __init__(self, stream, *, start_time, frames, data_qos, tf):
        self.stream = stream
        self.start_time = start_time
        self.frames = frames
        self.tf = tf
        self.pass_period_s = math.ceil(stream.duration + stream.dt)
        names = [m.TOPIC_METADATA, m.TOPIC_TRUTH_ODOM, m.TOPIC_TRUTH_FIX, m.TOPIC_IMU,
                 m.TOPIC_DTHETA, m.TOPIC_DV]
        if stream.gnss is not None:        # the receiver's topics (io.messages.encode_gnss)
            names += [m.TOPIC_GNSS_FIX, m.TOPIC_GNSS_VEL]
        self.topics = [Topic(ros_name(t), m.MSGTYPES[t],
                             latched_qos() if t == m.TOPIC_METADATA else data_qos,
                             data=t != m.TOPIC_METADATA) for t in names]
        self.index = {t: i for i, t in enumerate(names)}
        if tf:
            self.index["/tf"] = len(self.topics)
            self.topics.append(Topic("/tf", TF_MESSAGE, data_qos, data=False))

    def windows(self, k):
        start = self.start_time + k * self.pass_period_s
        for w in self.stream.windows(WINDOW_S):
            enc = encode_window(self.stream, w, start_time=start, frames=self.frames,
                                metadata=(k == 0 and w.index == 0))
            if self.tf:     # each transform right after its odometry message
                at = next(i for i, e in enumerate(enc) if e.topic == m.TOPIC_TRUTH_ODOM)
                enc.insert(at + 1, encode_tf(enc[at], self.frames))
            stamps, which, index = m.time_order(enc)
            ids = np.array([self.index[e.topic] for e in enc], dtype=np.int64)
            data = [enc[i].data[j] for i, j in zip(which.tolist(), index.tolist())]
            yield Chunk(stamps, ids[which], data)


class GeneratorNode(TrajgenNode):
    """The generator (see the module docstring)."""

    PARAMS = PARAMS

    def __init__(self, *, context=None, parameter_overrides=None, namespace=None):
        self.engine = None
        super().__init__("generator", context=context, parameter_overrides=parameter_overrides,
                         namespace=namespace)

    # ----------------------------------------------------------------- set-up

    def setup(self):
        self.created = time.monotonic()             # discovery runs from here, in DDS threads
        from trajgen_ros.config import load_scenario
        p = self.p
        self.frames = m.Frames(map=p["map_frame"], base=p["base_frame"], imu=p["imu_frame"],
                               gnss=p["gnss_frame"])
        scenario = load_scenario(p["scenario"])
        error_model = None
        if p["imu_errors"] and not p["ideal"]:
            from trajgen_ros.core.errors import parse_error_model
            error_model = parse_error_model(p["imu_errors"], field="imu_errors")
        self.stream = open_stream(scenario, inversion=p["inversion"], ideal=p["ideal"],
                                  seed=p["seed"], imu_rate_hz=p["imu_rate_hz"] or None,
                                  truth_rate_hz=p["truth_rate_hz"] or None,
                                  error_model=error_model, max_cost_s=p["max_cost_s"])
        self.duration_s = float(self.stream.duration)
        # keep-all publishers (the default, and always at time_scale 0): publish blocks until
        # the reliable subscribers acknowledge -- back-pressure, no loss; or keep-last N
        self.stream_qos = stream_qos(0 if p["time_scale"] == 0.0 else p["qos_depth"])
        tf = self._tf_available("publish_tf")
        self.source = ScenarioSource(self.stream, start_time=p["start_time"], frames=self.frames,
                                     data_qos=self.stream_qos, tf=tf)
        self.start_ns = m.start_time_ns(p["start_time"])
        self.engine = Playback(
            self, self.source, start_ns=self.start_ns, time_scale=p["time_scale"],
            clock_qos=self.stream_qos if p["publish_clock"] else None,
            clock_step_ns=max(round(self.stream.dt * 1e9), round(CLOCK_STEP_S * 1e9)),
            loop=p["loop"], discovery_s=p["discovery_s"],
            wait_for_subscriptions=p["wait_for_subscriptions"],
            wait_timeout_s=p["wait_timeout_s"], on_done=self._done)
        self.engine.created = self.created
        pubs = self.engine.pubs
        self.pubs = {t: pubs[i] for t, i in self.source.index.items() if t != "/tf"}
        self.tf_pub = pubs[self.source.index["/tf"]] if tf else None
        self.clock_pub = self.engine.clock_pub
        if self._tf_available("publish_tf_static"):
            self._publish_tf_static()
        sc = self.stream.scenario
        n = 1 + 2 * self.stream.n_truth + 3 * self.stream.n_imu
        self.get_logger().info(
            f"scenario {sc.name}: {self.duration_s:g} s, {self.stream.n_imu} IMU samples at "
            f"{sc.imu_rate_hz:g} Hz, truth at {sc.truth_rate_hz:g} Hz, "
            f"{n} messages; time_scale {p['time_scale']:g}")

    @property
    def sent(self):
        """Messages of the scenario published so far (TF included)."""
        return self.engine.sent if self.engine is not None else 0

    def _tf_available(self, param):
        """True if ``param`` (``publish_tf`` or ``publish_tf_static``) is set and tf2_msgs is
        installed (else says so, once)."""
        if not self.p[param]:
            return False
        try:
            import tf2_msgs.msg  # noqa: F401
        except ImportError:
            if not getattr(self, "_tf_warned", False):
                self._tf_warned = True
                self.get_logger().warning(f"{param}: the tf2_msgs Python package is not "
                                          "installed; /tf and /tf_static are not published")
            return False
        return True

    def _publish_tf_static(self):
        """The latched ``/tf_static``: ``io.messages.encode_tf_static`` -- base_link ->
        imu_link, the scenario's ``imu_mount`` (translation: the lever arm [m], rotation:
        ``q_bs`` x, y, z, w, :mod:`core.sensor`), identity without one; with a GNSS receiver
        also base_link -> gnss_link (the antenna lever arm, no rotation), in the same message
        (the latched publisher keeps one) -- published as its CDR bytes, those ``trajgen
        generate`` writes."""
        from tf2_msgs.msg import TFMessage
        self.tf_static_pub = self.create_publisher(TFMessage, "/tf_static", latched_qos())
        enc = m.encode_tf_static(self.stream.scenario, start_time=self.p["start_time"],
                                 frames=self.frames)
        self.tf_static_pub.publish(enc.data[0])

    # ----------------------------------------------------------------- the end

    def _done(self, wall):
        pressure = self.engine.sender.summary()
        self.get_logger().info(
            f"scenario {self.stream.scenario.name} done: {self.sent} messages, "
            f"{self.duration_s:g} s of simulation in {wall:.2f} s wall"
            + (f"; {pressure}" if pressure else ""))
        if self.p["exit_when_done"]:
            self.engine.wait_acked()
            self.done = True

    def finish(self):
        """Stop the producer thread."""
        if self.engine is not None:
            self.engine.close()
        super().finish()


#: The node class (``main`` runs it).
NODE_CLASS = GeneratorNode


def main(args=None):
    """Console entry point ``generator``; returns the exit status."""
    return run_node(GeneratorNode, args, name="generator",
                    description=__doc__.strip().split("\n\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
