"""Friction distributions (``lgp_force.model.params.FrictionSpec``, overrides through
``ParamTable.with_overrides``) and their chance terms as CasADi expressions
(``lgp_force.physics.robust``): values against ``math.erf`` / ``math.erfc`` and numpy, gradients
against finite differences, monotonicity, finiteness of the logs far in the tails."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from lgp_force.model.params import (
    FRICTION_RANGE,
    FrictionSpec,
    Param,
    ParameterError,
    ParamTable,
    Uncertainty,
    friction_param,
    friction_table_json,
)
from lgp_force.physics import robust

NORMAL = FrictionSpec.normal("bottle", "table", 0.15, 0.03)
WIDE = FrictionSpec.normal("bottle", "table", 0.1, 0.2)  # 31 % of N(0.1, 0.2^2) is below 0
UNIFORM = FrictionSpec.uniform("pad", "cap", 0.2, 0.4)
FIXED = FrictionSpec.fixed("pad", "cap", 0.6)


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def _trunc_cdf(x: float, mean: float, sd: float) -> float:
    """Reference: (Phi(z) - Phi(z0)) / (1 - Phi(z0)) with math.erf."""
    if x <= 0:
        return 0.0
    z0 = _phi(-mean / sd)
    return (_phi((x - mean) / sd) - z0) / (1.0 - z0)


def _table(**extra) -> ParamTable:
    """The bottle domain's friction layout: plain values plus spreads (std of mu)."""
    ps = [friction_param("bottle", "table", 0.15, "base on the table"),
          friction_param("pad", "cap", 0.6, "pads on the cap"),
          Param("friction_spread.bottle.table", 0.03, "-", *FRICTION_RANGE, "std of mu"),
          Param("mass.bottle", 0.3, "kg", 1e-3, 20.0, "bottle")]
    return ParamTable(ps).with_overrides(extra or None)


# -------------------------------------------------------------------- FrictionSpec


@pytest.mark.parametrize("spec", [NORMAL, WIDE])
def test_truncated_normal_cdf_against_erf(spec):
    mean, sd = spec.params
    for x in np.linspace(-0.1, mean + 6 * sd, 41):
        assert spec.cdf(x) == pytest.approx(_trunc_cdf(x, mean, sd), abs=1e-14)
        assert spec.survival(x) == pytest.approx(1.0 - _trunc_cdf(x, mean, sd), abs=1e-14)
    # deep upper tail: relative precision where 1 - cdf underflows in the reference
    x = mean + 20 * sd
    ref = 0.5 * math.erfc(20 / math.sqrt(2)) / (1.0 - _phi(-mean / sd))
    assert spec.survival(x) == pytest.approx(ref, rel=1e-12)


def test_uniform_and_fixed_cdf():
    assert [UNIFORM.cdf(x) for x in (0.1, 0.2, 0.25, 0.4, 0.5)] == pytest.approx(
        [0, 0, 0.25, 1, 1])
    assert FIXED.cdf(0.59) == 0.0 and FIXED.cdf(0.6) == 1.0
    assert FIXED.survival(0.6) == 1.0 and FIXED.survival(0.61) == 0.0


@pytest.mark.parametrize("spec", [NORMAL, WIDE, UNIFORM])
def test_quantile_inverts_the_cdf(spec):
    for p in (1e-12, 1e-6, 0.01, 0.3, 0.5, 0.9, 1 - 1e-6):
        x = spec.quantile(p)
        assert spec.cdf(x) == pytest.approx(p, rel=1e-9, abs=1e-15), (p, x)
    assert spec.quantile(0.0) == spec.support[0]
    if spec.model is Uncertainty.NORMAL:  # upper(eps): the 1 - eps quantile, from the tail
        assert spec.survival(spec.upper(1e-9)) == pytest.approx(1e-9, rel=1e-6)
    else:
        assert spec.upper() == spec.support[1]


def test_upper_is_the_most_favourable_mu():
    assert UNIFORM.upper() == 0.4 and FIXED.upper() == 0.6
    # N(0.15, 0.03^2): the 1 - 1e-9 quantile is 5.998 sd above the mean (truncation ~0)
    assert NORMAL.upper() == pytest.approx(0.15 + 5.997807 * 0.03, rel=1e-6)
    with pytest.raises(ValueError, match="not in"):
        NORMAL.quantile(1.5)


def test_sampling_matches_the_distributions():
    rng = np.random.default_rng(0)
    n = 200_000
    for spec in (NORMAL, WIDE, UNIFORM):
        x = spec.sample(rng, n)
        assert x.shape == (n,) and x.min() >= spec.support[0] and x.max() <= spec.support[1]
        for p in (0.1, 0.5, 0.9):  # empirical cdf at the quantiles (3 s.e.)
            assert abs(np.mean(x <= spec.quantile(p)) - p) <= 3 * math.sqrt(p * (1 - p) / n)
    mean, sd = WIDE.params
    a = -mean / sd  # truncated normal mean: mean + sd phi(a) / (1 - Phi(a))
    ref = mean + sd * math.exp(-a * a / 2) / math.sqrt(2 * math.pi) / (1 - _phi(a))
    assert WIDE.sample(rng, n).mean() == pytest.approx(ref, abs=4 * sd / math.sqrt(n))
    assert np.all(FIXED.sample(rng, 5) == 0.6)


def test_nominal_spread_json_and_text():
    assert (NORMAL.nominal, NORMAL.spread) == (0.15, 0.03)
    assert UNIFORM.nominal == pytest.approx(0.3)
    assert UNIFORM.spread == pytest.approx(0.2 / math.sqrt(12))
    assert str(UNIFORM) == "uniform(0.2, 0.4)" and str(FIXED) == "fixed(0.6)"
    assert FrictionSpec.from_json("pad", "cap", UNIFORM.to_json()) == UNIFORM
    assert FrictionSpec.normal("a", "b", 0.3, 0.0) == FrictionSpec.fixed("a", "b", 0.3)
    with pytest.raises(ValueError, match="lo < hi"):
        FrictionSpec.uniform("a", "b", 0.4, 0.2)


# ----------------------------------------------------------------- the table, --set


def test_plain_values_and_spreads_give_distributions():
    P = _table()
    assert P.friction("table", "bottle") == NORMAL  # symmetric lookup, table order
    assert P.friction("pad", "cap") == FIXED
    assert P["friction.bottle.table"] == 0.15
    assert friction_table_json(P) == {"bottle.table": {"dist": "normal", "params": [0.15, 0.03]},
                                      "pad.cap": {"dist": "fixed", "params": [0.6]}}


def test_set_a_distribution():
    P = _table(**{"friction.bottle.table": "normal(0.3,0.05)",
                  "friction.pad.cap": "uniform(0.2, 0.4)"})
    assert P.friction("bottle", "table") == FrictionSpec.normal("bottle", "table", 0.3, 0.05)
    assert P["friction.bottle.table"] == 0.3 and P["friction_spread.bottle.table"] == 0.05
    assert P.friction("pad", "cap") == UNIFORM and P["friction.pad.cap"] == pytest.approx(0.3)
    assert _table(**{"friction.pad.cap": "FIXED( 0.7 )"}).friction("pad", "cap").params == (0.7,)


def test_a_plain_number_keeps_the_spread():
    P = _table(**{"friction.bottle.table": 0.3})
    assert P.friction("bottle", "table") == FrictionSpec.normal("bottle", "table", 0.3, 0.03)
    Q = _table(**{"friction.pad.cap": "uniform(0.2,0.4)"}).with_overrides(
        {"friction.pad.cap": "0.5"})
    assert Q.friction("pad", "cap").params == pytest.approx((0.4, 0.6))
    R = _table(**{"friction_spread.bottle.table": 0.0})  # no spread: a fixed coefficient
    assert R.friction("bottle", "table") == FrictionSpec.fixed("bottle", "table", 0.15)
    S = _table(**{"friction.bottle.table": 0.2, "friction_spread.bottle.table": 0.04})
    assert S.friction("bottle", "table") == FrictionSpec.normal("bottle", "table", 0.2, 0.04)


@pytest.mark.parametrize("overrides,needle", [
    ({"friction.bottle.table": "uniform(0.4,0.2)"},
     "friction.bottle.table='uniform(0.4,0.2)': needs lo < hi"),
    ({"friction.bottle.table": "normal(0.3,-0.1)"},
     "friction.bottle.table='normal(0.3,-0.1)': sd -0.1 must be >= 0"),
    ({"friction.bottle.table": "uniform(0.2,3.5)"},
     "friction.bottle.table='uniform(0.2,3.5)': [0.2, 3.5] is outside [0, 3]"),
    ({"friction.bottle.table": "normal(4, 0.1)"}, "mean 4 is outside [0, 3]"),
    ({"friction.bottle.table": "normal(0.3)"}, "expected normal(MEAN, SD)"),
    ({"friction.bottle.table": "gamma(1, 2)"}, "unknown distribution 'gamma'"),
    ({"friction.bottle.table": "normal(a, b)"}, "normal(MEAN, SD) needs numbers"),
    ({"friction.pad.cap": "abc"}, "friction.pad.cap='abc': not a number"),
    ({"friction.bottle.table": 3.5}, "friction.bottle.table=3.5 is outside [0, 3]"),
    ({"friction.bottle.table": "normal(0.3,0.05)", "friction_spread.bottle.table": 0.1},
     "friction_spread.bottle.table=0.1: friction.bottle.table is set to the distribution"),
    ({"mass.bottle": "normal(1, 0.1)"}, "mass.bottle='normal(1, 0.1)': not a number"),
])
def test_bad_distributions_name_key_and_value(overrides, needle):
    with pytest.raises(ParameterError) as exc:
        _table(**overrides)
    assert needle in str(exc.value), str(exc.value)


def test_shifting_a_uniform_out_of_range_is_refused():
    P = _table(**{"friction.pad.cap": "uniform(0, 0.4)"})
    with pytest.raises(ParameterError, match=r"friction.pad.cap=0.1: keeping the spread of "
                                             r"uniform\(0, 0.4\)"):
        P.with_overrides({"friction.pad.cap": 0.1})


def test_bottle_domain_pairs_all_have_distributions():
    from domains.bottle.scene import default_params

    P = default_params()
    keys = [k for k in P.keys() if k.startswith("friction.")]
    assert keys and all(P.param(k).dist is not None for k in keys)
    assert str(P.friction("bottle", "table")) == "normal(0.15, 0.03)"
    assert P.friction("vise_jaw", "bottle").model is Uncertainty.FIXED


# ------------------------------------------------------------------- robust.py


def _fn(spec, kind=ca.SX):
    m = kind.sym("m")
    P, lP = robust.success_probability_expr(spec, m), robust.log_success_expr(spec, m)
    return ca.Function("p", [m], [P, lP, ca.gradient(P, m), ca.gradient(lP, m)])


def _eval(f, m):
    return [float(v) for v in f(m)]


@pytest.mark.parametrize("spec", [NORMAL, WIDE])
def test_normal_success_probability_against_erfc(spec):
    f = _fn(spec)
    for m in np.linspace(0.0, spec.params[0] + 8 * spec.params[1], 60):
        P, lP, _, _ = _eval(f, m)
        ref = spec.survival(m)
        assert P == pytest.approx(ref, rel=1e-11, abs=1e-300)
        assert lP == pytest.approx(math.log(ref), rel=1e-11, abs=1e-12)


def test_normal_log_stays_finite_far_in_the_tail():
    f = _fn(NORMAL)
    for k in (30, 38, 100, 1e4):  # z = k sd above the mean: erfc underflows beyond ~27
        m = 0.15 + k * 0.03
        P, lP, _, dlP = _eval(f, m)
        z = k / math.sqrt(2)
        asym = -z * z - math.log(z * math.sqrt(math.pi)) - math.log(NORMAL._tail0() * 2)
        assert math.isfinite(lP) and math.isfinite(dlP) and P >= 0.0
        assert lP == pytest.approx(asym, rel=1e-3)  # leading asymptotic terms
        assert dlP < 0


def test_uniform_smooth_clamp():
    f = _fn(UNIFORM)
    k = robust.UNIFORM_SMOOTHING
    for m in np.linspace(0.2 + 0.05 * 0.2, 0.4 - 0.05 * 0.2, 30):  # away from the ends
        assert _eval(f, m)[0] == pytest.approx(UNIFORM.survival(m), abs=1e-12)
    assert _eval(f, 0.4)[0] == pytest.approx(k * math.log(2), rel=1e-9)
    assert _eval(f, 0.2)[0] == pytest.approx(1 - k * math.log(2), rel=1e-9)
    assert _eval(f, 0.1)[0] == pytest.approx(1.0, abs=1e-12)
    for m in (0.41, 0.5, 3.0, 100.0):  # above hi: tiny, yet its log is finite and linear
        P, lP, _, dlP = _eval(f, m)
        t = (0.4 - m) / 0.2
        assert 0.0 <= P < 1e-6 and math.isfinite(lP)
        assert lP == pytest.approx(math.log(k) + t / k, rel=1e-9)
        assert dlP == pytest.approx(-1.0 / (0.2 * k), rel=1e-6)


def test_fixed_smooth_step():
    f = _fn(FIXED)
    assert _eval(f, 0.6)[0] == pytest.approx(0.5)
    assert _eval(f, 0.59)[0] == pytest.approx(1.0, abs=1e-6)
    assert _eval(f, 0.61)[0] == pytest.approx(0.0, abs=1e-6)
    assert math.isfinite(_eval(f, 10.0)[1])


@pytest.mark.parametrize("spec", [NORMAL, WIDE, UNIFORM, FIXED])
def test_gradients_against_finite_differences(spec):
    f = _fn(spec)
    lo, hi = spec.support
    hi = min(hi, spec.nominal + 6 * spec.spread) if spec.spread else spec.nominal
    ms = np.linspace(max(lo - 0.05, 1e-3), hi + 0.05, 37)
    h = 1e-7
    for m in ms:
        _, _, dP, dlP = _eval(f, m)
        Pp, lPp = _eval(f, m + h)[:2]
        Pm, lPm = _eval(f, m - h)[:2]
        assert dP == pytest.approx((Pp - Pm) / (2 * h), rel=1e-5, abs=1e-6), m
        assert dlP == pytest.approx((lPp - lPm) / (2 * h), rel=1e-5, abs=1e-5), m


@pytest.mark.parametrize("spec", [NORMAL, WIDE, UNIFORM, FIXED])
def test_monotone_decreasing(spec):
    f = _fn(spec)
    ms = np.linspace(0.0, 1.5, 3001)
    out = np.array([_eval(f, m)[:2] for m in ms])
    assert np.all(np.diff(out[:, 0]) <= 1e-15) and np.all(np.diff(out[:, 1]) <= 1e-12)
    assert np.all(np.isfinite(out[:, 1]))


def test_mx_symbols_and_the_erfc_switch():
    f = _fn(NORMAL, ca.MX)
    assert _eval(f, 0.2)[0] == pytest.approx(NORMAL.survival(0.2), rel=1e-12)
    x = ca.SX.sym("x")
    g = ca.Function("g", [x], [robust.erfc_expr(x), robust.log_erfc_expr(x)])
    for v in (-4.0, 0.0, 1.0, 2.4999, 2.5, 2.5001, 5.0, 20.0):
        e, le = (float(o) for o in g(v))
        assert e == pytest.approx(math.erfc(v), rel=1e-12)
        assert le == pytest.approx(math.log(math.erfc(v)), rel=1e-12)
