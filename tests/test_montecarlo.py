"""Monte-Carlo check of the chains under uncertain friction (``lgp_force.check.montecarlo``) on
hand-built chains with known utilisations; the fractions are compared with the analytic
probabilities of ``lgp_force.model.params.FrictionSpec`` (an independent implementation of the
distributions) within 3 standard errors."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from lgp_force.check import command
from lgp_force.check import plan_check as check
from lgp_force.check.montecarlo import monte_carlo
from lgp_force.check.plan_check import SURFACE_TOL, PlanFormatError
from lgp_force.model.params import FrictionSpec, ParamTable, friction_param, friction_table_json
from tests._beam_plan import beam_chain, beam_plan

GRASP = {"grip_N": 10.0, "mu": 0.5, "pad_radius": 0.01, "c": 0.6}


def _grasp_link(fx: float = 6.0, pair=("pad", "cap")) -> dict:
    """A hand's grasp carrying f_x: u = f_x^2 / (2 mu N)^2 = 36/100 = 0.36 at mu 0.5, so it
    needs mu >= 0.5 sqrt(0.36) = 0.3."""
    return {"model": "grasp", "between": ["right", "cap"], "X_W": [0, 0, 0, 0, 0, 0, 1],
            "w": [fx, 0, 0, 0, 0, 0],
            "params": {"mu": 0.5, "N": 10.0, "r": 0.01, "c": 0.6, "round_axis": "z",
                       "R": 0.02, "pair": list(pair)}}


def _patch_link(pair=("table", "bottle"), fx=2.4, cop=0.0) -> dict:
    """The bottle's base on the table, N = 20 N, f_x = 2.4 N at mu 0.15: friction
    utilisation (2.4 / 3)^2 = 0.64, needed mu = 0.15 * 0.8 = 0.12."""
    return {"model": "patch", "between": ["table", "bottle"], "X_W": [0, 0, 0, 0, 0, 0, 1],
            "w": [fx, 0, 20.0, cop, 0, 0],
            "params": {"mu": 0.15, "r": 0.04, "c": 0.6, "pair": list(pair)}}


def _plan(links, friction) -> dict:
    return {"friction": friction,
            "actions": [{"name": "push_twist", "keyframe": {"chains": [
                {"name": "exertion", "links": links, "bodies": []}]}}]}


def _within_3se(fraction: float, p: float, n: int) -> bool:
    return abs(fraction - p) <= 3.0 * math.sqrt(p * (1.0 - p) / n)


def test_grasp_uniform_matches_analytic():
    spec = FrictionSpec.uniform("pad", "cap", 0.2, 0.5)
    plan = _plan([_grasp_link()], {"pad.cap": spec.to_json()})
    mc = monte_carlo(plan, n=10_000, seed=0)
    need = 0.3 / math.sqrt(1.0 + SURFACE_TOL)
    assert mc.needed == {"pad.cap": pytest.approx(need, rel=1e-12)}
    p = spec.survival(need)
    assert p == pytest.approx(2.0 / 3.0, rel=1e-5)
    assert _within_3se(mc.fraction, p, mc.n), (mc.fraction, p)
    assert mc.standard_error == pytest.approx(math.sqrt(mc.fraction * (1 - mc.fraction) / mc.n))
    (pn,) = mc.pairs
    assert pn.fraction == mc.fraction and pn.n_terms == 1 and pn.dist == "uniform(0.2, 0.5)"
    assert "grasp limit surface" in pn.binding and pn.binding.startswith("keyframe 0")
    assert mc.n_terms == 1 and mc.failed == ()
    assert monte_carlo(plan, n=10_000, seed=0) == mc  # seeded
    assert monte_carlo(plan, n=10_000, seed=1).fraction != mc.fraction


def test_two_independent_pairs_multiply_and_pairs_match_either_order():
    grasp = FrictionSpec.uniform("pad", "cap", 0.2, 0.5)
    table = FrictionSpec.normal("bottle", "table", 0.15, 0.03)
    plan = _plan([_grasp_link(), _patch_link(pair=("table", "bottle"))],
                 {"pad.cap": grasp.to_json(), "bottle.table": table.to_json()})
    mc = monte_carlo(plan, n=20_000, seed=2)
    assert set(mc.needed) == {"pad.cap", "bottle.table"}
    need_t = 0.12 / math.sqrt(1.0 + SURFACE_TOL)
    assert mc.needed["bottle.table"] == pytest.approx(need_t, rel=1e-12)
    p = grasp.survival(0.3 / math.sqrt(1 + SURFACE_TOL)) * table.survival(need_t)
    assert _within_3se(mc.fraction, p, mc.n), (mc.fraction, p)
    # patch unilateral and centre of pressure hold: 3 patch terms + 1 grasp term
    assert mc.n_terms == 4 and mc.failed == ()


def test_the_largest_need_of_a_pair_binds():
    links = [_grasp_link(6.0), _grasp_link(8.0)]  # needs 0.3 and 0.4
    spec = FrictionSpec.normal("pad", "cap", 0.45, 0.1)
    mc = monte_carlo(_plan(links, {"pad.cap": spec.to_json()}), n=10_000, seed=3)
    assert mc.needed["pad.cap"] == pytest.approx(0.4, rel=1e-6)
    assert "link 1" in mc.pairs[0].binding and mc.pairs[0].n_terms == 2
    assert _within_3se(mc.fraction, spec.survival(0.4), mc.n)


def test_cone_hull_needs_mu0_times_u():
    """The beam twisted by 2 N m: the hull's utilisation u at mu 0.5 scales as 0.5/mu."""
    chain = beam_chain(0.1, tau=2.0)
    u = check.link_terms(chain["links"][0])[-1].utilisation
    assert 0.5 < u < 1.0
    spec = FrictionSpec.uniform("beam", "table", 0.2, 0.7)
    plan = beam_plan([chain], {"beam.table": spec.to_json()})
    mc = monte_carlo(plan, n=10_000, seed=4)
    need = 0.5 * u / (1.0 + SURFACE_TOL)
    assert mc.needed == {"beam.table": pytest.approx(need, rel=1e-12)}
    assert _within_3se(mc.fraction, spec.survival(need), mc.n)


@pytest.mark.parametrize("model", ["grasp", "patch", "cone_hull"])
def test_scaling_is_exact(model):
    """Re-evaluating the term at a sampled mu (the checker's own function) agrees with the
    threshold mu >= needed_mu that the Monte Carlo uses."""
    link = {"grasp": _grasp_link(), "patch": _patch_link(),
            "cone_hull": beam_chain(0.1, tau=2.0)["links"][0]}[model]
    term = next(t for t in check.link_terms(link) if t.mu_power > 0)
    need = term.needed_mu()
    for mu in np.r_[np.linspace(0.05, 1.0, 23), need * (1 + 1e-7), need * (1 - 1e-7)]:
        ln = copy.deepcopy(link)
        ln["params"]["mu"] = float(mu)
        t = next(t for t in check.link_terms(ln) if t.mu_power > 0)
        assert t.ok == (mu >= need), (mu, need, t.utilisation)
        assert t.utilisation == pytest.approx(term.utilisation * (term.mu / mu) ** term.mu_power,
                                              rel=1e-6)


def test_fixed_friction_and_friction_independent_failures():
    fixed = {"pad.cap": FrictionSpec.fixed("pad", "cap", 0.5).to_json(),
             "table.bottle": FrictionSpec.fixed("table", "bottle", 0.15).to_json()}
    mc = monte_carlo(_plan([_grasp_link(), _patch_link(pair=("bottle", "table"))], fixed),
                     n=1000)
    assert mc.fraction == 1.0 and mc.standard_error == 0.0
    # the centre of pressure outside the base (0.9 N m > r N = 0.8 N m): nothing helps
    mc = monte_carlo(_plan([_grasp_link(), _patch_link(cop=0.9)], fixed), n=1000)
    assert mc.fraction == 0.0 and len(mc.failed) == 1
    assert "patch centre of pressure" in mc.failed[0] and "centre of pressure 1.2656" in \
        mc.failed[0], mc.failed
    assert "friction-independent term fails" in mc.summary()


def test_format_errors_name_what_is_missing():
    with pytest.raises(PlanFormatError, match="no \"friction\" map"):
        monte_carlo({"actions": []})
    with pytest.raises(PlanFormatError, match="pad.cap is not in the plan's friction map"):
        monte_carlo(_plan([_grasp_link()], {"bottle.table": {"dist": "fixed", "params": [1]}}))
    with pytest.raises(PlanFormatError, match=r"friction\['pad.cap'\].*lo <= hi"):
        monte_carlo(_plan([_grasp_link()], {"pad.cap": {"dist": "uniform", "params": [2, 1]}}))
    with pytest.raises(PlanFormatError, match="needs dist"):
        monte_carlo(_plan([_grasp_link()], {"pad.cap": {"dist": "gamma", "params": [2, 1]}}))
    no_pair = _grasp_link()
    del no_pair["params"]["pair"]
    with pytest.raises(PlanFormatError, match="without params.pair"):
        monte_carlo(_plan([no_pair], {}))


def test_friction_table_json_feeds_the_monte_carlo():
    P = ParamTable([friction_param("pad", "cap", "uniform(0.2, 0.5)", "pads on the cap"),
                    friction_param("bottle", "table", 0.15, "base on the table")])
    fm = friction_table_json(P)
    assert fm == {"pad.cap": {"dist": "uniform", "params": [0.2, 0.5]},
                  "bottle.table": {"dist": "fixed", "params": [0.15]}}
    assert json.loads(json.dumps(fm)) == fm
    mc = monte_carlo(_plan([_grasp_link()], fm), n=4000, seed=5)
    assert _within_3se(mc.fraction, 2.0 / 3.0, mc.n)


def test_summary_reads():
    spec = FrictionSpec.normal("pad", "cap", 0.45, 0.1)
    s = monte_carlo(_plan([_grasp_link()], {"pad.cap": spec.to_json()}), n=2000).summary()
    assert s.startswith("Monte Carlo (2000 samples, seed 0): every chain term holds in ")
    assert "pad.cap normal(0.45, 0.1): needs >= 0.3, met in" in s, s


def test_cli_check_with_monte_carlo(tmp_path, capsys):
    spec = FrictionSpec.uniform("beam", "table", 0.2, 0.7)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(beam_plan([beam_chain(0.1, tau=2.0)],
                                         {"beam.table": spec.to_json()})))
    assert command.main([str(path), "--mc", "3000", "--seed", "7"]) == 0
    out = capsys.readouterr().out
    assert "plan check: OK" in out and "Monte Carlo (3000 samples, seed 7)" in out, out
    assert "beam.table uniform(0.2, 0.7): needs >= " in out
    assert command.main([str(path), "--mc", "--quiet"]) == 0  # N left out: 10^4
    assert "Monte Carlo (10000 samples, seed 0)" in capsys.readouterr().out
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(beam_plan([beam_chain()])))
    assert command.main([str(bare), "--mc", "100"]) == 2
    assert "friction" in capsys.readouterr().err
    assert command.main([str(path), "--mc", "0"]) == 2
    assert command.main([str(bare)]) == 0  # without --mc the friction map is not needed
