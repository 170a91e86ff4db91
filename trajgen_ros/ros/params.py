"""
Node parameters: declared with a ``ParameterDescriptor`` (unit, range, read-only), validated
into :class:`~trajgen_ros.core.validation.InputError` naming the parameter and the value, and
listed by ``--help``.

Every parameter is a :class:`Param`: name, default, description, unit, range or choices,
read-only (the nodes read their parameters once, at start-up).  :func:`declare_parameters`
declares them (so ``ros2 param describe`` shows unit and range) and validates the values; an
integer given for a floating-point parameter (``-p time_scale:=10``) is taken as that float.
"""

import math
import sys
from dataclasses import dataclass

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter

from trajgen_ros.core.validation import InputError

_FLOAT_MAX = sys.float_info.max
_INT_MAX = 2 ** 63 - 1

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_TYPE_WORDS = {ParameterType.PARAMETER_BOOL: "a bool (true/false)",
               ParameterType.PARAMETER_INTEGER: "an integer",
               ParameterType.PARAMETER_DOUBLE: "a number",
               ParameterType.PARAMETER_STRING: "a string",
               ParameterType.PARAMETER_STRING_ARRAY: "a list of strings",
               ParameterType.PARAMETER_DOUBLE_ARRAY: "a list of numbers"}

# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class Param:
    """
    One node parameter.

    Attributes
    ----------
    name : str
    default : bool, int, float, str, list of str or list of float
        Its type is the parameter's type.
    description : str
        What it does (one sentence).
    unit : str
        Unit, e.g. ``"Hz"``, ``"s"``; empty for none.
    lo, hi : float or int, optional
        Inclusive range; ``lo_open`` makes the lower bound exclusive (checked here, the
        descriptor's range stays inclusive).
    choices : tuple of str
        Allowed values of a string parameter.
    allow_empty : bool
        A string parameter may be empty (meaning "the default behaviour").
    length : int, optional
        Required length of an array parameter.
    read_only : bool
        The nodes read parameters once; all are read-only.
    """

    name: str
    default: object
    description: str
    unit: str = ""
    lo: float = None
    hi: float = None
    lo_open: bool = False
    choices: tuple = ()
    allow_empty: bool = True
    length: int = None
    read_only: bool = True

    @property
    def type(self):
        """The rcl_interfaces ParameterType of the default."""
        if isinstance(self.default, (list, tuple)):
            if self.default and all(isinstance(x, float) for x in self.default):
                return ParameterType.PARAMETER_DOUBLE_ARRAY
            return ParameterType.PARAMETER_STRING_ARRAY
        return _TYPES[type(self.default)]

    def descriptor(self):
        """The ``ParameterDescriptor`` declared with the parameter."""
        text = self.description
        if self.unit:
            text += f" [{self.unit}]"
        text += f" (default: {self.default!r})"
        d = ParameterDescriptor(name=self.name, type=self.type, description=text,
                                read_only=self.read_only)
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        elif self.lo_open and self.lo is not None:
            d.additional_constraints = f"> {self.lo:g}"
        if self.type == ParameterType.PARAMETER_DOUBLE and (self.lo is not None
                                                            or self.hi is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(-_FLOAT_MAX if self.lo is None else self.lo),
                to_value=float(_FLOAT_MAX if self.hi is None else self.hi), step=0.0)]
        elif self.type == ParameterType.PARAMETER_INTEGER and (self.lo is not None
                                                               or self.hi is not None):
            d.integer_range = [IntegerRange(
                from_value=int(-_INT_MAX if self.lo is None else self.lo),
                to_value=int(_INT_MAX if self.hi is None else self.hi), step=1)]
        return d

    def check(self, value):
        """The validated value (float for a double); InputError naming the parameter."""
        t = self.type
        if t == ParameterType.PARAMETER_DOUBLE:
            if not math.isfinite(value):
                raise InputError(self.name, "must be finite", value)
            value = float(value)
        if t in (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER):
            unit = f" {self.unit}" if self.unit else ""
            if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
                rel = ">" if self.lo_open else ">="
                raise InputError(self.name, f"must be {rel} {self.lo:g}{unit}", value)
            if self.hi is not None and value > self.hi:
                raise InputError(self.name, f"must be <= {self.hi:g}{unit}", value)
        if t == ParameterType.PARAMETER_STRING:
            if self.choices and value not in self.choices:
                raise InputError(self.name, "must be one of "
                                 + ", ".join(repr(c) if c == "" else c for c in self.choices), value)
            if not self.allow_empty and not value.strip():
                raise InputError(self.name, "must not be empty", value)
        if t == ParameterType.PARAMETER_STRING_ARRAY:
            value = list(value)
        if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
            value = [float(x) for x in value]
            if not all(math.isfinite(x) for x in value):
                raise InputError(self.name, "must be finite numbers", value)
        if self.length is not None and len(value) != self.length:
            raise InputError(self.name, f"must have {self.length} elements", value)
        return value


def _typed(p, value):
    """``value`` as the parameter's type (an integer for a double is that float); InputError
    naming the parameter for a value of another type."""
    t = p.type
    ok = {ParameterType.PARAMETER_BOOL: lambda v: isinstance(v, bool),
          ParameterType.PARAMETER_INTEGER: lambda v: isinstance(v, int) and not isinstance(v, bool),
          ParameterType.PARAMETER_DOUBLE: lambda v: isinstance(v, (int, float))
          and not isinstance(v, bool),
          ParameterType.PARAMETER_STRING: lambda v: isinstance(v, str),
          ParameterType.PARAMETER_STRING_ARRAY: lambda v: isinstance(v, (list, tuple))
          and all(isinstance(x, str) for x in v),
          ParameterType.PARAMETER_DOUBLE_ARRAY: lambda v: isinstance(v, (list, tuple))
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)}[t]
    if not ok(value):
        raise InputError(p.name, f"must be {_TYPE_WORDS[t]}", _plain(value))
    if t == ParameterType.PARAMETER_DOUBLE:
        return float(value)
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(x) for x in value]
    return list(value) if t == ParameterType.PARAMETER_STRING_ARRAY else value


def _plain(value):
    """A parameter value as Python prints it (rclpy hands arrays over as array.array)."""
    return list(value) if hasattr(value, "tolist") or type(value).__name__ == "array" else value


def declare_parameters(node, params):
    """
    Declare and validate parameters, through rclpy's public API only.

    Each parameter is first declared with a dynamically typed descriptor (so an override of
    any type arrives, the checks here word the error); the validated value then gets the
    parameter's own descriptor -- type, unit, range, read-only -- with
    ``Node.set_descriptor``, so ``ros2 param describe`` shows them and ``ros2 param get``
    the value as its type (``-p time_scale:=10`` is the double 10.0).

    Parameters
    ----------
    node : rclpy.node.Node
    params : sequence of Param

    Returns
    -------
    dict name -> value
        Validated values (doubles as float, string arrays as list).

    Raises
    ------
    InputError
        ``<name>: must be ..., got <value>`` for a value of the wrong type or out of range.
    """
    values = {}
    for p in params:
        default = list(p.default) if isinstance(p.default, tuple) else p.default
        loose = ParameterDescriptor(name=p.name, dynamic_typing=True,
                                    description=p.descriptor().description)
        value = node.declare_parameter(p.name, default, loose).value
        if value is None:   # an override of an empty list arrives typeless: it is []
            value = [] if isinstance(default, list) else default
        value = p.check(_typed(p, _plain(value)))
        param_type = Parameter.Type(p.type)
        try:
            node.set_descriptor(p.name, p.descriptor(),
                                Parameter(p.name, param_type, value).get_parameter_value())
        except InvalidParameterValueException:
            raise InputError(p.name, "is out of range", value) from None
        values[p.name] = value
    return values


def command_line_overrides(args, node_name, namespace="/"):
    """
    Names of the parameters the ROS arguments ``args`` set for the node ``node_name``:
    ``-p`` / ``--param NAME:=VALUE`` and the ``ros__parameters`` of a ``--params-file``
    (keys ``/**``, the node's name or its fully qualified name).

    Returns
    -------
    set of str
    """
    import yaml
    fqn = (namespace.rstrip("/") + "/" + node_name) if namespace else "/" + node_name
    names, ros, it = set(), False, iter(list(args or ()))
    for arg in it:
        if arg == "--ros-args":
            ros = True
        elif arg == "--":
            ros = False
        elif ros and arg in ("-p", "--param"):
            rule = next(it, "")
            name = rule.split(":=", 1)[0]
            if ":" in name:                      # node:name:=value
                node, name = name.split(":", 1)
                if node not in (node_name, fqn):
                    continue
            names.add(name)
        elif ros and arg == "--params-file":
            try:
                with open(next(it, ""), encoding="utf-8") as f:
                    tree = yaml.safe_load(f) or {}
            except (OSError, yaml.YAMLError):
                continue
            for key, body in tree.items() if isinstance(tree, dict) else ():
                if key in ("/**", node_name, fqn, fqn.lstrip("/")) and isinstance(body, dict):
                    names |= set(_flatten(body.get("ros__parameters") or {}))
    return names


def _flatten(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}"


def warn_unknown_overrides(node, params, overrides):
    """Log one warning per override (names in ``overrides``) that names no parameter of this
    node (a typo)."""
    known = {p.name for p in params} | set(node.list_parameters([], 0).names)
    for name in sorted(set(overrides) - known):
        node.get_logger().warning(f"{name}: not a parameter of this node; ignored "
                                  f"(known: {', '.join(p.name for p in params)})")


_TYPE_NAMES = {ParameterType.PARAMETER_BOOL: "bool", ParameterType.PARAMETER_INTEGER: "int",
               ParameterType.PARAMETER_DOUBLE: "double", ParameterType.PARAMETER_STRING: "string",
               ParameterType.PARAMETER_STRING_ARRAY: "string[]",
               ParameterType.PARAMETER_DOUBLE_ARRAY: "double[]"}


def help_text(name, params, description=""):
    """The ``--help`` text of a node: usage, what it does, every parameter."""
    lines = [f"usage: {name} [--help] [--ros-args -p NAME:=VALUE ... | --params-file FILE]", ""]
    if description:
        lines += [description.strip().replace("``", ""), ""]
    lines.append(f"parameters (ros2 run trajgen_ros {name} --ros-args -p NAME:=VALUE; "
                 f"all in config/{name}.yaml; every parameter is read-only: read once at "
                 "start-up, `ros2 param set` refuses a change):")
    for p in params:
        d = p.descriptor()
        extra = f"; {d.additional_constraints}" if d.additional_constraints else ""
        rng = ""
        if p.lo is not None or p.hi is not None:
            lo = "-inf" if p.lo is None else f"{p.lo:g}"
            hi = "inf" if p.hi is None else f"{p.hi:g}"
            rng = f"; range {'(' if p.lo_open else '['}{lo}, {hi}]"
        lines.append(f"  {p.name} ({_TYPE_NAMES[p.type]}): {d.description}{rng}{extra}")
    return "\n".join(lines)
