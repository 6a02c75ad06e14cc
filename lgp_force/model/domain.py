"""Domains as plug-ins: the ``Domain`` contract and how domains are found.

A domain is any importable object -- usually a package's module -- that meets the
:class:`Domain` protocol below, registered under the entry-point group ``lgp_force.domains``
of its distribution's metadata. In ``pyproject.toml``::

    [project.entry-points."lgp_force.domains"]
    button = "lgp_button"          # the entry point's name is the domain's name

After ``pip install`` (``-e`` for a working copy) the domain is known to the command line
(``lgp-force solve button``) and the API (``lgp_force.make_problem("button", ...)``), with
no edit of this package. The three shipped domains (``bottle``, ``nut``, ``cutting``) are
registered the same way by lgp-force's own ``pyproject.toml``.

The contract (checked by :func:`load_domain` on every load; a miss raises
``DomainError`` naming the domain, the entry point and what is missing or mistyped):

``NAME: str``
    The domain's name, equal to its entry point's name (``Problem.domain``, plan JSON).
``SETTINGS: tuple[str, ...]``
    Its named settings, at least one; the command line's default is the first (``solve``:
    ``fixturing`` when the domain has it, ``strategies``: ``push-twist`` when it has it).
``REMOVABLE: tuple[str, ...]``
    The scene elements ``without`` may remove (may be empty).
``MAX_DEPTH: int | Mapping[str, int]``
    The skeleton length its settings' strategies need (per setting, or one for all; each
    >= 1): ``lgp-force strategies`` enumerates to it, ``solve`` searches to at least it.
``problem(setting, *, without, overrides, seed, distractors) -> Problem``
    Builds a problem; built with ``lgp_force.model.problem.ProblemArgs`` it checks its
    arguments (``ProblemError`` / ``ParameterError``) and its names
    (``lgp_force.model.names``) like every shipped domain.
``default_params() -> ParamTable``
    Its parameters with units (``lgp-force params <name>``).

Nothing here keeps state between calls: the entry points are read on each lookup.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Protocol, runtime_checkable

from lgp_force.errors import DomainError

#: the entry-point group domains are registered under
ENTRY_POINT_GROUP = "lgp_force.domains"
#: ``problem``'s keyword-only arguments (the common arguments, ``ProblemArgs``)
PROBLEM_KEYWORDS = ("without", "overrides", "seed", "distractors")


@runtime_checkable
class Domain(Protocol):
    """The typed module interface a domain plug-in meets (module docstring)."""

    NAME: str
    SETTINGS: tuple[str, ...]
    REMOVABLE: tuple[str, ...]
    MAX_DEPTH: int | Mapping[str, int]

    def problem(self, setting: str, *, without=(), overrides=None, seed: int = 0,
                distractors: int = 0): ...

    def default_params(self): ...


def _entry_points():
    from importlib.metadata import entry_points

    seen: dict[str, list] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if all(e.value != ep.value for e in seen.get(ep.name, [])):
            seen.setdefault(ep.name, []).append(ep)
    return seen


def available_domains() -> tuple[str, ...]:
    """The names of the registered domains, sorted."""
    return tuple(sorted(_entry_points()))


def _names_tuple(value, what: str, *, nonempty: bool) -> str | None:
    if not isinstance(value, tuple) or not all(isinstance(v, str) and v for v in value):
        return f"{what} must be a tuple of non-empty strings, got {value!r}"
    if nonempty and not value:
        return f"{what} must name at least one"
    if len(set(value)) != len(value):
        return f"{what} names one twice: {value!r}"
    return None


def contract_errors(obj, name: str) -> list[str]:
    """What ``obj`` lacks of the ``Domain`` contract, as registered under ``name`` (empty:
    it meets it)."""
    missing = [a for a in ("NAME", "SETTINGS", "REMOVABLE", "MAX_DEPTH", "problem",
                           "default_params") if not hasattr(obj, a)]
    if missing:
        return [f"missing {', '.join(missing)}"]
    errs = []
    if obj.NAME != name:
        errs.append(f"NAME is {obj.NAME!r}, not its entry point's name {name!r}")
    for attr, nonempty in (("SETTINGS", True), ("REMOVABLE", False)):
        why = _names_tuple(getattr(obj, attr), attr, nonempty=nonempty)
        if why:
            errs.append(why)
    depth = obj.MAX_DEPTH
    if isinstance(depth, Mapping):
        settings = obj.SETTINGS if isinstance(obj.SETTINGS, tuple) else ()
        lacking = [s for s in settings if s not in depth]
        if lacking:
            errs.append(f"MAX_DEPTH has no depth for the setting(s) {', '.join(lacking)}")
        if not all(_depth_ok(v) for v in depth.values()):
            errs.append(f"MAX_DEPTH values must be integers >= 1, got {dict(depth)!r}")
    elif not _depth_ok(depth):
        errs.append(f"MAX_DEPTH must be an integer >= 1 or a mapping setting -> depth, got "
                    f"{depth!r}")
    for fn in ("problem", "default_params"):
        if not callable(getattr(obj, fn)):
            errs.append(f"{fn} is not callable")
    if callable(obj.problem):
        why = _problem_signature_error(obj.problem)
        if why:
            errs.append(why)
    return errs


def _depth_ok(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def _problem_signature_error(fn: Callable) -> str | None:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None  # a builtin or C callable: taken as is
    params = sig.parameters.values()
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    names = {p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    lacking = [k for k in PROBLEM_KEYWORDS if k not in names]
    if lacking:
        return f"problem() takes no keyword argument {', '.join(lacking)}"
    return None


def load_domain(name) -> Domain:
    """The domain registered as ``name``, checked against the ``Domain`` contract.

    ``DomainError`` (an ``InputError``) for an unknown name (listing the registered ones),
    a name registered twice, an entry point that does not import, or an object that does
    not meet the contract (naming what is missing)."""
    eps = _entry_points()
    if not eps:
        raise DomainError(f"no domains are registered under the entry-point group "
                          f"{ENTRY_POINT_GROUP!r}: install lgp-force (pip install -e .) so its "
                          "entry points are registered")
    if not isinstance(name, str) or name not in eps:
        raise DomainError(f"unknown domain {name!r}; available: {', '.join(sorted(eps))}")
    if len(eps[name]) > 1:
        values = ", ".join(e.value for e in eps[name])
        raise DomainError(f"domain {name!r} is registered twice ({values}); uninstall one "
                          "of them")
    ep = eps[name][0]
    try:
        obj = ep.load()
    except Exception as exc:  # the plug-in's own import failed: name it, one line
        raise DomainError(f"domain {name!r} (entry point {ep.value!r}) cannot be loaded: "
                          f"{type(exc).__name__}: {exc}") from exc
    errs = contract_errors(obj, name)
    if errs:
        raise DomainError(f"domain {name!r} (entry point {ep.value!r}) does not meet the "
                          f"Domain contract (lgp_force.model.domain): {'; '.join(errs)}")
    return obj


def depth_of(domain: Domain, setting: str) -> int:
    """The skeleton length the domain's ``setting`` needs (``MAX_DEPTH``)."""
    d = domain.MAX_DEPTH
    return int(d[setting]) if isinstance(d, Mapping) else int(d)


def default_setting(domain: Domain, preferred: str | None = None) -> str:
    """``preferred`` when the domain has that setting, else its first."""
    return preferred if preferred in domain.SETTINGS else domain.SETTINGS[0]


def make_problem(domain: str, setting: str | None = None, *, without=(), overrides=None,
                 seed: int = 0, distractors: int = 0):
    """The problem of the registered domain ``domain`` in ``setting`` (default: its first
    setting) -- the API door that matches ``lgp-force solve DOMAIN --setting SETTING``.

    >>> import lgp_force
    >>> p = lgp_force.make_problem("bottle", "fixturing", without="second_arm", seed=3)
    >>> [r.name for r in p.scene.robots]
    ['left']
    """
    d = load_domain(domain)
    return d.problem(default_setting(d) if setting is None else setting, without=without,
                     overrides=overrides, seed=seed, distractors=distractors)


__all__ = ["ENTRY_POINT_GROUP", "Domain", "available_domains", "contract_errors",
           "default_setting", "depth_of", "load_domain", "make_problem"]
