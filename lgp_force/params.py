"""Named, unit-carrying, overridable physical parameters (DESIGN section 2).

Every physical number of a domain lives in one ``ParamTable``: a dotted key
(``friction.bottle.table``, ``mass.bottle``), a value, a unit, an admissible range and a
one-line description. ``with_overrides({"friction.bottle.table": 0.3})`` returns a new
table; unknown keys and out-of-range values raise ``ParameterError`` naming the key and
the value. Friction keys name a pair of *materials* in a fixed order; the lookup
``friction(a, b)`` is symmetric.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from enum import StrEnum

#: Admissible range of any Coulomb friction coefficient (DESIGN / issue 2).
FRICTION_RANGE = (0.0, 3.0)


class ParameterError(ValueError):
    """A parameter key is unknown or its value is out of range (message names both)."""


@dataclass(frozen=True)
class Param:
    key: str
    value: float
    unit: str
    lo: float = -math.inf
    hi: float = math.inf
    doc: str = ""

    def checked(self, value: float | str) -> Param:
        """This parameter with ``value``; a non-number, NaN, +-inf or a value outside
        ``[lo, hi]`` raises ``ParameterError`` naming the key and the value as given."""
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ParameterError(f"{self.key}={value!r}: not a number") from exc
        shown = f"{self.key}={_shown(value)}" + (f" {self.unit}" if self.unit != "-" else "")
        if not math.isfinite(v):
            raise ParameterError(f"{shown} is not a finite number")
        if not (self.lo <= v <= self.hi):
            raise ParameterError(f"{shown} is outside [{self.lo:g}, {self.hi:g}]")
        return replace(self, value=v)


def _shown(value) -> str:
    """A value as the user gave it, on one line (strings stripped, control chars escaped)."""
    if isinstance(value, str):
        text = value.strip()
        return text if text.isprintable() else repr(text)
    return str(value)


class Uncertainty(StrEnum):
    """Uncertainty model of one friction coefficient (used by the robust variants)."""

    UNIFORM = "uniform"  # mu ~ U[nominal - spread, nominal + spread]
    NORMAL = "normal"  # mu ~ N(nominal, spread^2)


@dataclass(frozen=True)
class FrictionSpec:
    """Friction of one material pair: nominal value and an uncertainty model."""

    a: str
    b: str
    nominal: float
    model: Uncertainty = Uncertainty.NORMAL
    spread: float = 0.0

    def cdf(self, mu: float) -> float:
        """P(mu_true <= mu) under the uncertainty model."""
        if self.spread <= 0.0:
            return 1.0 if mu >= self.nominal else 0.0
        if self.model is Uncertainty.UNIFORM:
            lo, hi = self.nominal - self.spread, self.nominal + self.spread
            return min(1.0, max(0.0, (mu - lo) / (hi - lo)))
        return 0.5 * (1.0 + math.erf((mu - self.nominal) / (self.spread * math.sqrt(2.0))))


class ParamTable:
    """Immutable mapping key -> ``Param`` (the Model side: a scene is built from it)."""

    def __init__(self, params: Iterable[Param]):
        table: dict[str, Param] = {}
        for p in params:
            if p.key in table:
                raise ParameterError(f"duplicate parameter {p.key}")
            table[p.key] = p.checked(p.value)
        self._table = table

    def __getitem__(self, key: str) -> float:
        return self.param(key).value

    def param(self, key: str) -> Param:
        try:
            return self._table[key]
        except KeyError:
            raise ParameterError(
                f"unknown parameter {key!r} (see `lgp-force params <domain>`)"
            ) from None

    def __contains__(self, key: str) -> bool:
        return key in self._table

    def __iter__(self):
        return iter(self._table.values())

    def keys(self) -> list[str]:
        return list(self._table)

    def with_overrides(self, overrides: Mapping[str, float | str] | None) -> ParamTable:
        if not overrides:
            return self
        new = dict(self._table)
        for key, value in overrides.items():
            new[key] = self.param(key).checked(value)
        return ParamTable(new.values())

    def friction_key(self, a: str, b: str) -> str:
        for k in (f"friction.{a}.{b}", f"friction.{b}.{a}"):
            if k in self._table:
                return k
        raise ParameterError(f"no friction coefficient for material pair ({a}, {b})")

    def friction(self, a: str, b: str) -> FrictionSpec:
        key = self.friction_key(a, b)
        _, m1, m2 = key.split(".")
        spread_key = f"friction_spread.{m1}.{m2}"
        spread = self[spread_key] if spread_key in self._table else 0.0
        return FrictionSpec(m1, m2, self[key], Uncertainty.NORMAL, spread)


def mu_param_name(friction_key: str) -> str:
    """NLP parameter name of a friction coefficient: ``friction.a.b`` -> ``mu_a_b``."""
    return "mu_" + "_".join(friction_key.split(".")[1:])


def parse_overrides(items: Iterable[str]) -> dict[str, str]:
    """Parse ``KEY=VALUE`` strings (the CLI's ``--set``); malformed items raise."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ParameterError(f"--set {item!r}: expected KEY=VALUE")
        out[key.strip()] = value.strip()
    return out


def friction_param(a: str, b: str, value: float, doc: str) -> Param:
    return Param(f"friction.{a}.{b}", value, "-", *FRICTION_RANGE, doc)
