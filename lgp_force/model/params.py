"""Named, unit-carrying, overridable physical parameters (DESIGN section 2).

Every physical number of a domain lives in one ``ParamTable``: a dotted key
(``friction.bottle.table``, ``mass.bottle``), a value, a unit, an admissible range and a
one-line description. ``with_overrides({"friction.bottle.table": 0.3})`` returns a new
table; unknown keys and out-of-range values raise ``ParameterError`` naming the key and
the value. Friction keys name a pair of *materials* in a fixed order; the lookup
``friction(a, b)`` is symmetric.

Friction is uncertain: every pair ``friction.<a>.<b>`` carries a distribution of its
coefficient (:class:`FrictionSpec`): ``fixed(mu)``, ``uniform(lo, hi)`` or ``normal(mean,
sd)`` (truncated at 0). Its value in the table (``table["friction.a.b"]``, what the
planner uses) is the distribution's nominal value (fixed: mu, uniform: the midpoint,
normal: the mean). Overrides: ``friction.a.b=normal(0.3,0.05)`` / ``=uniform(0.2,0.4)`` /
``=fixed(0.3)`` set the distribution; a plain number sets the nominal value and keeps the
pair's spread (the distribution is shifted). An optional ``friction_spread.<a>.<b>`` key
mirrors the pair's standard deviation: a table built from plain values and spreads gives
``normal(value, spread)`` (``fixed(value)`` for no or zero spread), overriding the spread
rescales the distribution about its nominal value, and setting a distribution updates the
spread key.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from enum import StrEnum
from types import MappingProxyType

import numpy as np

from lgp_force.errors import ParameterError

#: Admissible range of any Coulomb friction coefficient (DESIGN / issue 2).
FRICTION_RANGE = (0.0, 3.0)


@dataclass(frozen=True)
class Param:
    """One parameter; ``dist`` is the distribution of a friction pair (``friction.a.b``
    keys, set by :class:`ParamTable`; ``value`` is then its nominal value), else None."""

    key: str
    value: float
    unit: str
    lo: float = -math.inf
    hi: float = math.inf
    doc: str = ""
    dist: FrictionSpec | None = None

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


# ------------------------------------------------------------------ distributions


class Uncertainty(StrEnum):
    """Distribution family of one friction coefficient, with its parameters."""

    FIXED = "fixed"  # (mu,): a point mass
    UNIFORM = "uniform"  # (lo, hi): mu ~ U[lo, hi], lo < hi
    NORMAL = "normal"  # (mean, sd): mu ~ N(mean, sd^2) truncated to mu >= 0, sd > 0


_FORMS = MappingProxyType({Uncertainty.FIXED: "fixed(MU)", Uncertainty.UNIFORM: "uniform(LO, HI)",
                           Uncertainty.NORMAL: "normal(MEAN, SD)"})
_ARITY = MappingProxyType({Uncertainty.FIXED: 1, Uncertainty.UNIFORM: 2, Uncertainty.NORMAL: 2})
_DIST_RE = re.compile(r"^\s*([A-Za-z_]+)\s*\((.*)\)\s*$", re.DOTALL)
_SQRT2 = math.sqrt(2.0)


def _upper_tail(z: float) -> float:
    """Q(z) = P(Z > z) of a standard normal Z (precise in both tails)."""
    return 0.5 * math.erfc(z / _SQRT2)


def _upper_tail_inverse(q: float) -> float:
    """z with Q(z) = q, 0 < q < 1, by bisection on the monotone Q (to ~1e-15)."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _upper_tail(mid) > q:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * max(1.0, abs(mid)):
            break
    return 0.5 * (lo + hi)


def _dist_error(model: Uncertainty, params: tuple[float, ...]) -> str | None:
    """Why ``params`` are not a valid distribution of a friction coefficient (or None)."""
    lo_r, hi_r = FRICTION_RANGE
    if len(params) != _ARITY[model]:
        return f"expected {_FORMS[model]}"
    if not all(math.isfinite(v) for v in params):
        return "not finite numbers"
    if model is Uncertainty.FIXED:
        (mu,) = params
        if not lo_r <= mu <= hi_r:
            return f"mu {mu:g} is outside [{lo_r:g}, {hi_r:g}]"
    elif model is Uncertainty.UNIFORM:
        lo, hi = params
        if not lo < hi:
            return f"needs lo < hi (lo {lo:g}, hi {hi:g})"
        if lo < lo_r or hi > hi_r:
            return f"[{lo:g}, {hi:g}] is outside [{lo_r:g}, {hi_r:g}]"
    else:
        mean, sd = params
        if not sd > 0:
            return f"sd {sd:g} must be >= 0"
        if not lo_r <= mean <= hi_r:
            return f"mean {mean:g} is outside [{lo_r:g}, {hi_r:g}]"
        if sd > hi_r - lo_r:
            return f"sd {sd:g} is outside [0, {hi_r - lo_r:g}]"
    return None


@dataclass(frozen=True)
class FrictionSpec:
    """Friction of one material pair ``(a, b)``: the distribution of its coefficient mu.

    * ``fixed(mu)``: the point mass at mu;
    * ``uniform(lo, hi)``: density ``1/(hi - lo)`` on ``[lo, hi]``;
    * ``normal(mean, sd)``: ``N(mean, sd^2)`` truncated to ``mu >= 0`` and renormalised:
      ``F(x) = (Phi(z) - Phi(z0)) / (1 - Phi(z0))`` for x >= 0, ``z = (x - mean)/sd``,
      ``z0 = -mean/sd``. ``normal(mean, 0)`` is made ``fixed(mean)``.

    Every support lies in ``FRICTION_RANGE`` (a normal's mean and sd; its tail above 3 is
    not cut). ``nominal`` (what the planner uses): mu, the midpoint, the mean (of the
    untruncated normal). ``spread``: the standard deviation (0, ``(hi - lo)/sqrt(12)``,
    sd). Invalid parameters raise ``ValueError`` naming the reason.
    """

    a: str
    b: str
    model: Uncertainty
    params: tuple[float, ...]

    def __post_init__(self) -> None:
        model = Uncertainty(self.model)
        params = tuple(float(v) for v in self.params)
        if model is Uncertainty.NORMAL and len(params) == 2 and params[1] == 0.0:
            model, params = Uncertainty.FIXED, params[:1]
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "params", params)
        why = _dist_error(model, params)
        if why is not None:
            raise ValueError(f"friction {self.a}.{self.b} = {self}: {why}")

    # ---------------------------------------------------------------- building
    @classmethod
    def fixed(cls, a: str, b: str, mu: float) -> FrictionSpec:
        return cls(a, b, Uncertainty.FIXED, (mu,))

    @classmethod
    def uniform(cls, a: str, b: str, lo: float, hi: float) -> FrictionSpec:
        return cls(a, b, Uncertainty.UNIFORM, (lo, hi))

    @classmethod
    def normal(cls, a: str, b: str, mean: float, sd: float) -> FrictionSpec:
        return cls(a, b, Uncertainty.NORMAL, (mean, sd))

    @classmethod
    def parse(cls, a: str, b: str, text: str, *, key: str | None = None) -> FrictionSpec:
        """``"normal(0.3, 0.05)"``, ``"uniform(0.2,0.4)"``, ``"fixed(0.3)"`` (case and
        spaces free); ``ParameterError`` naming ``key=text`` otherwise."""
        shown = f"{key or f'friction.{a}.{b}'}={text!r}"  # like Param.checked's strings
        m = _DIST_RE.match(text) if isinstance(text, str) else None
        forms = " | ".join(_FORMS.values())
        if m is None:
            raise ParameterError(f"{shown}: not a distribution ({forms})")
        try:
            model = Uncertainty(m.group(1).lower())
        except ValueError:
            raise ParameterError(f"{shown}: unknown distribution {m.group(1)!r} "
                                 f"({forms})") from None
        args = [s.strip() for s in m.group(2).split(",")]
        if len(args) != _ARITY[model]:
            raise ParameterError(f"{shown}: expected {_FORMS[model]}")
        try:
            vals = tuple(float(s) for s in args)
        except ValueError:
            raise ParameterError(f"{shown}: {_FORMS[model]} needs numbers") from None
        if model is Uncertainty.NORMAL and vals[1] == 0.0:  # a point mass
            why = _dist_error(Uncertainty.FIXED, vals[:1])
        else:
            why = _dist_error(model, vals)
        if why is not None:
            raise ParameterError(f"{shown}: {why}")
        return cls(a, b, model, vals)

    @classmethod
    def from_json(cls, a: str, b: str, d: Mapping) -> FrictionSpec:
        """From the plan's ``{"dist": ..., "params": [...]}`` (docs/plan_format.md)."""
        return cls(a, b, Uncertainty(d["dist"]), tuple(d["params"]))

    def to_json(self) -> dict:
        """``{"dist": "fixed" | "uniform" | "normal", "params": [...]}``."""
        return {"dist": self.model.value, "params": list(self.params)}

    def __str__(self) -> str:
        return f"{self.model.value}({', '.join(f'{v:g}' for v in self.params)})"

    def with_nominal(self, mu: float) -> FrictionSpec:
        """The same spread about a new nominal value (uniform: shifted; ValueError when
        the result leaves ``FRICTION_RANGE``)."""
        if self.model is Uncertainty.UNIFORM:
            h = 0.5 * (self.params[1] - self.params[0])
            return replace(self, params=(mu - h, mu + h))
        return replace(self, params=(mu,) + self.params[1:])

    def with_spread(self, sd: float) -> FrictionSpec:
        """The same nominal value with standard deviation ``sd`` (uniform: half-width
        ``sqrt(3) sd``; fixed becomes normal; ``sd = 0`` gives fixed)."""
        m = self.nominal
        if sd == 0.0:
            return replace(self, model=Uncertainty.FIXED, params=(m,))
        if self.model is Uncertainty.UNIFORM:
            h = math.sqrt(3.0) * sd
            return replace(self, params=(m - h, m + h))
        return replace(self, model=Uncertainty.NORMAL, params=(m, sd))

    # --------------------------------------------------------------- moments
    @property
    def nominal(self) -> float:
        if self.model is Uncertainty.UNIFORM:
            return 0.5 * (self.params[0] + self.params[1])
        return self.params[0]

    @property
    def spread(self) -> float:
        """Standard deviation: 0 (fixed), ``(hi - lo)/sqrt(12)`` (uniform), ``sd``
        (normal, before truncation)."""
        if self.model is Uncertainty.FIXED:
            return 0.0
        if self.model is Uncertainty.UNIFORM:
            return (self.params[1] - self.params[0]) / math.sqrt(12.0)
        return self.params[1]

    @property
    def support(self) -> tuple[float, float]:
        """Smallest and largest possible mu (normal: ``(0, inf)``)."""
        if self.model is Uncertainty.FIXED:
            return (self.params[0], self.params[0])
        if self.model is Uncertainty.UNIFORM:
            return (self.params[0], self.params[1])
        return (0.0, math.inf)

    def _tail0(self) -> float:
        """Untruncated normal mass above 0: ``Q(z0) = 1 - Phi(z0)``."""
        mean, sd = self.params
        return _upper_tail(-mean / sd)

    # ------------------------------------------------------------ probability
    def cdf(self, mu: float) -> float:
        """``P(mu_true <= mu)``."""
        mu = float(mu)
        if self.model is Uncertainty.FIXED:
            return 1.0 if mu >= self.params[0] else 0.0
        if self.model is Uncertainty.UNIFORM:
            lo, hi = self.params
            return min(1.0, max(0.0, (mu - lo) / (hi - lo)))
        if mu <= 0.0:
            return 0.0
        mean, sd = self.params
        z, z0 = (mu - mean) / sd, -mean / sd
        if z <= 0.0:  # lower half: differences of small lower tails
            return (_upper_tail(-z) - _upper_tail(-z0)) / self._tail0()
        return 1.0 - _upper_tail(z) / self._tail0()

    def survival(self, mu: float) -> float:
        """``P(mu_true >= mu)`` (1 - cdf for uniform and normal; the atom included for
        fixed), precise in the upper tail."""
        mu = float(mu)
        if self.model is Uncertainty.FIXED:
            return 1.0 if mu <= self.params[0] else 0.0
        if self.model is Uncertainty.NORMAL and mu > self.params[0]:
            return _upper_tail((mu - self.params[0]) / self.params[1]) / self._tail0()
        return 1.0 - self.cdf(mu)

    def quantile(self, p: float) -> float:
        """The mu with ``cdf(mu) = p``, ``0 <= p <= 1`` (normal: ``quantile(1) = inf``)."""
        p = float(p)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"quantile of {self}: p = {p!r} is not in [0, 1]")
        if self.model is Uncertainty.FIXED:
            return self.params[0]
        if self.model is Uncertainty.UNIFORM:
            lo, hi = self.params
            return lo + p * (hi - lo)
        if p == 0.0:
            return 0.0
        if p == 1.0:
            return math.inf
        return self._normal_quantile(p, 1.0 - p)

    def _normal_quantile(self, p: float, q: float) -> float:
        """Truncated-normal mu with lower mass p and upper mass q = 1 - p (both given, so
        either tail is precise): ``Phi(z) = Phi(z0) + p Q(z0)``, ``Q(z) = q Q(z0)``."""
        mean, sd = self.params
        t0 = self._tail0()
        lower = _upper_tail(mean / sd) + p * t0  # Phi(z0) + p Q(z0)
        z = -_upper_tail_inverse(lower) if lower <= 0.5 else _upper_tail_inverse(q * t0)
        return max(0.0, mean + sd * z)

    def upper(self, eps: float = 1e-9) -> float:
        """The most favourable mu of the support: uniform hi, fixed mu, normal its
        ``1 - eps`` quantile (computed from the upper tail)."""
        if self.model is Uncertainty.NORMAL:
            if not 0.0 < eps < 1.0:
                raise ValueError(f"upper of {self}: eps = {eps!r} is not in (0, 1)")
            return self._normal_quantile(1.0 - eps, eps)
        return self.support[1]

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent draws (n,) from ``rng`` (truncated normal: draws below 0 are
        drawn again; at most half are, the mean being >= 0)."""
        if self.model is Uncertainty.FIXED:
            return np.full(int(n), self.params[0])
        if self.model is Uncertainty.UNIFORM:
            return rng.uniform(self.params[0], self.params[1], int(n))
        mean, sd = self.params
        x = rng.normal(mean, sd, int(n))
        bad = x < 0.0
        while bad.any():
            x[bad] = rng.normal(mean, sd, int(bad.sum()))
            bad = x < 0.0
        return x


# ------------------------------------------------------------------------ the table


def _friction_pair(key: str) -> tuple[str, str] | None:
    """``friction.a.b`` -> ``(a, b)`` (None for any other key)."""
    parts = key.split(".")
    return (parts[1], parts[2]) if len(parts) == 3 and parts[0] == "friction" else None


def _spread_key(friction_key: str) -> str:
    return "friction_spread." + friction_key.split(".", 1)[1]


def _is_plain_number(value) -> bool:
    if isinstance(value, (int, float)):
        return True
    try:
        float(value)
    except (TypeError, ValueError, OverflowError):
        return False
    return True


class ParamTable:
    """Immutable mapping key -> ``Param`` (the Model side: a scene is built from it).

    Every friction pair gets a distribution (module docstring); ``table[key]`` of a
    friction key is its nominal value, ``friction(a, b)`` its :class:`FrictionSpec`.
    """

    def __init__(self, params: Iterable[Param]):
        table: dict[str, Param] = {}
        for p in params:
            if p.key in table:
                raise ParameterError(f"duplicate parameter {p.key}")
            table[p.key] = p.checked(p.value)
        for key, p in list(table.items()):
            pair = _friction_pair(key)
            if pair is None:
                continue
            spread = table.get(_spread_key(key))
            if p.dist is None:
                sd = spread.value if spread is not None else 0.0
                try:
                    dist = FrictionSpec.normal(*pair, p.value, sd)
                except ValueError as exc:
                    raise ParameterError(f"{key}={p.value:g} with {_spread_key(key)}={sd:g}: "
                                         f"{exc}") from None
                table[key] = replace(p, dist=dist)
                continue
            if (p.dist.a, p.dist.b) != pair or not math.isclose(
                    p.value, p.dist.nominal, rel_tol=1e-12, abs_tol=1e-15):
                raise ParameterError(f"{key}={p.value:g}: its distribution {p.dist} is for "
                                     f"{p.dist.a}.{p.dist.b} with nominal {p.dist.nominal:g}")
            if spread is not None and not math.isclose(spread.value, p.dist.spread,
                                                       rel_tol=1e-9, abs_tol=1e-12):
                raise ParameterError(f"{spread.key}={spread.value:g} is not the standard "
                                     f"deviation {p.dist.spread:g} of {key}={p.dist}")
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
        """A new table with ``overrides`` ({key: number or, for a friction key, a
        distribution ``normal(MEAN, SD)`` / ``uniform(LO, HI)`` / ``fixed(MU)``});
        ``ParameterError`` naming the key and the value for an unknown key, a value out
        of range, a malformed distribution, or a friction key given as a distribution
        together with its ``friction_spread`` key."""
        if not overrides:
            return self
        new = dict(self._table)
        as_dist: set[str] = set()
        spreads: dict[str, tuple[Param, object]] = {}
        for key, value in overrides.items():
            p = self.param(key)
            pair = _friction_pair(key)
            if pair is not None:
                if _is_plain_number(value):
                    v = p.checked(value).value
                    try:
                        dist = p.dist.with_nominal(v)
                    except ValueError as exc:
                        raise ParameterError(f"{key}={_shown(value)}: keeping the spread of "
                                             f"{p.dist} gives {exc}") from None
                elif isinstance(value, str) and _DIST_RE.match(value):
                    dist = FrictionSpec.parse(*pair, value, key=key)
                    as_dist.add(key)
                else:
                    raise ParameterError(f"{key}={value!r}: not a number nor a distribution "
                                         f"({' | '.join(_FORMS.values())})")
                new[key] = replace(p, value=dist.nominal, dist=dist)
            elif key.startswith("friction_spread."):
                spreads[key] = (p.checked(value), value)
            else:
                new[key] = p.checked(value)
        for skey, (sp, value) in spreads.items():
            fkey = "friction." + skey.split(".", 1)[1]
            new[skey] = sp
            if fkey not in new:
                continue
            if fkey in as_dist:
                raise ParameterError(f"{skey}={_shown(value)}: {fkey} is set to the "
                                     f"distribution {new[fkey].dist} too; give its spread there")
            f = new[fkey]
            try:
                dist = f.dist.with_spread(sp.value)
            except ValueError as exc:
                raise ParameterError(f"{skey}={_shown(value)}: rescaling {f.dist} gives "
                                     f"{exc}") from None
            new[fkey] = replace(f, value=dist.nominal, dist=dist)
        for fkey in as_dist:
            skey = _spread_key(fkey)
            if skey in new:
                new[skey] = new[skey].checked(new[fkey].dist.spread)
        return ParamTable(new.values())

    def friction_key(self, a: str, b: str) -> str:
        for k in (f"friction.{a}.{b}", f"friction.{b}.{a}"):
            if k in self._table:
                return k
        raise ParameterError(f"no friction coefficient for material pair ({a}, {b})")

    def friction(self, a: str, b: str) -> FrictionSpec:
        """The distribution of the pair's coefficient (materials in the table's order)."""
        return self._table[self.friction_key(a, b)].dist

    def frictions(self) -> tuple[FrictionSpec, ...]:
        """Every friction pair's distribution, in table order."""
        return tuple(p.dist for p in self._table.values() if p.dist is not None)


def friction_table_json(params: ParamTable) -> dict:
    """The plan's top-level ``"friction"`` map (docs/plan_format.md): ``{"<a>.<b>":
    {"dist": "fixed" | "uniform" | "normal", "params": [...]}}`` for every friction pair
    of the table (materials in the table's order; fixed ``[mu]``, uniform ``[lo, hi]``,
    normal ``[mean, sd]``, truncated at 0)."""
    return {f"{s.a}.{s.b}": s.to_json() for s in params.frictions()}


def mu_param_name(friction_key: str) -> str:
    """NLP parameter name of a friction coefficient: ``friction.a.b`` -> ``mu_a_b``."""
    return "mu_" + "_".join(friction_key.split(".")[1:])


def parse_overrides(items: Iterable[str]) -> dict[str, str]:
    """Parse ``KEY=VALUE`` strings (the CLI's ``--set``); malformed items and a key given
    twice (which value was meant?) raise ``ParameterError`` naming them."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise ParameterError(f"--set {item!r}: expected KEY=VALUE")
        key = key.strip()
        if key in out:
            raise ParameterError(f"--set {_shown(key)} is given twice ({_shown(out[key])} "
                                 f"and {_shown(value)}); give each key once")
        out[key] = value.strip()
    return out


def friction_param(a: str, b: str, value: float | str, doc: str) -> Param:
    """``friction.a.b``: ``value`` is the nominal coefficient (its distribution then
    follows ``friction_spread.a.b``, if the table has one) or a distribution
    ``"normal(MEAN, SD)"`` / ``"uniform(LO, HI)"`` / ``"fixed(MU)"``."""
    key = f"friction.{a}.{b}"
    if isinstance(value, str) and _DIST_RE.match(value):
        dist = FrictionSpec.parse(a, b, value, key=key)
        return Param(key, dist.nominal, "-", *FRICTION_RANGE, doc, dist)
    return Param(key, value, "-", *FRICTION_RANGE, doc)
