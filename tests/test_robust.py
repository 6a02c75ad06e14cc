"""Robust planning under uncertain friction: the paper's robust outcomes through the CLI,
each plan's analytic success probability against the independent Monte-Carlo estimate
(``lgp_force.montecarlo``, from the plan JSON alone), and every plan through the checker."""

from __future__ import annotations

import json

import pytest

from lgp_force.montecarlo import monte_carlo
from tests.checking import assert_executable, run_cli


def _solve(tmp_path, domain, *args) -> dict:
    out = tmp_path / "plan.json"
    res = run_cli("solve", domain, "--quiet", "--json", str(out), *args, timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    return json.loads(out.read_text())


def _forceful(plan: dict) -> dict:
    return [a for a in plan["actions"] if a["contact"]][-1]


def _mc_agrees(plan: dict) -> None:
    """The Monte-Carlo fraction is within 3 standard errors of the analytic probability, or
    above it (slack beyond the needed friction only adds successes)."""
    mc = monte_carlo(plan, n=10_000, seed=1)
    p = plan["robust"]["p_success"]
    assert mc.fraction >= p - 3 * max(mc.standard_error, 1e-4), (mc.fraction, p)
    # and not far above it either: the needed friction is where the plan's terms bind
    assert mc.fraction <= p + 3 * max(mc.standard_error, 1e-4) + 0.02, (mc.fraction, p)


@pytest.mark.parametrize("threshold,surface", [(0.5, "table"), (0.9, "blue_mat"),
                                               (0.99, "red_mat")])
def test_bottle_robust_setting_moves_table_blue_red(tmp_path, threshold, surface):
    """Needed mu at the largest push 0.25 / (0.6 * 0.04 * 42.94) = 0.2426 on any surface:
    P = 0.72 on the table, 0.94 on the blue mat, ~1 on the red mat
    (``domains/bottle/problems.py``)."""
    plan = _solve(tmp_path, "bottle", "--setting", "robust", "--min-success", str(threshold))
    assert _forceful(plan)["fixture"] == f"surface:{surface}"
    rob = plan["robust"]
    assert rob["p_success"] >= threshold
    assert {q["pair"] for q in rob["pairs"]} >= {f"bottle.{surface}"}
    _mc_agrees(plan)
    assert_executable(plan)


def test_nominal_plans_are_unchanged_by_the_distributions(tmp_path):
    plan = _solve(tmp_path, "bottle", "--setting", "robust")
    assert "robust" not in plan
    assert _forceful(plan)["fixture"] == "surface:table"  # nominal mu 0.26 > 0.2426
    assert plan["friction"]["bottle.table"] == {"dist": "normal", "params": [0.26, 0.03]}


def test_nut_min_success_takes_the_medium_weight(tmp_path):
    """P = 0.985: the light weight needs mu_beam >= 0.22 (P 0.94: pruned at the 0.985
    quantile 0.191 with a certificate), the medium one 0.18 (P 0.991) with the pads'
    0.25 on it (P 0.9997)."""
    plan = _solve(tmp_path, "nut", "--without", "second_arm", "--min-success", "0.985")
    assert _forceful(plan)["fixture"] == "weight:weight_medium"
    assert plan["robust"]["p_success"] >= 0.985
    _mc_agrees(plan)
    assert_executable(plan)


@pytest.mark.slow
def test_nut_most_robust_plan_is_the_medium_weight(tmp_path):
    """Maximal success: the heavy weight presses the beam down hardest but strains the
    grasp that carries it (pads on steel normal(0.42, 0.05) need 0.31), the light one leaves
    the beam's friction too uncertain; the medium one wins, the others are runners-up."""
    plan = _solve(tmp_path, "nut", "--without", "second_arm", "--robust", "--time-limit", "300")
    assert _forceful(plan)["fixture"] == "weight:weight_medium"
    runners = [t for t in plan["tried"] if "runner-up" in (t.get("reason") or "")]
    assert {_w(t["strategy"]) for t in runners} == {"weight_light", "weight_heavy"}
    _mc_agrees(plan)
    assert_executable(plan)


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
