"""Checks every domain's ``problem(...)`` makes of its arguments before building anything.

Each failure raises ``ProblemError`` naming the offending value (the CLI prints it as one
line and exits 2).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from domains.common.clutter import ProblemError


def checked_arguments(setting: str, without: Iterable[str], seed, distractors, *,
                      settings: tuple[str, ...], removable: tuple[str, ...],
                      hint: str = "") -> tuple[str, ...]:
    """``setting`` one of ``settings``; every element of ``without`` (stripped, duplicates
    dropped, returned in order) one of ``removable``; ``seed`` and ``distractors``
    non-negative integers. ``hint`` is appended to the unknown-element message."""
    if setting not in settings:
        raise ProblemError(f"unknown setting {setting!r}; choose one of {', '.join(settings)}")
    without = tuple(dict.fromkeys(w.strip() for w in without if w.strip()))
    for w in without:
        if w not in removable:
            raise ProblemError(f"unknown element to remove {w!r}; choose from "
                               f"{', '.join(removable) or 'nothing'}{hint}")
    for name, v in (("seed", seed), ("distractors", distractors)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ProblemError(f"{name}={v!r} must be a non-negative integer")
    return without
