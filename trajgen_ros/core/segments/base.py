"""
The segment base class and the registry that finds a segment's class by its ``type``.
"""

from dataclasses import dataclass, field, fields
from typing import ClassVar

from ..fields import Fields
from ..validation import InputError, ProgrammingError

#: The registered segment classes by their ``type`` key, in registration order (the order
#: in which an unknown type's error lists them).
SEGMENT_TYPES = {}


@dataclass(frozen=True)
class ParseContext:
    """
    What a segment's :meth:`Segment.parse` may need from outside its own mapping.

    Attributes
    ----------
    index : int
        Position of the segment in the scenario's list (field paths ``segments[index]``).
    name : str or None
        The segment's optional ``name``.
    body_axes : {"flu", "rfu"}
        How the scenario types body-frame vectors.
    transition : float or None
        The segment's blend time [s] with the scenario's ``joins: smooth``; None with
        ``joins: instant``.
    """

    index: int
    name: str = None
    body_axes: str = "flu"
    transition: float = None

    @property
    def path(self):
        """The field path of the segment, ``segments[index]``."""
        return f"segments[{self.index}]"

    @property
    def common(self):
        """The :class:`Segment` base fields, as keyword arguments of a subclass."""
        return {"index": self.index, "name": self.name, "transition": self.transition}


def meta(unit, yaml=(), bounds=""):
    """
    Field metadata: the SI ``unit`` of the value, the ``yaml`` key(s) it is read from and
    their ``bounds`` as the user types them.
    """
    return {"unit": unit, "yaml": tuple(yaml) if not isinstance(yaml, str) else (yaml,),
            "bounds": bounds}


@dataclass(frozen=True, kw_only=True)
class Segment:
    """
    One validated motion segment, SI units (see each subclass for its fields).

    A subclass is a frozen dataclass with a class attribute ``type`` (its YAML key),
    :meth:`parse` and :meth:`pieces`; :func:`register` adds it to :data:`SEGMENT_TYPES`.

    Attributes
    ----------
    index : int
        Position in the scenario's list of segments.
    name : str or None
        The optional ``name`` given in the scenario.
    transition : float or None
        Blend time of the segment's rate and acceleration changes [s], YAML
        ``transition_s`` in (0, 100] (default ``DEFAULT_TRANSITION_S``), with the
        scenario's ``joins: smooth``; None with ``joins: instant`` (steps, as in the
        paper).  A type that ignores it makes instant joins.
    """

    type: ClassVar[str] = ""

    index: int = field(default=0, metadata=meta("-", (), "position in the list"))
    name: str = field(default=None, metadata=meta("-", "name", "any string"))
    transition: float = field(default=None, metadata=meta("s", "transition_s", "(0, 100]"))

    @property
    def path(self):
        """The field path of this segment in error messages, ``segments[index]``."""
        return f"segments[{self.index}]"

    @property
    def known_duration(self):
        """
        Duration fixed by the fields alone [s]: the ``duration`` field where a type has
        one, 0 where the duration depends on the start state (turn, pitch).
        """
        return getattr(self, "duration", 0.0)

    @classmethod
    def parse(cls, f, ctx):
        """
        The segment from its YAML mapping.

        Parameters
        ----------
        f : core.fields.Fields
            Reader of the segment's mapping at path ``segments[index]``; ``type`` and
            ``name`` are already read, and :func:`parse_segment` refuses any key left
            unread afterwards.
        ctx : ParseContext

        Returns
        -------
        Segment
            ``cls(**ctx.common, ...)``.
        """
        raise NotImplementedError

    def pieces(self, state, gravity_model):
        """
        The smooth pieces of this segment, starting from ``state``.

        Parameters
        ----------
        state : core.segments.State
            Attitude, velocity and position at the segment's start.
        gravity_model : {"paper", "wgs84"}

        Returns
        -------
        list of core.motion.Piece
            Each with ``T`` and ``velocity_model`` set; ``t0`` is set by the trajectory.
        """
        raise NotImplementedError


def register(cls):
    """
    Class decorator: add a :class:`Segment` subclass to :data:`SEGMENT_TYPES` under its
    ``type``.  A bad class (not a Segment dataclass, no ``type``, a ``type``
    already taken, ``parse`` or ``pieces`` not overridden) is a programming error and
    raises :class:`~trajgen_ros.core.validation.ProgrammingError`.
    """
    # a subclass of the frozen Segment can only be a frozen dataclass, if it is one itself
    if not (isinstance(cls, type) and issubclass(cls, Segment)
            and "__dataclass_params__" in cls.__dict__):
        raise ProgrammingError(f"{cls!r} is not a dataclass derived from Segment (decorate it "
                               "with @dataclass(frozen=True, kw_only=True))")
    typ = cls.__dict__.get("type")
    if not isinstance(typ, str) or not typ.isidentifier():
        raise ProgrammingError(f"{cls.__name__} needs a class attribute type = '<identifier>'")
    if typ in SEGMENT_TYPES:
        raise ProgrammingError(f"segment type {typ!r} is already registered by "
                               f"{SEGMENT_TYPES[typ].__qualname__}")
    below = cls.__mro__[:cls.__mro__.index(Segment)]
    for method in ("parse", "pieces"):
        if not any(method in k.__dict__ for k in below):
            raise ProgrammingError(f"{cls.__name__} must define {method}()")
    for fl in fields(cls):
        if "unit" not in fl.metadata:
            raise ProgrammingError(f"{cls.__name__}.{fl.name} has no unit in its field "
                                   "metadata (use core.segments.meta)")
    SEGMENT_TYPES[typ] = cls
    return cls


#: ``joins`` of a scenario: ``instant`` (rate and acceleration steps between and inside
#: segments, the paper's motion) or ``smooth`` (every step blended over ``transition_s``).
JOINS = ("instant", "smooth")
#: Default ``transition_s`` [s] of a segment with ``joins: smooth``.
DEFAULT_TRANSITION_S = 2.0
#: Bounds of ``transition_s`` [s]: (0, MAX_TRANSITION_S].
MAX_TRANSITION_S = 100.0


def parse_segment(raw, index, *, body_axes="flu", joins="instant"):
    """
    Validate the YAML mapping of the segment at ``segments[index]``.

    Parameters
    ----------
    raw : dict
        The mapping as loaded, with its ``type`` key.
    index : int
    body_axes : {"flu", "rfu"}
        The scenario's ``body_axes``.
    joins : {"instant", "smooth"}
        The scenario's ``joins`` (:data:`JOINS`): with ``smooth`` the segment's
        ``transition_s`` (default :data:`DEFAULT_TRANSITION_S`) is read; with ``instant``
        giving one is an error.

    Returns
    -------
    Segment
        An instance of the class registered for ``raw["type"]``.
    """
    path = f"segments[{index}]"
    f = Fields(raw, path)
    typ = f.raw("type")
    cls = SEGMENT_TYPES.get(typ) if isinstance(typ, str) else None
    if cls is None:
        raise InputError(f.sub("type"), f"unknown segment type (known: {', '.join(SEGMENT_TYPES)})",
                         typ)
    name = f.raw("name")
    if name is not None and not isinstance(name, str):
        raise InputError(f.sub("name"), "must be a string", name)
    transition = None
    if joins == "smooth":
        transition = f.number("transition_s", DEFAULT_TRANSITION_S, lo=0.0, lo_open=True,
                              hi=MAX_TRANSITION_S)
    elif f.has("transition_s"):
        raise InputError(f.sub("transition_s"), "is only read with the scenario's joins: smooth "
                         "(joins is instant)", f.raw("transition_s"))
    seg = cls.parse(f, ParseContext(index=index, name=name, body_axes=body_axes,
                                    transition=transition))
    f.finish()
    return seg
