"""
Scenario files: parsing and validation.

A scenario YAML holds the origin, the initial attitude and velocity, rates, the gravity
model, ``body_axes`` and a list of motion segments (see ``config/scenarios/default.yaml``
for every key with its unit).  Parsing converts degrees and datasheet units to SI once;
every problem raises :class:`~trajgen_ros.core.validation.InputError` naming the field
path and the value, e.g. ``segments[3].bank_deg: must be in (-90, 90), got 95``.

Numbers may be written literally or as simple arithmetic on numbers and ``pi``
(``0.2*pi``, ``0.5*pi/180*10``, see :mod:`~trajgen_ros.core.fields`).  Each segment is
parsed by the class registered for its ``type`` (:mod:`~trajgen_ros.core.segments`).

``joins: instant`` (default, the paper's motion: angular rate and acceleration step
between and inside segments) or ``joins: smooth``: every such change is blended over the
segment's ``transition_s`` (default 2 s) by a smooth step whose first three derivatives
vanish at its ends (:func:`~trajgen_ros.core.motion.step_profile`), the stated end states
(bank, heading change, height change, speed) kept exactly.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .fields import DEG, Fields, to_float
from .gnss import parse_gnss
from .segments import parse_segment
from .segments.base import JOINS
from .segments.common import PLAUSIBLE
from .validation import InputError

__all__ = ["DEG", "MAX_IMU_SAMPLES", "MAX_RATE_HZ", "MIN_RATE_HZ", "PLAUSIBLE", "Scenario",
           "check_truth_rate",
           "load_scenario_file", "parse_scenario", "to_float", "with_rates"]

#: Limits that keep generation bounded in time and memory (the per-segment cycle limits
#: are in ``core.segments.common``).
MAX_IMU_SAMPLES = 20_000_000
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 2000.0


@dataclass(frozen=True)
class Scenario:
    """A validated scenario, SI units, RFU body frame internally."""

    name: str
    lat0: float
    lon0: float
    h0: float
    euler0: tuple            #: (psi, theta, gamma) [rad]
    v0_n: np.ndarray         #: (3,) ENU [m/s]
    imu_rate_hz: float
    truth_rate_hz: float
    gravity_model: str
    earth_rate: bool
    body_axes: str
    segments: tuple          #: of core.segments.Segment, one typed dataclass per segment
    imu_errors: object = None      #: raw config, parsed by core.errors
    gnss: object = None            #: core.gnss.GnssConfig, or None: no GNSS receiver
    description: str = ""
    notes: str = ""
    source: str = ""
    joins: str = "instant"   #: "instant" (rate steps, the paper) | "smooth" (blended)
    imu_mount: object = None  #: core.sensor.ImuMount, or None: the IMU at base_link
    vibration: object = None  #: raw ``vibration:`` section (validated; core.vibration)

    @property
    def known_duration(self):
        """Sum of the durations given explicitly (turn and pitch phases depend on the state)."""
        return float(sum(s.known_duration for s in self.segments))


# --------------------------------------------------------------------------- parsing

#: Scenario sections whose absence means "none" (no receiver, the IMU at base_link, no
#: vibration): written but left empty (YAML null) they are refused, not taken as absent.
OPTIONAL_SECTIONS = ("gnss", "imu_mount", "vibration")


def parse_scenario(data, *, name="scenario", source=""):
    """Validate a scenario mapping (already loaded from YAML) into a :class:`Scenario`."""
    if data is None:
        raise InputError("scenario", "is empty", None, show_value=False)
    f = Fields(data, "")
    nm = f.raw("name", name)
    if not isinstance(nm, str) or not nm:
        raise InputError("name", "must be a non-empty string", nm)
    desc = f.raw("description", "")
    notes = f.raw("notes", "")
    for key, v in (("description", desc), ("notes", notes)):
        if not isinstance(v, str):
            raise InputError(key, "must be a string", v)
    o = Fields(f.raw("origin", {}) or {}, "origin")
    lat0 = o.number("lat_deg", 45.0, lo=-89.9, hi=89.9) * DEG
    lon0 = o.number("lon_deg", 0.0, lo=-180, hi=360) * DEG
    h0 = o.number("h_m", 0.0, lo=-1e4, hi=1e5)
    o.finish()
    ini = Fields(f.raw("initial", {}) or {}, "initial")
    psi0 = ini.number("yaw_deg", 0.0, lo=-360, hi=360) * DEG
    th0 = ini.number("pitch_deg", 0.0, lo=-90, hi=90, lo_open=True, hi_open=True) * DEG
    ga0 = ini.number("roll_deg", 0.0, lo=-180, hi=180) * DEG
    if ini.has("velocity_enu_mps") and ini.has("speed_mps"):
        raise InputError("initial", "give velocity_enu_mps or speed_mps, not both",
                         ["velocity_enu_mps", "speed_mps"])
    v0 = ini.vector("velocity_enu_mps")
    if v0 is None:
        from .rotation import nose_n
        v0 = ini.number("speed_mps", 0.0, lo=-1e4, hi=1e4) * nose_n(psi0, th0)
    elif np.any(np.abs(v0) > 1e4):
        raise InputError("initial.velocity_enu_mps", "components must be within +-1e4 m/s",
                         ini.data["velocity_enu_mps"])
    ini.finish()
    imu_rate = f.number("imu_rate_hz", 100.0, lo=MIN_RATE_HZ, hi=MAX_RATE_HZ)
    truth_rate = f.number("truth_rate_hz", imu_rate, lo=MIN_RATE_HZ / 100, hi=MAX_RATE_HZ)
    check_truth_rate(imu_rate, truth_rate, "truth_rate_hz")
    grav = f.choice("gravity_model", ("paper", "wgs84"), "wgs84")
    earth_rate = f.boolean("earth_rate", True)
    axes = f.choice("body_axes", ("flu", "rfu"), "flu")
    errs = f.raw("imu_errors", None)
    for key in OPTIONAL_SECTIONS:     # `key:` with nothing after it is a slip, not "absent"
        if f.has(key) and data[key] is None:
            raise InputError(key, "is empty: give its keys ({} for the defaults), or leave the "
                             "section out", None, show_value=False)
    gnss = parse_gnss(f.raw("gnss", None), field="gnss", imu_rate_hz=imu_rate)
    joins = f.choice("joins", JOINS, "instant")
    from .sensor import parse_mount
    mount = parse_mount(f.raw("imu_mount", None))
    from .vibration import check_vibration
    vib = f.raw("vibration", None)
    check_vibration(vib)
    segs_raw = f.raw("segments")
    if not isinstance(segs_raw, list) or not segs_raw:
        raise InputError("segments", "must be a non-empty list of segments", segs_raw)
    if len(segs_raw) > 10_000:
        raise InputError("segments", "at most 10000 segments", len(segs_raw))
    segs = tuple(parse_segment(s, i, body_axes=axes, joins=joins)
                 for i, s in enumerate(segs_raw))
    f.finish()
    sc = Scenario(name=nm, gnss=gnss, lat0=lat0, lon0=lon0, h0=h0, euler0=(psi0, th0, ga0), v0_n=v0,
                  imu_rate_hz=imu_rate, truth_rate_hz=truth_rate, gravity_model=grav,
                  earth_rate=earth_rate, body_axes=axes, segments=segs, imu_errors=errs,
                  description=desc, notes=notes, source=source, joins=joins,
                  imu_mount=mount, vibration=vib)
    # durations of turn / pitch segments depend on the state; Trajectory checks the total.
    return sc


def check_truth_rate(imu_rate, truth_rate, field_name):
    """The truth rate must divide the IMU rate so truth stamps fall on IMU stamps."""
    ratio = imu_rate / truth_rate
    if ratio < 1 - 1e-12 or abs(ratio - round(ratio)) > 1e-9:
        raise InputError(field_name, f"must divide imu_rate_hz = {imu_rate:g} by a whole number",
                         truth_rate)


def with_rates(sc, *, imu_rate_hz=None, truth_rate_hz=None):
    """A copy of ``sc`` with other IMU / truth rates (CLI and node overrides)."""
    from dataclasses import replace
    imu = sc.imu_rate_hz if imu_rate_hz is None else float(imu_rate_hz)
    if not (math.isfinite(imu) and MIN_RATE_HZ <= imu <= MAX_RATE_HZ):
        raise InputError("imu_rate_hz", f"must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}]", imu_rate_hz)
    if truth_rate_hz is None:
        truth = sc.truth_rate_hz if imu_rate_hz is None else min(sc.truth_rate_hz, imu)
        if abs(imu / truth - round(imu / truth)) > 1e-9:
            truth = imu
    else:
        truth = float(truth_rate_hz)
        if not (math.isfinite(truth) and truth > 0):
            raise InputError("truth_rate_hz", "must be > 0", truth_rate_hz)
    check_truth_rate(imu, truth, "truth_rate_hz")
    return replace(sc, imu_rate_hz=imu, truth_rate_hz=truth)


class _DuplicateKey(Exception):
    def __init__(self, key, line):
        super().__init__(key)
        self.key, self.line, self.field = key, line, str(key)


def _unique_key_loader(yaml):
    """A SafeLoader that refuses a mapping with the same key twice (YAML keeps the last)."""

    class Loader(yaml.SafeLoader):
        pass

    def construct_mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:
                continue          # construct_mapping reports an unhashable key itself
            if key in seen:
                raise _DuplicateKey(key, key_node.start_mark.line + 1)
            seen.add(key)
        return loader.construct_mapping(node, deep=deep)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, construct_mapping)
    return Loader


#: Largest scenario file [bytes] and largest document once its aliases are expanded [nodes].
MAX_SCENARIO_BYTES = 1_000_000
MAX_SCENARIO_NODES = 100_000


def _expanded_nodes(root, limit):
    """
    Number of nodes of a composed YAML document with every alias expanded, counted on the
    node graph (an alias is the same node object again) without expanding anything; stops
    once past ``limit`` (a "billion laughs" document of a few hundred bytes expands to 1e9).
    """
    sizes = {}

    def size(node, depth=0):
        if id(node) in sizes:
            return sizes[id(node)]
        if depth > 200:
            raise RecursionError
        total = 1
        if isinstance(node.value, list):
            for item in node.value:
                parts = item if isinstance(item, tuple) else (item,)
                for part in parts:
                    total += size(part, depth + 1)
                    if total > limit:
                        break
        sizes[id(node)] = total
        return total

    return size(root)


def load_scenario_file(path):
    """
    Load and validate a scenario from a YAML file (``trajgen_ros.config.load_scenario`` also
    takes the name of a shipped scenario).
    """
    import yaml  # only here: core stays importable without it

    try:
        if Path(path).stat().st_size > MAX_SCENARIO_BYTES:
            raise InputError("scenario", f"file is larger than {MAX_SCENARIO_BYTES} bytes",
                             str(path))
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError("scenario", f"cannot read file ({exc.__class__.__name__})", str(path)) from None
    try:
        loader = _unique_key_loader(yaml)(text)
        try:
            root = loader.get_single_node()      # composed, aliases not expanded yet
            if root is not None and _expanded_nodes(root, MAX_SCENARIO_NODES) \
                    > MAX_SCENARIO_NODES:
                raise InputError("scenario", "document expands (YAML aliases) to more than "
                                 f"{MAX_SCENARIO_NODES} nodes", str(path))
            data = loader.construct_document(root) if root is not None else None
        finally:
            loader.dispose()
    except InputError:
        raise
    except _DuplicateKey as exc:
        raise InputError(exc.field, f"key given twice (line {exc.line})", exc.key) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise InputError("scenario", f"YAML syntax error{where}: {getattr(exc, 'problem', exc)}",
                         str(path)) from None
    except RecursionError:
        raise InputError("scenario", "YAML nested too deeply", str(path)) from None
    except ValueError as exc:   # an integer of more digits than Python converts (4300)
        raise InputError("scenario", "a value cannot be read (" + " ".join(str(exc).split()[:12])
                         + ")", str(path)) from None
    return parse_scenario(data, name=Path(path).stem, source=str(path))
