"""
Decode the package's ROS 2 messages (CDR bytes, as a bag stores them or a raw subscription
receives them) into arrays, and the arrays into NavStates / ImuSamples (the inverse of
:mod:`trajgen_ros.io.messages`; the map-frame algebra is :mod:`trajgen_ros.core.frames`).
A message that does not decode is an InputError naming the topic and the message index.
No rclpy.
"""

import json
import math

import numpy as np

from trajgen_ros.core import frames as frames_math
from trajgen_ros.core.samples import ImuSamples, Origin
from trajgen_ros.core.stream import StampPairer, imu_period_ns, order_notes, unpaired_notes
from trajgen_ros.core.validation import InputError
from trajgen_ros.io.cdr import CdrLayoutError, Layout
from trajgen_ros.io.layouts import (_LAYOUTS, CLOCK, IMU, METADATA_FORMAT, NAVSATFIX,
                                    ODOMETRY, TOPIC_CLOCK, TOPIC_DTHETA, TOPIC_DV,
                                    TOPIC_GNSS_FIX, TOPIC_GNSS_VEL, TOPIC_IMU,
                                    TOPIC_METADATA, TOPIC_TRUTH_FIX, TOPIC_TRUTH_ODOM,
                                    TWIST_WITH_COVARIANCE_STAMPED, VECTOR3STAMPED, _join_stamp)

__all__ = ["decode_stream", "pair_by_stamp", "canonical_cdr", "decode_string", "decode_metadata", "metadata_origin",
           "decode_odometry", "decode_navsatfix", "decode_gnss_fix", "decode_gnss_vel",
           "decode_imu", "decode_vector3stamped",
           "decode_clock", "nav_states", "imu_samples"]


# --- decoders --------------------------------------------------------------------

def _records(msgtype, blobs, topic, first=0):
    """
    Decode the messages of one topic into records (one group per distinct layout).

    Returns
    -------
    list of (indices, records, strings)
    """
    by_size = {}
    for i, b in enumerate(blobs):
        by_size.setdefault(len(b), []).append(i)
    groups = []
    for idx in by_size.values():
        try:
            layout = _LAYOUTS[msgtype](Layout(blobs[idx[0]]))
            strings = [s.decode("utf-8", errors="replace") for _, s in layout.strings]
            rec = layout.view([blobs[i] for i in idx])
        except CdrLayoutError as err:
            raise InputError(topic, f"message {first + idx[0]} is not a valid {msgtype} ({err})",
                             show_value=False) from None
        groups.append((np.asarray(idx), rec, strings))
    return groups


def _gather(msgtype, blobs, topic, fields, first=0):
    """Field arrays of all messages of a topic, in message order, plus the first's strings
    (``first``: the index of ``blobs[0]`` in its topic, for the errors)."""
    n = len(blobs)
    groups = _records(msgtype, blobs, topic, first)
    out = {}
    for f in fields + ["stamp"]:
        proto = _join_stamp(groups[0][1]) if f == "stamp" else groups[0][1][f]
        arr = np.empty((n,) + proto.shape[1:], dtype=proto.dtype.newbyteorder("="))
        for idx, rec, _ in groups:
            arr[idx] = _join_stamp(rec) if f == "stamp" else rec[f]
        out[f] = arr
    return out, min(groups, key=lambda g: g[0][0])[2]


def canonical_cdr(msgtype, blob):
    """
    ``blob`` re-packed with zeroed alignment padding (rosbags and this module zero it;
    Fast-CDR, i.e. rclpy's ``serialize_message``, leaves whatever was in its buffer).

    Two messages of a fixed-layout type are equal in content exactly when their canonical
    bytes are equal.  Types other than those of :data:`MSGTYPES` are returned unchanged.
    """
    blob = bytes(blob)
    if msgtype not in _LAYOUTS:
        return blob
    layout = _LAYOUTS[msgtype](Layout(blob))
    rec = layout.view([blob])
    out = layout.empty(1)
    for name in layout.names:
        out[name] = rec[name]
    return out.tobytes()


def decode_string(blob, topic=TOPIC_METADATA):
    """Text of one serialized std_msgs/String."""
    try:
        layout = Layout(blob)
        return layout.string()
    except CdrLayoutError as err:
        raise InputError(topic, f"not a valid std_msgs/String ({err})", show_value=False) from None


def decode_metadata(blob, topic=TOPIC_METADATA):
    """The metadata dict of one ``/trajgen/metadata`` message; InputError if it is not one."""
    text = decode_string(blob, topic)
    try:
        info = json.loads(text)
    except ValueError:
        raise InputError(topic, "metadata is not JSON", text[:80]) from None
    if not isinstance(info, dict) or info.get("format") != METADATA_FORMAT:
        raise InputError(topic, f"metadata format is not {METADATA_FORMAT}",
                         info.get("format") if isinstance(info, dict) else text[:80])
    try:
        o = info["origin"]
        Origin(float(o["lat_rad"]), float(o["lon_rad"]), float(o["h_m"]))
        int(info["start_time_ns"])
    except (KeyError, TypeError, ValueError):
        raise InputError(topic, "metadata lacks origin or start_time_ns", text[:80]) from None
    dt = info.get("imu_dt")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float))
                           or not math.isfinite(dt) or dt <= 0):
        raise InputError(f"{topic}.imu_dt", "must be a positive number of seconds or null", dt)
    for key, ok in (("gravity_model", lambda v: v in ("paper", "wgs84")),
                    ("earth_rate", lambda v: isinstance(v, bool))):
        if key in info and not ok(info[key]):
            raise InputError(f"{topic}.{key}", "is not a value this package writes", info[key])
    return info


def metadata_origin(info):
    """The Origin stored in a metadata dict."""
    o = info["origin"]
    return Origin(float(o["lat_rad"]), float(o["lon_rad"]), float(o["h_m"]))


#: Largest deviation of an orientation quaternion's norm from 1 accepted by the readers.
QUATERNION_NORM_TOLERANCE = 1e-3


def _check_values(out, topic, fields, bounds=None, first=0):
    """
    InputError ``<topic>.<field>[<index>]`` for the first message whose ``field`` is not
    finite (or outside ``bounds[field] = (lo, hi)``): a NaN would otherwise run through the
    INS and the comparison into NaN results.
    """
    for f in fields:
        a = np.asarray(out[f], dtype=float)
        bad = ~np.isfinite(a)
        what = "is not finite"
        if bounds and f in bounds and not bad.any():
            lo, hi = bounds[f]
            bad = (a < lo) | (a > hi)
            what = f"is outside [{lo:g}, {hi:g}]"
        if bad.any():
            k = int(np.argwhere(bad)[0][0])
            raise InputError(f"{topic}.{f}[{first + k}]", what, a[k].tolist())


def decode_odometry(blobs, *, topic=TOPIC_TRUTH_ODOM, first=0):
    """
    Raw fields of nav_msgs/Odometry messages.

    Returns
    -------
    dict
        ``stamp`` (N,) int64 [ns], ``position`` (N, 3), ``orientation`` (N, 4) (x, y, z, w),
        ``linear`` (N, 3), ``angular`` (N, 3), ``pose_covariance``, ``twist_covariance``
        (N, 36), and ``frame_id``, ``child_frame_id`` of the first message.
    """
    out, strings = _gather(ODOMETRY, blobs, topic, ["position", "orientation", "linear",
                                                    "angular", "pose_covariance",
                                                    "twist_covariance"], first)
    out["frame_id"], out["child_frame_id"] = strings
    _check_values(out, topic, ["position", "orientation", "linear", "angular"], first=first)
    # a rotation: the norm of the quaternion near 1 (a damaged one, near 0 or huge, would
    # turn into NaN or garbage when normalised); single-precision sources are far inside
    norm = np.linalg.norm(np.asarray(out["orientation"], dtype=float), axis=1)
    bad = np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(f"{topic}.orientation[{first + k}]", f"is not a unit quaternion "
                         f"(norm {norm[k]:.6g})", np.asarray(out["orientation"][k]).tolist())
    return out


def decode_navsatfix(blobs, *, topic=TOPIC_TRUTH_FIX, first=0):
    """
    Raw fields of sensor_msgs/NavSatFix messages: ``stamp``, ``latitude``, ``longitude`` [deg],
    ``altitude`` [m], ``position_covariance`` (N, 9), ``position_covariance_type``, ``status``,
    ``frame_id``.
    """
    out, strings = _gather(NAVSATFIX, blobs, topic, ["latitude", "longitude", "altitude",
                                                     "position_covariance",
                                                     "position_covariance_type", "status"],
                           first)
    out["frame_id"] = strings[0]
    _check_values(out, topic, ["latitude", "longitude", "altitude"],
                  {"latitude": (-90.0, 90.0), "longitude": (-180.0, 180.0)}, first)
    return out


def decode_gnss_fix(blobs, *, topic=TOPIC_GNSS_FIX, first=0):
    """
    Raw fields of a GNSS receiver's sensor_msgs/NavSatFix messages, as
    :func:`decode_navsatfix` plus ``service``; latitude, longitude and altitude may be NaN
    where ``status`` is ``STATUS_NO_FIX`` (-1), and must be finite everywhere else.
    """
    out, strings = _gather(NAVSATFIX, blobs, topic, ["latitude", "longitude", "altitude",
                                                     "position_covariance",
                                                     "position_covariance_type", "status",
                                                     "service"], first)
    out["frame_id"] = strings[0]
    fixed = out["status"] != -1
    _check_values({f: np.where(fixed, out[f], 0.0) for f in ("latitude", "longitude",
                                                              "altitude")}, topic,
                  ["latitude", "longitude", "altitude"],
                  {"latitude": (-90.0, 90.0), "longitude": (-180.0, 180.0)}, first)
    return out


def decode_gnss_vel(blobs, *, topic=TOPIC_GNSS_VEL, first=0):
    """
    Raw fields of geometry_msgs/TwistWithCovarianceStamped messages: ``stamp``, ``linear``,
    ``angular`` (N, 3), ``covariance`` (N, 36), ``frame_id``.
    """
    out, strings = _gather(TWIST_WITH_COVARIANCE_STAMPED, blobs, topic,
                           ["linear", "angular", "covariance"], first)
    out["frame_id"] = strings[0]
    _check_values(out, topic, ["linear", "angular"], None, first)
    return out


def decode_imu(blobs, *, topic=TOPIC_IMU, first=0):
    """Raw fields of sensor_msgs/Imu messages (``stamp`` plus every numeric field)."""
    out, strings = _gather(IMU, blobs, topic, ["orientation", "orientation_covariance",
                                               "angular_velocity", "angular_velocity_covariance",
                                               "linear_acceleration",
                                               "linear_acceleration_covariance"], first)
    out["frame_id"] = strings[0]
    _check_values(out, topic, ["angular_velocity", "linear_acceleration"], first=first)
    return out


def decode_vector3stamped(blobs, *, topic=TOPIC_DTHETA, first=0):
    """``stamp`` (N,) int64 [ns], ``vector`` (N, 3), ``frame_id`` of Vector3Stamped messages."""
    out, strings = _gather(VECTOR3STAMPED, blobs, topic, ["vector"], first)
    out["frame_id"] = strings[0]
    _check_values(out, topic, ["vector"], first=first)
    return out


def decode_clock(blobs, *, topic=TOPIC_CLOCK):
    """Clock times [ns], shape (N,) int64."""
    groups = _records(CLOCK, blobs, topic)
    out = np.empty(len(blobs), dtype=np.int64)
    for idx, rec, _ in groups:
        out[idx] = _join_stamp(rec)
    return out


def decode_stream(kind, blobs, topic, on_undecodable):
    """
    One batch of a live stream: ``(stamps, payload)``, or None when no message decodes.

    ``kind``: ``"increment"`` (Vector3Stamped: payload (N, 3)), ``"imu"`` (sensor_msgs/Imu:
    payload (N, 6), angular velocity then linear acceleration), ``"odom"`` or ``"fix"``
    (payload: the messages' bytes, for decoding later).  A message that does not decode (or
    holds a bad value) is dropped alone -- ``on_undecodable(InputError)`` is called for it --
    and the rest of its batch is kept.
    """
    def decode(part):
        if kind == "increment":
            d = decode_vector3stamped(part, topic=topic)
            return d["stamp"], d["vector"]
        if kind == "imu":
            d = decode_imu(part, topic=topic)
            return d["stamp"], np.hstack([d["angular_velocity"], d["linear_acceleration"]])
        dec = decode_odometry if kind == "odom" else decode_navsatfix
        return np.array([int(dec([b], topic=topic)["stamp"][0]) for b in part]), part

    try:
        return decode(blobs)
    except InputError:
        pass
    good = []
    for blob in blobs:
        try:
            decode([blob])
            good.append(blob)
        except InputError as err:
            on_undecodable(err)
    return decode(good) if good else None


def pair_by_stamp(a, b, a_topic, b_topic, notes=None):
    """
    Indices of the messages of two decoded topics that share a stamp, in stamp order.

    The whole-topic form of the streams' pairing (:class:`trajgen_ros.core.stream.StampPairer`,
    which ``trajgen ins``, ``trajgen compare`` and the ins node use): topics recorded live end
    unevenly (a recorder stopped between the two messages of one instant) and may lose a
    message, so the unpaired ones are skipped, and so are repeated and earlier stamps of a
    topic; one line per topic and kind says how many (appended to ``notes``).

    Returns
    -------
    ia, ib : int ndarrays
        ``a["stamp"][ia] == b["stamp"][ib]``, increasing.

    Raises
    ------
    InputError
        No stamp in common.
    """
    sa, sb = np.asarray(a["stamp"]), np.asarray(b["stamp"])
    if len(sa) == len(sb) and np.array_equal(sa, sb) and (len(sa) < 2
                                                          or np.all(np.diff(sa) > 0)):
        k = np.arange(len(sa))
        return k, k
    pairer = StampPairer(("a", "b"), (1, 1), {"a": a_topic, "b": b_topic})
    pairer.add("a", sa, np.arange(len(sa), dtype=float)[:, None])
    pairer.add("b", sb, np.arange(len(sb), dtype=float)[:, None])
    pairer.close()
    common, ia, ib = pairer.take()
    if not len(common):
        raise InputError(b_topic, f"no message shares a stamp with {a_topic}", show_value=False)
    if notes is not None:
        notes += unpaired_notes(pairer.counts, {"a": (a_topic, b_topic), "b": (b_topic, a_topic)})
        notes += order_notes(pairer.counts, pairer.topics)
    return ia[:, 0].astype(np.intp), ib[:, 0].astype(np.intp)


def nav_states(odom, fix, origin, start_ns, *, odom_topic=TOPIC_TRUTH_ODOM,
               fix_topic=TOPIC_TRUTH_FIX, notes=None):
    """
    NavStates from decoded odom + fix fields (the inverse of :func:`encode_odometry` and
    :func:`encode_navsatfix`), the two paired by stamp (:func:`pair_by_stamp`: what has no
    partner is skipped and said in ``notes``).

    Position from the fix (lat/lon [deg -> rad], h); attitude
    ``q_nb = conj(q_map_n) * q_map_b``; ``v_n = mat_nb @ v_b``;
    ``omega_nb_b = omega_eb_b - mat_nb.T @ omega_en_n``.  ``a_n`` is not carried by the
    messages and is returned as zeros.

    Raises
    ------
    InputError
        The two topics share no stamp.
    """
    io, jf = pair_by_stamp(odom, fix, odom_topic, fix_topic, notes)
    return frames_math.nav_from_map((odom["stamp"][io] - start_ns) / 1e9,
                                    odom["orientation"][io], odom["linear"][io],
                                    odom["angular"][io], np.radians(fix["latitude"][jf]),
                                    np.radians(fix["longitude"][jf]), fix["altitude"][jf],
                                    origin)


def imu_samples(start_ns, *, dtheta=None, dv=None, data_raw=None, dt=None,
                dtheta_topic=TOPIC_DTHETA, dv_topic=TOPIC_DV, notes=None):
    """
    ImuSamples from decoded topics.

    Δθ and Δv are paired by stamp (:func:`pair_by_stamp`: an increment without its partner is
    skipped and said in ``notes``; the INS then sees a gap).  The increments come from ``dtheta`` / ``dv`` (decoded Vector3Stamped) when both are given
    (exact), else from ``data_raw`` (decoded Imu) times the period ``dt``.  ``dt`` defaults to
    :func:`trajgen_ros.core.stream.imu_period_ns` of the stamps (the median of the first
    spacings).  The variances are the covariance diagonals of the first
    Imu message (zeros without ``data_raw``).
    """
    if dtheta is not None and dv is not None:
        i, j = pair_by_stamp(dtheta, dv, dtheta_topic, dv_topic, notes)
        dtheta = {"stamp": dtheta["stamp"][i], "vector": dtheta["vector"][i]}
        dv = {"stamp": dv["stamp"][j], "vector": dv["vector"][j]}
        stamp = dtheta["stamp"]
    else:
        stamp = data_raw["stamp"]
    if dt is None:
        if len(stamp) < 2:
            raise InputError(dtheta_topic if data_raw is None else TOPIC_IMU,
                             "cannot infer the IMU period from fewer than 2 messages "
                             "(and the bag has no metadata)", len(stamp))
        dt = imu_period_ns(stamp) / 1e9
    if dtheta is not None and dv is not None:
        d_theta, d_v = dtheta["vector"], dv["vector"]
    else:
        d_theta = data_raw["angular_velocity"] * dt
        d_v = data_raw["linear_acceleration"] * dt
    if data_raw is not None and len(data_raw["stamp"]):
        gyro_var = data_raw["angular_velocity_covariance"][0, ::4].copy()
        accel_var = data_raw["linear_acceleration_covariance"][0, ::4].copy()
    else:
        gyro_var, accel_var = np.zeros(3), np.zeros(3)
    return ImuSamples(t=(stamp - start_ns) / 1e9, dt=dt, dtheta=d_theta, dv=d_v,
                      gyro_var=gyro_var, accel_var=accel_var)


