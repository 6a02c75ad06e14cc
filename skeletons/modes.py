"""Modes: the geometric / force regimes an action switches on, as data.

The discrete layer only *names* modes; the continuous layer (the skeleton -> NLP translator) is
the only place that knows how a mode becomes constraints. Each ``ModeKind`` has an ordered tuple
of role names; a ground ``Mode`` carries one object per role, read with ``mode.arg("fixture")``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType

from .logic import Term, Var, check_term, ground_term

__all__ = ["Mode", "ModeKind", "ModeTemplate"]


class ModeKind(Enum):
    """The kinds of mode, each with its ordered role names (``ModeKind.X.roles``).

    - ``GRASP(arm, obj)``: the arm takes the object in hand to carry it (the object moves with it).
    - ``GRASP_AS(arm, obj, grasp)``: as ``GRASP``, with the object's grasp named ``grasp``
      (one of several the domain offers for it, e.g. a knife's top or side grasp).
    - ``PLACE_ON(arm, obj, surface)``: the object is put down on a region of the surface and
      released (stable resting contact).
    - ``PLACE_IN_VISE(arm, obj, vise)``: the object is put between the open vise jaws and released.
    - ``CLOSE_VISE(vise, obj)``: the jaws close on the object (it becomes fixed to the vise).
    - ``OPEN_VISE(vise, obj)``: the jaws open (the object rests in the vise, no longer clamped).
    - ``HOLD(arm, obj)``: the arm grasps the object where it stands, as a fixture; the object
      does not move.
    - ``EXERT_WRENCH(arm, obj, contact, fixture)``: the hand applies a wrench (push-and-twist) on
      the object through a ``contact`` patch (``grasp``, ``fingertips`` or ``palm``) while the
      ``fixture`` (another arm, a closed vise or a supporting surface) resists it.
    - ``TOOL_WRENCH(arm, tool, obj, fixture)``: as ``EXERT_WRENCH`` but applied through a tool
      held in the hand.
    """

    GRASP = ("grasp", ("arm", "obj"))
    GRASP_AS = ("grasp_as", ("arm", "obj", "grasp"))
    PLACE_ON = ("place_on", ("arm", "obj", "surface"))
    PLACE_IN_VISE = ("place_in_vise", ("arm", "obj", "vise"))
    CLOSE_VISE = ("close_vise", ("vise", "obj"))
    OPEN_VISE = ("open_vise", ("vise", "obj"))
    HOLD = ("hold", ("arm", "obj"))
    EXERT_WRENCH = ("exert_wrench", ("arm", "obj", "contact", "fixture"))
    TOOL_WRENCH = ("tool_wrench", ("arm", "tool", "obj", "fixture"))

    def __init__(self, label: str, roles: tuple[str, ...]) -> None:
        self.label = label
        self.roles = roles

    def role_index(self, role: str) -> int:
        """Position of ``role`` in ``roles``; ``KeyError`` naming the role and kind if absent."""
        try:
            return self.roles.index(role)
        except ValueError:
            raise KeyError(
                f"mode {self.name} has no role {role!r} (roles: {', '.join(self.roles)})"
            ) from None


def _check_arity(kind: ModeKind, n: int) -> None:
    if not isinstance(kind, ModeKind):
        raise TypeError(f"mode kind must be a ModeKind, got {kind!r}")
    if n != len(kind.roles):
        raise ValueError(
            f"mode {kind.name} takes {len(kind.roles)} arguments ({', '.join(kind.roles)}), got {n}"
        )


@dataclass(frozen=True)
class ModeTemplate:
    """A mode of an action schema: ``kind`` and one term (variable or constant) per role."""

    kind: ModeKind
    args: tuple[Term, ...]

    def __post_init__(self) -> None:
        args = tuple(check_term(t, f"argument of mode {self.kind}") for t in self.args)
        _check_arity(self.kind, len(args))
        object.__setattr__(self, "args", args)

    @property
    def variables(self) -> tuple[Var, ...]:
        """The distinct variables among the arguments."""
        return tuple(dict.fromkeys(t for t in self.args if isinstance(t, Var)))

    def ground(self, binding: Mapping[str, str]) -> Mode:
        """The ground mode under ``binding`` (parameter name -> object)."""
        return Mode(self.kind, tuple(ground_term(t, binding) for t in self.args))

    def __str__(self) -> str:
        return f"{self.kind.name}({', '.join(str(t) for t in self.args)})"


@dataclass(frozen=True)
class Mode:
    """A ground mode: ``kind`` and one object name per role (in ``kind.roles`` order)."""

    kind: ModeKind
    args: tuple[str, ...]

    def __post_init__(self) -> None:
        args = tuple(self.args)
        _check_arity(self.kind, len(args))
        for a in args:
            if not isinstance(a, str) or isinstance(a, Var):
                raise ValueError(f"mode {self.kind.name} argument {a!r} is not an object name")
        object.__setattr__(self, "args", args)

    def arg(self, role: str) -> str:
        """The object playing ``role`` (one of ``kind.roles``), e.g. ``mode.arg("fixture")``."""
        return self.args[self.kind.role_index(role)]

    @property
    def by_role(self) -> Mapping[str, str]:
        """Read-only mapping role -> object."""
        return MappingProxyType(dict(zip(self.kind.roles, self.args, strict=True)))

    def __str__(self) -> str:
        pairs = ", ".join(f"{r}={a}" for r, a in zip(self.kind.roles, self.args, strict=True))
        return f"{self.kind.name}({pairs})"
