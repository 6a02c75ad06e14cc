"""Bottle domain, symbolic layer: open a push-and-twist childproof cap.

Pure standard library. Objects: arms (``left``, ``right``), movables (the bottle and the tools),
surfaces (``table``, ``blue_mat``, ``red_mat``), vises (``vise``), tools (``pusher``: declared both
``tool`` and ``movable``, so it is picked and placed like any movable; the bottle is not a tool,
so no action uses it as one) and the hand contacts ``grasp``, ``fingertips``, ``palm``.

Extra predicates: ``HasCap(obj)`` (static: the object has a push-and-twist cap) and
``CapOpen(obj)`` (the goal).

Schemas, after the shared ones (``COMMON_SCHEMAS``, 1-6):

7. ``push_twist(?a: arm, ?o: movable, ?c: contact, ?f: arm|vise|surface)``: the empty hand of
   ``?a`` pushes down on the cap and twists it through contact ``?c`` while ``?f`` fixtures the
   bottle. Pre: ``HandEmpty(?a)``, ``HasCap(?o)``, ``Fixtured(?o, ?f)``, not ``Holds(?a, ?o)``, not
   ``Carried(?o)`` (no arm carries it; another arm may ``Holds`` it), ``?f != ?a``. Add
   ``CapOpen(?o)``. Mode ``EXERT_WRENCH(?a, ?o, ?c, ?f)``.
8. ``push_twist_tool(?a: arm, ?t: tool, ?o: movable, ?f: arm|vise|surface)``: the same through the
   tool carried by ``?a``. Pre: ``Holding(?a, ?t)``, ``HasCap(?o)``, ``Fixtured(?o, ?f)``,
   ``?f != ?a``, ``?t != ?o``. Add ``CapOpen(?o)``. Mode ``TOOL_WRENCH(?a, ?t, ?o, ?f)``.
"""

from __future__ import annotations

from skeletons import (
    ActionSchema,
    Distinct,
    Domain,
    ModeKind,
    ModeTemplate,
    Not,
    Param,
    Predicate,
    SymbolicProblem,
    Var,
)

from ..common.actions import (
    CARRIED,
    COMMON_AXIOMS,
    COMMON_PREDICATES,
    COMMON_SCHEMAS,
    FIXTURE_TYPES,
    FIXTURED,
    HAND_EMPTY,
    HOLDING,
    HOLDS,
    HandContact,
    ObjType,
    common_init,
)

__all__ = [
    "BOTTLE_PREDICATES",
    "BOTTLE_SCHEMAS",
    "CAP_OPEN",
    "HAS_CAP",
    "PUSH_TWIST_SCHEMA",
    "PUSH_TWIST_TOOL_SCHEMA",
    "bottle_domain",
    "bottle_symbolic_problem",
]

HAS_CAP = Predicate("HasCap", 1)
CAP_OPEN = Predicate("CapOpen", 1)

BOTTLE_PREDICATES: tuple[Predicate, ...] = (*COMMON_PREDICATES, HAS_CAP, CAP_OPEN)

_a, _o, _c, _f, _t = Var("a"), Var("o"), Var("c"), Var("f"), Var("t")

PUSH_TWIST_SCHEMA = ActionSchema(
    name="push_twist",
    params=(
        Param("a", ObjType.ARM),
        Param("o", ObjType.MOVABLE),
        Param("c", ObjType.CONTACT),
        Param("f", FIXTURE_TYPES),
    ),
    pre=(
        HAND_EMPTY(_a),
        HAS_CAP(_o),
        FIXTURED(_o, _f),
        Not(HOLDS(_a, _o)),
        Not(CARRIED(_o)),
        Distinct(_f, _a),
    ),
    add=(CAP_OPEN(_o),),
    modes=(ModeTemplate(ModeKind.EXERT_WRENCH, (_a, _o, _c, _f)),),
    robot="a",
)

PUSH_TWIST_TOOL_SCHEMA = ActionSchema(
    name="push_twist_tool",
    params=(
        Param("a", ObjType.ARM),
        Param("t", ObjType.TOOL),
        Param("o", ObjType.MOVABLE),
        Param("f", FIXTURE_TYPES),
    ),
    pre=(
        HOLDING(_a, _t),
        HAS_CAP(_o),
        FIXTURED(_o, _f),
        Distinct(_f, _a),
        Distinct(_t, _o),
    ),
    add=(CAP_OPEN(_o),),
    modes=(ModeTemplate(ModeKind.TOOL_WRENCH, (_a, _t, _o, _f)),),
    robot="a",
)

BOTTLE_SCHEMAS: tuple[ActionSchema, ...] = (
    *COMMON_SCHEMAS,
    PUSH_TWIST_SCHEMA,
    PUSH_TWIST_TOOL_SCHEMA,
)


def bottle_domain() -> Domain:
    """The bottle domain: shared schemas (1-6), ``push_twist``, ``push_twist_tool``."""
    return Domain(
        name="bottle",
        schemas=BOTTLE_SCHEMAS,
        axioms=COMMON_AXIOMS,
        types=tuple(ObjType),
        predicates=BOTTLE_PREDICATES,
    )


def bottle_symbolic_problem(
    *,
    arms: tuple[str, ...],
    surfaces: tuple[str, ...],
    vises: tuple[str, ...],
    tools: tuple[str, ...],
    bottle: str = "bottle",
    bottle_on: str = "table",
    tools_on: str = "table",
) -> SymbolicProblem:
    """The symbolic problem of a bottle scene: open the cap of ``bottle``.

    Objects are declared in the order arms, movables (bottle, then tools), surfaces, vises,
    tools, contacts (``grasp``, ``fingertips``, ``palm``): this is the search's tie order. Initially
    the bottle rests on ``bottle_on`` and every tool on ``tools_on``, untouched; hands are empty;
    vises are open and empty. Goal: ``CapOpen(bottle)``. ``ValueError`` if ``bottle_on`` or
    ``tools_on`` is not one of ``surfaces``.
    """
    arms, surfaces, vises, tools = tuple(arms), tuple(surfaces), tuple(vises), tuple(tools)
    for what, where in (("bottle_on", bottle_on), ("tools_on", tools_on)):
        if (what == "bottle_on" or tools) and where not in surfaces:
            raise ValueError(f"{what}={where!r} is not one of the surfaces {surfaces}")
    objects = {
        ObjType.ARM: arms,
        ObjType.MOVABLE: (bottle, *tools),
        ObjType.SURFACE: surfaces,
        ObjType.VISE: vises,
        ObjType.TOOL: tools,
        ObjType.CONTACT: tuple(HandContact),
    }
    resting = {bottle: bottle_on, **dict.fromkeys(tools, tools_on)}
    init = common_init(arms=arms, resting=resting, vises=vises) | {HAS_CAP.fact(bottle)}
    return SymbolicProblem(objects=objects, init=init, goal=(CAP_OPEN.fact(bottle),))
