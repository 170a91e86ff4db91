"""
Reading validated numbers from the mappings of a scenario file.

Numbers may be written literally or as simple arithmetic on numbers and ``pi``
(``0.2*pi``, ``0.5*pi/180*10``) so that the paper's tables can be typed as printed; the
expression is parsed, never evaluated as code.  Every problem raises
:class:`~trajgen_ros.core.validation.InputError` naming the field path and the value, e.g.
``segments[3].bank_deg: must be in (-90, 90), got 95``.
"""

import ast
import math
import operator

import numpy as np

from .validation import InputError

#: Degrees to radians.
DEG = math.pi / 180.0

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNOPS = {ast.UAdd: operator.pos, ast.USub: operator.neg}
_NAMES = {"pi": math.pi}


class _NotArithmetic(ValueError):
    """An expression :func:`to_float` refuses; it never leaves this module."""


def _eval_expr(node):
    if isinstance(node, ast.Expression):
        return _eval_expr(node.body)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        left, right = _eval_expr(node.left), _eval_expr(node.right)
        if isinstance(node.op, ast.Pow) and (abs(right) > 64 or abs(left) > 1e6):
            raise _NotArithmetic("power too large")
        return _BINOPS[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
        return _UNOPS[type(node.op)](_eval_expr(node.operand))
    raise _NotArithmetic("not a number")


def to_float(value, path):
    """A finite float from a number or an arithmetic string on numbers and ``pi``."""
    if isinstance(value, bool) or value is None:
        raise InputError(path, "must be a number", value)
    if isinstance(value, (int, float)):
        try:
            x = float(value)
        except OverflowError:       # an integer beyond float64 (1e400 written out)
            raise InputError(path, "must be finite (the integer is beyond float64)",
                             value) from None
    elif isinstance(value, str) and len(value) <= 200:
        try:
            x = _eval_expr(ast.parse(value.strip(), mode="eval"))
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, TypeError,
                RecursionError, MemoryError):   # ValueError: _NotArithmetic, a NUL byte
            raise InputError(path, "must be a number or arithmetic on numbers and pi",
                             value) from None
    else:
        raise InputError(path, "must be a number", value)
    if not math.isfinite(x):
        raise InputError(path, "must be finite", value)
    return x


def _kind(data):
    """What a YAML document that is not a mapping holds, in words."""
    if data is None:
        return "nothing"
    if isinstance(data, str):
        return f"text ({len(data)} characters)"
    if isinstance(data, list):
        return f"a list ({len(data)} items)"
    return f"a {type(data).__name__}"


class Fields:
    """
    Reads the keys of one mapping, remembering which were used.

    Parameters
    ----------
    data : dict
        The mapping as loaded from YAML.
    path : str
        Its field path (``""`` for the top level, ``"segments[3]"``), prefixed to every
        key in error messages.
    """

    def __init__(self, data, path):
        if not isinstance(data, dict):
            # the value's type, not the value: a file that is not a scenario (a text or a
            # system file named by mistake) must never be echoed
            if not path:
                raise InputError("scenario", "must be a YAML mapping of scenario keys; the "
                                 f"file holds {_kind(data)}", show_value=False)
            raise InputError(path, "must be a mapping", data)
        for k in data:
            if not isinstance(k, str):
                raise InputError(path or "scenario", "keys must be strings", k)
        self.data, self.path, self.used = data, path, set()

    def sub(self, key):
        """The field path of ``key``."""
        return f"{self.path}.{key}" if self.path else key

    def has(self, key):
        return key in self.data

    def raw(self, key, default=None):
        """The value as loaded, unchecked."""
        self.used.add(key)
        return self.data.get(key, default)

    def number(self, key, default=None, *, lo=None, hi=None, lo_open=False, hi_open=False,
               required=False):
        """A float in ``[lo, hi]`` (ends open where asked); ``None`` if absent and optional."""
        self.used.add(key)
        if key not in self.data:
            if required or default is None:
                if required:
                    raise InputError(self.sub(key), "is required", show_value=False)
                return None
            return float(default)
        x = to_float(self.data[key], self.sub(key))
        check_range(x, self.sub(key), self.data[key], lo, hi, lo_open, hi_open)
        return x

    def choice(self, key, options, default):
        self.used.add(key)
        v = self.data.get(key, default)
        if v not in options:
            raise InputError(self.sub(key), f"must be one of {list(options)}", v)
        return v

    def boolean(self, key, default):
        self.used.add(key)
        v = self.data.get(key, default)
        if not isinstance(v, bool):
            raise InputError(self.sub(key), "must be true or false", v)
        return v

    def vector(self, key, default=None):
        """A (3,) array from a list of three numbers."""
        self.used.add(key)
        if key not in self.data:
            return None if default is None else np.asarray(default, dtype=float)
        v = self.data[key]
        if not isinstance(v, (list, tuple)) or len(v) != 3:
            raise InputError(self.sub(key), "must be a list of 3 numbers", v)
        return np.array([to_float(x, f"{self.sub(key)}[{i}]") for i, x in enumerate(v)])

    def one_of(self, keys):
        """The one key of ``keys`` that is present (error if none or several)."""
        present = [k for k in keys if k in self.data]
        if len(present) != 1:
            raise InputError(self.path, f"give exactly one of {list(keys)}", sorted(present))
        return present[0]

    def finish(self):
        """Refuse any key that was not read."""
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise InputError(self.sub(extra[0]), "unknown key", self.data[extra[0]])


def check_range(x, path, raw, lo, hi, lo_open, hi_open):
    """Raise :class:`InputError` unless ``x`` lies in the interval (``raw`` is shown)."""
    if lo is not None and (x < lo or (lo_open and x == lo)):
        bracket = "(" if lo_open else "["
        hib = "inf)" if hi is None else (f"{hi:g})" if hi_open else f"{hi:g}]")
        raise InputError(path, f"must be in {bracket}{lo:g}, {hib}", raw)
    if hi is not None and (x > hi or (hi_open and x == hi)):
        bracket = "(" if lo_open else "["
        lob = "-inf" if lo is None else f"{lo:g}"
        hib = f"{hi:g})" if hi_open else f"{hi:g}]"
        raise InputError(path, f"must be in {bracket if lo is not None else '('}{lob}, {hib}",
                         raw)
