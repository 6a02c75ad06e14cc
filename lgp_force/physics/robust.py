"""Friction chance terms as smooth CasADi expressions (groundwork for robust planning).

A stability term that holds when the true friction coefficient of its material pair is at
least ``m`` (the *needed* friction: ``mu0 sqrt(u)`` for a friction ellipsoid at utilisation
u, ``mu0 u`` for a cone hull; ``lgp_force.check.plan_check.LinkTerm.needed_mu``) holds with the
probability

    P(m) = P(mu_true >= m) = 1 - F(m)

under the pair's distribution (:class:`lgp_force.model.params.FrictionSpec`). The builders below
return ``P(m)`` and ``log P(m)`` for a CasADi symbol (``SX`` / ``MX``, or a ``DM`` value) ``m``;
both are smooth, ``log P`` stays finite far into the tails (a chance constraint is best
written as ``log P(m) >= log(1 - eps)``, a sum of logs for independent pairs):

* ``normal(mean, sd)`` truncated at 0: ``P(m) = erfc(z / sqrt 2) / erfc(z0 / sqrt 2)``, ``z =
  (m - mean)/sd``, ``z0 = -mean/sd`` (the renormalisation of the truncation). Exact for m >=
  0 -- a needed friction is never negative; below 0 it continues smoothly above 1 (not
  clamped, to stay smooth). CasADi has ``erf`` but no ``erfc``: ``erfc(x) = 1 - erf(x)`` for x
  <= 2.5 (relative error < 1e-12 there), and ``exp(-x^2) K(x) / sqrt(pi)`` above, ``K``
  Laplace's continued fraction ``1/(x + (1/2)/(x + 1/(x + (3/2)/(x + ...))))`` at depth 40
  (relative error < 1e-15 for x >= 2.5); ``log erfc`` uses ``-x^2 + log(K(x)/sqrt(pi))``
  there, finite for any x. The two branches meet to ~1e-12 (relative).
* ``uniform(lo, hi)``: ``P = clamp((hi - m)/(hi - lo), 0, 1)`` smoothed as ``k (sp(t/k) -
  sp((t - 1)/k))``, ``t = (hi - m)/(hi - lo)``, ``sp`` = softplus, ``k = UNIFORM_SMOOTHING =
  1e-3`` (the width, a fraction of the range). It lies in (0, 1), increases with t, is
  within ``k log 2`` (7e-4) of the clamp at the ends and within ``k exp(-d/k)`` at a distance
  d (range fractions) from them. ``log P`` is ``log k + t/k + log1p(-exp(t/k)/2)`` for t/k <
  -30 (error < 1e-26), so it decreases linearly instead of underflowing.
* ``fixed(mu)``: the step ``m <= mu`` as the logistic ``sigma((mu - m)/w)``, ``w =
  FIXED_SMOOTHING * mu`` (1e-6 for mu = 0); ``log P = -sp(-(mu - m)/w)``.

Every ``if_else`` branch is evaluated on an argument clamped to its own range, so neither
the value nor the derivative of the unused branch can be inf or NaN.
"""

from __future__ import annotations

import math

import casadi as ca

from lgp_force.model.params import FrictionSpec, Uncertainty

#: erfc(x): 1 - erf(x) up to here, the continued fraction above.
ERFC_SWITCH = 2.5
#: Depth of the continued fraction of erfc (x >= ERFC_SWITCH).
ERFC_CF_DEPTH = 40
#: Width of the smoothed clamp of a uniform distribution, as a fraction of its range.
UNIFORM_SMOOTHING = 1e-3
#: Width of the smoothed step of a fixed coefficient, as a fraction of it.
FIXED_SMOOTHING = 1e-3
#: Below this argument (t/k) the uniform's log P uses its exponential tail.
_UNIFORM_TAIL = -30.0
_LOG_SQRT_PI = 0.5 * math.log(math.pi)


def _erfc_cf(x):
    """``K(x) = sqrt(pi) exp(x^2) erfc(x)`` by Laplace's continued fraction (x >= 2.5)."""
    t = x
    for n in range(ERFC_CF_DEPTH, 0, -1):
        t = x + (0.5 * n) / t
    return 1.0 / t


def erfc_expr(x):
    """``erfc(x)`` of a CasADi expression, precise in the upper tail (module docstring)."""
    hi, lo = ca.fmax(x, ERFC_SWITCH), ca.fmin(x, ERFC_SWITCH)
    return ca.if_else(x > ERFC_SWITCH, ca.exp(-hi * hi - _LOG_SQRT_PI) * _erfc_cf(hi),
                      1.0 - ca.erf(lo))


def log_erfc_expr(x):
    """``log erfc(x)``, finite for every x (module docstring)."""
    hi, lo = ca.fmax(x, ERFC_SWITCH), ca.fmin(x, ERFC_SWITCH)
    return ca.if_else(x > ERFC_SWITCH, -hi * hi - _LOG_SQRT_PI + ca.log(_erfc_cf(hi)),
                      ca.log(1.0 - ca.erf(lo)))


def _softplus(a):
    """``log(1 + exp(a))`` without overflow."""
    return ca.fmax(a, 0.0) + ca.log1p(ca.exp(-ca.fabs(a)))


def _normal_args(spec: FrictionSpec, m):
    mean, sd = spec.params
    z = (m - mean) / (sd * math.sqrt(2.0))
    denom = math.erfc(-mean / (sd * math.sqrt(2.0)))  # 2 P(N(mean, sd^2) >= 0)
    return z, denom


def _uniform_arg(spec: FrictionSpec, m):
    lo, hi = spec.params
    return (hi - m) / ((hi - lo) * UNIFORM_SMOOTHING)  # t / k


def _fixed_arg(spec: FrictionSpec, m):
    mu = spec.params[0]
    w = FIXED_SMOOTHING * mu if mu > 0 else 1e-6
    return (mu - m) / w


def success_probability_expr(spec: FrictionSpec, m):
    """``P(mu_true >= m)`` under ``spec`` as a smooth CasADi expression of ``m`` (a needed
    friction coefficient, dimensionless); see the module docstring for each family."""
    if spec.model is Uncertainty.NORMAL:
        z, denom = _normal_args(spec, m)
        return erfc_expr(z) / denom
    if spec.model is Uncertainty.UNIFORM:
        a, b = _uniform_arg(spec, m), 1.0 / UNIFORM_SMOOTHING
        return UNIFORM_SMOOTHING * (_softplus(a) - _softplus(a - b))
    x = _fixed_arg(spec, m)
    return 1.0 / (1.0 + ca.exp(-x))


def log_success_expr(spec: FrictionSpec, m):
    """``log P(mu_true >= m)`` (:func:`success_probability_expr`), written to stay finite
    and smooth far into the tails."""
    if spec.model is Uncertainty.NORMAL:
        z, denom = _normal_args(spec, m)
        return log_erfc_expr(z) - math.log(denom)
    if spec.model is Uncertainty.UNIFORM:
        a, b = _uniform_arg(spec, m), 1.0 / UNIFORM_SMOOTHING
        a_lo, a_hi = ca.fmin(a, _UNIFORM_TAIL), ca.fmax(a, _UNIFORM_TAIL)
        k = UNIFORM_SMOOTHING
        tail = math.log(k) + a_lo + ca.log1p(-0.5 * ca.exp(a_lo))
        body = ca.log(k * (_softplus(a_hi) - _softplus(a_hi - b)))
        return ca.if_else(a < _UNIFORM_TAIL, tail, body)
    return -_softplus(-_fixed_arg(spec, m))
