"""Breadth-first skeleton tree search with sound pruning of infeasible prefixes.

A *skeleton* is a sequence of ground actions that is applicable from the initial state and
reaches a state whose closure satisfies the goal. The tree's nodes are action prefixes; a node's
children are the applicable ground actions in tie order (schema declaration order, then argument
order by object declaration order).

Search rules:

- Breadth-first: skeletons are yielded in order of length, ties in the tree's stable order.
  The same domain and problem always give the same sequence.
- A goal node is yielded and not expanded (a skeleton is never the prefix of another).
- A child whose basic state already occurs on its path (including the initial state) is not
  generated: such a path only undoes itself (``open_vise`` after ``close_vise``).
- ``max_depth`` bounds the skeleton length; the empty skeleton is yielded if the initial state
  already satisfies the goal.

Pruning (rai's ``labelInfeasible``). The continuous layer builds one NLP per skeleton, and the NLP
of a prefix -- its phases' mode constraints, kinematics, collisions and wrench stability up to
the prefix's last keyframe -- is a *subset* of the constraints of the NLP of every extension of
that prefix (an extension only appends phases; it never removes or relaxes a constraint of an
earlier phase). Hence if a prefix's NLP is infeasible, so is the NLP of every skeleton that
extends it, and ``label_infeasible(prefix)`` may soundly remove the whole subtree: no skeleton
equal to or extending a labelled prefix is yielded afterwards. Labels are checked lazily, when a
node is taken from the queue (before it is yielded or expanded), so a label given while the
generator is suspended affects everything it yields next. Nothing else is removed.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from .logic import Fact
from .schema import Domain, GroundAction, SymbolicProblem, ground_actions

__all__ = ["Skeleton", "SearchStats", "SkeletonTree", "enumerate_skeletons", "format_skeleton"]

Skeleton = tuple[GroundAction, ...]
"""An action sequence from the initial state to the goal."""


def format_skeleton(skeleton: Iterable[GroundAction]) -> str:
    """``pick(left, bottle, table); place(left, bottle, red_mat); ...``."""
    return "; ".join(str(a) for a in skeleton)


@dataclass(frozen=True)
class SearchStats:
    """Counters of a ``SkeletonTree``, accumulated over all its ``iter_skeletons`` calls.

    ``nodes_expanded``: non-goal nodes whose children were generated. ``nodes_generated``: nodes
    put in the queue. ``skeletons_yielded``: skeletons handed out. ``pruned``: queued nodes
    discarded because they equal or extend a prefix labelled infeasible (each removes its whole,
    never generated, subtree). ``repeated_states``: children not generated because their state
    already occurs on their path.
    """

    nodes_expanded: int = 0
    nodes_generated: int = 0
    skeletons_yielded: int = 0
    pruned: int = 0
    repeated_states: int = 0


class SkeletonTree:
    """The tree of action prefixes of a symbolic problem, searched breadth-first to ``max_depth``.

    ``iter_skeletons()`` yields skeletons lazily; ``label_infeasible(prefix)`` records a prefix
    whose NLP was found infeasible, which removes every skeleton equal to or extending it from
    what is yielded afterwards (see the module docstring for why this is sound).
    """

    def __init__(self, domain: Domain, problem: SymbolicProblem, *, max_depth: int) -> None:
        if not isinstance(max_depth, int) or isinstance(max_depth, bool) or max_depth < 0:
            raise ValueError(f"max_depth must be an int >= 0, got {max_depth!r}")
        self._domain = domain
        self._problem = problem
        self._max_depth = max_depth
        self._actions = ground_actions(domain, problem)
        self._action_set = frozenset(self._actions)
        self._goal = frozenset(problem.goal)
        # Interned states: id -> basic state, closure, goal flag, successors (filled lazily).
        self._state_ids: dict[frozenset[Fact], int] = {}
        self._states: list[frozenset[Fact]] = []
        self._closures: list[frozenset[Fact]] = []
        self._is_goal: list[bool] = []
        self._successors: dict[int, tuple[tuple[GroundAction, int], ...]] = {}
        self._root = self._intern(problem.init)
        self._infeasible: set[Skeleton] = set()
        self._infeasible_lengths: set[int] = set()
        self._counts = dict.fromkeys(SearchStats.__dataclass_fields__, 0)

    @property
    def domain(self) -> Domain:
        """The domain searched."""
        return self._domain

    @property
    def problem(self) -> SymbolicProblem:
        """The problem searched."""
        return self._problem

    @property
    def max_depth(self) -> int:
        """The longest skeleton length considered."""
        return self._max_depth

    @property
    def ground_actions(self) -> tuple[GroundAction, ...]:
        """All ground actions that can ever apply, in tie order."""
        return self._actions

    @property
    def infeasible_prefixes(self) -> frozenset[Skeleton]:
        """The prefixes labelled infeasible so far."""
        return frozenset(self._infeasible)

    @property
    def stats(self) -> SearchStats:
        """A snapshot of the search counters."""
        return SearchStats(**self._counts)

    def label_infeasible(self, prefix: Iterable[GroundAction]) -> None:
        """Record ``prefix`` as infeasible: no skeleton equal to or extending it is yielded later.

        ``TypeError`` if an element is not a ``GroundAction``; ``ValueError`` for the empty prefix
        or an action that is not a ground action of this problem.
        """
        prefix = tuple(prefix)
        if not prefix:
            raise ValueError("the empty prefix cannot be labelled infeasible")
        for a in prefix:
            if not isinstance(a, GroundAction):
                raise TypeError(f"a prefix is a sequence of GroundAction, got {a!r}")
            if a not in self._action_set:
                raise ValueError(f"{a} is not a ground action of this problem")
        self._infeasible.add(prefix)
        self._infeasible_lengths.add(len(prefix))

    def is_pruned(self, prefix: Iterable[GroundAction]) -> bool:
        """Whether ``prefix`` equals or extends a prefix labelled infeasible."""
        prefix = tuple(prefix)
        return any(
            k <= len(prefix) and prefix[:k] in self._infeasible for k in self._infeasible_lengths
        )

    def iter_skeletons(self) -> Iterator[Skeleton]:
        """Yield the skeletons of length <= ``max_depth`` breadth-first (see module docstring)."""
        counts = self._counts
        queue: deque[tuple[Skeleton, tuple[int, ...]]] = deque([((), (self._root,))])
        while queue:
            prefix, path = queue.popleft()
            if self._infeasible and self.is_pruned(prefix):
                counts["pruned"] += 1
                continue
            sid = path[-1]
            if self._is_goal[sid]:
                counts["skeletons_yielded"] += 1
                yield prefix
                continue
            depth = len(prefix)
            if depth >= self._max_depth:
                continue
            counts["nodes_expanded"] += 1
            last_level = depth + 1 == self._max_depth
            for action, nid in self._children(sid):
                if nid in path:
                    counts["repeated_states"] += 1
                    continue
                if last_level and not self._is_goal[nid]:
                    continue  # could neither be yielded nor expanded
                counts["nodes_generated"] += 1
                queue.append((prefix + (action,), path + (nid,)))

    def _intern(self, state: frozenset[Fact]) -> int:
        sid = self._state_ids.get(state)
        if sid is None:
            sid = len(self._states)
            self._state_ids[state] = sid
            closure = self._domain.closure(state)
            self._states.append(state)
            self._closures.append(closure)
            self._is_goal.append(self._goal <= closure)
        return sid

    def _children(self, sid: int) -> tuple[tuple[GroundAction, int], ...]:
        children = self._successors.get(sid)
        if children is None:
            state, closure = self._states[sid], self._closures[sid]
            children = tuple(
                (a, self._intern(a.apply(state))) for a in self._actions if a.applicable(closure)
            )
            self._successors[sid] = children
        return children


def enumerate_skeletons(domain: Domain, problem: SymbolicProblem, max_depth: int) -> list[Skeleton]:
    """All skeletons of length <= ``max_depth``, in the search's breadth-first order."""
    return list(SkeletonTree(domain, problem, max_depth=max_depth).iter_skeletons())
