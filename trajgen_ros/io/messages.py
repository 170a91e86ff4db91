"""
Encode NavStates / ImuSamples as the package's ROS 2 messages, and decode them back: arrays
in, bytes out (the map-frame algebra is :mod:`trajgen_ros.core.frames`).

Everything here works on CDR bytes (what rosbag2 stores and what ``Publisher.publish(bytes)``
sends), packed for a whole stream at once by :mod:`trajgen_ros.io.cdr`.  No rclpy.

Messages (topic names are absolute, as a live recorder stores them)
-------------------------------------------------------------------
``/ground_truth/odom``, ``/ins/odom`` (nav_msgs/Odometry)
    ``header.frame_id = frames.map`` (the ENU tangent plane at the Origin),
    ``child_frame_id = frames.base``.
    ``pose.position`` = ENU position on the tangent plane (``core.earth.geodetic_to_enu``).
    ``pose.orientation`` = ``q_map_b``, the attitude relative to the *map* frame, which
    differs from the local-level frame at the vehicle by the Earth-curvature angle:
    ``mat_map_b = mat_ne(lat0, lon0) @ mat_ne(lat, lon).T @ mat_nb``.
    ``twist`` in ``base_link``: ``linear = mat_nb.T @ v_n`` (FLU velocity relative to the
    Earth-fixed map), ``angular = omega_eb_b = omega_nb_b + mat_nb.T @ omega_en_n`` (rate
    relative to the map).  Covariances: zero for truth; diagonal variances when given.
``/ground_truth/fix``, ``/ins/fix`` (sensor_msgs/NavSatFix)
    ``frame_id = frames.base``; latitude/longitude [deg], altitude = ellipsoidal height [m];
    ``status = STATUS_FIX``, ``service = SERVICE_GPS``.  Truth: ``position_covariance`` zero
    and ``position_covariance_type = COVARIANCE_TYPE_UNKNOWN`` (0) -- the truth is exact, and
    "unknown" keeps consumers from inverting an all-zero matrix; with ``position_var``
    (ENU variances [m^2]) the type is ``COVARIANCE_TYPE_DIAGONAL_KNOWN`` (2).
``/imu/data_raw`` (sensor_msgs/Imu)
    ``frame_id = frames.imu``, stamp = end of the sample interval,
    ``angular_velocity = dtheta / dt``, ``linear_acceleration = dv / dt`` (dt = the nominal
    period), orientation the identity (0, 0, 0, 1) with ``orientation_covariance[0] = -1``
    (REP-145: no orientation estimate), rate / acceleration covariances ``diag(gyro_var)``, ``diag(accel_var)``.
``/imu/delta_theta``, ``/imu/delta_velocity`` (geometry_msgs/Vector3Stamped)
    ``frame_id = frames.imu``; the increments [rad], [m/s] themselves, same stamps.
``/gnss/fix`` (sensor_msgs/NavSatFix), only with a scenario ``gnss:`` section
    The receiver's fix of its antenna (``core.gnss``): ``frame_id = frames.gnss`` (the
    antenna frame, as sensor_msgs documents: navsat_transform looks up ``base_link ->
    frame_id`` to remove the lever arm), stamp = measurement time + latency (the receiver's
    output time), ``status`` per the scenario's status windows (0 fix, 1 SBAS, 2 GBAS) and
    ``service`` from its ``service`` list; ``position_covariance = diag(east, north, up)``
    variances of the model (white + Gauss-Markov stationary), type
    ``COVARIANCE_TYPE_DIAGONAL_KNOWN`` (2).  In an outage: ``status = STATUS_NO_FIX`` (-1),
    latitude, longitude and altitude NaN, covariance zero, type ``COVARIANCE_TYPE_UNKNOWN`` (0)
    -- what navsat_transform checks before it uses a fix.
``/gnss/vel`` (geometry_msgs/TwistWithCovarianceStamped), with ``/gnss/fix``
    ``frame_id = frames.gnss``, same stamps as the fixes that have a position (none in an
    outage).  ``twist.linear`` = the antenna's velocity in **ENU axes** at the antenna (the
    convention of receiver drivers such as ublox_gps' ``fix_velocity``, not the axes of the
    frame named), ``twist.angular`` zero; covariance ``diag(vE, vN, vU, -1, -1, -1)``: the
    velocity variances of the model and -1 for the angular part, which a receiver does not
    measure.
``/tf_static`` (tf2_msgs/TFMessage), one latched message stamped at ``start_time``
    ``frames.base -> frames.imu`` (translation: the ``imu_mount`` lever arm [m], rotation its
    ``q_bs``, x, y, z, w; the identity without a mount) and, with a receiver, ``frames.base
    -> frames.gnss`` (the antenna lever arm, no rotation): :func:`static_transforms`, the
    one definition the generator node publishes and ``trajgen generate`` writes (into a bag
    only when the scenario has an ``imu_mount`` or a ``gnss`` section, so the bags of other
    scenarios are unchanged).
``/clock`` (rosgraph_msgs/Clock)
    simulation time.
``/trajgen/metadata`` (std_msgs/String)
    one JSON object (see :func:`encode_metadata`): format tag, Origin, start time, IMU period,
    frames, scenario name, seed, inversion.  A bag is self-describing with it; without it the
    reader recovers the Origin from the first fix and odom position
    (``core.frames.origin_from_fix``)
    and takes the first truth stamp as time zero.

Stamps
------
ROS time = ``start_time + t``, as integer nanoseconds: ``round(start_time * 1e9)`` computed
exactly (start times near the Unix epoch exceed float64's ns resolution) plus
``round(t * 1e9)``.  The bag's receive timestamp of every message is its header stamp.
"""

import json
import math

import numpy as np

from trajgen_ros.core import frames as frames_math
from trajgen_ros.core.validation import InputError
from trajgen_ros.io.cdr import Layout, to_bytes_list
from trajgen_ros.io.decode import *  # noqa: F401,F403 (the decoders, re-exported)
from trajgen_ros.io.layouts import *  # noqa: F401,F403 (names, frames, stamps, re-exported)
from trajgen_ros.io.layouts import (_COV_DIAGONAL_KNOWN, _COV_UNKNOWN, _SERVICE_GPS,
                                    _STATUS_FIX, _STATUS_NO_FIX, _layout, _split_stamp)


def _diag_cov(var, n, dim, name):
    """Row-major covariance matrices (n, dim*dim) with diagonal ``var`` ((dim,) or (n, dim))."""
    var = np.asarray(var, dtype=float)
    if var.shape not in ((dim,), (n, dim)):
        raise InputError(name, f"must have shape ({dim},) or ({n}, {dim})", var.shape)
    cov = np.zeros((n, dim * dim))
    cov[:, ::dim + 1] = var
    return cov


def _check_nav(states):
    n = len(states.t)
    for name, shape in (("q_nb", (n, 4)), ("v_n", (n, 3)), ("lat", (n,)), ("lon", (n,)),
                        ("h", (n,)), ("omega_nb_b", (n, 3))):
        if np.shape(getattr(states, name)) != shape:
            raise InputError(f"NavStates.{name}", f"must have shape {shape}",
                             np.shape(getattr(states, name)))


# --- encoders --------------------------------------------------------------------

def encode_odometry(states, origin, *, start_time=0.0, frames=Frames(), topic=TOPIC_TRUTH_ODOM,
                    pose_var=None, twist_var=None):
    """
    nav_msgs/Odometry of navigation states, relative to the map frame at ``origin``.

    Parameters
    ----------
    states : NavStates
        N states (q_nb FLU->ENU (x, y, z, w), v_n, lat/lon/h, omega_nb_b).
    origin : Origin
        The map frame's origin.
    start_time : float
        ROS time [s] of t = 0.
    frames : Frames
        ``frames.map`` is the header frame, ``frames.base`` the child frame.
    topic : str
        Topic name.
    pose_var, twist_var : array_like, shape (6,) or (N, 6), optional
        Diagonal variances (x, y, z [m^2], rotation about x, y, z [rad^2]) and
        (linear [m^2/s^2], angular [rad^2/s^2]); zero when omitted (truth).

    Returns
    -------
    EncodedTopic
    """
    _check_nav(states)
    n = len(states)
    ns = stamps_ns(states.t, start_time)
    rec = _layout(ODOMETRY, frames.map, frames.base).empty(n)
    _split_stamp(rec, ns)
    rec["position"], rec["orientation"] = frames_math.map_pose(       # ENU plane, q_map_b
        states.q_nb, states.lat, states.lon, states.h, origin)
    rec["linear"], rec["angular"] = frames_math.body_twist(          # v_b, omega_eb_b
        states.q_nb, states.v_n, states.omega_nb_b, states.lat, states.h)
    if pose_var is not None:
        rec["pose_covariance"] = _diag_cov(pose_var, n, 6, "pose_var")
    if twist_var is not None:
        rec["twist_covariance"] = _diag_cov(twist_var, n, 6, "twist_var")
    return EncodedTopic(topic, ODOMETRY, ns, to_bytes_list(rec))


def encode_navsatfix(states, *, start_time=0.0, frames=Frames(), topic=TOPIC_TRUTH_FIX,
                     position_var=None):
    """
    sensor_msgs/NavSatFix of the geodetic positions of ``states``.

    Parameters
    ----------
    states : NavStates
    start_time : float
        ROS time [s] of t = 0.
    frames : Frames
        ``frames.base`` is the header frame (the antenna is at the body origin).
    topic : str
    position_var : array_like, shape (3,) or (N, 3), optional
        ENU position variances [m^2] (``COVARIANCE_TYPE_DIAGONAL_KNOWN``); omitted: zeros
        and ``COVARIANCE_TYPE_UNKNOWN`` (truth).

    Returns
    -------
    EncodedTopic
    """
    _check_nav(states)
    n = len(states)
    ns = stamps_ns(states.t, start_time)
    rec = _layout(NAVSATFIX, frames.base).empty(n)
    _split_stamp(rec, ns)
    rec["status"] = _STATUS_FIX
    rec["service"] = _SERVICE_GPS
    rec["latitude"] = np.degrees(np.asarray(states.lat, dtype=float))
    # wrapped to [-180, 180): an INS's longitude is an unwrapped angle (a long run, or a
    # diverging solution, passes the antimeridian); NavSatFix's is a position
    lon = np.degrees(np.asarray(states.lon, dtype=float))
    rec["longitude"] = np.where((lon >= -180.0) & (lon < 180.0), lon,
                                (lon + 180.0) % 360.0 - 180.0)
    rec["altitude"] = np.asarray(states.h, dtype=float)
    if position_var is None:
        rec["position_covariance_type"] = _COV_UNKNOWN
    else:
        rec["position_covariance"] = _diag_cov(position_var, n, 3, "position_var")
        rec["position_covariance_type"] = _COV_DIAGONAL_KNOWN
    return EncodedTopic(topic, NAVSATFIX, ns, to_bytes_list(rec))


def encode_truth(states, origin, *, start_time=0.0, frames=Frames()):
    """``[ground_truth/odom, ground_truth/fix]`` of the truth states (zero covariances)."""
    return [encode_odometry(states, origin, start_time=start_time, frames=frames,
                            topic=TOPIC_TRUTH_ODOM),
            encode_navsatfix(states, start_time=start_time, frames=frames, topic=TOPIC_TRUTH_FIX)]


def encode_ins(states, origin, *, start_time=0.0, frames=Frames(), pose_var=None,
               twist_var=None, position_var=None):
    """``[ins/odom, ins/fix]`` of INS estimates (same frames and encoders as the truth)."""
    return [encode_odometry(states, origin, start_time=start_time, frames=frames,
                            topic=TOPIC_INS_ODOM, pose_var=pose_var, twist_var=twist_var),
            encode_navsatfix(states, start_time=start_time, frames=frames, topic=TOPIC_INS_FIX,
                             position_var=position_var)]


def encode_imu(imu, *, start_time=0.0, frames=Frames()):
    """
    ``[imu/data_raw, imu/delta_theta, imu/delta_velocity]`` of IMU increments.

    Parameters
    ----------
    imu : ImuSamples
        N increments; ``imu.t`` are the interval end times (the stamps), ``imu.dt`` the
        nominal period that turns increments into rates.
    start_time : float
        ROS time [s] of t = 0.
    frames : Frames
        ``frames.imu`` is the header frame of all three topics.

    Returns
    -------
    list of EncodedTopic
    """
    n = len(imu.t)
    dtheta = np.asarray(imu.dtheta, dtype=float)
    dv = np.asarray(imu.dv, dtype=float)
    for name, arr in (("dtheta", dtheta), ("dv", dv)):
        if arr.shape != (n, 3):
            raise InputError(f"ImuSamples.{name}", f"must have shape ({n}, 3)", arr.shape)
    dt = float(imu.dt)
    if not math.isfinite(dt) or dt <= 0.0:
        raise InputError("imu.dt", "the IMU period must be positive", imu.dt)
    ns = stamps_ns(imu.t, start_time)

    rec = _layout(IMU, frames.imu).empty(n)
    _split_stamp(rec, ns)
    rec["orientation"][:, 3] = 1.0                       # the identity (x, y, z, w): a valid
    rec["orientation_covariance"][:, 0] = -1.0          # quaternion, marked unknown (REP-145)
    rec["angular_velocity"] = dtheta / dt
    rec["angular_velocity_covariance"] = _diag_cov(imu.gyro_var, 1, 3, "gyro_var")
    rec["linear_acceleration"] = dv / dt
    rec["linear_acceleration_covariance"] = _diag_cov(imu.accel_var, 1, 3, "accel_var")
    out = [EncodedTopic(TOPIC_IMU, IMU, ns, to_bytes_list(rec))]
    for topic, vec in ((TOPIC_DTHETA, dtheta), (TOPIC_DV, dv)):
        rec = _layout(VECTOR3STAMPED, frames.imu).empty(n)
        _split_stamp(rec, ns)
        rec["vector"] = vec
        out.append(EncodedTopic(topic, VECTOR3STAMPED, ns, to_bytes_list(rec)))
    return out


def encode_gnss(gnss, *, start_time=0.0, frames=Frames()):
    """
    ``[gnss/fix, gnss/vel]`` of receiver outputs (module docstring).

    Parameters
    ----------
    gnss : core.gnss.GnssSamples
        N measurements: stamps ``t`` [s], ``status``, geodetic ``lat``, ``lon`` [rad], ``h``
        [m] and ENU ``v_n`` [m/s] (NaN where no fix), ``position_var``, ``velocity_var``
        (3,) ENU variances, ``service``.
    start_time : float
        ROS time [s] of t = 0.
    frames : Frames
        ``frames.gnss`` is the header frame of both topics.

    Returns
    -------
    list of EncodedTopic
    """
    n = len(gnss)
    ns = stamps_ns(gnss.t, start_time)
    status = np.asarray(gnss.status, dtype=np.int8)
    valid = status != _STATUS_NO_FIX
    rec = _layout(NAVSATFIX, frames.gnss).empty(n)
    _split_stamp(rec, ns)
    rec["status"] = status
    rec["service"] = int(gnss.service)
    rec["latitude"] = np.degrees(np.asarray(gnss.lat, dtype=float))
    lon = np.degrees(np.asarray(gnss.lon, dtype=float))
    rec["longitude"] = np.where((lon >= -180.0) & (lon < 180.0) | np.isnan(lon), lon,
                                (lon + 180.0) % 360.0 - 180.0)
    rec["altitude"] = np.asarray(gnss.h, dtype=float)
    cov = _diag_cov(gnss.position_var, 1, 3, "position_var")
    rec["position_covariance"] = np.where(valid[:, None], cov, 0.0)
    rec["position_covariance_type"] = np.where(valid, _COV_DIAGONAL_KNOWN, _COV_UNKNOWN)
    fix = EncodedTopic(TOPIC_GNSS_FIX, NAVSATFIX, ns, to_bytes_list(rec))
    m = int(np.count_nonzero(valid))
    rec = _layout(TWIST_WITH_COVARIANCE_STAMPED, frames.gnss).empty(m)
    _split_stamp(rec, ns[valid])
    rec["linear"] = np.asarray(gnss.v_n, dtype=float)[valid]
    cov = np.zeros((1, 36))
    cov[0, [0, 7, 14]] = np.asarray(gnss.velocity_var, dtype=float)
    cov[0, [21, 28, 35]] = -1.0                  # angular rate: not measured
    rec["covariance"] = cov
    vel = EncodedTopic(TOPIC_GNSS_VEL, TWIST_WITH_COVARIANCE_STAMPED, ns[valid],
                       to_bytes_list(rec))
    return [fix, vel]


#: The latched static transforms' topic and its message type.
TOPIC_TF_STATIC = "/tf_static"
TFMESSAGE = "tf2_msgs/msg/TFMessage"


def static_transforms(scenario, frames=Frames()):
    """
    The scenario's static transforms, all children of ``frames.base`` (FLU).

    Parameters
    ----------
    scenario : Scenario
        Its ``imu_mount`` (``core.sensor.ImuMount`` or None) and ``gnss``
        (``core.gnss.GnssConfig`` or None).
    frames : Frames

    Returns
    -------
    list of (child_frame_id, translation, rotation)
        ``frames.imu`` first: translation (3,) the IMU lever arm [m] and rotation (4,) the
        mount's ``q_bs`` (x, y, z, w), zero and the identity without a mount; then, with a
        receiver, ``frames.gnss``: the antenna lever arm [m] and the identity.
    """
    mount = getattr(scenario, "imu_mount", None)
    identity = np.array([0.0, 0.0, 0.0, 1.0])
    if mount is None:
        out = [(frames.imu, np.zeros(3), identity)]
    else:
        out = [(frames.imu, np.asarray(mount.lever_arm, dtype=float).reshape(3),
                np.asarray(mount.q_bs, dtype=float).reshape(4))]
    gnss = getattr(scenario, "gnss", None)
    if gnss is not None:
        out.append((frames.gnss, np.asarray(gnss.lever_arm_b, dtype=float).reshape(3), identity))
    return out


def has_static_transforms(scenario):
    """True if ``trajgen generate`` writes ``/tf_static`` for ``scenario``: it has an
    ``imu_mount`` or a ``gnss`` section."""
    return (getattr(scenario, "imu_mount", None) is not None
            or getattr(scenario, "gnss", None) is not None)


def encode_tf_static(scenario, *, start_time=0.0, frames=Frames()):
    """
    The one latched ``/tf_static`` tf2_msgs/TFMessage of a run: :func:`static_transforms`,
    each a geometry_msgs/TransformStamped with ``frame_id = frames.base``, stamped at
    ``start_time``.

    Returns
    -------
    EncodedTopic
        One message (CDR bytes, packed here: no tf2_msgs needed).
    """
    transforms = static_transforms(scenario, frames)
    lay = Layout()
    lay.field("count", "u4")                 # sequence<TransformStamped> length
    for i, (child, _, _) in enumerate(transforms):
        lay.field(f"sec{i}", "i4")
        lay.field(f"nanosec{i}", "u4")
        lay.string(frames.base)              # header.frame_id
        lay.string(child)                    # child_frame_id
        lay.field(f"translation{i}", "f8", 3)
        lay.field(f"rotation{i}", "f8", 4)   # (x, y, z, w)
    ns = start_time_ns(start_time)
    rec = lay.empty(1)
    rec["count"] = len(transforms)
    for i, (_, translation, rotation) in enumerate(transforms):
        rec[f"sec{i}"] = ns // 1_000_000_000
        rec[f"nanosec{i}"] = ns % 1_000_000_000
        rec[f"translation{i}"] = translation
        rec[f"rotation{i}"] = rotation
    return EncodedTopic(TOPIC_TF_STATIC, TFMESSAGE, np.array([ns], dtype=np.int64),
                        to_bytes_list(rec))


def _static_topic(scenario, window_index, start_time, frames):
    """``[/tf_static]`` of a generated bag's window (its message in window 0, empty after),
    or ``[]`` for a scenario without static transforms of its own."""
    if not has_static_transforms(scenario):
        return []
    if window_index == 0:
        return [encode_tf_static(scenario, start_time=start_time, frames=frames)]
    return [EncodedTopic(TOPIC_TF_STATIC, TFMESSAGE, np.zeros(0, dtype=np.int64), [])]


def encode_clock(t, *, start_time=0.0):
    """rosgraph_msgs/Clock messages at simulation times ``t`` [s]."""
    ns = stamps_ns(t, start_time)
    rec = _layout(CLOCK).empty(len(ns))
    _split_stamp(rec, ns)
    return EncodedTopic(TOPIC_CLOCK, CLOCK, ns, to_bytes_list(rec))


def encode_string(text):
    """CDR bytes of a std_msgs/String."""
    layout = Layout()
    layout.string(text)
    return to_bytes_list(layout.empty(1))[0]


def metadata_dict(origin, *, start_time=0.0, imu_dt=None, frames=Frames(), scenario=None,
                  seed=None, inversion=None, extra=None):
    """
    The ``/trajgen/metadata`` JSON object.

    Keys: ``format`` (:data:`METADATA_FORMAT`), ``origin`` {``lat_rad``, ``lon_rad``,
    ``h_m``}, ``start_time_ns`` (ROS time of t = 0), ``imu_dt`` [s] or null, ``frames``
    {``map``, ``base``, ``imu``}, ``scenario``, ``seed``, ``inversion``, and the items of
    ``extra`` (JSON-serialisable; may not override the keys above).  Floats are written with
    ``repr`` precision, so they read back bit for bit.
    """
    info = {
        "format": METADATA_FORMAT,
        "origin": {"lat_rad": float(origin.lat), "lon_rad": float(origin.lon),
                   "h_m": float(origin.h)},
        "start_time_ns": start_time_ns(start_time),
        "imu_dt": None if imu_dt is None else float(imu_dt),
        "frames": {"map": frames.map, "base": frames.base, "imu": frames.imu},
        "scenario": scenario,
        "seed": None if seed is None else int(seed),
        "inversion": inversion,
    }
    for key, value in dict(extra or {}).items():
        if key in info:
            raise InputError(f"extra.{key}", "would override a standard metadata key", value)
        info[key] = value
    return info


def encode_metadata(origin, *, start_time=0.0, imu_dt=None, frames=Frames(), scenario=None,
                    seed=None, inversion=None, extra=None):
    """
    One ``/trajgen/metadata`` std_msgs/String message (JSON of :func:`metadata_dict`),
    stamped at ``start_time`` so that it is the first message of a bag.
    """
    info = metadata_dict(origin, start_time=start_time, imu_dt=imu_dt, frames=frames,
                         scenario=scenario, seed=seed, inversion=inversion, extra=extra)
    text = json.dumps(info, sort_keys=True, allow_nan=False)
    return EncodedTopic(TOPIC_METADATA, STRING,
                        np.array([info["start_time_ns"]], dtype=np.int64), [encode_string(text)])


def _generated_metadata(scenario, origin, trajectory, *, imu_dt, seed, inversion, error_model,
                        start_time, frames):
    """The ``/trajgen/metadata`` topic of a generation run (one message); with a GNSS
    receiver its ``extra`` also holds ``gnss`` (the configuration, SI, and its frame);
    ``imu_mount`` (lever arm [m], rpy [deg], :meth:`~trajgen_ros.core.sensor.ImuMount.to_dict`)
    and ``vibration`` (the scenario's section) only when the scenario has them."""
    extra = {"gravity_model": scenario.gravity_model, "earth_rate": bool(scenario.earth_rate),
             "imu_rate_hz": scenario.imu_rate_hz, "truth_rate_hz": scenario.truth_rate_hz,
             "ideal": bool(error_model.is_ideal),
             "segments": trajectory.segment_spans()}
    mount = getattr(scenario, "imu_mount", None)
    if mount is not None:
        extra["imu_mount"] = mount.to_dict()
    if getattr(scenario, "vibration", None) is not None:
        extra["vibration"] = scenario.vibration       # the section as given (JSON-safe YAML)
    if getattr(scenario, "gnss", None) is not None:
        extra["gnss"] = dict(scenario.gnss.as_dict(), frame=frames.gnss)
    return encode_metadata(
        origin, start_time=start_time, imu_dt=imu_dt, frames=frames, scenario=scenario.name,
        seed=seed, inversion=inversion, extra=extra)


def encode_generated(gen, *, start_time=0.0, frames=Frames()):
    """
    Every topic of a generation run (``core.generate.Generated``), encoded: the metadata (its
    ``extra`` with ``segments``: each segment's index, name, type and span,
    ``core.trajectory.Trajectory.segment_spans``), ``/tf_static`` (:func:`encode_tf_static`)
    when the scenario has an ``imu_mount`` or a receiver, the truth and the IMU topics, and the
    GNSS topics (:func:`encode_gnss`) when the scenario has a receiver.  The one
    definition that ``trajgen generate`` and the generator node share, so that offline and
    live messages are the same bytes; :func:`encode_window` is the same for one window of a
    stream.
    """
    meta = _generated_metadata(gen.scenario, gen.origin, gen.trajectory, imu_dt=gen.imu.dt,
                               seed=gen.seed, inversion=gen.inversion,
                               error_model=gen.error_model, start_time=start_time,
                               frames=frames)
    gnss = [] if gen.gnss is None else encode_gnss(gen.gnss, start_time=start_time,
                                                   frames=frames)
    return ([meta] + _static_topic(gen.scenario, 0, start_time, frames)
            + encode_truth(gen.truth, gen.origin, start_time=start_time, frames=frames)
            + encode_imu(gen.imu, start_time=start_time, frames=frames) + gnss)


def encode_window(stream, window, *, start_time=0.0, frames=Frames()):
    """
    The topics of one window of a generation stream (``core.generate.GenerationStream``):
    the same list as :func:`encode_generated` -- metadata, ``/tf_static`` (with an
    ``imu_mount`` or a receiver), truth, IMU, and ``gnss/fix``, ``gnss/vel`` when the
    scenario has a receiver -- with the metadata and ``/tf_static`` messages in window 0
    only (empty topics in the others, so that every window lists the same topics in the same
    order).

    The windows of a stream, each encoded and merged by :func:`time_order`, concatenate to
    the messages of :func:`encode_generated` of the whole run, in its time order, byte for
    byte (windows are half-open in time; equal stamps fall in one window).

    Parameters
    ----------
    stream : GenerationStream
        Supplies the scenario, Origin, IMU period, seed, inversion and error model.
    window : Window
        ``window.truth`` (NavStates) and ``window.imu`` (ImuSamples) of this window.
    start_time : float or Fraction
        ROS time [s] of t = 0.
    frames : Frames

    Returns
    -------
    list of EncodedTopic
    """
    if window.index == 0:
        meta = _generated_metadata(stream.scenario, stream.origin, stream.trajectory,
                                   imu_dt=stream.dt,
                                   seed=stream.seed, inversion=stream.inversion,
                                   error_model=stream.error_model, start_time=start_time,
                                   frames=frames)
    else:
        meta = EncodedTopic(TOPIC_METADATA, STRING, np.zeros(0, dtype=np.int64), [])
    gnss = [] if window.gnss is None else encode_gnss(window.gnss, start_time=start_time,
                                                      frames=frames)
    return ([meta] + _static_topic(stream.scenario, window.index, start_time, frames)
            + encode_truth(window.truth, stream.origin, start_time=start_time,
                                  frames=frames)
            + encode_imu(window.imu, start_time=start_time, frames=frames) + gnss)


def encode_windows(stream, windows=None, *, start_time=0.0, frames=Frames()):
    """
    :func:`encode_window` of each window: an iterator of lists of EncodedTopic, what
    ``io.writer.write_bag`` writes window by window.

    Parameters
    ----------
    stream : GenerationStream
    windows : iterable of Window, optional
        Default ``stream.windows()`` (one window per computation block).
    start_time : float or Fraction
    frames : Frames
    """
    for window in (stream.windows() if windows is None else windows):
        yield encode_window(stream, window, start_time=start_time, frames=frames)


def time_order(topics):
    """
    The messages of several topics merged by stamp, ties kept in the order of ``topics`` and
    then of each topic's own messages (the order bags are written and streams published in).

    Returns
    -------
    stamps, which, index : int64 arrays (M,)
        The stamp of each merged message, the position of its topic in ``topics`` and its
        position within that topic.
    """
    topics = list(topics)
    if not topics:
        z = np.zeros(0, dtype=np.int64)
        return z, z.copy(), z.copy()
    stamps = np.concatenate([np.asarray(e.timestamps, dtype=np.int64) for e in topics])
    which = np.concatenate([np.full(len(e), i, dtype=np.int64) for i, e in enumerate(topics)])
    index = np.concatenate([np.arange(len(e), dtype=np.int64) for e in topics])
    order = np.argsort(stamps, kind="stable")
    return stamps[order], which[order], index[order]
