"""Typed first-order vocabulary of the discrete layer: variables, predicates, facts, axioms.

A *fact* is a ground atom such as ``On(bottle, table)``: it is true in a symbolic state exactly
when it is a member of that state's fact set (closed-world assumption). An *atom* is a fact
template whose arguments may be variables (``Var("o")``, printed ``?o``) or constants (object
names). A *literal* is an atom or its negation; a ``Distinct`` condition states that two terms
denote different objects. *Axioms* (derived predicates) define facts that are never asserted
by an action but computed from the basic facts of each state, e.g. ``Fixtured(?o, ?f)``.

Variables are a separate type (never a string beginning with ``?``), so no code in this package
decides anything by looking inside a string.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

__all__ = [
    "Atom",
    "Axiom",
    "Condition",
    "Distinct",
    "Fact",
    "Literal",
    "Not",
    "Predicate",
    "Term",
    "Var",
    "derive",
    "stratify",
]


def check_name(value: object, what: str) -> str:
    """Return ``value`` if it is a usable name (non-empty str, not ``?``-prefixed), else raise."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"{what} must be a non-empty string, got {value!r}")
    if value.startswith("?"):
        raise ValueError(
            f"{what} {value!r} looks like a variable: write variables as Var({value[1:]!r}), "
            "constants as plain object names"
        )
    return str(value)


@dataclass(frozen=True, order=True)
class Var:
    """A variable of an atom template; ``name`` is the schema parameter it stands for."""

    name: str

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"variable name must be an identifier, got {self.name!r}")

    def __str__(self) -> str:
        return f"?{self.name}"


Term = Var | str
"""An argument of an atom template: a variable or a constant (an object name)."""


def check_term(term: object, what: str) -> Term:
    if isinstance(term, Var):
        return term
    return check_name(term, what)


@dataclass(frozen=True, order=True)
class Fact:
    """A ground atom: ``predicate`` applied to object names ``args``, e.g. ``On(bottle, table)``."""

    predicate: str
    args: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_name(self.predicate, "predicate name")
        args = tuple(self.args)
        for arg in args:
            if isinstance(arg, Var):
                raise ValueError(f"fact {self.predicate} has variable {arg}: facts are ground")
            check_name(arg, f"argument of fact {self.predicate}")
        object.__setattr__(self, "args", args)

    def __str__(self) -> str:
        return f"{self.predicate}({', '.join(self.args)})"


@dataclass(frozen=True, order=True)
class Atom:
    """An atom template: ``predicate`` applied to terms (variables or constants)."""

    predicate: str
    args: tuple[Term, ...] = ()

    def __post_init__(self) -> None:
        check_name(self.predicate, "predicate name")
        args = tuple(check_term(t, f"argument of atom {self.predicate}") for t in self.args)
        object.__setattr__(self, "args", args)

    @property
    def variables(self) -> tuple[Var, ...]:
        """The distinct variables of the atom, in order of first occurrence."""
        return tuple(dict.fromkeys(t for t in self.args if isinstance(t, Var)))

    def ground(self, binding: Mapping[str, str]) -> Fact:
        """The fact obtained by replacing each variable ``Var(p)`` by ``binding[p]``."""
        return Fact(self.predicate, tuple(ground_term(t, binding) for t in self.args))

    def __str__(self) -> str:
        return f"{self.predicate}({', '.join(str(t) for t in self.args)})"


def ground_term(term: Term, binding: Mapping[str, str]) -> str:
    if isinstance(term, Var):
        try:
            return binding[term.name]
        except KeyError:
            raise ValueError(f"variable {term} is not bound") from None
    return term


@dataclass(frozen=True)
class Predicate:
    """A predicate symbol with a fixed number of arguments; call it to build atoms or facts.

    ``ON = Predicate("On", 2)``; ``ON(Var("o"), Var("s"))`` is an atom template and
    ``ON.fact("bottle", "table")`` the fact ``On(bottle, table)``.
    """

    name: str
    arity: int

    def __post_init__(self) -> None:
        check_name(self.name, "predicate name")
        if not isinstance(self.arity, int) or isinstance(self.arity, bool) or self.arity < 0:
            raise ValueError(f"arity of predicate {self.name} must be an int >= 0")

    def __call__(self, *terms: Term) -> Atom:
        self._check_arity(len(terms))
        return Atom(self.name, terms)

    def fact(self, *objects: str) -> Fact:
        """The ground fact ``name(objects...)``."""
        self._check_arity(len(objects))
        return Fact(self.name, objects)

    def _check_arity(self, n: int) -> None:
        if n != self.arity:
            raise ValueError(f"predicate {self.name} takes {self.arity} arguments, got {n}")

    def __str__(self) -> str:
        return f"{self.name}/{self.arity}"


@dataclass(frozen=True)
class Literal:
    """An atom (``positive=True``) or its negation (holds when the fact is absent)."""

    atom: Atom
    positive: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.atom, Atom):
            raise TypeError(f"a literal wraps an Atom, got {self.atom!r}")

    def __str__(self) -> str:
        return str(self.atom) if self.positive else f"not {self.atom}"


def Not(atom: Atom) -> Literal:
    """The negated literal ``not atom``."""
    return Literal(atom, positive=False)


@dataclass(frozen=True)
class Distinct:
    """The condition that two terms denote different objects (``?f != ?a``)."""

    left: Term
    right: Term

    def __post_init__(self) -> None:
        object.__setattr__(self, "left", check_term(self.left, "argument of Distinct"))
        object.__setattr__(self, "right", check_term(self.right, "argument of Distinct"))

    @property
    def variables(self) -> tuple[Var, ...]:
        """The distinct variables among the two terms."""
        return tuple(dict.fromkeys(t for t in (self.left, self.right) if isinstance(t, Var)))

    def holds(self, binding: Mapping[str, str]) -> bool:
        """Whether the two terms denote different objects under ``binding``."""
        return ground_term(self.left, binding) != ground_term(self.right, binding)

    def __str__(self) -> str:
        return f"{self.left} != {self.right}"


Condition = Literal | Distinct
"""A precondition or an axiom body element."""


def as_condition(item: object, where: str) -> Condition:
    """Normalise a precondition item: a bare ``Atom`` means the positive literal."""
    if isinstance(item, Atom):
        return Literal(item)
    if isinstance(item, (Literal, Distinct)):
        return item
    raise TypeError(f"{where}: expected an Atom, Literal or Distinct, got {item!r}")


def condition_variables(cond: Condition) -> tuple[Var, ...]:
    """The variables a condition mentions."""
    return cond.atom.variables if isinstance(cond, Literal) else cond.variables


@dataclass(frozen=True)
class Axiom:
    """A rule of a derived predicate: ``head`` holds for every binding that satisfies ``body``.

    Body variables that do not occur in the head are existential (``Carried(?o) :- Holding(?a, ?o)``
    reads "some arm holds ?o"). Several axioms may share a head predicate (their union defines it).
    Rules must be *safe*: every variable of the head, of a negated literal and of a ``Distinct``
    occurs in a positive body literal. Negation is allowed on basic predicates and on derived
    predicates of a lower stratum (``stratify`` checks there is no recursion).
    """

    head: Atom
    body: tuple[Condition, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.head, Atom):
            raise TypeError(f"axiom head must be an Atom, got {self.head!r}")
        body = tuple(as_condition(c, f"axiom {self.head}") for c in self.body)
        object.__setattr__(self, "body", body)
        positives = [c for c in body if isinstance(c, Literal) and c.positive]
        if not positives:
            raise ValueError(f"axiom {self.head} needs at least one positive body literal")
        bound = {v for c in positives for v in c.atom.variables}
        needed = list(self.head.variables)
        for c in body:
            if not (isinstance(c, Literal) and c.positive):
                needed.extend(condition_variables(c))
        for v in needed:
            if v not in bound:
                raise ValueError(
                    f"axiom {self}: variable {v} does not occur in a positive body literal"
                )

    def __str__(self) -> str:
        return f"{self.head} :- {', '.join(str(c) for c in self.body)}"

    def matches(self, index: Mapping[str, frozenset[Fact] | set[Fact]]) -> Iterator[Fact]:
        """Head facts of every satisfying binding; ``index`` maps a predicate to its true facts."""
        positives = [c.atom for c in self.body if isinstance(c, Literal) and c.positive]
        others = [c for c in self.body if not (isinstance(c, Literal) and c.positive)]
        for binding in _join(positives, index, {}):
            if all(_condition_holds(c, binding, index) for c in others):
                yield self.head.ground(binding)


def _unify(atom: Atom, fact: Fact, binding: dict[str, str]) -> dict[str, str] | None:
    if len(atom.args) != len(fact.args):
        return None
    out = dict(binding)
    for term, value in zip(atom.args, fact.args, strict=True):
        if isinstance(term, Var):
            bound = out.setdefault(term.name, value)
            if bound != value:
                return None
        elif term != value:
            return None
    return out


def _join(
    atoms: list[Atom], index: Mapping[str, frozenset[Fact] | set[Fact]], binding: dict[str, str]
) -> Iterator[dict[str, str]]:
    if not atoms:
        yield binding
        return
    first, rest = atoms[0], atoms[1:]
    for fact in index.get(first.predicate, ()):
        extended = _unify(first, fact, binding)
        if extended is not None:
            yield from _join(rest, index, extended)


def _condition_holds(
    cond: Condition, binding: Mapping[str, str], index: Mapping[str, frozenset[Fact] | set[Fact]]
) -> bool:
    if isinstance(cond, Distinct):
        return cond.holds(binding)
    fact = cond.atom.ground(binding)
    return (fact in index.get(fact.predicate, ())) == cond.positive


def stratify(axioms: Iterable[Axiom]) -> tuple[tuple[Axiom, ...], ...]:
    """Group axioms into strata so that each stratum only reads predicates of earlier ones.

    Returns the strata in evaluation order (stable: declaration order of the head predicates).
    Raises ``ValueError`` naming the predicates if the derived predicates depend on each other
    recursively (not needed by any domain, so not supported).
    """
    axioms = tuple(axioms)
    by_head: dict[str, list[Axiom]] = {}
    for ax in axioms:
        by_head.setdefault(ax.head.predicate, []).append(ax)
    deps: dict[str, set[str]] = {
        head: {
            c.atom.predicate
            for ax in rules
            for c in ax.body
            if isinstance(c, Literal) and c.atom.predicate in by_head
        }
        for head, rules in by_head.items()
    }
    order: list[str] = []
    done: set[str] = set()
    remaining = list(by_head)
    while remaining:
        ready = [h for h in remaining if deps[h] <= done]
        if not ready:
            raise ValueError(
                "recursive derived predicates are not supported: " + ", ".join(sorted(remaining))
            )
        for h in ready:
            order.append(h)
            done.add(h)
        remaining = [h for h in remaining if h not in done]
    return tuple(tuple(by_head[h]) for h in order)


def derive(strata: tuple[tuple[Axiom, ...], ...], facts: frozenset[Fact]) -> frozenset[Fact]:
    """The closure of a state: its basic ``facts`` plus every fact the axioms derive."""
    if not strata:
        return facts
    index: dict[str, set[Fact]] = defaultdict(set)
    for fact in facts:
        index[fact.predicate].add(fact)
    derived: set[Fact] = set()
    for stratum in strata:
        new = {f for ax in stratum for f in ax.matches(index)}
        for fact in new:
            index[fact.predicate].add(fact)
        derived |= new
    return facts | derived
