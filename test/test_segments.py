"""
Typed segments and their registry (``core.segments``).

- Bit identity: every shipped scenario generates, bit for bit, the data that the code
  before the typed segments generated (golden SHA-256 in ``golden_shipped_sha256.json``,
  computed from that code; its provenance is in the file).  An intended change of a
  shipped scenario's data replaces its entry by ``_digests(name)`` and says why.
- The registry: one module per type, unknown types name the known ones, every type
  documents its fields' units and YAML keys, no module of ``core`` switches on a type
  name, and ``register`` refuses a malformed class.
- The extension path: a ``yaw_spin`` type defined in this module only (no core file
  edited) parses from YAML, checks its start state, generates, and its truth and ideal
  increments equal the closed form.
"""

import ast
import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO, SCENARIOS
from trajgen_ros.config import load_scenario
from trajgen_ros.core import MAT_FLU_RFU, MAT_RFU_FLU, earth
from trajgen_ros.core.fields import DEG
from trajgen_ros.core.generate import generate
from trajgen_ros.core.motion import ConstVelocity, EulerPiece
from trajgen_ros.core.rotation import euler_from_mat_bn, mat_bn_from_euler, quat_to_mat
from trajgen_ros.core.scenario import parse_scenario
from trajgen_ros.core.segments import SEGMENT_TYPES, Segment, register
from trajgen_ros.core.segments.common import DURATION, ZERO, Quantity, const
from trajgen_ros.core.validation import InputError, ProgrammingError

GOLDEN = Path(__file__).with_name("golden_shipped_sha256.json")
SHIPPED = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
BUILTIN = ("hold", "accelerate", "turn", "flat_turn", "pitch", "coning", "paddling",
           "coning_precession", "custom", "route")


# --------------------------------------------------------------------------- bit identity

def _digest(arrays):
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _digests(name):
    """
    SHA-256 of the ideal increments, the truth, the piece breakpoints and the IMU with
    the scenario's own errors at seed 0 (what the bags are written from).
    """
    g = generate(load_scenario(name), ideal=True)
    imu, tr = g.ideal_imu, g.truth
    n = generate(load_scenario(name), seed=0).imu
    return {"ideal_imu": _digest([imu.t, imu.dtheta, imu.dv]),
            "truth": _digest([tr.t, tr.q_nb, tr.v_n, tr.lat, tr.lon, tr.h, tr.omega_nb_b, tr.a_n]),
            "breakpoints": _digest([g.trajectory.breakpoints]),
            "imu_seed0": _digest([n.t, n.dtheta, n.dv, n.gyro_var, n.accel_var])}


def test_golden_covers_every_shipped_scenario():
    assert sorted(json.loads(GOLDEN.read_text())["scenarios"]) == SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_bit_identical_to_the_untyped_code(name):
    assert _digests(name) == json.loads(GOLDEN.read_text())["scenarios"][name]


# --------------------------------------------------------------------------- registry

def _one_segment(seg, **top):
    data = {"origin": {"lat_deg": 45.0, "lon_deg": 10.0, "h_m": 100.0},
            "segments": [{"type": "accelerate", "duration_s": 2.0, "accel_mps2": 1.0}, seg]}
    data.update(top)
    return parse_scenario(data)


def _error(seg, **top):
    with pytest.raises(InputError) as e:
        _one_segment(seg, **top)
    return str(e.value)


def test_one_module_per_type_each_registered():
    """
    Every module of core/segments but the support modules defines exactly one
    registered type, named like the module, found without being listed anywhere.
    """
    import importlib
    import pkgutil

    import trajgen_ros.core.segments as pkg
    modules = sorted(m.name for m in pkgutil.iter_modules(pkg.__path__)
                     if m.name not in pkg.SUPPORT_MODULES)
    assert modules == sorted(BUILTIN)
    for name in modules:
        module = importlib.import_module(f"{pkg.__name__}.{name}")
        defined = [cls for cls in SEGMENT_TYPES.values() if cls.__module__ == module.__name__]
        assert [cls.type for cls in defined] == [name]
        assert issubclass(defined[0], Segment) and getattr(pkg, defined[0].__name__) is defined[0]


@pytest.mark.parametrize("bad", ["loop", ["turn"], None, 3])
def test_unknown_type_lists_the_known_types(bad):
    msg = _error({"type": bad, "duration_s": 1.0})
    assert msg.startswith("segments[1].type: unknown segment type (known: ")
    assert all(typ in msg for typ in SEGMENT_TYPES)


def test_segment_name_kept_and_must_be_a_string():
    sc = _one_segment({"type": "hold", "duration_s": 1.0, "name": "cruise"})
    assert sc.segments[1].name == "cruise" and sc.segments[1].index == 1
    assert sc.segments[1].path == "segments[1]"
    assert _error({"type": "hold", "duration_s": 1.0, "name": 7}).startswith(
        "segments[1].name: must be a string")


@pytest.mark.parametrize("typ", BUILTIN)
def test_every_field_has_unit_and_yaml_key_in_the_docstring(typ):
    cls = SEGMENT_TYPES[typ]
    assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen
    doc = cls.__doc__
    base = {fl.name for fl in dataclasses.fields(Segment)}
    for fl in dataclasses.fields(cls):
        assert fl.metadata["unit"], fl.name
        if fl.name in base:   # the base fields are documented once, in Segment
            doc_of = Segment.__doc__
            assert re.search(rf"^\s+{fl.name} :", doc_of, re.M), f"Segment.{fl.name}"
            assert all(key in doc_of for key in fl.metadata["yaml"]), f"Segment.{fl.name}"
            continue
        assert re.search(rf"^\s+{fl.name} :", doc, re.M), f"{typ}.{fl.name} not documented"
        for key in fl.metadata["yaml"]:
            assert key.split(".")[0] in doc, f"{typ}.{fl.name}: YAML key {key} not documented"


def test_segments_are_frozen_and_si():
    sc = _one_segment({"type": "turn", "bank_deg": 30, "roll_rate_dps": 10,
                       "heading_change_deg": 90})
    turn = sc.segments[1]
    assert turn.bank == 30 * DEG and turn.roll_rate == 10 * DEG
    assert turn.heading_change == 90 * DEG and turn.turn_duration is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        turn.bank = 0.1
    assert sc.known_duration == 2.0  # the turn's duration depends on its start speed


_TYPE_NAMES = {"typ", "type_", "kind", "seg_type", "segment_type"}


def _is_type_expr(node):
    """``x.type``, ``x["type"]``, ``x.get("type")`` or a variable named like a type."""
    if isinstance(node, ast.Attribute):
        return node.attr == "type"
    if isinstance(node, ast.Subscript):
        return isinstance(node.slice, ast.Constant) and node.slice.value == "type"
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
        return (node.func.attr == "get" and bool(node.args)
                and isinstance(node.args[0], ast.Constant) and node.args[0].value == "type")
    return isinstance(node, ast.Name) and node.id in _TYPE_NAMES


def _type_switches(source, names):
    """
    Segment type names compared with a segment's type, matched on, or keys of a dispatch
    dict (two or more type names as keys of one literal).
    """
    found = []

    def consts(node):
        if isinstance(node, ast.Constant) and node.value in names:
            return [node.value]
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            return [c for e in node.elts for c in consts(e)]
        return []

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            parts = [node.left] + node.comparators
            if any(_is_type_expr(x) for x in parts):
                found += [c for x in parts for c in consts(x)]
        elif isinstance(node, ast.Match) and _is_type_expr(node.subject):
            found += [c for case in node.cases for sub in ast.walk(case.pattern)
                      if isinstance(sub, ast.MatchValue) for c in consts(sub.value)]
        elif isinstance(node, ast.Dict):
            keys = [c for k in node.keys if k is not None for c in consts(k)]
            found += keys if len(keys) >= 2 else []
    return found


def test_no_module_of_core_switches_on_a_segment_type():
    """
    No comparison of a segment's type with a type name, match on it or dispatch dict
    keyed by type names anywhere in core (the string switches of the former
    scenario._parse_segment and motion.build_pieces).
    """
    names = set(BUILTIN)
    old_switch = ('if typ == "hold": pass\nelif typ in ("coning", "paddling"): pass\n'
                  'if s.type != "pitch" and raw["type"] == "turn": pass\n'
                  'BUILD = {"hold": 1, "custom": 2}\nmatch seg.type:\n    case "custom": pass\n')
    assert sorted(_type_switches(old_switch, names)) == ["coning", "custom", "custom", "hold",
                                                         "hold", "paddling", "pitch", "turn"]
    assert _type_switches('name = "custom" if x else "ideal"\nif name == "custom": pass\n'
                          'for axis in ("yaw", "pitch", "roll"): pass\n', names) == []
    core = REPO / "trajgen_ros" / "core"
    users = {str(p.relative_to(core)): _type_switches(p.read_text(encoding="utf-8"),
                                                      set(SEGMENT_TYPES))
             for p in sorted(core.rglob("*.py"))}
    assert {k: v for k, v in users.items() if v} == {}


def test_register_refuses_malformed_classes():
    class NotADataclass(Segment):
        type = "x_plain"

    @dataclass(frozen=True, kw_only=True)
    class NoType(Segment):
        pass

    @dataclass(frozen=True, kw_only=True)
    class TakenType(Segment):
        type = "hold"

        @classmethod
        def parse(cls, f, ctx):
            return cls(**ctx.common)

        def pieces(self, state, gravity_model):
            return []

    @dataclass(frozen=True, kw_only=True)
    class NoPieces(Segment):
        type = "x_no_pieces"

        @classmethod
        def parse(cls, f, ctx):
            return cls(**ctx.common)

    @dataclass(frozen=True, kw_only=True)
    class NoParse(Segment):
        type = "x_no_parse"

        def pieces(self, state, gravity_model):
            return []

    @dataclass(frozen=True, kw_only=True)
    class NoUnit(Segment):
        type = "x_no_unit"
        speed: float = 1.0

        @classmethod
        def parse(cls, f, ctx):
            return cls(**ctx.common)

        def pieces(self, state, gravity_model):
            return []

    before = dict(SEGMENT_TYPES)
    for cls, why in ((NotADataclass, "not a dataclass"), (int, "not a dataclass"),
                     (NoType, "class attribute type"), (TakenType, "already registered"),
                     (NoPieces, "must define pieces"), (NoParse, "must define parse"),
                     (NoUnit, "no unit")):
        with pytest.raises(ProgrammingError, match=why):
            register(cls)
    assert SEGMENT_TYPES == before


# --------------------------------------------------------------------------- a new type

YAW_RATE = Quantity("yaw_rate_dps", "rad/s", lo=-720, hi=720, scale=DEG)


@dataclass(frozen=True, kw_only=True)
class YawSpin(Segment):
    """
    Spin in place about the vertical at a constant yaw rate: ``psi(t) = psi0 + r t``,
    pitch, roll and position held.  Starts at rest.

    Attributes
    ----------
    duration : float
        [s], YAML ``duration_s`` in (0, 1e7].
    yaw_rate : float
        r [rad/s], YAML ``yaw_rate_dps`` in [-720, 720]; positive = counter-clockwise
        seen from above.
    """

    type = "yaw_spin"

    duration: float = field(metadata=DURATION.meta())
    yaw_rate: float = field(metadata=YAW_RATE.meta())

    @classmethod
    def parse(cls, f, ctx):
        return cls(**ctx.common, duration=DURATION.read(f), yaw_rate=YAW_RATE.read(f))

    def pieces(self, state, gravity_model):
        speed = float(np.linalg.norm(state.v_n))
        if speed > 0.0:
            raise InputError(self.path, "a yaw spin must start at rest; speed [m/s]", speed)
        pc = EulerPiece(self.duration, state.euler, (const(self.yaw_rate), ZERO, ZERO), "yaw spin")
        pc.velocity_model = ConstVelocity(state.v_n)
        return [pc]


@pytest.fixture
def yaw_spin():
    """``yaw_spin`` registered for one test only."""
    register(YawSpin)
    yield YawSpin
    del SEGMENT_TYPES["yaw_spin"]


SPIN_YAML = """
origin: {lat_deg: 30.0, lon_deg: 120.0, h_m: 50.0}
initial: {yaw_deg: 10.0, pitch_deg: 2.0, roll_deg: -3.0}
imu_rate_hz: 200
earth_rate: false
segments:
  - {type: hold, duration_s: 1.0}
  - {type: yaw_spin, duration_s: 4.0, yaw_rate_dps: 45, name: spin}
  - {type: hold, duration_s: 1.0}
"""


def test_a_type_defined_outside_core_is_unknown_until_registered():
    assert "yaw_spin" not in SEGMENT_TYPES
    with pytest.raises(InputError, match=r"segments\[1\]\.type: unknown segment type"):
        parse_scenario(yaml.safe_load(SPIN_YAML))


def test_new_type_parses_and_validates(yaw_spin):
    sc = parse_scenario(yaml.safe_load(SPIN_YAML))
    spin = sc.segments[1]
    assert isinstance(spin, YawSpin) and spin.name == "spin"
    assert spin.duration == 4.0 and spin.yaw_rate == 45 * DEG
    assert sc.known_duration == 6.0
    data = yaml.safe_load(SPIN_YAML)
    data["segments"][1]["yaw_rate_dps"] = 800
    with pytest.raises(InputError, match=r"^segments\[1\]\.yaw_rate_dps: must be in \[-720, 720\]"):
        parse_scenario(data)
    data["segments"][1] = {"type": "yaw_spin", "duration_s": 1.0, "yaw_rate_dps": 5, "spin": 1}
    with pytest.raises(InputError, match=r"^segments\[1\]\.spin: unknown key"):
        parse_scenario(data)
    data["segments"][1] = {"type": "yaw_spin", "yaw_rate_dps": 5}
    with pytest.raises(InputError, match=r"^segments\[1\]\.duration_s: is required"):
        parse_scenario(data)
    data["segments"][0] = {"type": "accelerate", "duration_s": 1.0, "accel_mps2": 1.0}
    data["segments"][1] = {"type": "yaw_spin", "duration_s": 1.0, "yaw_rate_dps": 5}
    with pytest.raises(InputError, match=r"^segments\[1\]: a yaw spin must start at rest"):
        generate(parse_scenario(data), ideal=True)


def test_new_type_generates_its_closed_form_truth(yaw_spin):
    """
    Truth: yaw ramps at r over [1, 5] s and holds after, pitch, roll and position stay.
    Ideal increments (no Earth rate, at rest, so no transport rate): the body rate is
    ``C_n^b (0, 0, r)`` and the specific force ``-C_n^b g^n``, both free of psi, so both
    are constant in the body; each increment is the constant times dt, to the rounding of
    the interval's length (the quadrature of a constant).
    """
    sc = parse_scenario(yaml.safe_load(SPIN_YAML))
    g = generate(sc, ideal=True)
    psi0, th0, ga0, r = 10 * DEG, 2 * DEG, -3 * DEG, 45 * DEG
    tr = g.truth
    mat_bn = MAT_RFU_FLU @ np.transpose(quat_to_mat(tr.q_nb), (0, 2, 1))  # C_n^b(RFU)
    psi, theta, gamma = euler_from_mat_bn(mat_bn)
    expect = psi0 + r * np.clip(tr.t - 1.0, 0.0, 4.0)
    assert np.max(np.abs(np.angle(np.exp(1j * (psi - expect))))) < 1e-12
    assert np.max(np.abs(theta - th0)) < 1e-12 and np.max(np.abs(gamma - ga0)) < 1e-12
    assert np.all(tr.v_n == 0.0)
    assert np.all(tr.lat == sc.lat0) and np.all(tr.lon == sc.lon0) and np.all(tr.h == sc.h0)

    imu, dt = g.ideal_imu, g.ideal_imu.dt
    c_bn = mat_bn_from_euler(np.array([psi0]), np.array([th0]), np.array([ga0]))[0]
    spin = (imu.t - dt >= 1.0 - 1e-9) & (imu.t <= 5.0 + 1e-9)
    assert spin.sum() == 800 and (~spin).sum() == 400
    # the interval (t_k - dt, t_k] has the length dt to within the rounding of t_k
    tol = 4 * np.finfo(float).eps * imu.t[-1]
    w_flu = MAT_FLU_RFU @ c_bn @ np.array([0.0, 0.0, r])
    np.testing.assert_allclose(imu.dtheta[spin], np.tile(w_flu * dt, (800, 1)), rtol=0,
                               atol=tol * r)
    assert np.max(np.abs(imu.dtheta[~spin])) < tol * r
    g_n = earth.gravity_n(np.array([sc.lat0]), np.array([sc.h0]), sc.gravity_model)[0]
    f_flu = MAT_FLU_RFU @ c_bn @ -g_n
    np.testing.assert_allclose(imu.dv, np.tile(f_flu * dt, (len(imu.t), 1)), rtol=0,
                               atol=tol * np.linalg.norm(g_n))
