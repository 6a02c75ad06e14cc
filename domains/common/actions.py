"""Shared symbolic actions: pick/place, place into the vise, hold-as-fixture, the vise, fixturing.

Symbolic only (pure standard library): the continuous layer decides whether the modes these
actions switch on are physically realisable (masses, friction, reach are unknown here).

Object types (``ObjType``): ``arm`` (a robot arm with its hand), ``movable`` (anything that can be
picked and carried; a tool is also declared movable), ``surface`` (a support region: table, mats),
``vise``, ``tool`` (a movable an arm can apply a wrench through), ``contact`` (a hand contact
patch, ``HandContact``). A *fixture* parameter ranges over ``FIXTURE_TYPES`` = arm | vise | surface.

Predicates (basic):

- ``HandEmpty(arm)``: the hand touches nothing.
- ``Holding(arm, obj)``: the arm carries the object in its hand (the object moves with it).
- ``Holds(arm, obj)``: the arm grasps the object where it stands, as a fixture (it does not move).
- ``On(obj, surface)``: the object rests on the surface.
- ``InVise(obj, vise)``: the object stands between the vise jaws.
- ``ViseOpen(vise)`` / ``ViseClosed(vise)``: jaw state (exactly one holds).
- ``ViseEmpty(vise)``: nothing stands in the vise.
- ``Free(obj)``: no arm touches the object.

Derived predicates (axioms, evaluated on every state):

- ``Fixtured(obj, fixture)``: something resists a wrench on ``obj``: ``Holds(fixture, obj)`` (a
  second arm), ``InVise(obj, fixture)`` and ``ViseClosed(fixture)`` (the vise), or
  ``On(obj, fixture)`` (friction against the supporting surface; the continuous layer decides
  whether that friction suffices). Other domains add rules (e.g. weighed down by a weight).
- ``Carried(obj)``: some arm is ``Holding`` the object.

Schemas, in declaration (= search tie) order, in ``COMMON_SCHEMAS``:

1. ``hold(?a: arm, ?o: movable, ?s: surface)``: the arm grasps ``?o`` where it rests on ``?s``.
   The surface is a parameter because the object must rest somewhere; objects in the vise are not
   held (the closed vise already fixtures them), so there is no ``hold_in_vise``. There is no
   release: a holding arm stays a fixture until the end of the skeleton.
2. ``pick(?a: arm, ?o: movable, ?s: surface)``
3. ``place(?a: arm, ?o: movable, ?s: surface)``
4. ``place_in_vise(?a: arm, ?o: movable, ?v: vise)``
5. ``close_vise(?v: vise, ?o: movable)`` (no robot)
6. ``open_vise(?v: vise, ?o: movable)`` (no robot)

``PICK_FROM_VISE_SCHEMA`` (take an object out of the open vise) is provided for domains that
start with an object in the vise (cutting); it is not in ``COMMON_SCHEMAS``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from enum import StrEnum

from skeletons import (
    ActionSchema,
    Axiom,
    Fact,
    ModeKind,
    ModeTemplate,
    Param,
    Predicate,
    Var,
)

__all__ = [
    "CARRIED",
    "CLOSE_VISE_SCHEMA",
    "COMMON_AXIOMS",
    "COMMON_PREDICATES",
    "COMMON_SCHEMAS",
    "FIXTURED",
    "FIXTURE_TYPES",
    "FREE",
    "HAND_EMPTY",
    "HOLDING",
    "HOLDS",
    "HOLD_SCHEMA",
    "IN_VISE",
    "ON",
    "OPEN_VISE_SCHEMA",
    "PICK_FROM_VISE_SCHEMA",
    "PICK_SCHEMA",
    "PLACE_IN_VISE_SCHEMA",
    "PLACE_SCHEMA",
    "VISE_CLOSED",
    "VISE_EMPTY",
    "VISE_OPEN",
    "HandContact",
    "ObjType",
    "common_init",
]


class ObjType(StrEnum):
    """Object type names of the shared vocabulary."""

    ARM = "arm"
    MOVABLE = "movable"
    SURFACE = "surface"
    VISE = "vise"
    TOOL = "tool"
    CONTACT = "contact"


FIXTURE_TYPES: tuple[str, ...] = (ObjType.ARM, ObjType.VISE, ObjType.SURFACE)
"""What a fixture parameter ranges over: a second arm, a vise, or a supporting surface."""


class HandContact(StrEnum):
    """Hand contact patches through which an arm exerts a wrench (objects of type ``contact``).

    ``GRASP``: the closed fingers grasp the part (two pads); ``FINGERTIPS``: the closed fingertips
    press as one small patch; ``PALM``: the palm presses flat.
    """

    GRASP = "grasp"
    FINGERTIPS = "fingertips"
    PALM = "palm"


HAND_EMPTY = Predicate("HandEmpty", 1)
HOLDING = Predicate("Holding", 2)
HOLDS = Predicate("Holds", 2)
ON = Predicate("On", 2)
IN_VISE = Predicate("InVise", 2)
VISE_OPEN = Predicate("ViseOpen", 1)
VISE_CLOSED = Predicate("ViseClosed", 1)
VISE_EMPTY = Predicate("ViseEmpty", 1)
FREE = Predicate("Free", 1)
FIXTURED = Predicate("Fixtured", 2)
CARRIED = Predicate("Carried", 1)

COMMON_PREDICATES: tuple[Predicate, ...] = (
    HAND_EMPTY,
    HOLDING,
    HOLDS,
    ON,
    IN_VISE,
    VISE_OPEN,
    VISE_CLOSED,
    VISE_EMPTY,
    FREE,
    FIXTURED,
    CARRIED,
)

_a, _o, _s, _v, _f = Var("a"), Var("o"), Var("s"), Var("v"), Var("f")

HOLD_SCHEMA = ActionSchema(
    name="hold",
    params=(Param("a", ObjType.ARM), Param("o", ObjType.MOVABLE), Param("s", ObjType.SURFACE)),
    pre=(HAND_EMPTY(_a), FREE(_o), ON(_o, _s)),
    add=(HOLDS(_a, _o),),
    delete=(HAND_EMPTY(_a), FREE(_o)),
    modes=(ModeTemplate(ModeKind.HOLD, (_a, _o)),),
    robot="a",
)

PICK_SCHEMA = ActionSchema(
    name="pick",
    params=(Param("a", ObjType.ARM), Param("o", ObjType.MOVABLE), Param("s", ObjType.SURFACE)),
    pre=(HAND_EMPTY(_a), FREE(_o), ON(_o, _s)),
    add=(HOLDING(_a, _o),),
    delete=(HAND_EMPTY(_a), ON(_o, _s), FREE(_o)),
    modes=(ModeTemplate(ModeKind.GRASP, (_a, _o)),),
    robot="a",
)

PLACE_SCHEMA = ActionSchema(
    name="place",
    params=(Param("a", ObjType.ARM), Param("o", ObjType.MOVABLE), Param("s", ObjType.SURFACE)),
    pre=(HOLDING(_a, _o),),
    add=(ON(_o, _s), HAND_EMPTY(_a), FREE(_o)),
    delete=(HOLDING(_a, _o),),
    modes=(ModeTemplate(ModeKind.PLACE_ON, (_a, _o, _s)),),
    robot="a",
)

PLACE_IN_VISE_SCHEMA = ActionSchema(
    name="place_in_vise",
    params=(Param("a", ObjType.ARM), Param("o", ObjType.MOVABLE), Param("v", ObjType.VISE)),
    pre=(HOLDING(_a, _o), VISE_OPEN(_v), VISE_EMPTY(_v)),
    add=(IN_VISE(_o, _v), HAND_EMPTY(_a), FREE(_o)),
    delete=(HOLDING(_a, _o), VISE_EMPTY(_v)),
    modes=(ModeTemplate(ModeKind.PLACE_IN_VISE, (_a, _o, _v)),),
    robot="a",
)

CLOSE_VISE_SCHEMA = ActionSchema(
    name="close_vise",
    params=(Param("v", ObjType.VISE), Param("o", ObjType.MOVABLE)),
    pre=(IN_VISE(_o, _v), VISE_OPEN(_v)),
    add=(VISE_CLOSED(_v),),
    delete=(VISE_OPEN(_v),),
    modes=(ModeTemplate(ModeKind.CLOSE_VISE, (_v, _o)),),
    robot=None,
)

OPEN_VISE_SCHEMA = ActionSchema(
    name="open_vise",
    params=(Param("v", ObjType.VISE), Param("o", ObjType.MOVABLE)),
    pre=(IN_VISE(_o, _v), VISE_CLOSED(_v)),
    add=(VISE_OPEN(_v),),
    delete=(VISE_CLOSED(_v),),
    modes=(ModeTemplate(ModeKind.OPEN_VISE, (_v, _o)),),
    robot=None,
)

PICK_FROM_VISE_SCHEMA = ActionSchema(
    name="pick_from_vise",
    params=(Param("a", ObjType.ARM), Param("o", ObjType.MOVABLE), Param("v", ObjType.VISE)),
    pre=(HAND_EMPTY(_a), FREE(_o), IN_VISE(_o, _v), VISE_OPEN(_v)),
    add=(HOLDING(_a, _o), VISE_EMPTY(_v)),
    delete=(HAND_EMPTY(_a), IN_VISE(_o, _v), FREE(_o)),
    modes=(ModeTemplate(ModeKind.GRASP, (_a, _o)),),
    robot="a",
)

COMMON_SCHEMAS: tuple[ActionSchema, ...] = (
    HOLD_SCHEMA,
    PICK_SCHEMA,
    PLACE_SCHEMA,
    PLACE_IN_VISE_SCHEMA,
    CLOSE_VISE_SCHEMA,
    OPEN_VISE_SCHEMA,
)

COMMON_AXIOMS: tuple[Axiom, ...] = (
    Axiom(FIXTURED(_o, _f), (HOLDS(_f, _o),)),
    Axiom(FIXTURED(_o, _f), (IN_VISE(_o, _f), VISE_CLOSED(_f))),
    Axiom(FIXTURED(_o, _f), (ON(_o, _f),)),
    Axiom(CARRIED(_o), (HOLDING(_a, _o),)),
)


def common_init(
    *, arms: Iterable[str], resting: Mapping[str, str], vises: Iterable[str]
) -> frozenset[Fact]:
    """Initial facts of the shared vocabulary.

    Every arm's hand is empty; each movable in ``resting`` (object -> surface) rests on its
    surface untouched (``On``, ``Free``); every vise is open and empty.
    """
    facts = {HAND_EMPTY.fact(a) for a in arms}
    for obj, surface in resting.items():
        facts |= {ON.fact(obj, surface), FREE.fact(obj)}
    for v in vises:
        facts |= {VISE_OPEN.fact(v), VISE_EMPTY.fact(v)}
    return frozenset(facts)
