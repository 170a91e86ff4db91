"""
Motion segments: one frozen dataclass per segment ``type``, found through a registry.

A scenario's ``segments:`` list is parsed item by item by :func:`parse_segment`, which
looks the item's ``type`` up in :data:`SEGMENT_TYPES` and calls that class's
``parse``; the trajectory then asks each segment for its smooth pieces
(:mod:`~trajgen_ros.core.motion`) with ``pieces(state, gravity_model)``.  Every field is
in SI units; its field metadata holds the unit, the YAML key(s) it is read from and
their bounds (``dataclasses.fields(Turn)``), and the class docstring says the same in
words.

========================  =====================================================
``hold``                  :class:`Hold` (eq. 1)
``accelerate``            :class:`Accelerate` (eq. 2)
``turn``                  :class:`Turn`, coordinated turn (eq. 3-5)
``flat_turn``             :class:`FlatTurn`, yaw-only turn
``pitch``                 :class:`Pitch`, climb or descent (eq. 6-8)
``coning``                :class:`Coning` (eq. 9, or classical)
``paddling``              :class:`Paddling` (eq. 10)
``coning_precession``     :class:`ConingPrecession` (eq. 11)
``custom``                :class:`Custom`, Euler rates and acceleration profiles
``route``                 :class:`Route`, waypoints over WGS-84 (turns, climbs, speed)
========================  =====================================================

How to add a segment type
-------------------------
1. Write one module named for the type, e.g. ``core/segments/spiral.py``::

       from dataclasses import dataclass, field
       from ..fields import DEG
       from ..motion import ConstVelocity, EulerPiece
       from .base import Segment, register
       from .common import DURATION, ZERO, Quantity, const

       RATE = Quantity("rate_dps", "rad/s", lo=-3600, hi=3600, scale=DEG)

       @register
       @dataclass(frozen=True, kw_only=True)
       class Spiral(Segment):
           '''What it flies, with its equations and their source; each field's unit
           and bounds under Attributes.'''

           type = "spiral"                              # the YAML ``type``
           duration: float = field(metadata=DURATION.meta())
           rate: float = field(metadata=RATE.meta())

           @classmethod
           def parse(cls, f, ctx):                      # f: core.fields.Fields
               return cls(**ctx.common, duration=DURATION.read(f), rate=RATE.read(f))

           def pieces(self, state, gravity_model):      # state: State at the start
               pc = EulerPiece(self.duration, state.euler, (const(self.rate), ZERO, ZERO))
               pc.velocity_model = ConstVelocity(state.v_n)
               return [pc]

   ``parse`` reads its keys from ``f`` (errors name ``segments[i].<key>``; a key it
   does not read is refused as unknown); cross-field checks raise
   :class:`~trajgen_ros.core.validation.InputError` with ``f.sub(key)``.  ``pieces``
   returns closed-form pieces of :mod:`~trajgen_ros.core.motion` with their velocity
   model; a check that needs the start state raises ``InputError(self.path, ...)``
   (:func:`~trajgen_ros.core.segments.common.nose_start` is the shared one of the
   vehicle manoeuvres).  Fields with a ``duration`` count into
   ``Scenario.known_duration``.
2. That is all: this package imports every module in it (but ``base`` and ``common``)
   at import time, so the ``@register`` in the new file adds the type, and an unknown
   type's error lists it.  A type defined elsewhere, e.g. in a test, needs only
   ``@register`` on its class, run before the scenario is parsed.
3. Write its test: parse from YAML, its bad inputs, and its truth against the closed
   form (``test/test_segments.py`` does all three for a type defined in the test).

Nothing else changes: no other module switches on the segment type.
"""

import importlib
import pkgutil

from .base import SEGMENT_TYPES, ParseContext, Segment, meta, parse_segment, register
from .common import State

#: Modules of this package that define no segment type.
SUPPORT_MODULES = ("base", "common")

# one module per type, registered in the order of their module names
for _module in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _module not in SUPPORT_MODULES:
        importlib.import_module(f"{__name__}.{_module}")

from .accelerate import Accelerate  # noqa: E402 (already imported above; names for users)
from .coning import Coning  # noqa: E402
from .coning_precession import ConingPrecession  # noqa: E402
from .custom import Custom  # noqa: E402
from .flat_turn import FlatTurn  # noqa: E402
from .hold import Hold  # noqa: E402
from .paddling import Paddling  # noqa: E402
from .pitch import Pitch  # noqa: E402
from .route import Route  # noqa: E402
from .turn import Turn  # noqa: E402

__all__ = ["SEGMENT_TYPES", "SUPPORT_MODULES", "ParseContext", "Segment", "State", "meta",
           "parse_segment", "register", "Accelerate", "Coning", "ConingPrecession", "Custom",
           "FlatTurn", "Hold", "Paddling", "Pitch", "Route", "Turn"]
