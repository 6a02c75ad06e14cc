"""Execute a plan in the MuJoCo physics simulator, with friction drawn from its distributions.

Owns: the simulation model built from a plan JSON (``model``), the executed timeline
(``schedule``), one trial's controllers, mechanism and monitors (``trial``), and
``simulate``. May import: ``model``, ``check`` (the plan's loading and its friction map),
``errors``. The command line (``lgp-force simulate``) and the replay of a trial are
output's (``lgp_force.output.simulate_command``, ``lgp_force.output.sim_replay``).

``simulate(plan, ...)`` builds the model from the plan JSON alone and the Panda URDF
(``lgp_force.sim.model``), runs ``trials`` executions (``lgp_force.sim.trial``), each with
every material pair's friction drawn from the plan's ``friction`` map (``sampled``: one
coefficient per pair per trial, pairs independent, the distributions of
``docs/plan_format.md``; ``nominal``: the nominal values) and reports the success rate with
its Wilson 95 % interval and the failures by their first cause. Trials that draw the same
coefficients are the same simulation (nothing else is random): it runs once.
``docs/simulation.md`` describes the model, the controllers and the criteria.

MuJoCo is an optional dependency (``pip install -e ".[sim]"``); this package imports it,
``lgp_force`` does not.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from lgp_force.check import PlanFormatError
from lgp_force.check.montecarlo import friction_map, sample_friction

#: the Wilson score interval's z for 95 %
Z95 = 1.959963984540054


class FrictionMode(StrEnum):
    SAMPLED = "sampled"  # each trial draws every pair from its distribution
    NOMINAL = "nominal"  # every trial at the nominal values


@dataclass(frozen=True)
class SimOptions:
    """``trials``; ``seed`` of the friction draws; ``friction`` mode; ``overrides``:
    ``{"a.b": value or distribution text}`` replacing pairs of the plan's map (a number
    sets the nominal value and keeps the spread, as ``lgp-force solve --set``);
    ``record``: keep the first trial's body poses for a replay."""

    trials: int = 20
    seed: int = 0
    friction: FrictionMode = FrictionMode.SAMPLED
    overrides: Mapping[str, str | float] = field(default_factory=dict)
    record: bool = False


@dataclass(frozen=True)
class SimReport:
    """The trials' outcome: ``successes`` of ``trials``, the Wilson 95 % interval,
    failures by first cause, every trial (``results``), the friction map used, the
    simulations actually run (distinct draws) and the wall time [s]."""

    trials: int
    successes: int
    interval: tuple[float, float]
    causes: dict[str, int]
    results: tuple
    friction: dict
    simulations: int
    seconds: float

    @property
    def rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    def summary(self) -> str:
        lo, hi = self.interval
        lines = [f"simulated {self.trials} trials ({self.simulations} distinct simulations, "
                 f"{self.seconds:.1f} s): {self.successes} succeeded, rate {self.rate:.3f} "
                 f"(Wilson 95 % interval {lo:.3f}-{hi:.3f})"]
        for cause, n in sorted(self.causes.items(), key=lambda kv: -kv[1]):
            first = next(r for r in self.results if r.failure is not None and
                         r.failure.cause.value == cause)
            lines.append(f"  {n} x {cause}  (e.g. {first.failure})")
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {"format": "lgp-force/simulation@1", "trials": self.trials,
                "successes": self.successes, "rate": self.rate,
                "wilson95": list(self.interval), "causes": self.causes,
                "simulations": self.simulations, "seconds": self.seconds,
                "friction": self.friction,
                "results": [{"ok": r.ok, "cause": None if r.ok else r.failure.cause.value,
                             "t": None if r.ok else r.failure.t,
                             "detail": None if r.ok else r.failure.detail,
                             "friction": r.friction,
                             "travel": {str(k): v for k, v in r.travel.items()},
                             "sim_time": r.sim_time} for r in self.results]}


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (successes of n)::

        (p + z^2/2n -+ z sqrt(p (1 - p)/n + z^2/4n^2)) / (1 + z^2/n),  p = successes / n
    """
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def _apply_overrides(fm: dict, overrides: Mapping[str, str | float]) -> dict:
    """The plan's friction map with ``overrides`` (``"a.b"`` -> number or distribution
    text) applied; an unknown pair or a bad value raises ``ValueError`` naming it."""
    from lgp_force.errors import ParameterError
    from lgp_force.model.params import FrictionSpec

    out = {k: {"dist": d, "params": list(p)} for k, (d, p) in fm.items()}
    for key, value in overrides.items():
        pair = key.split(".")
        if len(pair) != 2 or not all(pair):
            raise ValueError(f"--set friction.{key}: a friction pair is friction.A.B")
        known = key if key in out else f"{pair[1]}.{pair[0]}"
        if known not in out:
            raise ValueError(f"--set friction.{key}: the plan has no friction pair {key} "
                             f"(its pairs: {', '.join(out) or 'none'})")
        a, b = known.split(".")
        try:
            if isinstance(value, int | float) or _is_number(value):
                spec = FrictionSpec.from_json(a, b, out[known]).with_nominal(float(value))
            else:
                spec = FrictionSpec.parse(a, b, str(value), key=f"friction.{key}")
        except ParameterError as exc:
            raise ValueError(f"--set friction.{key}={value}: {exc}") from None
        out[known] = spec.to_json()
    return out


def _is_number(text) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True


def _nominal(dist: str, prm) -> float:
    if dist == "uniform":
        return 0.5 * (prm[0] + prm[1])
    return float(prm[0])


def simulate(plan, *, options: SimOptions | None = None, progress=None, **kw) -> SimReport:
    """Run ``options.trials`` simulated executions of the solved ``plan`` (a plan dict, or
    a ``Plan``; module docstring). The options as a ``SimOptions``, or as its fields by
    keyword (``simulate(plan, trials=50, friction="nominal")``). ``progress(i, n)`` is
    called after each distinct simulation."""
    from lgp_force.sim.model import build_model
    from lgp_force.sim.trial import Trial, TrialResult

    if hasattr(plan, "to_json"):
        plan = plan.to_json()
    if options is None:
        if "friction" in kw:
            kw["friction"] = FrictionMode(kw["friction"])
        options = SimOptions(**kw)
    elif kw:
        raise TypeError("give the options as a SimOptions or as keywords, not both")
    opts = options
    if int(opts.trials) < 1:
        raise ValueError(f"trials = {opts.trials}: need at least 1")
    if plan.get("status") != "solved":
        raise PlanFormatError(f"the plan's status is {plan.get('status')!r}, not 'solved'")
    t0 = time.perf_counter()
    fm = _apply_overrides(friction_map(plan), opts.overrides)
    rng = np.random.default_rng(opts.seed)
    keys = sorted(fm)
    n = int(opts.trials)
    if opts.friction is FrictionMode.NOMINAL:
        draws = np.array([[_nominal(fm[k]["dist"], fm[k]["params"]) for k in keys]] * n)
    else:
        draws = np.stack([sample_friction(fm[k]["dist"], tuple(fm[k]["params"]), rng, n)
                          for k in keys], axis=1) if keys else np.zeros((n, 0))
    sm = build_model(plan)
    default = sm.params.incidental_friction
    done: dict[tuple, TrialResult] = {}
    results = []
    for i in range(n):
        key = tuple(np.round(draws[i], 12))
        friction = dict(zip(keys, (float(v) for v in draws[i]), strict=True))
        if key not in done:
            sm.set_friction(friction, default)
            res = Trial(sm, plan, record=opts.record and not done).run()
            done[key] = res
            if progress is not None:
                progress(len(done), n)
        r = done[key]
        results.append(TrialResult(r.ok, r.failure, friction, r.travel, r.sim_time,
                                   r.frames if i == 0 else []))
    succ = sum(r.ok for r in results)
    causes = Counter(r.failure.cause.value for r in results if not r.ok)
    return SimReport(n, succ, wilson(succ, n), dict(causes), tuple(results), fm, len(done),
                     time.perf_counter() - t0)


__all__ = ["FrictionMode", "SimOptions", "SimReport", "simulate", "wilson"]
