"""Nut domain, symbolic layer: tighten the nut on the bolt of a beam.

Pure standard library. Objects: arms, the beam (type ``workpiece``: it can be held, not
carried), weights (``movable`` and ``weight``), the spanner (``movable`` and ``tool``),
surfaces (``table``, ``rack``, and ``beam_top``: a place ON the beam), the contact
``grasp`` (the fingers on the nut).

Extra predicates: ``HasNut(o)`` (static), ``NutTight(o)`` (the goal), ``Weight(w)``
(static), ``PlaceOn(s, o)`` (static: surface s lies on object o), ``Loaded(o)`` (derived:
a weight rests on a place on o).

Fixturing rules (replacing the shared ``On`` rule, so a beam with a weight on it is not
also offered as fixtured by friction alone):

* ``Fixtured(o, a) :- Holds(a, o)`` (a second arm),
* ``Fixtured(o, w) :- On(w, s), PlaceOn(s, o), Weight(w)`` (a weight presses it down; the
  continuous layer decides whether the beam's friction then holds),
* ``Fixtured(o, s) :- On(o, s), not Loaded(o)`` (its own friction on its support).

Schemas, after the shared hold (on a workpiece), pick and place:

* ``twist_nut(?a: arm, ?o: workpiece, ?c: contact, ?f: arm|surface|weight)``: the empty
  hand turns the nut through contact ``?c``. Pre: ``HandEmpty(?a)``, ``HasNut(?o)``,
  ``Fixtured(?o, ?f)``, not ``Holds(?a, ?o)``, ``?f != ?a``. Add ``NutTight(?o)``. Mode
  ``EXERT_WRENCH``.
* ``twist_nut_tool(?a: arm, ?t: tool, ?o: workpiece, ?f)``: the same with the tool in hand
  (``Holding(?a, ?t)``). Mode ``TOOL_WRENCH``.
"""

from __future__ import annotations

from dataclasses import replace

from skeletons import (
    ActionSchema,
    Axiom,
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
    COMMON_PREDICATES,
    FIXTURED,
    HAND_EMPTY,
    HOLD_SCHEMA,
    HOLDING,
    HOLDS,
    ON,
    PICK_SCHEMA,
    PLACE_SCHEMA,
    HandContact,
    ObjType,
    common_init,
)

__all__ = ["NUT_SCHEMAS", "NUT_TIGHT", "nut_domain", "nut_symbolic_problem"]

WORKPIECE = "workpiece"
WEIGHT_T = "weight"

HAS_NUT = Predicate("HasNut", 1)
NUT_TIGHT = Predicate("NutTight", 1)
WEIGHT = Predicate("Weight", 1)
PLACE_ON_OBJ = Predicate("PlaceOn", 2)
LOADED = Predicate("Loaded", 1)

NUT_PREDICATES = (*COMMON_PREDICATES, HAS_NUT, NUT_TIGHT, WEIGHT, PLACE_ON_OBJ, LOADED)

_a, _o, _c, _f, _t, _s, _w = (Var(n) for n in "aocftsw")
FIXTURES = (ObjType.ARM, ObjType.SURFACE, WEIGHT_T)

HOLD_WORKPIECE_SCHEMA = replace(HOLD_SCHEMA, params=(
    Param("a", ObjType.ARM), Param("o", WORKPIECE), Param("s", ObjType.SURFACE)))

TWIST_NUT_SCHEMA = ActionSchema(
    name="twist_nut",
    params=(Param("a", ObjType.ARM), Param("o", WORKPIECE), Param("c", ObjType.CONTACT),
            Param("f", FIXTURES)),
    pre=(HAND_EMPTY(_a), HAS_NUT(_o), FIXTURED(_o, _f), Not(HOLDS(_a, _o)), Distinct(_f, _a)),
    add=(NUT_TIGHT(_o),),
    modes=(ModeTemplate(ModeKind.EXERT_WRENCH, (_a, _o, _c, _f)),),
    robot="a",
)

TWIST_NUT_TOOL_SCHEMA = ActionSchema(
    name="twist_nut_tool",
    params=(Param("a", ObjType.ARM), Param("t", ObjType.TOOL), Param("o", WORKPIECE),
            Param("f", FIXTURES)),
    pre=(HOLDING(_a, _t), HAS_NUT(_o), FIXTURED(_o, _f), Distinct(_f, _a), Distinct(_t, _o)),
    add=(NUT_TIGHT(_o),),
    modes=(ModeTemplate(ModeKind.TOOL_WRENCH, (_a, _t, _o, _f)),),
    robot="a",
)

NUT_SCHEMAS = (HOLD_WORKPIECE_SCHEMA, PICK_SCHEMA, PLACE_SCHEMA, TWIST_NUT_SCHEMA,
               TWIST_NUT_TOOL_SCHEMA)

NUT_AXIOMS = (
    Axiom(FIXTURED(_o, _f), (HOLDS(_f, _o),)),
    Axiom(LOADED(_o), (ON(_w, _s), PLACE_ON_OBJ(_s, _o), WEIGHT(_w))),
    Axiom(FIXTURED(_o, _w), (ON(_w, _s), PLACE_ON_OBJ(_s, _o), WEIGHT(_w))),
    Axiom(FIXTURED(_o, _s), (ON(_o, _s), Not(LOADED(_o)))),
    Axiom(CARRIED(_o), (HOLDING(_a, _o),)),
)


def nut_domain() -> Domain:
    """The nut domain: hold (a workpiece), pick, place, ``twist_nut``, ``twist_nut_tool``."""
    return Domain(name="nut", schemas=NUT_SCHEMAS, axioms=NUT_AXIOMS,
                  types=(*tuple(ObjType), WORKPIECE, WEIGHT_T), predicates=NUT_PREDICATES)


def nut_symbolic_problem(*, arms, weights, tools, surfaces, beam="beam", beam_top="beam_top",
                         weights_on="table", tools_on="rack") -> SymbolicProblem:
    """Tighten the nut of ``beam``. Tie order: arms, weights (as given), tools, surfaces."""
    arms, weights, tools = tuple(arms), tuple(weights), tuple(tools)
    objects = {
        ObjType.ARM: arms,
        WORKPIECE: (beam,),
        ObjType.MOVABLE: (*weights, *tools),
        WEIGHT_T: weights,
        ObjType.SURFACE: tuple(surfaces),
        ObjType.TOOL: tools,
        ObjType.CONTACT: (HandContact.GRASP,),
    }
    resting = {beam: "table", **dict.fromkeys(weights, weights_on),
               **dict.fromkeys(tools, tools_on)}
    init = common_init(arms=arms, resting=resting, vises=()) | {HAS_NUT.fact(beam)} | {
        WEIGHT.fact(w) for w in weights}
    if beam_top in surfaces:
        init |= {PLACE_ON_OBJ.fact(beam_top, beam)}
    return SymbolicProblem(objects=objects, init=init, goal=(NUT_TIGHT.fact(beam),))
