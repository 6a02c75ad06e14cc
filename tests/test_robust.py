"""Robust planning under uncertain friction: the paper's robust outcomes through the CLI,
each plan's analytic success probability against the independent Monte-Carlo estimate
(``lgp_force.check.montecarlo``, from the plan JSON alone), and every plan through the checker."""

from __future__ import annotations

import json

import pytest

from lgp_force.check.montecarlo import monte_carlo
from lgp_force.planners import chance, stage
from tests.checking import assert_executable, run_cli


def _solve(tmp_path, domain, *args) -> dict:
    out = tmp_path / "plan.json"
    res = run_cli("solve", domain, "--quiet", "--json", str(out), *args, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    return json.loads(out.read_text())


def forceful_contact(plan: dict) -> dict:
    return [a for a in plan["actions"] if a["contact"]][-1]


def _mc_agrees(plan: dict) -> None:
    """The Monte-Carlo fraction is within 3 standard errors of the analytic probability, or
    above it (slack beyond the needed friction only adds successes)."""
    mc = monte_carlo(plan, n=10_000, seed=1)
    p = plan["robust"]["p_success"]
    assert mc.fraction >= p - 3 * max(mc.standard_error, 1e-4), (mc.fraction, p)
    # and not far above it either: the needed friction is where the plan's terms bind
    assert mc.fraction <= p + 3 * max(mc.standard_error, 1e-4) + 0.02, (mc.fraction, p)
    # pair by pair: the friction the plan reports it needs is at least the least mu at
    # which the Monte-Carlo check's own evaluation of its terms holds, and at most 3 %
    # above it (a carried grasp keeps 2 % to spare: ``translate.PAYLOAD_SLACK``)
    needs = {q.pair: q.needed for q in mc.pairs}
    for q in plan["robust"]["pairs"]:
        assert needs[q["pair"]] - 1e-6 <= q["needed_mu"] <= 1.03 * needs[q["pair"]] + 1e-6, (
            q, needs[q["pair"]])


@pytest.mark.parametrize("threshold,surface", [(0.5, "table"), (0.9, "blue_mat"),
                                               (0.99, "red_mat")])
def test_bottle_robust_setting_moves_table_blue_red(tmp_path, threshold, surface):
    """Needed mu at the largest push 0.25 / (0.6 * 0.04 * 42.94) = 0.2426 on any surface:
    P = 0.72 on the table, 0.94 on the blue mat, ~1 on the red mat
    (``domains/bottle/problems.py``)."""
    plan = _solve(tmp_path, "bottle", "--setting", "robust", "--min-success", str(threshold))
    assert forceful_contact(plan)["fixture"] == f"surface:{surface}"
    rob = plan["robust"]
    assert rob["p_success"] >= threshold
    assert {q["pair"] for q in rob["pairs"]} >= {f"bottle.{surface}"}
    _mc_agrees(plan)
    assert_executable(plan)


def test_nominal_plans_are_unchanged_by_the_distributions(tmp_path):
    plan = _solve(tmp_path, "bottle", "--setting", "robust")
    assert "robust" not in plan
    assert forceful_contact(plan)["fixture"] == "surface:table"  # nominal mu 0.26 > 0.2426
    assert plan["friction"]["bottle.table"] == {"dist": "normal", "params": [0.26, 0.03]}


def test_nut_min_success_takes_the_medium_weight(tmp_path):
    """P = 0.985: the light weight needs mu_beam >= 0.22 (P 0.94: pruned at the 0.985
    quantile 0.191 with a certificate), the medium one 0.18 (P 0.991) with the pads'
    0.25 on it (P 0.9997)."""
    plan = _solve(tmp_path, "nut", "--without", "second_arm", "--min-success", "0.985")
    assert forceful_contact(plan)["fixture"] == "weight:weight_medium"
    assert plan["robust"]["p_success"] >= 0.985
    _mc_agrees(plan)
    assert_executable(plan)


def test_nut_light_weight_has_no_room_for_p95(tmp_path):
    """P = 0.95: the beam's statics let the light weight reach P 0.963 only at the inner
    end of its place (x_B = 0.05), where the spanner's jaws on the nut would come within
    the clearance margin of it; clear of them (x_B >= 0.061, ``placement.clear_place``)
    it reaches 0.944 < 0.95. The light skeleton is pruned with that reason, before any
    NLP, and the medium weight's plan is found."""
    plan = _solve(tmp_path, "nut", "--without", "second_arm", "--min-success", "0.95")
    assert forceful_contact(plan)["fixture"] == "weight:weight_medium"
    light = [t for t in plan["tried"] if "twist_nut_tool(left, spanner, beam, weight_light)"
             in t["strategy"]]
    assert len(light) == 1 and light[0]["status"] == "infeasible"
    assert "clear of the spanner" in light[0]["reason"]
    assert plan["robust"]["p_success"] >= 0.95
    _mc_agrees(plan)
    assert_executable(plan)


def test_nut_most_robust_plan_is_the_medium_weight(tmp_path):
    """Maximal success: the heavy weight presses the beam down hardest but strains the
    grasp that carries it (pads on steel normal(0.42, 0.05) need 0.31), the light one leaves
    the beam's friction too uncertain; the medium one wins. The others are runners-up or
    dominated: their success bound (branch and bound, ``chance.skeleton_success_bound``)
    does not exceed the medium plan's probability, so they are not solved."""
    plan = _solve(tmp_path, "nut", "--without", "second_arm", "--robust", "--time-limit", "300")
    assert forceful_contact(plan)["fixture"] == "weight:weight_medium"
    p = plan["robust"]["p_success"]
    others = [t for t in plan["tried"] if "runner-up" in (t.get("reason") or "") or
              t["status"] == "dominated"]
    assert {_w(t["strategy"]) for t in others} == {"weight_light", "weight_heavy"}
    for t in others:
        if t["status"] == "dominated":
            bound = float(t["reason"].split("at most ")[1].split(" ")[0])
            assert bound <= p
    _mc_agrees(plan)
    assert_executable(plan)


@pytest.mark.slow
def test_success_bounds_hold_for_every_weight_solved(monkeypatch):
    """Soundness of the branch and bound: with the bounds switched off every weight's
    skeleton is solved for its most robust plan; each plan's success probability is at
    most its skeleton's bound, and the medium weight still wins."""
    import domains.nut as nut
    import lgp_force
    import lgp_force.planners.lgp as planner
    from skeletons import SkeletonTree

    problem = nut.problem("fixturing", without=("second_arm",), seed=0)
    ctx = stage.make_context(problem, False, planner.Chance(None))
    monkeypatch.setattr(planner, "skeleton_success_bound", lambda ctx, skel, steps=0: (1.0, ""))
    plan = lgp_force.solve(problem, seed=0, robust=True, time_limit_s=300)
    monkeypatch.undo()
    assert forceful_contact(plan.to_json())["fixture"] == "weight:weight_medium"
    tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem, max_depth=4)
    skels = {tuple(stage.action_str(a) for a in s): s for s in tree.iter_skeletons()}
    solved = [(plan.strategy, plan.data["robust"]["p_success"])] + [
        (t.strategy, float(t.reason.split("probability ")[1].split(" ")[0]))
        for t in plan.tried if "runner-up" in t.reason]
    assert len(solved) == 3
    for strategy, p in solved:
        bound, _ = chance.skeleton_success_bound(ctx, skels[strategy])
        assert p <= bound + 5e-5, (strategy, p, bound)  # the runner-ups' 4 decimals


def _w(strategy) -> str:
    return next(s.split(", ")[1] for s in strategy if s.startswith("pick(") and "weight" in s)


@pytest.mark.parametrize("args,msg", [
    (["--min-success", "1.5"], "--min-success=1.5 must lie strictly between 0 and 1"),
    (["--min-success", "0.9", "--robust"], "--min-success and --robust exclude each other"),
])
def test_bad_robust_options_are_refused_before_planning(args, msg):
    res = run_cli("solve", "bottle", "--setting", "robust", *args)
    assert res.returncode == 2 and msg in res.stderr, res.stderr


def test_cutting_most_robust_top_grasp_holds_the_knife_toward_the_blade(tmp_path):
    """Top grasps only, the soft cut on the board, pads on the handle normal(0.6, 0.1): the
    press's pivot torque F (0.11 - h) about the pads' normal grows with the lever from the
    grasp to the blade, so the most robust plan holds the knife at the handle's end toward
    the blade (h = -0.03: +0.025 m from the handle's centre) and presses the least (3 N)."""
    plan = _solve(tmp_path, "cutting", "--setting", "board", "--without", "side_grasp",
                  "--robust")
    pick = next(a for a in plan["actions"] if a["name"] == "pick_knife")
    assert pick["args"][2] == "top"
    from benchmarks.robust_cutting import grasp_offset

    assert grasp_offset(plan) == pytest.approx(0.025, abs=1e-3)
    press = next(a for a in plan["actions"] if a["name"] == "press")
    assert press["forces"]["press"] == pytest.approx(3.0, abs=0.05)
    assert plan["robust"]["p_success"] > 0.99
    _mc_agrees(plan)
    assert_executable(plan)


def test_success_bound_matches_a_scan_of_placements(monkeypatch):
    """``relaxation.success_bound`` (bisection over S of the certified relaxation, the
    weight's place a variable) against an independent route: the weight fixed at each of
    41 places along the part of its region clear of the spanner (``placement.clear_place``,
    tested in ``test_placement.py``; for these fixed places it is switched off), the
    capacity at half the nominal friction (``check_action``), the beam's needed friction
    mu tau / capacity (the table hull binds there -- asserted --, so the capacity is
    linear in mu; at the nominal friction the spanner's grasp binds the heavier
    weights, issue 25) and its survival. The bisection's bound is an upper bound on the
    best place's probability, within its resolution (0.5 % of 1 - P)."""
    from dataclasses import replace

    import numpy as np

    import domains.nut as nut
    import lgp_force.physics.relaxation as relaxation
    from lgp_force.physics.chain import FixtureState
    from lgp_force.physics.placement import ClearPlace, clear_place

    p0 = nut.problem("fixturing", without=("second_arm",))
    params = p0.scene.params
    bt = params.friction("beam", "table")
    mu_half = 0.5 * params["friction.beam.table"]
    p_half = nut.problem("fixturing", without=("second_arm",),
                         overrides={"friction.beam.table": mu_half})
    region = p0.scene.regions[0]
    task = p0.data.task_for("twist_nut_tool")
    for w in ("weight_light", "weight_medium", "weight_heavy"):
        b = relaxation.success_bound(p0, "tool", FixtureState("table", loads=(w,)))
        lo = clear_place(p0, task, "beam", w, region).lo[0]
        assert region.lo[0] < lo < region.hi[0]
        best = 0.0
        with monkeypatch.context() as m:
            m.setattr(relaxation, "clear_place",
                      lambda problem, task, fixture, load, r: ClearPlace(r.lo, r.hi, ""))
            for x in np.linspace(lo, region.hi[0], 41):
                r = replace(region, lo=(float(x), 0.0), hi=(float(x), 0.0))
                prob = replace(p_half, scene=replace(p_half.scene, regions=(r,)))
                res = relaxation.check_action(prob, "tool", FixtureState("table", loads=(w,)))
                assert "table" in res.binding_term, res.binding_term
                best = max(best, bt.survival(mu_half * params["task.torque"] / res.capacity))
        assert b.pairs == {"friction.beam.table"}
        assert best <= b.p_max <= 1.0 - 0.99 * (1.0 - best), (w, best, b.p_max)


def test_lifting_bound_is_the_weight_over_twice_the_grip():
    """``chance.carry_needs``: a weight picked with the top grasp (z_T = -z_F, upright)
    puts its whole weight in the pads' plane: the pads need m g / (2 N_max (1 - 2 x 0.01))
    (the robust keyframes' payload slack); the heavy weight's need sets the pad pair's,
    and its survival bounds the plan (``carry_bound``)."""
    import domains.nut as nut
    from skeletons import SkeletonTree

    problem = nut.problem("fixturing", without=("second_arm",), seed=0)
    params = problem.scene.params
    tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem, max_depth=4)
    skel = next(s for s in tree.iter_skeletons() if any(
        stage.action_str(a) == "pick(left, weight_heavy, table)" for a in s) and any(
        stage.action_str(a) == "pick(left, spanner, rack)" for a in s))
    needs = chance.carry_needs(problem, skel)
    want = params["mass.weight_heavy"] * 9.81 / (2 * params["grip.max"] * 0.98)
    assert needs["friction.pad.steel"] == pytest.approx(want, rel=1e-3)
    p, why = chance.carry_bound(problem, skel)
    assert p == pytest.approx(params.friction("pad", "steel").survival(want), rel=1e-3)
    assert "friction.pad.steel" in why


def test_a_coarse_success_bound_bisects_on_to_the_fine_one():
    """``success_bound(steps=6)`` brackets the fine bound from above (sound, looser), and
    going on from its bracket (``start=``) gives exactly the 12-step bound."""
    import domains.nut as nut
    from lgp_force.physics.chain import FixtureState
    from lgp_force.physics.relaxation import success_bound

    p0 = nut.problem("fixturing", without=("second_arm",))
    state = FixtureState("table", loads=("weight_medium",))
    fine = success_bound(p0, "tool", state)
    coarse = success_bound(p0, "tool", state, steps=6)
    assert not coarse.exact and fine.exact
    assert coarse.p_max >= fine.p_max
    assert 1.0 - coarse.p_max >= (1.0 - fine.p_max) / 1.39  # exp(20.7 / 64)
    assert success_bound(p0, "tool", state, start=coarse) == fine
