"""
Datasheet units and the parsing of an error configuration into an :class:`~.model.ImuErrorModel`.

Configuration
-------------
``parse_error_model(cfg)`` takes ``None`` / ``"ideal"`` (no errors), a preset name (see
:data:`~.presets.PRESETS`), or a mapping ``{preset: <name>, gyro: {...}, accel: {...}}``
whose sensor sections override the preset term by term.

**Units go in the key.**  Every term is written ``<term>_<unit>``, for example
``bias_deg_h: 0.5`` or ``vrw_ug_rthz: 150``; a value is a number (same on all three axes) or a
list of three numbers (x, y, z of the FLU body frame), or ``null`` to switch the term off.
Value-with-unit strings (``"0.5 deg/h"``) are rejected with a message naming the key scheme.
Each term may be given once per sensor, with any one of its unit suffixes; a term given in
the sensor section replaces the preset's value of that term whatever unit either used.
Values are converted to SI once, here.  ``g`` as a unit (ug, mg, range_g, deg/h/g) is the
standard gravity 9.80665 m/s^2, as on datasheets, not the local gravity.

``rth`` = per square-root hour, ``rthz`` = per square-root hertz, ``rts`` = per square-root
second.

Gyro terms (output: angle increments [rad])::

  term                 keys                                             meaning
  bias                 bias_deg_h | bias_deg_s | bias_rad_s             constant bias
  turn_on_bias         turn_on_bias_deg_h | _deg_s | _rad_s             1-sigma, drawn once per run
  white (ARW)          arw_deg_rth | arw_deg_s_rthz | arw_deg_h_rthz |  angle random walk
                       arw_rad_rts                                      (or rate noise density)
  gm_sigma             gm_sigma_deg_h | _deg_s | _rad_s                 Gauss-Markov 1-sigma
                       bias_instability_deg_h | _deg_s                  ... or its Allan peak
  gm_tau               gm_tau_s                                         GM correlation time
  rw (RRW)             rrw_deg_h_rth | rrw_rad_s_rts                    rate random walk
  scale_factor         scale_factor_ppm | scale_factor_pct              (1 + s) gain error
  misalignment         misalignment_matrix | misalignment_mrad |        axis misalignment
                       misalignment_urad | misalignment_deg
  g_sensitivity        g_sensitivity_deg_h_g | g_sensitivity_deg_s_g    gyro bias per g of f_b
  range                range_deg_s | range_rad_s                        saturation of the mean rate
  quantum              quantization_rad | quantization_urad |           increment LSB
                       quantization_deg

Accelerometer terms (output: velocity increments [m/s])::

  bias                 bias_ug | bias_mg | bias_m_s2
  turn_on_bias         turn_on_bias_ug | _mg | _m_s2
  white (VRW)          vrw_m_s_rth | vrw_ug_rthz | vrw_m_s_rts          velocity random walk
  gm_sigma             gm_sigma_ug | _mg | _m_s2, bias_instability_ug | _mg
  gm_tau               gm_tau_s
  rw (AcRW)            acrw_m_s_h_rth | acrw_ug_rth | acrw_m_s2_rts     acceleration random walk
  scale_factor         scale_factor_ppm | scale_factor_pct
  misalignment         as for the gyro
  range                range_g | range_m_s2                             saturation of mean f_b
  quantum              quantization_m_s | quantization_mm_s

``bias_instability_*`` is the datasheet's in-run bias stability read as the *minimum
(floor) of the Allan-deviation plot*, as most MEMS datasheets quote it.  It is modelled by a
Gauss-Markov process of correlation time ``gm_tau_s`` whose Allan-deviation peak equals it:
``sigma = B / 0.617364`` (the peak of the Gauss-Markov Allan deviation is 0.617364 sigma at
tau = 1.8926 T, from the Allan variance in :mod:`.discretize`).  If a datasheet gives the
IEEE-952 flicker coefficient B instead, its Allan floor is 0.664 B.

Misalignment: ``misalignment_matrix`` is the 3x3 matrix ``M`` whose row i is the direction of
sensor axis i in the body frame (reading = ``M @ x_body``); it must be close to identity
(every ``|M - I|`` entry <= 0.1, row norms within 1 %).  ``misalignment_<angle unit>`` is either
a 3-vector -- a small rotation vector of the whole sensor triad relative to the body
(orthogonal misalignment, ``M = rotvec_to_mat(theta).T``) -- or a 3x3 matrix of small angles
with zero diagonal, entry (i, j) the tilt of sensor axis i towards body axis j
(non-orthogonal, ``M = I + A``).  Angles are limited to 0.1 rad.  ``g_sensitivity`` is a
number (same on every axis), 3 numbers (a diagonal) or a 3x3 matrix ``G``: the gyro error rate
is ``G @ f_b``.

Every unit a key may end in is one entry of :data:`UNITS`; the keys of both sensors come
from one table of (term, key prefix, gyro units, accelerometer units), so a unit or a key is
added in one place.  Every problem raises
:class:`~trajgen_ros.core.validation.InputError` naming the field path and the value.
"""

import math
from collections.abc import Mapping

import numpy as np

from trajgen_ros.core.rotation import rotvec_to_mat
from trajgen_ros.core.validation import InputError

from .discretize import GM_ADEV_PEAK
from .model import SENSORS, TERMS, ImuErrorModel, SensorErrors
from .presets import PRESETS

__all__ = ["G_STD", "MAX_MISALIGNMENT", "MAX_SCALE_FACTOR", "PLAUSIBLE_MAX", "UNITS", "parse_error_model",
           "unit_keys"]

#: Standard gravity [m/s^2], the datasheet unit ``g``.
G_STD = 9.80665
_DEG = math.pi / 180.0
#: Largest misalignment angle / deviation from identity accepted [rad].
MAX_MISALIGNMENT = 0.1
#: Largest |scale factor error| accepted [-] (10 %).
MAX_SCALE_FACTOR = 0.1
#: Plausibility bounds [SI] of the magnitude terms, per sensor: a value beyond one is a typo
#: (a unit slip of 10^3 or more), not an IMU.  Each is at least 30x the worst consumer-MEMS
#: datasheet value of its kind: gyro bias / turn-on / Gauss-Markov 1 rad/s (57 deg/s),
#: ARW 0.1 rad/sqrt(s) (344 deg/sqrt(h)), rate random walk 0.1 rad/s/sqrt(s), g-sensitivity
#: 0.01 rad/s per m/s^2 (56 deg/s/g), quantum 0.01 rad, range 1e4 rad/s; accelerometer bias /
#: turn-on / Gauss-Markov 100 m/s^2 (10 g), VRW 1 m/s/sqrt(s), acceleration random walk
#: 1 m/s^2/sqrt(s), quantum 1 m/s, range 1e5 m/s^2; Gauss-Markov correlation time 1e9 s.
PLAUSIBLE_MAX = {
    "gyro": {"bias": 1.0, "turn_on_bias": 1.0, "gm_sigma": 1.0, "white": 0.1, "rw": 0.1,
             "g_sensitivity": 0.01, "quantum": 0.01, "range": 1e4, "gm_tau": 1e9},
    "accel": {"bias": 100.0, "turn_on_bias": 100.0, "gm_sigma": 100.0, "white": 1.0,
              "rw": 1.0, "quantum": 1.0, "range": 1e5, "gm_tau": 1e9},
}

#: Unit suffix of a key -> factor to SI (``None``: the value is a direction-cosine matrix).
UNITS = {
    # rate [rad/s] and specific force [m/s^2]: bias, turn-on bias, Gauss-Markov, range
    "deg_h": _DEG / 3600.0, "deg_s": _DEG, "rad_s": 1.0,
    "ug": 1e-6 * G_STD, "mg": 1e-3 * G_STD, "g": G_STD, "m_s2": 1.0,
    # white-noise density [rad/sqrt(s)], [m/s/sqrt(s)]
    "deg_rth": _DEG / 60.0, "deg_s_rthz": _DEG, "deg_h_rthz": _DEG / 3600.0, "rad_rts": 1.0,
    "m_s_rth": 1.0 / 60.0, "ug_rthz": 1e-6 * G_STD, "m_s_rts": 1.0,
    # random-walk density [rad/s/sqrt(s)], [m/s^2/sqrt(s)]
    "deg_h_rth": _DEG / 3600.0 / 60.0, "rad_s_rts": 1.0,
    "m_s_h_rth": 1.0 / 3600.0 / 60.0, "ug_rth": 1e-6 * G_STD / 60.0, "m_s2_rts": 1.0,
    # gyro g-sensitivity [rad/s per m/s^2]
    "deg_h_g": _DEG / 3600.0 / G_STD, "deg_s_g": _DEG / G_STD,
    # time [s], ratio [-], angle [rad], increment quantum [rad], [m/s]
    "s": 1.0, "ppm": 1e-6, "pct": 1e-2,
    "mrad": 1e-3, "urad": 1e-6, "deg": _DEG, "rad": 1.0, "matrix": None,
    "m_s": 1.0, "mm_s": 1e-3,
}

_RATE_G = ("deg_h", "deg_s", "rad_s")
_RATE_A = ("ug", "mg", "m_s2")
_ANGLE = ("mrad", "urad", "deg", "matrix")
# The keys of both sensors: (term, key prefix (gyro, accel), gyro units, accel units); a key
# is "<prefix>_<unit>".  Row order is the key order; a term's first key is its primary key
# (used by ImuErrorModel.config and describe()).
_TABLE = (
    ("bias", "bias", _RATE_G, _RATE_A),
    ("turn_on_bias", "turn_on_bias", _RATE_G, _RATE_A),
    ("white", ("arw", "vrw"), ("deg_rth", "deg_s_rthz", "deg_h_rthz", "rad_rts"),
     ("m_s_rth", "ug_rthz", "m_s_rts")),
    ("gm_sigma", "gm_sigma", _RATE_G, _RATE_A),
    ("gm_sigma", "bias_instability", _RATE_G[:2], _RATE_A[:2]),
    ("gm_tau", "gm_tau", ("s",), ("s",)),
    ("rw", ("rrw", "acrw"), ("deg_h_rth", "rad_s_rts"), ("m_s_h_rth", "ug_rth", "m_s2_rts")),
    ("scale_factor", "scale_factor", ("ppm", "pct"), ("ppm", "pct")),
    ("misalignment", "misalignment", _ANGLE, _ANGLE),
    ("g_sensitivity", "g_sensitivity", ("deg_h_g", "deg_s_g"), ()),
    ("range", "range", ("deg_s", "rad_s"), ("g", "m_s2")),
    ("quantum", "quantization", ("urad", "rad", "deg"), ("m_s", "mm_s")),
)
# A datasheet's in-run bias stability is the Allan-deviation floor: sigma = value / peak.
_DIVISOR = {"bias_instability": GM_ADEV_PEAK}
# check kinds: "any" signed vector, "nonneg", "pos" (> 0), "sf" bounded, "mis", "gsens"
_KIND = {"bias": "any", "turn_on_bias": "nonneg", "white": "nonneg", "gm_sigma": "nonneg",
         "gm_tau": "pos", "rw": "nonneg", "scale_factor": "sf", "misalignment": "mis",
         "g_sensitivity": "gsens", "range": "pos", "quantum": "nonneg"}


def unit_keys(sensor: str) -> dict:
    """
    The keys a sensor section accepts.

    Parameters
    ----------
    sensor : ``"gyro"`` or ``"accel"``.

    Returns
    -------
    dict ``key -> (term, factor to SI)`` in table order (``None``: a direction-cosine matrix).

    Raises
    ------
    InputError
        ``sensor`` is neither.
    """
    if sensor not in SENSORS:
        raise InputError("sensor", f"must be one of {', '.join(SENSORS)}", sensor)
    col = SENSORS.index(sensor)
    keys = {}
    for term, prefix, *units in _TABLE:
        prefix = prefix if isinstance(prefix, str) else prefix[col]
        for unit in units[col]:
            factor = UNITS[unit]
            if prefix in _DIVISOR:
                factor = factor / _DIVISOR[prefix]
            keys[f"{prefix}_{unit}"] = (term, factor)
    return keys


def _primary_keys(keys):
    primary = {}
    for key, (term, _) in keys.items():
        primary.setdefault(term, key)
    return primary


_KEYS = {s: unit_keys(s) for s in SENSORS}
_PRIMARY = {s: _primary_keys(_KEYS[s]) for s in SENSORS}


def _is_number(v):
    return (isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, (bool, np.bool_)))


def _number(v, path):
    if isinstance(v, str):
        # YAML 1.1 reads 1.0e30 (no sign in the exponent) as a string: a number all the same
        try:
            number = float(v.strip()) if len(v) <= 64 else None
        except ValueError:
            number = None
        if number is None:
            raise InputError(path, "must be a number; the unit goes in the key "
                                   "(e.g. bias_deg_h: 0.5), not in the value", v)
        v = number
    if not _is_number(v):
        raise InputError(path, "must be a number", v)
    v = float(v)
    if not math.isfinite(v):
        raise InputError(path, "must be finite", v)
    return v


def _vector(v, path):
    """Number or list of 3 numbers -> ((3,) floats, [(element path, user value, float)])."""
    if _is_number(v) or isinstance(v, str):
        x = _number(v, path)
        return np.full(3, x), [(path, v, x)]
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, (list, tuple)):
        raise InputError(path, "must be a number or a list of 3 numbers", v)
    if len(v) != 3:
        raise InputError(path, f"must be a number or a list of 3 numbers (x, y, z), "
                               f"has {len(v)} elements", v)
    vals = [_number(e, f"{path}[{i}]") for i, e in enumerate(v)]
    return np.array(vals), [(f"{path}[{i}]", v[i], vals[i]) for i in range(3)]


def _is_matrix_like(v):
    return isinstance(v, (list, tuple, np.ndarray)) and len(v) == 3 and all(
        isinstance(r, (list, tuple, np.ndarray)) for r in v)


def _matrix(v, path):
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if (not isinstance(v, (list, tuple)) or len(v) != 3
            or not all(isinstance(r, (list, tuple)) and len(r) == 3 for r in v)):
        raise InputError(path, "must be a 3x3 matrix (a list of 3 rows of 3 numbers)", v)
    return np.array([[_number(e, f"{path}[{i}][{j}]") for j, e in enumerate(r)]
                     for i, r in enumerate(v)])


def _to_si(sensor, key, value, path):
    """Parse one key of a sensor section: returns (term, SI value)."""
    term, factor = _KEYS[sensor][key]
    kind = _KIND[term]
    if kind == "mis":
        return term, _misalignment(value, factor, path)
    if kind == "gsens":
        gs = (_matrix(value, path) if _is_matrix_like(value)
              else np.diag(_vector(value, path)[0])) * factor
        _check_plausible(sensor, term, key, float(np.max(np.abs(gs))), factor, path, value)
        return term, gs
    vec, elems = _vector(value, path)
    for epath, orig, x in elems:
        if kind == "nonneg" and x < 0.0:
            raise InputError(epath, "must be >= 0", orig)
        if kind == "pos" and not x > 0.0:
            raise InputError(epath, "must be > 0", orig)
        if kind == "sf" and abs(x * factor) > MAX_SCALE_FACTOR:
            raise InputError(epath, f"scale-factor error must be within +-{MAX_SCALE_FACTOR:g} "
                                    f"(10 %)", orig)
        _check_plausible(sensor, term, key, abs(x * factor), factor, epath, orig)
    return term, vec * factor


_A_SENSOR = {"gyro": "a gyro", "accel": "an accelerometer"}


def _check_plausible(sensor, term, key, si, factor, path, orig):
    """``si`` (a magnitude in SI) within :data:`PLAUSIBLE_MAX`, else an error in the key's unit."""
    bound = PLAUSIBLE_MAX[sensor].get(term)
    if bound is not None and si > bound:
        raise InputError(path, f"is implausible for {_A_SENSOR[sensor]}: {key} at most "
                               f"{bound / factor:.3g} ({bound:g} in SI units; README, "
                               f"'Scenario reference')", orig)


def _misalignment(value, factor, path):
    if factor is None:  # full matrix
        m = _matrix(value, path)
        dev = float(np.max(np.abs(m - np.eye(3))))
        if dev > MAX_MISALIGNMENT:
            raise InputError(path, f"must be a small-angle matrix close to identity "
                                   f"(max |M - I| = {dev:.3g} > {MAX_MISALIGNMENT:g})", value)
        norms = np.linalg.norm(m, axis=1)
        if np.any(np.abs(norms - 1.0) > 0.01):
            raise InputError(path, f"rows must be unit directions of the sensor axes within 1 % "
                                   f"(row norms {np.round(norms, 4).tolist()}; put gain "
                                   f"errors in scale_factor_ppm)", value)
        return m
    if _is_matrix_like(value):
        ang = _matrix(value, path) * factor
        if np.any(np.diag(ang) != 0.0):
            raise InputError(path, "diagonal of a misalignment-angle matrix must be 0 (put "
                                   "gain errors in scale_factor_ppm)", value)
        big = float(np.max(np.abs(ang)))
        if big > MAX_MISALIGNMENT:
            raise InputError(path, f"misalignment angles must be small (largest "
                                   f"{big:.3g} rad > {MAX_MISALIGNMENT:g} rad)", value)
        return np.eye(3) + ang
    if _is_number(value) or isinstance(value, str):
        raise InputError(path, "must be a rotation vector (3 angles) or a 3x3 matrix of "
                               "angles with zero diagonal", value)
    vec, _ = _vector(value, path)
    theta = vec * factor
    big = float(np.linalg.norm(theta))
    if big > MAX_MISALIGNMENT:
        raise InputError(path, f"misalignment rotation must be small (|theta| = {big:.3g} rad "
                               f"> {MAX_MISALIGNMENT:g} rad)", value)
    return rotvec_to_mat(theta).T


def _parse_sensor(sensor, section, path):
    """Sensor section -> {term: SI value or None}."""
    if section is None:
        return {}
    if not isinstance(section, Mapping):
        raise InputError(path, "must be a mapping of error terms", section)
    terms = {}
    seen = {}
    for key, value in section.items():
        kpath = f"{path}.{key}"
        if not isinstance(key, str) or key not in _KEYS[sensor]:
            valid = ", ".join(_KEYS[sensor])
            raise InputError(kpath, f"unknown {sensor} error term (valid: {valid})", key)
        term = _KEYS[sensor][key][0]
        if term in seen:
            raise InputError(kpath, f"gives the same term as {path}.{seen[term]}; "
                                    f"give it once", value)
        seen[term] = key
        terms[term] = None if value is None else _to_si(sensor, key, value, kpath)[1]
    return terms


def _build_sensor(terms, path):
    base = SensorErrors.ideal()
    vals = {t: getattr(base, t) for t in TERMS}
    for t, v in terms.items():
        if v is not None:
            vals[t] = v
    if np.any(vals["gm_sigma"]):
        if terms.get("gm_tau") is None:
            raise InputError(f"{path}.gm_tau_s", "is required when gm_sigma / "
                                                 "bias_instability is given", None,
                             show_value=False)
    return SensorErrors(**vals)


def _config_of(terms, sensor):
    """Effective terms -> dict in primary keys and datasheet units."""
    out = {}
    sigma = terms.get("gm_sigma")
    for t in TERMS:
        v = terms.get(t)
        if v is None:
            continue
        if t == "misalignment":
            if not np.array_equal(v, np.eye(3)):
                out["misalignment_matrix"] = v.tolist()
            continue
        key = _PRIMARY[sensor][t]
        x = v / _KEYS[sensor][key][1]
        if t == "g_sensitivity":
            if np.any(v):
                out[key] = x.tolist()
            continue
        if t == "gm_tau" and (sigma is None or not np.any(sigma)):
            continue
        if t in ("bias", "turn_on_bias", "white", "gm_sigma", "rw", "scale_factor",
                 "quantum") and not np.any(v):
            continue
        x = x.tolist()
        out[key] = x[0] if x[0] == x[1] == x[2] else x
    return out


def _unknown_preset(field, name):
    return InputError(field, f"unknown preset (valid: ideal, {', '.join(PRESETS)})", name)


def parse_error_model(cfg: None | str | Mapping, *,
                      field: str = "imu_errors") -> ImuErrorModel:
    """
    Build an :class:`~.model.ImuErrorModel` from a scenario's error configuration.

    Parameters
    ----------
    cfg : None, ``"ideal"``, a preset name (a key of :data:`~.presets.PRESETS`), or a mapping
        with optional keys ``preset`` (name), ``gyro`` and ``accel`` (term mappings, module
        docstring).  Terms in ``gyro`` / ``accel`` override the preset's, term by term.
    field : field path used in error messages.

    Returns
    -------
    ImuErrorModel

    Raises
    ------
    InputError
        Naming the field path and value: unknown preset or term, non-numeric or
        non-finite value, wrong vector length, negative noise / tau / quantum, range or tau
        not positive, scale factor beyond 10 %, misalignment not a small-angle matrix near
        identity, Gauss-Markov sigma without tau, the same term given twice.
    """
    preset_name = None
    sections = {}
    if cfg is None or (isinstance(cfg, str) and cfg == "ideal"):
        preset_name = "ideal"
    elif isinstance(cfg, str):
        if cfg not in PRESETS:
            raise _unknown_preset(field, cfg)
        preset_name = cfg
    elif isinstance(cfg, Mapping):
        for key in cfg:
            if key not in ("preset", "gyro", "accel"):
                raise InputError(f"{field}.{key}", "unknown key (valid: preset, gyro, accel)",
                                 key)
        p = cfg.get("preset")
        if p is not None:
            if not isinstance(p, str) or (p != "ideal" and p not in PRESETS):
                raise _unknown_preset(f"{field}.preset", p)
            preset_name = p
        sections = {s: cfg.get(s) for s in SENSORS}
    else:
        raise InputError(field, "must be null, 'ideal', a preset name or a mapping "
                                "{preset, gyro, accel}", cfg)

    merged = {}
    for sensor in SENSORS:
        spath = f"{field}.{sensor}"
        base = {}
        if preset_name not in (None, "ideal"):
            base = _parse_sensor(sensor, PRESETS[preset_name][sensor], spath)
        base.update(_parse_sensor(sensor, sections.get(sensor), spath))
        merged[sensor] = base
    gyro = _build_sensor(merged["gyro"], f"{field}.gyro")
    accel = _build_sensor(merged["accel"], f"{field}.accel")
    overridden = any(sections.get(s) for s in SENSORS)
    if preset_name in (None, "ideal"):
        name = "custom" if overridden else "ideal"
    else:
        name = f"{preset_name} (modified)" if overridden else preset_name
    if gyro.is_ideal and accel.is_ideal:
        name = "ideal" if name == "custom" else name
    config = {}
    for sensor in SENSORS:
        c = _config_of(merged[sensor], sensor)
        if c:
            config[sensor] = c
    return ImuErrorModel(name=name, gyro=gyro, accel=accel, config=config)
