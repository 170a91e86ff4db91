"""
The playback engine shared by the ``generator`` (a scenario as a source) and the ``player``
(a bag as a source): publishers, a producer thread that encodes windows ahead into a bounded
queue, the wait for subscribers, pacing, ``/clock`` and back-pressure.

A *source* describes its topics (:class:`Topic`) and yields, pass by pass, windows of encoded
messages (:class:`Chunk`: stamps [ns], topic index, CDR bytes) in time order.  The engine's
producer thread pulls those windows ahead of playback into a queue of at most
:data:`QUEUE_WINDOWS` windows, so memory stays bounded at any duration and the first message
goes out as soon as the first window is encoded.

Pacing
------
Simulation time runs ``time_scale`` times as fast as the steady wall clock from the moment
playback starts (``start_ns`` at that moment).  A timer fires every :data:`TICK_S` s of wall
time; within a tick the engine publishes each message when its time has come, sleeping in
between, so the messages of a tick are spread over it instead of leaving in one burst: a
topic carries at most the messages due in the same ~0.1 ms (what ``time.sleep`` resolves) at
once.  ``time_scale: 0`` publishes :data:`BATCH_MESSAGES` per callback through keep-all
publishers: a reliable keep-all writer blocks while its reliable subscribers have not
acknowledged (:class:`~trajgen_ros.ros.common.BackPressure`), so the stream runs at the pace
of the slowest of them, without loss.

/clock
------
With ``publish_clock`` the engine publishes ``/clock`` on the grid ``start_ns + j *
clock_step_ns``, each grid point before the messages it covers (stamps <= it), so no message
is ever ahead of the clock of a ``use_sim_time`` consumer; the grid ends at the point that
covers the last message of a pass.

The start
---------
Playback begins once the subscriptions the ROS graph shows on the data topics have matched
(after the discovery window ``discovery_s`` from the node's start, the graph unchanged for
:data:`SETTLE_S`), or once ``wait_for_subscriptions`` subscriptions summed over the data topics
matched; either wait ends after ``wait_timeout_s`` with a warning naming what did not match.
"""

import queue
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration

from trajgen_ros.io.cdr import CDR_LE
from trajgen_ros.ros.common import BackPressure, message_class

#: With ``time_scale: 0``, messages published per timer callback.
BATCH_MESSAGES = 2000
#: Bound of the final wait for acknowledgements [s].
ACK_TIMEOUT_S = 10.0
#: Timer period while playing at a time scale > 0 [s] (wall).
TICK_S = 0.005
#: Part of a tick the engine spends publishing and sleeping until the next message is due;
#: the rest is left to the executor.
TICK_BUSY = 0.95
#: Wall time the graph must stay unchanged -- every subscription it shows on the data topics
#: matched -- before the first message [s]: the subscribers' side of a match completes a
#: moment after the publishers' (a message sent before it arrives only with the next
#: reliable repair, or never for a best-effort reader).
SETTLE_S = 0.3
#: Windows the producer thread encodes ahead of playback (the bound of the queue).
QUEUE_WINDOWS = 4


@dataclass(frozen=True)
class Topic:
    """
    One topic a source plays.

    Attributes
    ----------
    name : str
        Name the publisher is created with (remapping rules of the node apply).
    msgtype : str
        ``pkg/msg/Type``.
    qos : rclpy.qos.QoSProfile
        Offered QoS.
    data : bool
        Counted by the wait for subscribers (the data topics; not metadata or TF).
    """

    name: str
    msgtype: str
    qos: object
    data: bool = True


@dataclass(frozen=True)
class Chunk:
    """
    One window of encoded messages in publishing order.

    Attributes
    ----------
    stamps : ndarray, shape (M,), int64
        Time of each message [ns] (non-decreasing); the engine paces by it.
    which : ndarray, shape (M,), int
        Index of each message's topic in the source's ``topics``.
    data : list of bytes
        CDR bytes of each message.
    """

    stamps: np.ndarray
    which: np.ndarray
    data: list

    def __len__(self):
        return len(self.data)


class _PassEnd:
    """Queue marker: pass ``index`` has no more windows."""

    def __init__(self, index):
        self.index = index


class _Failed:
    """Queue marker: the producer raised ``error``."""

    def __init__(self, error):
        self.error = error


def clock_bytes(ns):
    """CDR bytes of a rosgraph_msgs/Clock at ROS time ``ns`` [ns]."""
    return CDR_LE + struct.pack("<iI", ns // 1_000_000_000, ns % 1_000_000_000)


class Playback:
    """
    Plays a source on a node (see the module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
    source : object
        ``topics`` (list of :class:`Topic`) and ``windows(pass_index)`` (iterator of
        :class:`Chunk`); optionally ``describe_pass(index)`` for the log.
    start_ns : int
        Simulation time at the start of playback, the origin of the ``/clock`` grid [ns].
    time_scale : float
        Simulation seconds per wall second; 0: as fast as reliable subscribers acknowledge.
    clock_qos : rclpy.qos.QoSProfile or None
        QoS of ``/clock``; None: no ``/clock``.
    clock_step_ns : int
        Grid step of ``/clock`` [ns].
    loop : bool
        Play pass after pass (``source.windows(k)`` for k = 0, 1, ...).
    discovery_s, wait_for_subscriptions, wait_timeout_s : float, int, float
        The wait for subscribers (module docstring).
    on_done : callable
        Called once after the last pass, with the wall time played [s].
    """

    def __init__(self, node, source, *, start_ns, time_scale, clock_qos=None, clock_step_ns,
                 loop=False, discovery_s=0.0, wait_for_subscriptions=0, wait_timeout_s=0.0,
                 on_done=None):
        self.node = node
        self.source = source
        self.start_ns = int(start_ns)
        self.time_scale = float(time_scale)
        self.clock_step_ns = int(clock_step_ns)
        self.loop = bool(loop)
        self.discovery_s = float(discovery_s)
        self.want = int(wait_for_subscriptions)
        self.wait_timeout_s = float(wait_timeout_s)
        self.on_done = on_done
        self.created = time.monotonic()
        self.log = node.get_logger()
        self.sender = BackPressure(self.log)
        self.pubs = [node.create_publisher(message_class(t.msgtype), t.name, t.qos)
                     for t in source.topics]
        self.data_pubs = [p for p, t in zip(self.pubs, source.topics) if t.data]
        self.clock_pub = None
        if clock_qos is not None:
            from rosgraph_msgs.msg import Clock as ClockMsg
            self.clock_pub = node.create_publisher(ClockMsg, "/clock", clock_qos)
        self.clock_index = -1       # last grid point published
        self.sent = 0               # messages of the source published
        self.passes = 0             # passes finished
        self.wall0 = None
        self.finished = False
        self._graph = None          # (signature, wall time it last changed)
        self._chunk = None
        self._pos = 0
        self._pass_over = False     # the current pass has no more messages
        self._stop = threading.Event()
        self._queue = queue.Queue(maxsize=QUEUE_WINDOWS)
        self._producer = threading.Thread(target=self._produce, name="playback-producer",
                                          daemon=True)
        self._producer.start()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(0.0 if self.time_scale == 0.0 else TICK_S, self._tick,
                                       clock=steady)

    # ----------------------------------------------------------------- producer

    def _put(self, item):
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _produce(self):
        """Encode windows ahead of playback (runs in its own thread)."""
        try:
            k = 0
            while not self._stop.is_set():
                for chunk in self.source.windows(k):
                    if len(chunk) and not self._put(chunk):
                        return
                if not self._put(_PassEnd(k)) or not self.loop:
                    return
                k += 1
        except BaseException as err:      # handed to the node's thread, raised there
            self._put(_Failed(err))

    def close(self):
        """Stop the producer thread (idempotent)."""
        self._stop.set()
        if getattr(self, "timer", None) is not None:
            self.timer.cancel()
        with_producer = getattr(self, "_producer", None)
        if with_producer is not None and with_producer.is_alive() \
                and with_producer is not threading.current_thread():
            with_producer.join(5.0)

    # ----------------------------------------------------------------- the stream

    def _current(self, wait):
        """
        The window holding the next message, or None: no message ready yet (``wait`` [s]
        bounds the wait for the producer) or the pass is over (``_pass_over``).
        """
        while self._chunk is None or self._pos >= len(self._chunk):
            if self._pass_over:
                return None
            try:
                item = self._queue.get(timeout=wait) if wait else self._queue.get_nowait()
            except queue.Empty:
                return None
            if isinstance(item, _Failed):
                raise item.error
            if isinstance(item, _PassEnd):
                self._chunk, self._pos, self._pass_over = None, 0, True
                return None
            self._chunk, self._pos = item, 0
        return self._chunk

    def _publish_until(self, limit_ns, budget, wait):
        """Publish the messages with stamp <= ``limit_ns`` (at most ``budget``)."""
        n = 0
        while n < budget:
            chunk = self._current(wait)
            if chunk is None:
                break
            end = int(np.searchsorted(chunk.stamps, limit_ns, side="right"))
            end = min(end, self._pos + budget - n)
            if end <= self._pos:
                break
            pubs, send = self.pubs, self.sender.send
            for i, data in zip(chunk.which[self._pos:end].tolist(), chunk.data[self._pos:end]):
                send(pubs[i], data)
            n += end - self._pos
            self._pos = end
        self.sent += n
        return n

    def _next_stamp(self, wait):
        chunk = self._current(wait)
        return None if chunk is None else int(chunk.stamps[self._pos])

    def _advance(self, target_ns, budget=None, wait=0.0):
        """
        Publish up to simulation time ``target_ns``: with ``/clock``, each grid point <= the
        target in turn (while the pass has a message after the previous point), then the data
        it covers; else every message due.  Returns the messages published.
        """
        budget = float("inf") if budget is None else budget
        if self.clock_pub is None:
            return self._publish_until(target_ns, budget, wait)
        n = 0
        while n < budget:
            j = self.clock_index + 1
            point = self.start_ns + j * self.clock_step_ns
            if point > target_ns or self._next_stamp(wait) is None:
                break              # not due yet, or nothing after the previous point
            self.sender.send(self.clock_pub, clock_bytes(point))
            self.clock_index = j
            n += self._publish_until(point, float("inf"), wait)
        return n

    def _next_due_ns(self):
        """Simulation time of the next thing to publish (None: none ready)."""
        stamp = self._next_stamp(0.0)
        if stamp is None or self.clock_pub is None:
            return stamp
        return self.start_ns + (self.clock_index + 1) * self.clock_step_ns

    # ----------------------------------------------------------------- waiting

    def matched(self):
        """Subscriptions matched on the data topics."""
        return sum(pub.get_subscription_count() for pub in self.data_pubs)

    def ready_to_play(self, now):
        """True once the subscriptions playback waits for have matched (or the wait timed out)."""
        timed_out = self.wait_timeout_s > 0.0 and now - self.created >= self.wait_timeout_s
        # per data topic: (subscriptions the graph shows, subscriptions matched)
        sig = tuple((self.node.count_subscribers(pub.topic_name), pub.get_subscription_count())
                    for pub in self.data_pubs)
        if self._graph is None or sig != self._graph[0]:
            self._graph = (sig, now)
        settled = now - self._graph[1] >= SETTLE_S
        if self.want:
            if self.matched() >= self.want:
                return settled
        elif now - self.created >= self.discovery_s and all(m >= g for g, m in sig):
            if settled:
                self.log.info(f"discovery settled after {now - self.created:.1f} s: "
                              f"{sum(m for _, m in sig)} subscription(s) on the data topics "
                              "matched; playing")
            return settled
        if not timed_out:
            return False
        missing = [f"{pub.topic_name} {m} of {g}" for pub, (g, m) in zip(self.data_pubs, sig)
                   if m < g]
        what = (f"only {self.matched()} of {self.want} subscriptions matched" if self.want else
                "subscriptions shown by the graph but not matched: " + ", ".join(missing))
        self.log.warning(f"wait_timeout_s: {what} after {now - self.created:.1f} s; "
                         "playing anyway")
        return True

    # ----------------------------------------------------------------- the timer

    def _tick(self):
        if self.finished:
            return
        if self.wall0 is None:
            now = time.monotonic()
            if not self.ready_to_play(now):
                return
            self.wall0 = now
        if self.time_scale == 0.0:
            self._advance(float("inf"), BATCH_MESSAGES, wait=0.05)
        else:
            busy_until = time.monotonic() + TICK_S * TICK_BUSY
            while True:
                self._advance(self._sim_now())
                due = self._next_due_ns()
                if due is None:
                    break
                wall_due = self.wall0 + (due - self.start_ns) / (self.time_scale * 1e9)
                if wall_due >= busy_until:
                    break
                time.sleep(max(0.0, wall_due - time.monotonic()))
        if self._pass_over:
            self._end_pass()

    def _sim_now(self):
        return self.start_ns + int((time.monotonic() - self.wall0) * self.time_scale * 1e9)

    def _end_pass(self):
        self._pass_over = False
        self.passes += 1
        if self.loop:
            self.log.info(f"pass {self.passes - 1} done ({self.sent} messages so far); "
                          "playing again")
            return
        self.finished = True
        self.timer.cancel()
        if self.on_done is not None:
            self.on_done(time.monotonic() - self.wall0)

    def wait_acked(self, extra=()):
        """Wait (bounded) until the reliable subscribers acknowledged everything sent."""
        for pub in list(self.pubs) + [q for q in (self.clock_pub, *extra) if q is not None]:
            if not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
                self.log.warning(f"{pub.topic_name}: a reliable subscriber did not acknowledge "
                                 f"within {ACK_TIMEOUT_S:g} s; going on")
                return
