"""
No module of the package reads a private rclpy attribute: every ``obj._name`` (and
``handle.take_message``, rclpy's C-extension call) that rclpy's own node, publisher,
subscription, timer, context and parameter objects have is absent from the source, and no
module imports rclpy's private implementation modules.  Grep level (the AST of each module):
our own private attributes are allowed unless rclpy has one of the same name.
"""

import ast
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from ros_helpers import new_domain_id

PACKAGE = Path(__file__).resolve().parents[1] / "trajgen_ros"


def _private_rclpy_names():
    """Private attribute names of live rclpy objects (instances and their classes): all of
    them, and those of a Node."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=new_domain_id())
    try:
        node = Node("probe", context=ctx, parameter_overrides=[Parameter("x", value=1)])
        objs = [node, ctx, node.create_publisher(String, "t", QoSProfile(depth=1)),
                node.create_subscription(String, "t", lambda m: None, QoSProfile(depth=1)),
                node.create_timer(1.0, lambda: None), Parameter("y", value=2.0),
                rclpy.executors.SingleThreadedExecutor(context=ctx)]
        per = [{n for n in list(vars(obj)) + dir(type(obj))
                if n.startswith("_") and not (n.startswith("__") and n.endswith("__"))}
               for obj in objs]
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return set().union(*per) | {"take_message"}, per[0]


def test_the_probe_finds_what_the_nodes_used_to_read():
    names, of_node = _private_rclpy_names()
    assert {"_parameter_overrides", "_parameters"} <= of_node
    assert "take_message" in names


def _node_classes(tree):
    """Classes deriving (by name) from rclpy's Node or the package's node base."""
    out = set()
    for cls in ast.walk(tree):
        if isinstance(cls, ast.ClassDef) and any(
                getattr(b, "id", getattr(b, "attr", "")).endswith("Node") for b in cls.bases):
            out.add(cls)
    return out


def test_no_module_reads_a_private_rclpy_attribute():
    names, of_node = _private_rclpy_names()
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        in_node = {id(n) for cls in _node_classes(tree) for n in ast.walk(cls)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") in (
                    "getattr", "hasattr", "setattr") and len(node.args) > 1 \
                    and isinstance(node.args[1], ast.Constant) and node.args[1].value in names:
                found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} "
                             f"{node.func.id}(..., {node.args[1].value!r})")
            if not isinstance(node, ast.Attribute):
                continue
            on_self = isinstance(node.value, ast.Name) and node.value.id == "self"
            # self.x: a node's own attribute unless rclpy's Node has it; any other object:
            # none of rclpy's private names
            bad = (node.attr in of_node and id(node) in in_node) if on_self \
                else node.attr in names
            if bad:
                found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} .{node.attr}")
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) \
                    else [node.module or ""]
                for mod in mods:
                    if mod.startswith("rclpy") and any(
                            part.startswith("_") or part == "impl" for part in mod.split(".")):
                        found.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno} "
                                     f"import {mod}")
    assert found == [], "\n".join(found)


def test_rclpy_is_imported_at_module_top_only():
    """The ROS idioms issue: rclpy imports at the top of each module, none inside a function
    (where an rclpy release that moves a name would break only when that path runs)."""
    inner = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for sub in ast.walk(node):
                    names = ([a.name for a in sub.names] if isinstance(sub, ast.Import) else
                             [sub.module or ""] if isinstance(sub, ast.ImportFrom) else [])
                    if any(n.split(".")[0] == "rclpy" for n in names):
                        inner.append(f"{path.relative_to(PACKAGE)}:{sub.lineno}")
    assert inner == [], inner
