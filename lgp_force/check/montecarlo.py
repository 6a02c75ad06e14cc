"""Monte-Carlo check of a plan's forceful chains under uncertain friction, from the plan JSON.

``monte_carlo(plan, n, seed)`` estimates the probability that every stability term of
every chain link of every keyframe (``keyframe.chains``, docs/plan_format.md) holds when
the friction coefficients are drawn from the plan's top-level ``"friction"`` map instead
of taking the values the planner used. Like :mod:`lgp_force.check.plan_check` it reads only the plan
JSON (no planner code); the terms are :func:`lgp_force.check.plan_check.link_terms`.

Sampling: one coefficient per material pair per sample, shared by every link and keyframe
that names the pair (the same surfaces), pairs independent; ``fixed`` is the point mass,
``uniform`` U[lo, hi], ``normal`` N(mean, sd^2) truncated at 0 (draws below 0 are drawn
again). Only the pairs of friction terms (grasp, patch, cone hull) are sampled; ``support``
and ``rigid`` links do not depend on friction.

Exact scaling: with every force, frame and normal force as the plan has them, a friction
term's utilisation at mu is ``u(mu) = u0 (mu0 / mu)^p`` (u0 at the link's ``mu0``; p = 2
for the grasp and patch friction ellipsoids, p = 1 for the cone hull), so the term holds
(``u <= 1 + SURFACE_TOL``, the checker's tolerance) exactly when ``mu >= mu0 (u0 / (1 +
SURFACE_TOL))^(1/p)`` (:meth:`lgp_force.check.plan_check.LinkTerm.needed_mu`; 0 for an unloaded
term, also at mu = 0). The utilisations are evaluated once, at the plan's numbers; a
sample holds when its coefficient of every pair reaches that pair's needed friction (the
largest over the pair's terms) and every friction-independent term (unilateral, centre of
pressure, the cone hull's load model and tipping) holds -- if one fails, no sample does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from lgp_force.check.plan_check import LinkTerm, PlanFormatError, link_terms

MC_SAMPLES = 10_000  # default number of samples
DISTRIBUTIONS = MappingProxyType({"fixed": 1, "uniform": 2, "normal": 2})  # name -> arity


@dataclass(frozen=True)
class PairNeed:
    """What the chains need of one material pair.

    Attributes:
        pair: key of the plan's friction map (``"a.b"``).
        dist: its distribution, e.g. ``"normal(0.15, 0.03)"``.
        needed: smallest coefficient for which every term using the pair holds.
        binding: the term that sets ``needed`` (keyframe, chain, link, term name).
        fraction: fraction of the samples with a coefficient >= ``needed``.
        n_terms: friction terms that use the pair.
    """

    pair: str
    dist: str
    needed: float
    binding: str
    fraction: float
    n_terms: int


@dataclass(frozen=True)
class MonteCarloReport:
    """Result of :func:`monte_carlo`.

    Attributes:
        fraction: fraction of the ``n`` samples in which every chain term holds.
        n: number of samples; ``seed``: the generator's seed.
        standard_error: ``sqrt(fraction (1 - fraction) / n)``.
        pairs: per sampled material pair, what the chains need of it.
        failed: friction-independent terms that fail at the plan's numbers (then
            ``fraction`` is 0).
        n_terms: stability terms evaluated (all links of all keyframes).
    """

    fraction: float
    n: int
    seed: int | None
    standard_error: float
    pairs: tuple[PairNeed, ...]
    failed: tuple[str, ...]
    n_terms: int

    @property
    def needed(self) -> dict[str, float]:
        """Needed friction per pair (``"a.b"`` -> mu)."""
        return {p.pair: p.needed for p in self.pairs}

    def summary(self) -> str:
        lines = [f"Monte Carlo ({self.n} samples, seed {self.seed}): every chain term holds "
                 f"in {100 * self.fraction:.2f} % of the samples (+- "
                 f"{100 * self.standard_error:.2f} %, 1 s.e.; {self.n_terms} terms)"]
        lines += [f"  friction-independent term fails: {f}" for f in self.failed]
        for p in self.pairs:
            need = f">= {p.needed:.4g}" if math.isfinite(p.needed) else "(no coefficient helps)"
            lines.append(f"  {p.pair} {p.dist}: needs {need}, met in {100 * p.fraction:.2f} % "
                         f"(binding: {p.binding})")
        return "\n".join(lines)


# --------------------------------------------------------------------------- input


def friction_map(plan: dict) -> dict[str, tuple[str, tuple[float, ...]]]:
    """The plan's ``"friction"`` map, validated: ``{"a.b": (dist, params)}``."""
    fm = plan.get("friction")
    if not isinstance(fm, Mapping):
        raise PlanFormatError("the plan has no \"friction\" map of distributions "
                              "(docs/plan_format.md); a Monte-Carlo check needs one")
    out = {}
    for key, d in fm.items():
        where = f"friction[{key!r}]"
        if not isinstance(d, Mapping) or d.get("dist") not in DISTRIBUTIONS:
            raise PlanFormatError(f"{where}: {d!r} needs dist fixed | uniform | normal")
        prm = d.get("params")
        if not isinstance(prm, list) or len(prm) != DISTRIBUTIONS[d["dist"]] or not all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in prm):
            raise PlanFormatError(f"{where}: params {prm!r} are not "
                                  f"{DISTRIBUTIONS[d['dist']]} finite numbers")
        prm = tuple(float(v) for v in prm)
        if d["dist"] == "uniform" and not prm[0] <= prm[1]:
            raise PlanFormatError(f"{where}: uniform needs lo <= hi, got {list(prm)}")
        if d["dist"] == "normal" and not (prm[0] >= 0.0 and prm[1] >= 0.0):
            raise PlanFormatError(f"{where}: normal needs mean >= 0 and sd >= 0, got "
                                  f"{list(prm)}")
        if min(prm) < 0.0:
            raise PlanFormatError(f"{where}: a friction coefficient is >= 0, got {list(prm)}")
        out[str(key)] = (d["dist"], prm)
    return out


def _pair_key(pair: tuple[str, str], friction: Mapping, where: str) -> str:
    for key in (f"{pair[0]}.{pair[1]}", f"{pair[1]}.{pair[0]}"):
        if key in friction:
            return key
    raise PlanFormatError(f"{where}: material pair {pair[0]}.{pair[1]} is not in the plan's "
                          f"friction map ({', '.join(sorted(friction)) or 'empty'})")


def chain_terms(plan: dict) -> list[tuple[str, LinkTerm]]:
    """Every stability term of every chain link of every keyframe, with where it is
    (``keyframe k (action): chain c link i (model a->b): term``)."""
    actions = plan.get("actions")
    if not isinstance(actions, list):
        raise PlanFormatError("actions missing")
    out = []
    for k, a in enumerate(actions):
        kf = a.get("keyframe") if isinstance(a, Mapping) else None
        if not isinstance(kf, Mapping):
            raise PlanFormatError(f"actions[{k}].keyframe missing")
        for ch in kf.get("chains") or []:
            for i, ln in enumerate(ch.get("links", [])):
                if not isinstance(ln, Mapping) or "w" not in ln:
                    raise PlanFormatError(f"actions[{k}]: chain {ch.get('name')} link {i} "
                                          f"has no wrench w")
                where = (f"keyframe {k} ({a.get('name')}): chain {ch.get('name')} link {i} "
                         f"({ln.get('model')} {'->'.join(ln.get('between', []))})")
                out += [(f"{where}: {t.name}", t) for t in link_terms(ln)]
    return out


def sample_friction(dist: str, prm: tuple[float, ...], rng: np.random.Generator, n: int
                    ) -> np.ndarray:
    """n draws of a friction coefficient (module docstring: normal truncated at 0)."""
    if dist == "fixed" or (dist == "normal" and prm[1] == 0.0):
        return np.full(n, prm[0])
    if dist == "uniform":
        return rng.uniform(prm[0], prm[1], n)
    x = rng.normal(prm[0], prm[1], n)
    bad = x < 0.0
    while bad.any():  # acceptance >= 1/2 per draw: the mean is >= 0
        x[bad] = rng.normal(prm[0], prm[1], int(bad.sum()))
        bad = x < 0.0
    return x


def _shown(dist: str, prm: tuple[float, ...]) -> str:
    return f"{dist}({', '.join(f'{v:g}' for v in prm)})"


# ---------------------------------------------------------------------------- entry


def monte_carlo(plan: dict, n: int = MC_SAMPLES, seed: int | None = 0) -> MonteCarloReport:
    """Fraction of ``n`` friction samples (``numpy.random.default_rng(seed)``) in which
    every chain term of the plan holds (module docstring). ``PlanFormatError`` when the
    plan has no usable ``"friction"`` map or a friction term's pair is not in it."""
    n = int(n)
    if n < 1:
        raise ValueError(f"n = {n} samples: need at least 1")
    friction = friction_map(plan)
    terms = chain_terms(plan)
    failed = tuple(f"{where}: {t.message}" for where, t in terms
                   if t.mu_power == 0 and not t.ok)
    need: dict[str, tuple[float, str, int]] = {}  # pair -> (needed, binding, n_terms)
    for where, t in terms:
        if t.mu_power == 0:
            continue
        if t.pair is None:
            raise PlanFormatError(f"{where}: a friction term without params.pair")
        key = _pair_key(t.pair, friction, where)
        mu = t.needed_mu()
        old = need.get(key, (-1.0, "", 0))
        need[key] = (mu, where, old[2] + 1) if mu > old[0] else (old[0], old[1], old[2] + 1)
    rng = np.random.default_rng(seed)
    ok = np.full(n, not failed)
    pairs = []
    for key in sorted(need):
        mu_needed, binding, count = need[key]
        dist, prm = friction[key]
        held = sample_friction(dist, prm, rng, n) >= mu_needed
        ok &= held
        pairs.append(PairNeed(key, _shown(dist, prm), mu_needed, binding, float(held.mean()),
                              count))
    frac = float(ok.mean())
    return MonteCarloReport(frac, n, seed, math.sqrt(frac * (1.0 - frac) / n), tuple(pairs),
                            failed, len(terms))
