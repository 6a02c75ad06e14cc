"""Cutting domain, symbolic layer: cut a vegetable with a knife.

Pure standard library. Objects: arms, the vegetable (``movable`` and ``vegetable``), the
blocker (``movable``: it starts in the vise), the knife (``tool`` only: it is picked from
its holder with a named grasp and never put down), surfaces (``table`` or ``board``),
the vise, and the knife's grasps (``grasp``: ``top``, ``side``).

Extra predicates: ``Vegetable(o)`` (static), ``InHolder(t)`` (the knife stands in its
holder), ``PressedWith(o, f)`` (the blade pressed into ``o`` while ``f`` fixtured it),
``Cut(o)`` (the goal).

Schemas, after the shared hold, pick, place, place_in_vise, close_vise, open_vise and
pick_from_vise (the blocker starts in the vise):

* ``pick_knife(?a: arm, ?t: tool, ?g: grasp)``: the empty hand takes the knife from its
  holder with grasp ``?g``. Pre ``HandEmpty(?a)``, ``InHolder(?t)``; add ``Holding(?a,
  ?t)``; mode ``GRASP_AS(?a, ?t, ?g)``.
* ``press(?a: arm, ?t: tool, ?o: vegetable, ?f: arm|vise|surface)``: the blade's edge
  pressed down on ``?o`` at the cut. Pre ``Holding(?a, ?t)``, ``Vegetable(?o)``,
  ``Fixtured(?o, ?f)``, ``?f != ?a``; add ``PressedWith(?o, ?f)``; delete ``Free(?o)`` (the
  blade stays in the cut: nothing picks or holds the vegetable now). Mode
  ``TOOL_WRENCH(?a, ?t, ?o, ?f)``.
* ``slice(?a, ?t, ?o, ?f)``: the blade drawn along its edge through the cut. Pre
  ``Holding(?a, ?t)``, ``PressedWith(?o, ?f)``, ``Fixtured(?o, ?f)`` (the same fixture);
  add ``Cut(?o)``. Mode ``TOOL_WRENCH(?a, ?t, ?o, ?f)``.
"""

from __future__ import annotations

from skeletons import (
    ActionSchema,
    Distinct,
    Domain,
    ModeKind,
    ModeTemplate,
    Param,
    Predicate,
    SymbolicProblem,
    Var,
)

from ..common.actions import (
    CLOSE_VISE_SCHEMA,
    COMMON_AXIOMS,
    COMMON_PREDICATES,
    FIXTURE_TYPES,
    FIXTURED,
    FREE,
    HAND_EMPTY,
    HOLD_SCHEMA,
    HOLDING,
    IN_VISE,
    OPEN_VISE_SCHEMA,
    PICK_FROM_VISE_SCHEMA,
    PICK_SCHEMA,
    PLACE_IN_VISE_SCHEMA,
    PLACE_SCHEMA,
    VISE_OPEN,
    ObjType,
    common_init,
)

__all__ = ["CUT", "CUTTING_SCHEMAS", "cutting_domain", "cutting_symbolic_problem"]

VEGETABLE_T = "vegetable"
GRASP_T = "grasp"

VEGETABLE = Predicate("Vegetable", 1)
IN_HOLDER = Predicate("InHolder", 1)
PRESSED_WITH = Predicate("PressedWith", 2)
CUT = Predicate("Cut", 1)

CUTTING_PREDICATES = (*COMMON_PREDICATES, VEGETABLE, IN_HOLDER, PRESSED_WITH, CUT)

_a, _t, _g, _o, _f = (Var(n) for n in "atgof")

PICK_KNIFE_SCHEMA = ActionSchema(
    name="pick_knife",
    params=(Param("a", ObjType.ARM), Param("t", ObjType.TOOL), Param("g", GRASP_T)),
    pre=(HAND_EMPTY(_a), IN_HOLDER(_t)),
    add=(HOLDING(_a, _t),),
    delete=(HAND_EMPTY(_a), IN_HOLDER(_t)),
    modes=(ModeTemplate(ModeKind.GRASP_AS, (_a, _t, _g)),),
    robot="a",
)

PRESS_SCHEMA = ActionSchema(
    name="press",
    params=(Param("a", ObjType.ARM), Param("t", ObjType.TOOL), Param("o", VEGETABLE_T),
            Param("f", FIXTURE_TYPES)),
    pre=(HOLDING(_a, _t), VEGETABLE(_o), FIXTURED(_o, _f), Distinct(_f, _a)),
    add=(PRESSED_WITH(_o, _f),),
    delete=(FREE(_o),),
    modes=(ModeTemplate(ModeKind.TOOL_WRENCH, (_a, _t, _o, _f)),),
    robot="a",
)

SLICE_SCHEMA = ActionSchema(
    name="slice",
    params=(Param("a", ObjType.ARM), Param("t", ObjType.TOOL), Param("o", VEGETABLE_T),
            Param("f", FIXTURE_TYPES)),
    pre=(HOLDING(_a, _t), PRESSED_WITH(_o, _f), FIXTURED(_o, _f)),
    add=(CUT(_o),),
    modes=(ModeTemplate(ModeKind.TOOL_WRENCH, (_a, _t, _o, _f)),),
    robot="a",
)

CUTTING_SCHEMAS = (HOLD_SCHEMA, PICK_FROM_VISE_SCHEMA, PICK_SCHEMA, PLACE_SCHEMA,
                   PLACE_IN_VISE_SCHEMA, CLOSE_VISE_SCHEMA, OPEN_VISE_SCHEMA,
                   PICK_KNIFE_SCHEMA, PRESS_SCHEMA, SLICE_SCHEMA)


def cutting_domain() -> Domain:
    """The cutting domain: the shared schemas, ``pick_knife``, ``press``, ``slice``."""
    return Domain(name="cutting", schemas=CUTTING_SCHEMAS, axioms=COMMON_AXIOMS,
                  types=(*tuple(ObjType), VEGETABLE_T, GRASP_T), predicates=CUTTING_PREDICATES)


def cutting_symbolic_problem(*, arms, vegetable: str, vegetable_on: str, surfaces,
                             vises=(), blocker: str | None = None, knife: str = "knife",
                             grasps=("top", "side")) -> SymbolicProblem:
    """Cut ``vegetable`` (resting on ``vegetable_on``); the knife stands in its holder; the
    ``blocker`` (if any) stands in the first vise, which is open. Tie order: arms, the
    vegetable, the blocker, surfaces, vises, grasps (as given)."""
    arms, surfaces, vises = tuple(arms), tuple(surfaces), tuple(vises)
    if vegetable_on not in surfaces:
        raise ValueError(f"vegetable_on={vegetable_on!r} is not one of {surfaces}")
    objects = {
        ObjType.ARM: arms,
        ObjType.MOVABLE: (vegetable,) + ((blocker,) if blocker else ()),
        VEGETABLE_T: (vegetable,),
        ObjType.SURFACE: surfaces,
        ObjType.VISE: vises,
        ObjType.TOOL: (knife,),
        GRASP_T: tuple(grasps),
    }
    init = common_init(arms=arms, resting={vegetable: vegetable_on}, vises=vises[1:]) | {
        VEGETABLE.fact(vegetable), IN_HOLDER.fact(knife)}
    if vises:
        v = vises[0]
        init |= {VISE_OPEN.fact(v)}
        if blocker:
            init |= {IN_VISE.fact(blocker, v), FREE.fact(blocker)}
        else:
            init |= common_init(arms=(), resting={}, vises=(v,))
    return SymbolicProblem(objects=objects, init=init, goal=(CUT.fact(vegetable),))
