"""The checks behind lgp-force's input contract, shared by the command line and the API.

Each function takes a value as the user gave it (a Python value through the API, the
parsed option through the CLI) and the name to show (``seed`` or ``--seed``), and returns
the value in its canonical type, or raises :class:`~lgp_force.errors.InputError` with one
line naming the value (``--seed=-3 must be a non-negative integer``). ``bool`` is never
taken for a number, NaN and infinities never for a finite one.

Units: seconds for time limits, radians for joint steps.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable, Mapping

from lgp_force.errors import InputError

#: largest joint step of the plan checker's collision sampling [rad]: half a turn. A step
#: of the motions' waypoint spacing (0.2 rad) or more already checks little beyond the
#: waypoints (which a test does on purpose with 2 rad); one beyond half a turn is a units
#: mistake (``--step 10``: degrees?) that would silently check nothing between them
STEP_RAD_MAX = math.pi


def shown(value) -> str:
    """A value on one line as the user gave it: strings that print as themselves plain,
    others (control characters, line breaks) as ``repr``; numbers with ``:g``."""
    if isinstance(value, str):
        return value if value.isprintable() else repr(value)
    if isinstance(value, float):
        return f"{value:g}"
    return " ".join(repr(value).splitlines())


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _typed(value) -> str:
    """``name=value`` text for a value of the wrong type (strings quoted)."""
    return repr(value) if isinstance(value, str) else shown(value)


def non_negative_int(value, name: str) -> int:
    """An integer >= 0 (a seed, a number of distractor boxes)."""
    if not _is_int(value) or value < 0:
        raise InputError(f"{name}={_typed(value)} must be a non-negative integer")
    return int(value)


def at_least_one(value, name: str) -> int:
    """An integer >= 1 (a skeleton depth, a number of plans or samples)."""
    if not _is_int(value):
        raise InputError(f"{name}={_typed(value)} must be an integer >= 1")
    if value < 1:
        raise InputError(f"{name}={value} must be >= 1")
    return int(value)


def time_limit(value, name: str, *, zero: bool = False) -> float:
    """A wall-clock budget [s]: a finite number > 0 (``zero``: >= 0, the API's, where a
    budget of 0 asks for the typed ``TIMEOUT`` plan at once; on the command line a 0 is
    taken for a mistake)."""
    if not _is_real(value) or not math.isfinite(value):
        raise InputError(f"{name}={_typed(value)} must be a finite number "
                         f"{'>= 0' if zero else '> 0'} s")
    if value < 0 or (value == 0 and not zero):
        raise InputError(f"{name}={value:g} must be {'>= 0' if zero else '> 0'} s")
    return float(value)


def probability(value, name: str) -> float:
    """A required success probability, strictly between 0 and 1."""
    if not _is_real(value) or not (math.isfinite(value) and 0.0 < value < 1.0):
        raise InputError(f"{name}={_typed(value)} must lie strictly between 0 and 1")
    return float(value)


def step_rad(value, name: str) -> float:
    """The checker's largest joint step between collision samples, in (0, STEP_RAD_MAX]."""
    if not _is_real(value) or not (math.isfinite(value) and 0.0 < value <= STEP_RAD_MAX):
        raise InputError(f"{name}={_typed(value)} must be in (0, pi] rad (a joint step, "
                         "in radians: the default 0.02 samples every segment densely)")
    return float(value)


def positive_finite(value, name: str) -> float:
    """A finite number > 0 (a replay speed)."""
    if not _is_real(value) or not (math.isfinite(value) and value > 0):
        raise InputError(f"{name}={_typed(value)} must be a finite number > 0")
    return float(value)


def flag(value, name: str) -> bool:
    """True or False (numpy's bools too)."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise InputError(f"{name}={_typed(value)} must be True or False")


def choice(value, name: str, options: Iterable[str], *, what: str = "") -> str:
    """One of ``options`` (the message lists them)."""
    options = tuple(options)
    if not isinstance(value, str) or value not in options:
        raise InputError(f"unknown {what or name} {_typed(value)}; choose one of "
                         f"{', '.join(options)}")
    return value


def names(value, name: str) -> tuple[str, ...]:
    """Names given as one comma-separated string (``"second_arm,mats"``, as on the command
    line) or an iterable of such strings; stripped, empty ones and duplicates dropped, in
    order."""
    if isinstance(value, str):
        items = value.split(",")
    elif isinstance(value, Iterable) and not isinstance(value, (bytes, Mapping)):
        given = list(value)
        bad = next((v for v in given if not isinstance(v, str)), None)
        if bad is not None:
            raise InputError(f"{name}={_typed(value)}: {_typed(bad)} is not a name (give "
                             "names as strings, or one comma-separated string)")
        items = [part for v in given for part in v.split(",")]
    else:
        raise InputError(f"{name}={_typed(value)} must be names: a comma-separated string "
                         "or a sequence of strings")
    return tuple(dict.fromkeys(v.strip() for v in items if v.strip()))


def overrides(value, name: str = "overrides") -> dict[str, float | str]:
    """A mapping of parameter keys (strings) to numbers or strings (``None``: empty)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise InputError(f"{name}={_typed(value)} must be a mapping of parameter keys to "
                         "values")
    out: dict[str, float | str] = {}
    for key, v in value.items():
        if not isinstance(key, str):
            raise InputError(f"{name}: key {_typed(key)} is not a parameter key (a string)")
        if isinstance(v, bool) or not isinstance(v, (numbers.Real, str)):
            raise InputError(f"{name}[{key!r}]={_typed(v)} must be a number or a string")
        out[key] = v
    return out


def output_path(flag_name: str, path) -> None:
    """``path`` can be written: a non-empty string whose directory exists and is
    writable, and no directory itself (None: no output)."""
    if path is None:
        return
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"{flag_name} {_typed(path)}: not a path")
    path = os.fspath(path)
    if not path.strip():
        raise InputError(f"{flag_name} {path!r}: empty path")
    text = shown(path)
    if os.path.isdir(path):
        raise InputError(f"{flag_name} {text}: is a directory")
    d = os.path.dirname(path) or "."
    if not os.path.isdir(d):
        what = "is not a directory" if os.path.exists(d) else "does not exist"
        raise InputError(f"{flag_name} {text}: directory {shown(d)} {what}")
    if not os.access(d, os.W_OK | os.X_OK):
        raise InputError(f"{flag_name} {text}: directory {shown(d)} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{flag_name} {text}: the file is not writable")


__all__ = ["STEP_RAD_MAX", "at_least_one", "choice", "flag", "names", "non_negative_int",
           "output_path", "overrides", "positive_finite", "probability", "shown", "step_rad",
           "time_limit"]
