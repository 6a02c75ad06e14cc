"""Discrete (task-planning) layer of lgp-force: typed facts, action schemas, skeleton search.

Pure Python standard library (imports no casadi, pinocchio, coal or numpy). The pieces:

- ``logic``: ``Var``, ``Predicate``, ``Atom``, ``Fact``, ``Literal``/``Not``, ``Distinct``,
  ``Axiom`` (derived predicates, stratified).
- ``modes``: ``ModeKind`` (with ordered role names), ``ModeTemplate``, ``Mode`` -- the geometric
  and force regimes an action switches on, as data for the continuous layer.
- ``schema``: ``Param``, ``ActionSchema``, ``GroundAction``, ``Domain``, ``SymbolicProblem``,
  ``ground_actions``, ``simulate``.
- ``search``: ``SkeletonTree`` (breadth-first, deterministic, sound ``label_infeasible``
  pruning), ``SearchStats``, ``enumerate_skeletons``.
"""

from .logic import Atom, Axiom, Condition, Distinct, Fact, Literal, Not, Predicate, Term, Var
from .modes import Mode, ModeKind, ModeTemplate
from .schema import (
    ActionSchema,
    Domain,
    GroundAction,
    Param,
    SymbolicProblem,
    ground_actions,
    simulate,
)
from .search import SearchStats, Skeleton, SkeletonTree, enumerate_skeletons, format_skeleton

__all__ = [
    "ActionSchema",
    "Atom",
    "Axiom",
    "Condition",
    "Distinct",
    "Domain",
    "Fact",
    "GroundAction",
    "Literal",
    "Mode",
    "ModeKind",
    "ModeTemplate",
    "Not",
    "Param",
    "Predicate",
    "SearchStats",
    "Skeleton",
    "SkeletonTree",
    "SymbolicProblem",
    "Term",
    "Var",
    "enumerate_skeletons",
    "format_skeleton",
    "ground_actions",
    "simulate",
]
