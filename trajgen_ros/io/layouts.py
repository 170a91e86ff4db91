"""
What the encoders (:mod:`trajgen_ros.io.messages`) and the decoders
(:mod:`trajgen_ros.io.decode`) share: topic and type names, frame ids, the encoded-topic
container, exact nanosecond stamps, and the CDR layout of each message type (declaration
order of the .msg files).  No rclpy.
"""

import math
import re
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache

import numpy as np

from trajgen_ros.core.validation import InputError
from trajgen_ros.io.cdr import Layout

__all__ = ["TOPIC_TRUTH_ODOM", "TOPIC_TRUTH_FIX", "TOPIC_INS_ODOM", "TOPIC_INS_FIX", "TOPIC_IMU",
           "TOPIC_DTHETA", "TOPIC_DV", "TOPIC_CLOCK", "TOPIC_METADATA", "TOPIC_GNSS_FIX",
           "TOPIC_GNSS_VEL", "ODOMETRY", "NAVSATFIX", "IMU", "VECTOR3STAMPED",
           "TWIST_WITH_COVARIANCE_STAMPED", "CLOCK", "STRING", "MSGTYPES", "METADATA_FORMAT", "Frames",
           "EncodedTopic", "start_time_ns", "stamps_ns"]

TOPIC_TRUTH_ODOM = "/ground_truth/odom"
TOPIC_TRUTH_FIX = "/ground_truth/fix"
TOPIC_INS_ODOM = "/ins/odom"
TOPIC_INS_FIX = "/ins/fix"
TOPIC_IMU = "/imu/data_raw"
TOPIC_DTHETA = "/imu/delta_theta"
TOPIC_DV = "/imu/delta_velocity"
TOPIC_CLOCK = "/clock"
TOPIC_METADATA = "/trajgen/metadata"
TOPIC_GNSS_FIX = "/gnss/fix"
TOPIC_GNSS_VEL = "/gnss/vel"

ODOMETRY = "nav_msgs/msg/Odometry"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
IMU = "sensor_msgs/msg/Imu"
VECTOR3STAMPED = "geometry_msgs/msg/Vector3Stamped"
CLOCK = "rosgraph_msgs/msg/Clock"
STRING = "std_msgs/msg/String"
TWIST_WITH_COVARIANCE_STAMPED = "geometry_msgs/msg/TwistWithCovarianceStamped"

#: Message type of every topic this package writes.
MSGTYPES = {
    TOPIC_TRUTH_ODOM: ODOMETRY, TOPIC_TRUTH_FIX: NAVSATFIX,
    TOPIC_INS_ODOM: ODOMETRY, TOPIC_INS_FIX: NAVSATFIX,
    TOPIC_IMU: IMU, TOPIC_DTHETA: VECTOR3STAMPED, TOPIC_DV: VECTOR3STAMPED,
    TOPIC_CLOCK: CLOCK, TOPIC_METADATA: STRING,
    TOPIC_GNSS_FIX: NAVSATFIX, TOPIC_GNSS_VEL: TWIST_WITH_COVARIANCE_STAMPED,
}

#: ``format`` tag of the metadata JSON.
METADATA_FORMAT = "trajgen_ros/metadata/1"

# sensor_msgs/NavSatStatus and NavSatFix constants.
_STATUS_FIX = 0
_STATUS_NO_FIX = -1
_SERVICE_GPS = 1
_COV_UNKNOWN = 0
_COV_DIAGONAL_KNOWN = 2

_INT32_MAX = 2 ** 31 - 1


#: A frame id by the ROS 2 name rules (tokens of ``[A-Za-z0-9_]`` not starting with a digit,
#: joined by single ``/``) without the leading ``/`` that tf2 rejects.
FRAME_ID = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


@dataclass(frozen=True)
class Frames:
    """Frame ids of the emitted messages."""

    map: str = "map"
    base: str = "base_link"
    imu: str = "imu_link"
    gnss: str = "gnss_link"   #: the GNSS antenna (``gnss/fix``, ``gnss/vel``)

    def __post_init__(self):
        for name in ("map", "base", "imu", "gnss"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value or "\x00" in value:
                raise InputError(f"frames.{name}", "must be a non-empty string", value)
            if len(value) > 255 or not FRAME_ID.fullmatch(value):
                raise InputError(f"frames.{name}", "must be a ROS frame id: names of letters, "
                                 "digits and '_' (not starting with a digit) joined by '/', "
                                 "no leading '/' (tf2), at most 255 characters", value)


@dataclass(frozen=True)
class EncodedTopic:
    """
    One topic's serialized messages.

    Attributes
    ----------
    topic : str
        Absolute topic name.
    msgtype : str
        ROS 2 type name (``pkg/msg/Type``).
    timestamps : ndarray, shape (N,), int64
        Bag receive timestamps [ns] (the header stamps).
    data : list of bytes
        CDR-serialized messages (encapsulation header included), one per timestamp.
    """

    topic: str
    msgtype: str
    timestamps: np.ndarray
    data: list

    def __len__(self):
        return len(self.data)


# --- time ----------------------------------------------------------------------

def start_time_ns(start_time):
    """
    ``start_time`` [s] (float, int or ``fractions.Fraction``) as exact integer nanoseconds.
    Pass ``Fraction(start_ns, 10**9)`` to carry a stamp read from a bag exactly (a float
    cannot hold an epoch-scale time to the nanosecond).

    Raises
    ------
    InputError
        ``start_time`` not a finite number in [0, 2**31) s (builtin_interfaces/Time's sec is
        int32).
    """
    if isinstance(start_time, bool) or not isinstance(start_time, (int, float, np.integer,
                                                                    np.floating, Fraction)):
        raise InputError("start_time", "must be a number of seconds", start_time)
    if not math.isfinite(float(start_time)) or not 0.0 <= float(start_time) < _INT32_MAX:
        raise InputError("start_time", f"must be in [0, {_INT32_MAX}) s", start_time)
    return int(round(Fraction(start_time) * 10 ** 9))


def stamps_ns(t, start_time=0.0):
    """ROS stamps [ns] of the simulation times ``t`` [s], shape (N,) int64."""
    t = np.asarray(t, dtype=float)
    if t.size and not np.all(np.isfinite(t)):
        raise InputError("t", "sample times must be finite", t[~np.isfinite(t)][0])
    ns = start_time_ns(start_time) + np.rint(t * 1e9).astype(np.int64)
    if ns.size and (ns.min() < 0 or ns.max() >= _INT32_MAX * 10 ** 9):
        raise InputError("start_time", "start_time + t leaves builtin_interfaces/Time's range",
                         start_time)
    return ns


def _split_stamp(rec, ns):
    rec["sec"] = ns // 1_000_000_000
    rec["nanosec"] = ns % 1_000_000_000


def _join_stamp(rec):
    return rec["sec"].astype(np.int64) * 1_000_000_000 + rec["nanosec"].astype(np.int64)


# --- layouts (declaration order of the .msg files) -----------------------------

def _odometry_layout(layout, frame_id=None, child_frame_id=None):
    layout.header(frame_id)
    layout.string(child_frame_id)
    layout.field("position", "f8", 3)          # pose.pose.position
    layout.field("orientation", "f8", 4)       # pose.pose.orientation (x, y, z, w)
    layout.field("pose_covariance", "f8", 36)  # (x, y, z, rot x, rot y, rot z), row major
    layout.field("linear", "f8", 3)            # twist.twist.linear
    layout.field("angular", "f8", 3)           # twist.twist.angular
    layout.field("twist_covariance", "f8", 36)
    return layout


def _navsatfix_layout(layout, frame_id=None):
    layout.header(frame_id)
    layout.field("status", "i1")
    layout.field("service", "u2")
    layout.field("latitude", "f8")
    layout.field("longitude", "f8")
    layout.field("altitude", "f8")
    layout.field("position_covariance", "f8", 9)
    layout.field("position_covariance_type", "u1")
    return layout


def _imu_layout(layout, frame_id=None):
    layout.header(frame_id)
    layout.field("orientation", "f8", 4)
    layout.field("orientation_covariance", "f8", 9)
    layout.field("angular_velocity", "f8", 3)
    layout.field("angular_velocity_covariance", "f8", 9)
    layout.field("linear_acceleration", "f8", 3)
    layout.field("linear_acceleration_covariance", "f8", 9)
    return layout


def _vector3stamped_layout(layout, frame_id=None):
    layout.header(frame_id)
    layout.field("vector", "f8", 3)
    return layout


def _twist_with_covariance_stamped_layout(layout, frame_id=None):
    layout.header(frame_id)
    layout.field("linear", "f8", 3)            # twist.twist.linear
    layout.field("angular", "f8", 3)           # twist.twist.angular
    layout.field("covariance", "f8", 36)       # (linear x, y, z, angular x, y, z), row major
    return layout


def _clock_layout(layout):
    layout.field("sec", "i4")
    layout.field("nanosec", "u4")
    return layout


_LAYOUTS = {ODOMETRY: _odometry_layout, NAVSATFIX: _navsatfix_layout, IMU: _imu_layout,
            VECTOR3STAMPED: _vector3stamped_layout, CLOCK: _clock_layout,
            TWIST_WITH_COVARIANCE_STAMPED: _twist_with_covariance_stamped_layout}


@lru_cache(maxsize=64)
def _layout(msgtype, *strings):
    """The (cached, read-only) encoder layout of a message type with these frame ids."""
    return _LAYOUTS[msgtype](Layout(), *strings)
