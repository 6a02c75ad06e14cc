"""Action schemas, domains, symbolic problems, grounding and symbolic simulation.

- A ``Param`` is a typed schema parameter; its ``types`` is a *union*: the parameter ranges over
  every object declared under any of them (a fixture parameter ranges over arms, vises and
  surfaces). Type names are plain strings (a ``StrEnum`` member is one).
- An ``ActionSchema`` is a STRIPS-style operator with negative preconditions, ``Distinct``
  conditions, preconditions on derived predicates, add/delete effects (delete applied first,
  then add) and the *modes* the action switches on (data for the continuous layer).
- A ``Domain`` bundles the schemas (their order is the search's tie order), the axioms that
  define derived predicates, and optionally the declared types and predicates (then every use is
  checked against them).
- A ``SymbolicProblem`` is typed objects (an object may be declared under several types, e.g. a
  tool that is also movable), an initial set of basic facts and a conjunctive goal.
- ``ground_actions`` instantiates every schema over the objects; ``GroundAction`` is one
  instance, printed ``push_twist(left, bottle, grasp, right)``.

A symbolic state is a ``frozenset[Fact]`` of *basic* facts (closed world); its *closure*
(``Domain.closure``) adds the derived facts. Preconditions and goals are tested on the closure.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from .logic import (
    Atom,
    Axiom,
    Condition,
    Distinct,
    Fact,
    Literal,
    Predicate,
    Var,
    as_condition,
    check_name,
    condition_variables,
    derive,
    stratify,
)
from .modes import Mode, ModeKind, ModeTemplate

__all__ = [
    "ActionSchema",
    "Domain",
    "GroundAction",
    "Param",
    "SymbolicProblem",
    "ground_actions",
    "simulate",
]


@dataclass(frozen=True)
class Param:
    """A schema parameter ``name`` ranging over the objects of any of ``types`` (a union)."""

    name: str
    types: tuple[str, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"parameter name must be an identifier, got {self.name!r}")
        types = (self.types,) if isinstance(self.types, str) else tuple(self.types)
        if not types:
            raise ValueError(f"parameter {self.name} needs at least one type")
        types = tuple(
            dict.fromkeys(str(check_name(t, f"type of parameter {self.name}")) for t in types)
        )
        object.__setattr__(self, "types", types)

    @property
    def var(self) -> Var:
        """The variable that stands for this parameter in atoms and modes."""
        return Var(self.name)

    def __str__(self) -> str:
        return f"?{self.name}: {' | '.join(self.types)}"


@dataclass(frozen=True)
class ActionSchema:
    """An action template.

    ``pre`` items are ``Literal`` (an ``Atom`` is accepted as the positive literal) or
    ``Distinct``; ``add``/``delete`` are atoms over basic predicates; ``modes`` are the mode
    templates the action switches on; ``robot`` is the name of the parameter that is the acting
    robot arm, or ``None`` for actions no arm performs (e.g. the vise closing). Every variable
    must be a declared parameter (``ValueError`` names the schema and variable otherwise).
    """

    name: str
    params: tuple[Param, ...]
    pre: tuple[Condition, ...] = ()
    add: tuple[Atom, ...] = ()
    delete: tuple[Atom, ...] = ()
    modes: tuple[ModeTemplate, ...] = ()
    robot: str | None = None

    def __post_init__(self) -> None:
        check_name(self.name, "schema name")
        params = tuple(self.params)
        for p in params:
            if not isinstance(p, Param):
                raise TypeError(f"schema {self.name}: parameters must be Param, got {p!r}")
        names = [p.name for p in params]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"schema {self.name}: duplicate parameter(s) {', '.join(dup)}")
        pre = tuple(as_condition(c, f"schema {self.name} precondition") for c in self.pre)
        add, delete = tuple(self.add), tuple(self.delete)
        for a in add + delete:
            if not isinstance(a, Atom):
                raise TypeError(f"schema {self.name}: effects must be Atom, got {a!r}")
        modes = tuple(self.modes)
        for m in modes:
            if not isinstance(m, ModeTemplate):
                raise TypeError(f"schema {self.name}: modes must be ModeTemplate, got {m!r}")
        robot = self.robot.name if isinstance(self.robot, Var) else self.robot
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "pre", pre)
        object.__setattr__(self, "add", add)
        object.__setattr__(self, "delete", delete)
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "robot", robot)
        declared = set(names)
        used: list[tuple[str, Var]] = []
        used += [(f"precondition {c}", v) for c in pre for v in condition_variables(c)]
        used += [(f"effect {a}", v) for a in add + delete for v in a.variables]
        used += [(f"mode {m}", v) for m in modes for v in m.variables]
        for where, v in used:
            if v.name not in declared:
                raise ValueError(
                    f"schema {self.name}: {where} uses undeclared parameter {v} "
                    f"(parameters: {', '.join(names) or 'none'})"
                )
        if robot is not None and robot not in declared:
            raise ValueError(f"schema {self.name}: robot {robot!r} is not a declared parameter")

    def atoms(self) -> Iterable[Atom]:
        """Every atom of the schema (preconditions and effects)."""
        yield from (c.atom for c in self.pre if isinstance(c, Literal))
        yield from self.add
        yield from self.delete

    def __str__(self) -> str:
        return f"{self.name}({', '.join(str(p) for p in self.params)})"


@dataclass(frozen=True, order=True)
class GroundAction:
    """One instance of a schema: ``schema_name`` applied to the objects ``args`` (parameter order).

    Identity (equality, hash, order) is ``(schema_name, args)``; the other fields follow from it:
    ``binding`` maps parameter name -> object; ``pre`` are facts that must hold (derived ones
    included) and ``pre_not`` facts that must not; ``add``/``delete`` the basic facts the action
    makes true/false; ``modes`` the ground modes it switches on (read ``m.kind`` and
    ``m.arg(role)``); ``robot`` the acting arm's name or ``None``.
    """

    schema_name: str
    args: tuple[str, ...]
    binding: Mapping[str, str] = field(compare=False, repr=False)
    pre: tuple[Fact, ...] = field(compare=False, repr=False)
    pre_not: tuple[Fact, ...] = field(compare=False, repr=False)
    add: tuple[Fact, ...] = field(compare=False, repr=False)
    delete: tuple[Fact, ...] = field(compare=False, repr=False)
    modes: tuple[Mode, ...] = field(compare=False, repr=False)
    robot: str | None = field(compare=False, repr=False)
    _pre_set: frozenset[Fact] = field(init=False, compare=False, repr=False)
    _pre_not_set: frozenset[Fact] = field(init=False, compare=False, repr=False)
    _add_set: frozenset[Fact] = field(init=False, compare=False, repr=False)
    _delete_set: frozenset[Fact] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_pre_set", frozenset(self.pre))
        object.__setattr__(self, "_pre_not_set", frozenset(self.pre_not))
        object.__setattr__(self, "_add_set", frozenset(self.add))
        object.__setattr__(self, "_delete_set", frozenset(self.delete))

    def applicable(self, closure: frozenset[Fact]) -> bool:
        """Whether the preconditions hold in a state's closure (basic + derived facts)."""
        return self._pre_set <= closure and self._pre_not_set.isdisjoint(closure)

    def unmet(self, closure: frozenset[Fact]) -> tuple[str, ...]:
        """The preconditions that fail in ``closure``, printed (empty when applicable)."""
        missing = [str(f) for f in self.pre if f not in closure]
        present = [f"not {f}" for f in self.pre_not if f in closure]
        return tuple(missing + present)

    def apply(self, state: frozenset[Fact]) -> frozenset[Fact]:
        """The successor of a basic state: delete effects removed, then add effects added."""
        return (state - self._delete_set) | self._add_set

    def modes_of(self, kind: ModeKind) -> tuple[Mode, ...]:
        """The modes of the given ``ModeKind``."""
        return tuple(m for m in self.modes if m.kind is kind)

    def __str__(self) -> str:
        return f"{self.schema_name}({', '.join(self.args)})"

    def __repr__(self) -> str:
        return f"GroundAction({self})"


@dataclass(frozen=True)
class SymbolicProblem:
    """Typed objects, the initial basic facts and a conjunctive goal.

    ``objects`` maps a type name to the objects of that type; an object may appear under several
    types. The *declaration order* of objects (first appearance, iterating ``objects`` in order)
    is the search's tie order for arguments. ``ValueError`` if a fact of ``init`` or ``goal``
    names an undeclared object.
    """

    objects: Mapping[str, tuple[str, ...]] = field(hash=False)
    init: frozenset[Fact]
    goal: tuple[Fact, ...]

    def __post_init__(self) -> None:
        objects: dict[str, tuple[str, ...]] = {}
        for type_name, names in self.objects.items():
            check_name(type_name, "type name")
            if isinstance(names, str):
                raise TypeError(f"objects of type {type_name!r} must be a tuple of names")
            names = tuple(check_name(n, f"object of type {type_name!r}") for n in names)
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"type {type_name!r} declares {', '.join(dup)} twice")
            objects[str(type_name)] = names
        object.__setattr__(self, "objects", MappingProxyType(objects))
        object.__setattr__(self, "init", frozenset(self.init))
        object.__setattr__(self, "goal", tuple(self.goal))
        for f in (*self.init, *self.goal):
            if not isinstance(f, Fact):
                raise TypeError(f"initial and goal facts must be Fact, got {f!r}")
        known = set(self.object_order)
        for what, facts in (("initial", sorted(self.init)), ("goal", self.goal)):
            for f in facts:
                for a in f.args:
                    if a not in known:
                        raise ValueError(f"{what} fact {f} names unknown object {a!r}")

    @property
    def object_order(self) -> tuple[str, ...]:
        """All objects, each once, in declaration order."""
        return tuple(dict.fromkeys(n for names in self.objects.values() for n in names))

    def types_of(self, obj: str) -> tuple[str, ...]:
        """The types ``obj`` is declared under."""
        return tuple(t for t, names in self.objects.items() if obj in names)

    def objects_of(self, types: Iterable[str]) -> tuple[str, ...]:
        """Objects of any of ``types``, each once, in declaration order."""
        wanted = {n for t in types for n in self.objects.get(t, ())}
        return tuple(n for n in self.object_order if n in wanted)


@dataclass(frozen=True)
class Domain:
    """Action schemas (in search tie order), axioms of derived predicates, declared vocabulary.

    If ``types`` is non-empty, every parameter type and every problem type must be one of them;
    otherwise the known types are those the parameters use. If ``predicates`` is non-empty, every
    atom and fact must use a declared predicate with its arity. Derived predicates (axiom heads)
    may not appear in effects. ``ValueError`` names the offending value.
    """

    name: str
    schemas: tuple[ActionSchema, ...]
    axioms: tuple[Axiom, ...] = ()
    types: tuple[str, ...] = ()
    predicates: tuple[Predicate, ...] = ()
    _strata: tuple[tuple[Axiom, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        schemas, axioms = tuple(self.schemas), tuple(self.axioms)
        object.__setattr__(self, "schemas", schemas)
        object.__setattr__(self, "axioms", axioms)
        object.__setattr__(self, "types", tuple(str(t) for t in self.types))
        object.__setattr__(self, "predicates", tuple(self.predicates))
        names = [s.name for s in schemas]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"domain {self.name}: duplicate schema name(s) {', '.join(dup)}")
        if self.types:
            for s in schemas:
                for p in s.params:
                    for t in p.types:
                        if t not in self.types:
                            raise ValueError(
                                f"domain {self.name}: schema {s.name} parameter ?{p.name} has "
                                f"unknown type {t!r} (declared: {', '.join(self.types)})"
                            )
        arity: dict[str, int] = {p.name: p.arity for p in self.predicates}
        declared = bool(self.predicates)
        atoms = [(f"schema {s.name}", a) for s in schemas for a in s.atoms()]
        for ax in axioms:
            atoms.append((f"axiom {ax}", ax.head))
            atoms += [(f"axiom {ax}", c.atom) for c in ax.body if isinstance(c, Literal)]
        for where, a in atoms:
            n = arity.get(a.predicate)
            if n is None:
                if declared:
                    raise ValueError(
                        f"domain {self.name}: {where} uses unknown predicate {a.predicate!r}"
                    )
                arity[a.predicate] = len(a.args)
            elif n != len(a.args):
                raise ValueError(
                    f"domain {self.name}: {where}: {a.predicate} takes {n} arguments, "
                    f"got {len(a.args)}"
                )
        derived = self.derived_predicates
        for s in schemas:
            for a in s.add + s.delete:
                if a.predicate in derived:
                    raise ValueError(
                        f"domain {self.name}: schema {s.name} changes derived predicate "
                        f"{a.predicate!r} (derived facts follow from the axioms)"
                    )
        object.__setattr__(self, "_strata", stratify(axioms))

    @property
    def known_types(self) -> tuple[str, ...]:
        """Declared types, or (if none declared) the types the parameters use."""
        if self.types:
            return self.types
        return tuple(dict.fromkeys(t for s in self.schemas for p in s.params for t in p.types))

    @property
    def derived_predicates(self) -> frozenset[str]:
        """Names of the predicates defined by axioms."""
        return frozenset(ax.head.predicate for ax in self.axioms)

    @property
    def static_predicates(self) -> frozenset[str]:
        """Basic predicates no action changes (their truth is fixed by the initial state)."""
        changed = {a.predicate for s in self.schemas for a in s.add + s.delete}
        used = {a.predicate for s in self.schemas for a in s.atoms()}
        used |= {c.atom.predicate for ax in self.axioms for c in ax.body if isinstance(c, Literal)}
        used |= {p.name for p in self.predicates}
        return frozenset(used - changed - self.derived_predicates)

    def schema(self, name: str) -> ActionSchema:
        """The schema called ``name`` (``KeyError`` naming it if absent)."""
        for s in self.schemas:
            if s.name == name:
                return s
        raise KeyError(f"domain {self.name} has no schema {name!r}")

    def closure(self, state: frozenset[Fact]) -> frozenset[Fact]:
        """``state`` (basic facts) plus all facts derived by the axioms."""
        return derive(self._strata, state)

    def check_problem(self, problem: SymbolicProblem) -> None:
        """Raise ``ValueError`` naming the value if ``problem`` does not fit this domain.

        Checks: every object type is known; facts use declared predicates (if declared) with the
        right arity; the initial state asserts no derived fact.
        """
        known = self.known_types
        for t in problem.objects:
            if t not in known:
                raise ValueError(
                    f"problem declares objects of unknown type {t!r} for domain {self.name} "
                    f"(known types: {', '.join(known)})"
                )
        arity = {p.name: p.arity for p in self.predicates}
        derived = self.derived_predicates
        for what, facts in (("initial", sorted(problem.init)), ("goal", problem.goal)):
            for f in facts:
                if self.predicates:
                    if f.predicate not in arity:
                        raise ValueError(f"{what} fact {f} uses unknown predicate {f.predicate!r}")
                    if arity[f.predicate] != len(f.args):
                        raise ValueError(
                            f"{what} fact {f}: {f.predicate} takes {arity[f.predicate]} arguments"
                        )
                if what == "initial" and f.predicate in derived:
                    raise ValueError(f"initial fact {f} is derived: it follows from the axioms")


def _ground(schema: ActionSchema, args: tuple[str, ...]) -> GroundAction | None:
    """The ground action for ``args``, or ``None`` if a ``Distinct`` condition fails."""
    binding = dict(zip((p.name for p in schema.params), args, strict=True))
    pre: list[Fact] = []
    pre_not: list[Fact] = []
    for c in schema.pre:
        if isinstance(c, Distinct):
            if not c.holds(binding):
                return None
            continue
        (pre if c.positive else pre_not).append(c.atom.ground(binding))
    return GroundAction(
        schema_name=schema.name,
        args=args,
        binding=MappingProxyType(binding),
        pre=tuple(dict.fromkeys(pre)),
        pre_not=tuple(dict.fromkeys(pre_not)),
        add=tuple(dict.fromkeys(a.ground(binding) for a in schema.add)),
        delete=tuple(dict.fromkeys(a.ground(binding) for a in schema.delete)),
        modes=tuple(m.ground(binding) for m in schema.modes),
        robot=binding[schema.robot] if schema.robot is not None else None,
    )


def ground_actions(domain: Domain, problem: SymbolicProblem) -> tuple[GroundAction, ...]:
    """Every ground action that can ever apply, in search tie order.

    Order: schema declaration order, then the parameters' objects in declaration order (first
    parameter varying slowest). Instances that violate a ``Distinct`` condition or a
    precondition on a static predicate (false forever in this problem) are left out.
    """
    domain.check_problem(problem)
    static = domain.static_predicates
    out: list[GroundAction] = []
    for schema in domain.schemas:
        candidates = [problem.objects_of(p.types) for p in schema.params]
        for args in itertools.product(*candidates):
            ga = _ground(schema, tuple(args))
            if ga is None:
                continue
            if any(f.predicate in static and f not in problem.init for f in ga.pre):
                continue
            if any(f.predicate in static and f in problem.init for f in ga.pre_not):
                continue
            out.append(ga)
    return tuple(out)


def simulate(
    domain: Domain, problem: SymbolicProblem, skeleton: Sequence[GroundAction]
) -> tuple[frozenset[Fact], ...]:
    """The closures (basic + derived facts) of the states visited by ``skeleton``.

    Element 0 is the initial state, element k the state after the k-th action; the continuous
    layer reads e.g. what an object rests on during each phase. ``ValueError`` names the first
    action whose preconditions fail and the failing conditions.
    """
    state = problem.init
    closure = domain.closure(state)
    out = [closure]
    for k, action in enumerate(skeleton):
        if not action.applicable(closure):
            raise ValueError(
                f"action {k} {action} is not applicable: {', '.join(action.unmet(closure))}"
            )
        state = action.apply(state)
        closure = domain.closure(state)
        out.append(closure)
    return tuple(out)
