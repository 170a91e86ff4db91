"""
``player`` node: plays a rosbag2 bag (mcap or sqlite3, split or not, written by this package
or by any other tool) as live topics, at ``rate`` times real time.

``ros2 run trajgen_ros player --ros-args -p bag:=PATH -p rate:=10.0`` (``trajgen play BAG``
runs the same node).

The node is "a bag as a source" of the playback engine (:mod:`trajgen_ros.ros.playback`) the
generator also plays through: a producer thread reads the bag in windows (rosbags' Reader,
time order across the files of a split bag) into a bounded queue ahead of playback, so memory
does not grow with the bag, and the node publishes the recorded CDR bytes.

Time
----
Messages are paced by their bag (receive) times: ``rate`` 1 is real time, k is k times faster,
0 as fast as the reliable subscribers acknowledge (keep-all publishers that wait for them, no
loss).  ``start_offset_s`` and ``duration_s`` cut the part played, counted from the bag's first
message.  With ``rebase_stamps`` every time moves by one offset so that the first message
played is at ``start_time``: the bag times, the header stamps of every message whose type
starts with a ``std_msgs/Header`` (or a ``builtin_interfaces/Time``), the stamps inside
``tf2_msgs/TFMessage`` and the time zero of ``/trajgen/metadata``; otherwise they are played as
recorded.  With ``loop`` the part is played again and again, pass ``k`` moved by ``k`` times
its length rounded up to whole seconds, so time never runs backwards.  With ``publish_clock``
the node publishes ``/clock`` on the generator's grid (the first time played + ``j * max(IMU
period, 10 ms)``, each value before the messages it covers); a ``/clock`` recorded in the bag
is never replayed.

Topics and QoS
--------------
Every topic of the bag (``topics`` selects some, by name) is published under its recorded
name; ROS remapping (``--ros-args -r /imu/data_raw:=/imu/raw``) renames it.  Each topic
offers the reliability and durability recorded in the bag's metadata: a transient-local
(latched) topic -- and ``/trajgen/metadata`` and ``/tf_static`` always -- is offered latched
with a history of all its messages, a best-effort one best effort, every other one reliable
with the keep-all (or ``qos_depth``) history of the generator.  A topic whose message type is
not installed is skipped with a warning (an error if ``topics`` names it).

The start and the end
---------------------
As the generator: playback begins once the subscriptions the ROS graph shows on the topics
have matched (``discovery_s``, ``wait_for_subscriptions``, ``wait_timeout_s``); at the end the
node logs one line and, with ``exit_when_done``, waits (bounded) for the reliable subscribers'
acknowledgements and exits 0.
"""

import json
import math
import shutil
import struct
import tempfile
import time
from pathlib import Path

import numpy as np
from rclpy.qos import ReliabilityPolicy

from trajgen_ros.core.validation import InputError
from trajgen_ros.paths import check_input
from trajgen_ros.io.bag import reindex
from trajgen_ros.io import messages as m
from trajgen_ros.ros.common import (Param, TrajgenNode, data_qos, latched_qos, message_class,
                                    run_node, stream_qos)
from trajgen_ros.ros.playback import Chunk, Playback, Topic

#: Messages per window read from the bag.
WINDOW_MESSAGES = 2000
#: Largest step of ``/clock`` [s], unless the bag's IMU period is longer.
CLOCK_STEP_S = 0.01
#: Topics always offered latched.
LATCHED = ("/trajgen/metadata", "/tf_static")
#: Most messages a latched topic keeps for late subscribers.
LATCHED_DEPTH = 1000
#: History depth of a best-effort topic.
BEST_EFFORT_DEPTH = 100

PARAMS = (
    Param("bag", "", "The rosbag2 bag to play (a folder, or one .mcap / .db3 file)",
          allow_empty=False),
    Param("rate", 1.0, "Bag seconds per wall second (dimensionless); 0: as fast as the "
          "reliable subscribers acknowledge, without loss", lo=0.0, hi=10000.0),
    Param("publish_clock", False, "Publish rosgraph_msgs/Clock on /clock"),
    Param("loop", False, "Play the bag again and again (each pass later by its length)"),
    Param("start_offset_s", 0.0, "Start this far into the bag (from its first message)",
          unit="s", lo=0.0, hi=1e9),
    Param("duration_s", 0.0, "Play this much of the bag; 0: to its end", unit="s", lo=0.0,
          hi=1e9),
    Param("topics", [], "Topics to play (recorded names); empty: every topic of the bag"),
    Param("rebase_stamps", False, "Move every time (bag times, header stamps, /clock) so that "
          "the first message played is at start_time; false: play the recorded times"),
    Param("start_time", 0.0, "With rebase_stamps: ROS time of the first message played",
          unit="s", lo=0.0, hi=2.0 ** 31 - 1.0),
    Param("qos_depth", 0, "History of the reliable volatile publishers: 0 keeps all (a "
          "reliable subscriber that falls behind slows playback, nothing is lost); N keeps the "
          "last N (rate 0 always keeps all)", unit="messages", lo=0, hi=1_000_000),
    Param("exit_when_done", True, "Exit (status 0) when the bag has been played"),
    Param("discovery_s", 3.0, "With wait_for_subscriptions 0: discovery window from the node's "
          "start; playback begins after it, once every subscription the ROS graph shows on the "
          "topics has matched; 0: only wait for the subscriptions already discovered",
          unit="s", lo=0.0, hi=600.0),
    Param("wait_for_subscriptions", 0, "Start playing once this many subscriptions, summed "
          "over the played topics (not the latched ones), have matched", unit="subscriptions",
          lo=0, hi=10000),
    Param("wait_timeout_s", 30.0, "Longest wait for those subscriptions, then play anyway; 0: "
          "wait forever", unit="s", lo=0.0, hi=1e6),
)


def _abs(topic):
    return topic if topic.startswith("/") else "/" + topic


def open_bag(path, field="bag"):
    """
    A rosbags Reader of a complete bag, opened.

    Raises
    ------
    InputError
        No such path, not a bag, a bag cut short (``trajgen reindex`` rebuilds it), a bad file.
    """
    from rosbags.rosbag2 import Reader
    from trajgen_ros.io.bagfiles import READ_ERRORS
    p = check_input(path, field, want="bag")     # missing, too long, a FIFO: one line
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        if any(p.glob("*.mcap")) or any(p.glob("*.db3")):
            raise InputError(field, "is not a complete bag (no metadata.yaml; `trajgen reindex` "
                             "rebuilds it)", str(path))
        raise InputError(field, "is not a rosbag2 bag (no metadata.yaml)", str(path))
    try:
        reader = Reader(p)
        reader.open()
    except READ_ERRORS as err:
        text = " ".join(str(err).split())[:120]
        raise InputError(field, f"not a readable rosbag2 bag ({text})", str(path)) from None
    return reader


def recovered_copy(path):
    """
    A reindexed copy of a bag folder cut short, in a new temporary folder (``<tmp>/bag``).

    Returns
    -------
    (Path or None, str)
        The temporary folder (the caller removes it) and what the recovery skipped; None when
        ``path`` is not a folder of storage files or nothing could be recovered.
    """
    src = Path(path).expanduser()
    try:
        if not src.is_dir() or not (any(src.glob("*.mcap")) or any(src.glob("*.db3"))):
            return None, ""
    except OSError:
        return None, ""
    tmp = Path(tempfile.mkdtemp(prefix="trajgen_play_"))
    try:
        shutil.copytree(src, tmp / "bag")
        res = reindex(tmp / "bag", field="bag")
    except (InputError, OSError):
        shutil.rmtree(tmp, ignore_errors=True)
        return None, ""
    return tmp, res.recovery.describe()


def _policy(value):
    return str(getattr(value, "name", value)).upper()


class BagSource:
    """
    A bag as a playback source (see the module docstring).

    Parameters
    ----------
    reader : rosbags.rosbag2.Reader
        Opened.
    p : dict
        The player's validated parameters.
    log : rclpy logger
    """

    def __init__(self, reader, p, log):
        self.reader = reader            # for the set-up only; each pass opens its own
        self.path = p["bag"]
        by_topic = {}
        for c in reader.connections:
            name = _abs(c.topic)
            prev = by_topic.get(name)
            if prev and prev[0].msgtype != c.msgtype:
                raise InputError("bag", f"topic {name} is recorded with two message types "
                                 f"({prev[0].msgtype}, {c.msgtype})", self.path)
            by_topic.setdefault(name, []).append(c)
        wanted = [_abs(t) for t in p["topics"]]
        for t in wanted:
            if t not in by_topic:
                raise InputError("topics", "not in the bag (it has: "
                                 + ", ".join(sorted(by_topic)) + ")", t)
        names = wanted or sorted(by_topic)
        self.topics, self.conns, self.index = [], [], {}
        depth = 0 if p["rate"] == 0.0 else p["qos_depth"]
        for name in names:
            if name == m.TOPIC_CLOCK:
                continue                  # the player's own /clock, when asked for
            conns = by_topic[name]
            msgtype = conns[0].msgtype
            try:
                message_class(msgtype, field="topics")
            except InputError:
                if wanted:
                    raise
                log.warning(f"{name}: message type {msgtype} is not installed; not played")
                continue
            qos, data = self._qos(name, conns, depth)
            self.index[name] = len(self.topics)
            self.topics.append(Topic(name, msgtype, qos, data=data))
            self.conns += [(c, self.index[name]) for c in conns]
        if not self.topics:
            raise InputError("bag", "has no topic to play", self.path)
        self.msgtypes = [t.msgtype for t in self.topics]
        # the part played, in bag time [ns]
        first = int(reader.start_time)
        end = int(reader.end_time) - 1 if reader.message_count else first   # end_time: last + 1
        self.first = first + round(p["start_offset_s"] * 1e9)
        if self.first > end:
            raise InputError("start_offset_s", f"is past the bag's end (it holds "
                             f"{(end - first) / 1e9:.9g} s)", p["start_offset_s"])
        self.last = end if not p["duration_s"] else min(end, self.first
                                                         + round(p["duration_s"] * 1e9))
        step_s = max(self._imu_dt(by_topic) or 0.0, CLOCK_STEP_S)
        self.clock_step_ns = round(step_s * 1e9)
        self.period_ns = math.ceil((self.last - self.first) / 1e9 + step_s) * 1_000_000_000
        self.offset_ns = (m.start_time_ns(p["start_time"]) - self.first) if p["rebase_stamps"] \
            else 0
        self.start_ns = self.first + self.offset_ns
        self._stamped = {}

    def _qos(self, name, conns, depth):
        """(offered QoS, counted as data) of a topic from its recorded profiles."""
        profiles = [q for c in conns for q in (c.ext.offered_qos_profiles or [])]
        latched = name in LATCHED or (profiles and all(
            _policy(q.durability) == "TRANSIENT_LOCAL" for q in profiles))
        if latched:
            count = sum(c.msgcount for c in conns)
            q = latched_qos()
            q.depth = max(1, min(count, LATCHED_DEPTH))
            return q, False
        if profiles and all(_policy(q.reliability) == "BEST_EFFORT" for q in profiles):
            q = data_qos(BEST_EFFORT_DEPTH if not depth else depth)
            q.reliability = ReliabilityPolicy.BEST_EFFORT
            return q, True
        return stream_qos(depth), True

    def _imu_dt(self, by_topic):
        """The IMU period of the bag's ``/trajgen/metadata`` [s], or None."""
        conns = by_topic.get(m.TOPIC_METADATA)
        if not conns or conns[0].msgtype != m.STRING:
            return None
        for _, _, data in self.reader.messages(connections=conns):
            try:
                dt = m.decode_metadata(bytes(data)).get("imu_dt")
                return float(dt) if dt else None
            except (InputError, ValueError, TypeError, AttributeError):
                return None
        return None

    # ----------------------------------------------------------------- stamps

    def _stamp_kind(self, msgtype):
        """"header" (the message starts with a Time), "tf", "metadata" or None."""
        if msgtype not in self._stamped:
            from trajgen_ros.io.bagfiles import typestore
            kind = None
            if msgtype == "tf2_msgs/msg/TFMessage":
                kind = "tf"
            elif msgtype == m.STRING:
                kind = None
            else:
                try:
                    first = typestore().fielddefs[msgtype][1][0][1]
                    if first[1] in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time"):
                        kind = "header"
                except (KeyError, IndexError, TypeError):
                    kind = None
            self._stamped[msgtype] = kind
        return self._stamped[msgtype]

    def _shift(self, topic, msgtype, data, offset):
        """The message with every stamp moved by ``offset`` [ns]."""
        if topic == m.TOPIC_METADATA and msgtype == m.STRING:
            try:
                info = m.decode_metadata(data)
                info["start_time_ns"] = int(info["start_time_ns"]) + offset
                return m.encode_string(json.dumps(info, sort_keys=True, allow_nan=False))
            except (InputError, ValueError, TypeError, KeyError, AttributeError):
                return data
        kind = self._stamp_kind(msgtype)
        if kind == "header" and len(data) >= 12 and data[:2] in (b"\x00\x01", b"\x00\x00"):
            fmt = "<iI" if data[1] == 1 else ">iI"
            sec, nsec = struct.unpack_from(fmt, data, 4)
            ns = sec * 1_000_000_000 + nsec + offset
            return data[:4] + struct.pack(fmt, *divmod(ns, 1_000_000_000)) + data[12:]
        if kind == "tf":
            from trajgen_ros.io.bagfiles import typestore
            ts = typestore()
            msg = ts.deserialize_cdr(data, msgtype)
            for t in msg.transforms:
                ns = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec + offset
                t.header.stamp.sec, t.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            return bytes(ts.serialize_cdr(msg, msgtype))
        return data

    # ----------------------------------------------------------------- windows

    def windows(self, k):
        """Pass ``k``: a Reader of its own (opened in the thread that reads)."""
        reader = open_bag(self.path)
        try:
            yield from self._windows(reader, k)
        finally:
            reader.close()

    def _windows(self, reader, k):
        offset = self.offset_ns + k * self.period_ns
        ids = {(c.topic, c.msgtype): i for c, i in self.conns}
        self.of_conn = {c.id: ids[(c.topic, c.msgtype)] for c in reader.connections
                        if (c.topic, c.msgtype) in ids}
        conns = [c for c in reader.connections if c.id in self.of_conn]
        latched = [c for c in conns if not self.topics[self.of_conn[c.id]].data]
        stamps, which, data = [], [], []

        def chunk():
            out = Chunk(np.asarray(stamps, dtype=np.int64), np.asarray(which, dtype=np.int64),
                        list(data))
            stamps.clear(), which.clear(), data.clear()
            return out

        def add(conn, ts, raw):
            i = self.of_conn[conn.id]
            raw = bytes(raw)
            if offset:
                raw = self._shift(self.topics[i].name, self.msgtypes[i], raw, offset)
            stamps.append(ts + offset)
            which.append(i)
            data.append(raw)

        if self.first > int(reader.start_time) and latched:
            # latched messages recorded before the part played go out at its start
            for conn, _, raw in reader.messages(connections=latched, stop=self.first):
                add(conn, self.first, raw)
        for conn, ts, raw in reader.messages(connections=conns, start=self.first,
                                             stop=self.last + 1):
            add(conn, ts, raw)
            if len(data) >= WINDOW_MESSAGES:
                yield chunk()
        if data:
            yield chunk()


class PlayerNode(TrajgenNode):
    """The player (see the module docstring)."""

    PARAMS = PARAMS

    def __init__(self, *, context=None, parameter_overrides=None, namespace=None):
        self.engine = None
        self.reader = None
        super().__init__("player", context=context, parameter_overrides=parameter_overrides,
                         namespace=namespace)

    def setup(self):
        self.created = time.monotonic()
        self._copy = None
        p = dict(self.p)
        check_input(p["bag"], "bag", want="bag")  # a bad path is that error, not a recovery
        try:
            self.reader = open_bag(p["bag"])
        except InputError:
            # a bag cut short (a killed recorder, a full disk): play a reindexed copy, as
            # every reader of the package reads what such a bag holds and says what it skipped
            self._copy, recovery = recovered_copy(p["bag"])
            if self._copy is None:
                raise
            self.get_logger().warning(f"bag {p['bag']} is not a complete bag; playing a "
                                      f"recovered copy: {recovery}")
            p["bag"] = str(self._copy / "bag")
            self.reader = open_bag(p["bag"])
        self.source = BagSource(self.reader, p, self.get_logger())
        src = self.source
        self._close_reader()
        self.engine = Playback(
            self, src, start_ns=src.start_ns, time_scale=p["rate"],
            clock_qos=stream_qos(0 if p["rate"] == 0.0 else p["qos_depth"])
            if p["publish_clock"] else None,
            clock_step_ns=src.clock_step_ns, loop=p["loop"], discovery_s=p["discovery_s"],
            wait_for_subscriptions=p["wait_for_subscriptions"],
            wait_timeout_s=p["wait_timeout_s"], on_done=self._done)
        self.engine.created = self.created
        self.pubs = dict(zip((t.name for t in src.topics), self.engine.pubs))
        self.clock_pub = self.engine.clock_pub
        self.get_logger().info(
            f"bag {p['bag']}: {len(src.topics)} topics, {(src.last - src.first) / 1e9:.9g} s "
            f"from {src.start_ns / 1e9:.9f} s (stamps "
            f"{'rebased' if p['rebase_stamps'] else 'as recorded'}); rate {p['rate']:g}")

    @property
    def sent(self):
        """Messages of the bag published so far."""
        return self.engine.sent if self.engine is not None else 0

    def _done(self, wall):
        pressure = self.engine.sender.summary()
        src = self.source
        self.get_logger().info(
            f"bag {self.p['bag']} done: {self.sent} messages, {(src.last - src.first) / 1e9:g} s "
            f"of bag time in {wall:.2f} s wall" + (f"; {pressure}" if pressure else ""))
        if self.p["exit_when_done"]:
            self.engine.wait_acked()
            self.done = True

    def finish(self):
        """Stop the producer thread, close the bag."""
        if self.engine is not None:
            self.engine.close()
        self._close_reader()
        if getattr(self, "_copy", None) is not None:
            shutil.rmtree(self._copy, ignore_errors=True)
            self._copy = None
        super().finish()

    def _close_reader(self):
        if self.reader is not None:
            from trajgen_ros.io.bagfiles import READ_ERRORS
            try:
                self.reader.close()
            except READ_ERRORS:
                pass
            self.reader = None


#: The node class (``main`` runs it).
NODE_CLASS = PlayerNode


def main(args=None):
    """Console entry point ``player``; returns the exit status."""
    return run_node(PlayerNode, args, name="player",
                    description=__doc__.strip().split("\n\n")[0])


if __name__ == "__main__":
    raise SystemExit(main())
