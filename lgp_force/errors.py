"""The errors of lgp-force's input contract, in one module.

Every door -- the command line, ``lgp_force.solve`` / ``enumerate_strategies``, a domain's
``problem(...)`` (and ``lgp_force.make_problem``), ``lgp_force.check_plan``, the replay
(``lgp_force.output.viz``) -- rejects bad input by raising an :class:`InputError` whose message
is ONE line naming the offending value (``seed=-1 must be a non-negative integer``). The
command line prints it as ``lgp-force: error: <message>`` and exits with status 2; an
:class:`InputError` raised *after* the input was accepted (while planning) is a bug and is
reported as one.

The subclasses say which kind of input was bad; catching :class:`InputError` catches them
all:

* :class:`ParameterError` -- a parameter key or value (``--set``, ``overrides``);
* :class:`ProblemError` -- a problem description (setting, removed elements, clutter, a
  name the domain's actions use that its data does not define);
* :class:`DomainError` -- a domain plug-in (unknown name, or not meeting the
  ``lgp_force.model.domain.Domain`` contract);
* :class:`PlanFormatError` -- a plan JSON (unreadable, mistyped, not a solved plan).

All are ``ValueError`` subclasses, so code that caught ``ValueError`` still does. This
module imports nothing (the independent checker uses it too).
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: the (one-line) message names the offending value."""

    def __init__(self, message: str = "", *args):
        super().__init__(" ".join(str(message).splitlines()), *args)


class ParameterError(InputError):
    """A parameter key is unknown or its value is out of range (message names both)."""


class ProblemError(InputError):
    """Bad problem description (unknown setting, removable element, unplaceable clutter, a
    name used by the domain's actions that its data lacks...)."""


class DomainError(InputError):
    """A domain plug-in cannot be found or does not meet the ``Domain`` contract."""


class PlanFormatError(InputError):
    """The plan file is not a structurally complete, well-typed plan (message names where)."""


__all__ = ["DomainError", "InputError", "ParameterError", "PlanFormatError", "ProblemError"]
