"""The checker's friction-cone hull (``cone_hull``) and ``rigid`` link models
(``lgp_force.check.plan_check.cone_hull_utilisation``, ``link_terms``, ``check_plan``'s chains).

Every number is worked out by hand (``tests/_beam_plan.py``: a 0.4 m x 0.08 m beam of
4.7 N with a 25.5 N weight at x = 0.1 m); the LP is cross-checked against the planner's
own hull (``lgp_force.physics.mechanics.cone_hull_contains``, ProxQP) -- the checker itself does
not import it.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from lgp_force.check import plan_check as check
from lgp_force.physics import mechanics as mech
from tests._beam_plan import CORNERS, N_HAND, beam_chain, beam_plan, table_wrench

L, W, MU = 0.4, 0.08, 0.5
FZ = 4.7 + 25.5  # [N] beam + weight


def _hull(w, N=N_HAND, **kw) -> dict:
    args = {"mu": MU, "corners": CORNERS, "normal_forces": N, "generators": 8, "length": L,
            "width": W}
    args.update(kw)
    return check.cone_hull_utilisation(np.asarray(w, float), **args)


# ------------------------------------------------------------ cone_hull_utilisation


def test_loaded_beam_corner_forces_by_hand():
    w = table_wrench(0.1)
    np.testing.assert_allclose(w, [0, 0, 30.2, 0, -2.55, 0], atol=1e-12)
    r = _hull(w)
    assert r["failures"] == {}
    assert r["R_0"] == pytest.approx(2.35 + 25.5 * 0.25)  # beam/2 + W (1 - x_c/L), x_c = 0.3
    assert r["R_L"] == pytest.approx(2.35 + 25.5 * 0.75)
    np.testing.assert_allclose(r["model_normal_forces"], N_HAND, atol=1e-12)
    assert r["sum_error"] == pytest.approx(0.0, abs=1e-12)
    assert r["tip"] == 0.0 and r["hull"] == 0.0 and r["scale"] == math.inf


def test_push_along_the_beam_uses_all_the_friction():
    """A pure f_x: every corner's disc reaches mu N_i along d_0 = (1, 0) and the +-y corners
    of each end cancel their torques, so the capacity is mu sum N_i = 15.1 N."""
    w = table_wrench(0.1) + [10.0, 0, 0, 0, 0, 0]
    r = _hull(w)
    assert r["failures"] == {}
    assert r["hull"] == pytest.approx(10.0 / (MU * FZ), rel=1e-7)
    r = _hull(table_wrench(0.1) + [15.2, 0, 0, 0, 0, 0])
    assert r["hull"] == pytest.approx(15.2 / 15.1, rel=1e-7)
    assert "outside the friction-cone hull" in r["failures"]["hull"]


def test_twist_inside_and_outside_the_hull_symmetric_beam():
    """Weight at the centre: N_i = 30.2/4 = 7.55 N. The corner (0.2, 0.04) lies 11.3 deg off
    the x axis (< 22.5 deg), so of its octagon the vertex d = (0, 1) has the largest
    torque p x d = x = 0.2 m; the four corners' forces (0, +-mu N) cancel. Largest twist:
    mu sum_i N_i |x_i| = 0.5 * 30.2 * 0.2 = 3.02 N m."""
    N = [FZ / 4] * 4
    inside = _hull(table_wrench(0.0, tau=-3.0), N)  # the table resists the twist: +3.0
    assert inside["failures"] == {}
    assert inside["hull"] == pytest.approx(3.0 / 3.02, rel=1e-7)
    outside = _hull(table_wrench(0.0, tau=-3.05), N)
    assert outside["hull"] == pytest.approx(3.05 / 3.02, rel=1e-7)
    msg = outside["failures"]["hull"]
    assert set(outside["failures"]) == {"hull"}
    assert "utilisation 1.0099" in msg and "mu 0.5" in msg and "3.05" in msg, msg


def test_tipping_about_a_long_edge():
    """|tau_x| <= (W/2) f_z = 0.04 * 30.2 = 1.208 N m."""
    ok = _hull(table_wrench(0.1) + [0, 0, 0, 1.2, 0, 0])
    assert ok["failures"] == {} and ok["tip"] == pytest.approx(1.2 / 1.208)
    r = _hull(table_wrench(0.1) + [0, 0, 0, -1.3, 0, 0])
    assert set(r["failures"]) == {"tip"}
    assert r["tip"] == pytest.approx(1.3 / 1.208)
    assert "1.3 N m > (W/2) f_z = 1.208 N m" in r["failures"]["tip"], r["failures"]


def test_inconsistent_normal_forces():
    w = table_wrench(0.1)
    swapped = _hull(w, N_HAND[2:] + N_HAND[:2])  # the ends exchanged: the sum still holds
    assert set(swapped["failures"]) == {"load"}
    msg = swapped["failures"]["load"]
    assert "R_0 = 8.725 N, R_L = 21.475 N" in msg and "listed [10.7375, 10.7375" in msg, msg
    short = _hull(w, [4.0, 4.0, 10.0, 10.0])
    assert {"sum", "load"} <= set(short["failures"])
    assert "sum to 28 N, the wrench's f_z is 30.2 N" in short["failures"]["sum"]


def test_a_lifted_corner_pulls():
    """tau_y = -7 N m: R_0 = 15.1 - 17.5 = -2.4 N, the x = -L/2 end would have to pull."""
    w = np.array([0, 0, FZ, 0, -7.0, 0])
    N = [-1.2, -1.2, 16.3, 16.3]
    r = _hull(w, N)
    assert set(r["failures"]) == {"normal"}
    assert "corner 0 pulls (N_0 = -1.2 N < 0" in r["failures"]["normal"]


def test_corners_must_lie_on_the_beam_supports():
    corners = [[-0.15, -0.04], [-0.15, 0.04], [0.2, -0.04], [0.2, 0.04]]
    r = _hull(table_wrench(0.1), corners=corners)
    assert "corners" in r["failures"] and "x = +-L/2 = +-0.2 m" in r["failures"]["corners"]


@pytest.mark.parametrize("kw,needle", [
    ({"generators": 2}, "generators = 2"),
    ({"length": 0.0}, "length 0 m"),
    ({"normal_forces": [1.0, 2.0]}, "2 normal forces for 4 corners"),
])
def test_malformed_numbers(kw, needle):
    r = _hull(table_wrench(0.1), **kw)
    assert set(r["failures"]) == {"params"} and needle in r["failures"]["params"]
    r = check.cone_hull_utilisation(table_wrench(0.1), mu=MU, corners=CORNERS,
                                    normal_forces=N_HAND, length=L, width=W,
                                    load_model="cantilever")
    assert "unknown load model 'cantilever'" in r["failures"]["params"]


def test_hull_utilisation_scales_as_mu0_over_mu():
    w = table_wrench(0.1, tau=-1.0) + [3.0, -2.0, 0, 0, 0, 0]
    u = {mu: _hull(w, mu=mu)["hull"] for mu in (0.3, 0.5, 0.9)}
    for mu in (0.3, 0.9):
        assert u[mu] == pytest.approx(u[0.5] * 0.5 / mu, rel=1e-7)


def test_lp_agrees_with_the_planners_hull():
    """Independent LPs (HiGHS here, ProxQP in lgp_force.physics.mechanics): the same scale s."""
    rng = np.random.default_rng(3)
    P = np.array(CORNERS)
    for _ in range(30):
        N = rng.uniform(0.5, 12.0, 4)
        mu, m = rng.uniform(0.2, 1.0), int(rng.choice([6, 8, 12]))
        d = rng.normal(size=3) * [1.0, 1.0, 0.15] * mu * N.sum() / 3.0
        s_d = 1.0 + mech.cone_hull_contains(P, N, mu, d[:2], d[2], generators=m,
                                            max_scale=100.0)[1]
        assert 0.0 < s_d < 99.0
        scale = 0.3 + 1.5 * rng.uniform()
        target = d * s_d / scale  # its largest scale is `scale`
        w = [target[0], target[1], N.sum(), 0.0, 0.0, target[2]]
        r = check.cone_hull_utilisation(np.array(w), mu=mu, corners=P, normal_forces=N,
                                        generators=m, length=L, width=W)
        assert r["scale"] == pytest.approx(scale, rel=1e-6), (N, mu, m, d)
        margin = mech.cone_hull_contains(P, N, mu, target[:2], target[2], generators=m)[1]
        assert 1.0 + margin == pytest.approx(r["scale"], rel=1e-6)
        assert ("hull" in r["failures"]) == (scale < 1.0 - 1e-6)


def test_checker_does_not_import_the_planners_code():
    import ast
    import importlib

    tree = ast.parse(open(check.__file__).read())
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    mods |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    ours = {m for m in mods if m and m.startswith("lgp_force")}
    # the input contract (issue 26): its error types, value checks and the plan JSON's
    # types, shared with the API -- leaf modules that import nothing but the errors
    contract = {"lgp_force.errors", "lgp_force.inputs", "lgp_force.model.plan_schema"}
    assert ours <= {"lgp_force.model.robot", "lgp_force.check.montecarlo"} | contract, ours
    for name in contract:
        tree = ast.parse(open(importlib.import_module(name).__file__).read())
        used = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
            a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert {m for m in used if m and m.startswith("lgp_force")} <= {"lgp_force.errors"}, \
            (name, used)


# ------------------------------------------------------------------ link_terms


def test_rigid_link_has_no_terms_and_unknown_model_fails():
    rigid = {"model": "rigid", "between": ["spanner", "nut"], "w": [1e3] * 6,
             "params": {"pair": ["steel", "steel"]}}
    assert check.link_terms(rigid) == ()
    (t,) = check.link_terms({**rigid, "model": "glue"})
    assert not t.ok and "unknown model 'glue'" in t.message


def test_link_terms_of_a_cone_hull():
    ln = beam_chain(0.1, tau=-2.0)["links"][0]
    terms = {t.name: t for t in check.link_terms(ln)}
    assert all(t.ok for t in terms.values())
    fric = terms["cone hull friction"]
    assert fric.mu_power == 1 and fric.pair == ("beam", "table") and fric.mu == 0.5
    assert fric.needed_mu() == pytest.approx(0.5 * fric.utilisation / (1 + check.SURFACE_TOL))
    missing = copy.deepcopy(ln)
    del missing["params"]["corners"]
    (t,) = check.link_terms(missing)
    assert not t.ok and "corners" in t.message


# --------------------------------------------------------------- through check_plan


@pytest.fixture(scope="module")
def panda() -> check.PandaDescription:
    return check.PandaDescription.load()


def _chain_violations(plan, panda) -> list[str]:
    return [v for v in check.check_plan(plan, panda=panda).violations]


def test_beam_chain_checks_clean(panda):
    assert _chain_violations(beam_plan([beam_chain(0.1, tau=2.0)]), panda) == []


def test_check_plan_reports_cone_hull_failures(panda):
    # the spanner's 3.05 N m on a centred load: outside the hull (1.0099, as by hand)
    v = _chain_violations(beam_plan([beam_chain(0.0, tau=3.05)]), panda)
    assert len(v) == 1 and v[0].startswith(
        "keyframe 0 (press): chain fixturing link 0 (cone_hull table->beam): cone hull: "), v
    assert "utilisation 1.0099" in v[0]
    # normal forces the load model does not give (ends swapped)
    plan = beam_plan()
    hull = plan["actions"][0]["keyframe"]["chains"][0]["links"][0]
    hull["params"]["normal_forces"] = N_HAND[2:] + N_HAND[:2]
    v = _chain_violations(plan, panda)
    assert len(v) == 1 and "simply supported beam" in v[0], v
    # the weight moved without the table's wrench following: equilibrium breaks
    plan = beam_plan()
    weight = plan["actions"][0]["keyframe"]["chains"][0]["links"][1]
    weight["X_W"][0] += 0.05
    for state in (plan["initial"], plan["actions"][0]["keyframe"]):  # the weight with it:
        body = next(b for b in state["bodies"] if b["object"] == "weight")  # its support
        body["X_W"][0] += 0.05  # stays where the two touch
    v = _chain_violations(plan, panda)
    assert len(v) == 1 and "beam is not in equilibrium" in v[0], v


def test_rigid_link_enters_the_equilibrium_only(panda):
    plan = beam_plan([beam_chain(0.1, tau=1.0)])
    twist = plan["actions"][0]["keyframe"]["chains"][0]["links"][2]
    twist["w"][5] = 2.0  # the table's wrench still balances 1 N m
    v = _chain_violations(plan, panda)
    assert len(v) == 1 and "not in equilibrium" in v[0] and "1.0]" in v[0], v


# ------------------------------------------------- a solved plan (conftest: it SOLVES)


def test_solved_plan_with_its_support_as_cone_hull_or_rigid(two_arm_plan):
    """Uses the session fixture ``two_arm_plan`` (conftest.py solves the bottle's
    fixturing problem). The fixturing chain's ``support`` link (table -> bottle, pure
    normal force N_s, frame O at the base centre, z up) is equivalent to a square cone
    hull with N_s/4 per corner (tau_y = 0 -> R_0 = R_L = N_s/2, no in-plane load) and to
    a rigid pair: the plan still checks. Uneven corner forces break the load model."""
    d = two_arm_plan.to_json()
    assert check.check_plan(d).ok
    k = max(i for i, a in enumerate(d["actions"]) if a["contact"])
    chains = d["actions"][k]["keyframe"]["chains"]
    c = [ch["name"] for ch in chains].index("fixturing")
    j = next(i for i, ln in enumerate(chains[c]["links"]) if ln["model"] == "support")
    sup = chains[c]["links"][j]
    Ns = sup["w"][2]

    def with_link(link) -> dict:
        plan = json.loads(json.dumps(d))
        plan["actions"][k]["keyframe"]["chains"][c]["links"][j] = link
        return plan

    def hull(N) -> dict:
        return {**sup, "model": "cone_hull",
                "params": {"mu": 0.15, "pair": ["bottle", "table"],
                           "corners": [[-0.04, -0.04], [-0.04, 0.04], [0.04, -0.04],
                                       [0.04, 0.04]],
                           "normal_forces": N, "generators": 8,
                           "load_model": "simply_supported_beam", "length": 0.08,
                           "width": 0.08}}

    assert check.check_plan(with_link(hull([Ns / 4] * 4))).ok
    rigid = {**sup, "model": "rigid", "params": {"pair": ["bottle", "table"]}}
    assert check.check_plan(with_link(rigid)).ok
    uneven = [Ns / 4 + 1.0, Ns / 4 + 1.0, Ns / 4 - 1.0, Ns / 4 - 1.0]  # same sum, not a beam
    v = check.check_plan(with_link(hull(uneven))).violations
    assert v and all("cone_hull" in x for x in v), v
    assert any("simply supported beam" in x for x in v), v


def test_a_support_names_the_body_that_carries_the_load(vise_plan, panda):
    """Issue 25: in the vise the bottle stands on the table between the jaws, so its
    support link names the table, with its frame on the table's top; the old label
    (``vise``: the jaws, 23-38 mm away) fails the check, naming the distance."""
    plan = copy.deepcopy(vise_plan.to_json())  # the session's plan stays as solved
    act = next(a for a in plan["actions"] if a["name"] == "push_twist")
    support = next(ln for ch in act["keyframe"]["chains"] for ln in ch["links"]
                   if ln["model"] == "support")
    assert support["between"] == ["table", "bottle"]
    assert _chain_violations(plan, panda) == []
    support["between"] = ["vise", "bottle"]
    v = _chain_violations(plan, panda)
    assert len(v) == 1 and "from the surface of 'vise'" in v[0], v
