"""The button domain's symbolic layer (pure standard library, like every domain's).

Objects: arms, the box (``movable``), the table (``surface``), the hand contact
``fingertips``. Extra predicates: ``HasButton(o)`` (static) and ``Pressed(o)`` (the goal).
Schemas: the shared ``hold`` (a second arm grasps the box where it stands, as a fixture)
and

* ``press(?a: arm, ?o: movable, ?c: contact, ?f: arm|vise|surface)``: the empty hand of
  ``?a`` presses the button of ``?o`` through contact ``?c`` while ``?f`` fixtures it. Pre:
  ``HandEmpty(?a)``, ``HasButton(?o)``, ``Fixtured(?o, ?f)``, not ``Holds(?a, ?o)``,
  ``?f != ?a``. Add ``Pressed(?o)``. Mode ``EXERT_WRENCH(?a, ?o, ?c, ?f)``: the continuous
  layer decides whether the fixture (the table's friction, or the second arm) holds.
"""

from __future__ import annotations

from domains.common.actions import (
    COMMON_AXIOMS,
    COMMON_PREDICATES,
    FIXTURE_TYPES,
    FIXTURED,
    HAND_EMPTY,
    HOLD_SCHEMA,
    HOLDS,
    HandContact,
    ObjType,
    common_init,
)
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

HAS_BUTTON = Predicate("HasButton", 1)
PRESSED = Predicate("Pressed", 1)

_a, _o, _c, _f = Var("a"), Var("o"), Var("c"), Var("f")

PRESS_SCHEMA = ActionSchema(
    name="press",
    params=(Param("a", ObjType.ARM), Param("o", ObjType.MOVABLE), Param("c", ObjType.CONTACT),
            Param("f", FIXTURE_TYPES)),
    pre=(HAND_EMPTY(_a), HAS_BUTTON(_o), FIXTURED(_o, _f), Not(HOLDS(_a, _o)),
         Distinct(_f, _a)),
    add=(PRESSED(_o),),
    modes=(ModeTemplate(ModeKind.EXERT_WRENCH, (_a, _o, _c, _f)),),
    robot="a",
)


def button_domain() -> Domain:
    """``hold`` and ``press`` over the shared vocabulary."""
    return Domain(name="button", schemas=(HOLD_SCHEMA, PRESS_SCHEMA), axioms=COMMON_AXIOMS,
                  types=tuple(ObjType), predicates=(*COMMON_PREDICATES, HAS_BUTTON, PRESSED))


def button_symbolic_problem(*, arms: tuple[str, ...], box: str = "box",
                            on: str = "table") -> SymbolicProblem:
    """Press the button of ``box``, which rests on ``on``; arms in the search's tie order."""
    objects = {ObjType.ARM: tuple(arms), ObjType.MOVABLE: (box,), ObjType.SURFACE: (on,),
               ObjType.VISE: (), ObjType.TOOL: (),
               ObjType.CONTACT: (HandContact.FINGERTIPS.value,)}
    init = common_init(arms=arms, resting={box: on}, vises=()) | {HAS_BUTTON.fact(box)}
    return SymbolicProblem(objects=objects, init=init, goal=(PRESSED.fact(box),))
