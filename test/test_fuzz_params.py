"""
Property-based test over the node parameters: every node's parameter table takes any typed
override a user can give on the command line (``-p name:=value`` arrives as bool, int, double,
string or an array of those) and answers with the validated values or one InputError naming
the parameter -- never another exception.  The case count is printed at the session's end.
"""

import importlib
import math

import pytest
import rclpy
from fuzz_counts import CASES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from ros_helpers import new_domain_id

from trajgen_ros.core.validation import InputError
from trajgen_ros.ros.params import declare_parameters

NODES = ("generator", "ins", "recorder", "player")
TABLES = {n: importlib.import_module(f"trajgen_ros.ros.{n}").PARAMS for n in NODES}
INT64 = st.integers(-2 ** 63, 2 ** 63 - 1)
SCALARS = (st.booleans() | INT64 | st.floats(allow_nan=True, allow_infinity=True)
           | st.text(max_size=40) | st.sampled_from(["", "/", "..", "nan", "1e400", "-1",
                                                     "/etc/passwd", "a" * 300]))
VALUES = (SCALARS | st.lists(st.text(max_size=10), max_size=4)
          | st.lists(st.floats(allow_nan=True), min_size=1, max_size=4)
          | st.lists(INT64, min_size=1, max_size=4) | st.lists(st.booleans(), min_size=1,
                                                                 max_size=3))


@pytest.fixture(scope="module")
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=new_domain_id())
    yield ctx
    rclpy.shutdown(context=ctx)


@st.composite
def overrides(draw):
    node = draw(st.sampled_from(NODES))
    names = [p.name for p in TABLES[node]]
    chosen = draw(st.lists(st.sampled_from(names), min_size=1, max_size=4, unique=True))
    return node, {name: draw(VALUES) for name in chosen}


@settings(max_examples=200, deadline=10000, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(overrides())
def test_any_typed_override_is_validated_or_one_input_error(context, case):
    CASES["node_parameters"] += 1
    node_name, values = case
    try:
        params = [Parameter(k, value=v) for k, v in values.items()]
    except (TypeError, ValueError):      # not a ROS parameter value at all (mixed arrays)
        return
    node = rclpy.create_node("fuzz", context=context, parameter_overrides=params,
                             automatically_declare_parameters_from_overrides=False)
    try:
        try:
            got = declare_parameters(node, TABLES[node_name])
        except InputError as exc:
            # names the parameter (a required one left empty, e.g. the player's bag, counts)
            assert str(exc).split(":")[0] in {p.name for p in TABLES[node_name]}, (exc, values)
            return
        for p in TABLES[node_name]:
            v = got[p.name]
            if isinstance(v, float):
                assert not math.isnan(v), p.name
            if p.lo is not None and isinstance(v, (int, float)) and not isinstance(v, bool):
                assert v >= p.lo, p.name
    finally:
        node.destroy_node()


def test_node_parameter_cases_were_tried():
    assert CASES["node_parameters"] >= 150, CASES["node_parameters"]
