"""The nut domain's outcomes, through the CLI (``domains/nut/scene.py`` has the hand
calculations), and every plan through the independent checker."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import domains.nut as nut
from lgp_force.physics.chain import FixtureState
from lgp_force.physics.relaxation import check_action
from tests.checking import assert_executable, run_cli


def _solve(tmp_path, *args) -> tuple[int, dict, str]:
    """``lgp-force solve nut``: exit code, the plan JSON (solved) or {"reason": the printed
    summary} (no plan), stdout."""
    out = tmp_path / "plan.json"
    res = run_cli("solve", "nut", "--setting", "fixturing", "--quiet", "--json", str(out),
                  *args)
    assert res.returncode in (0, 1), res.stderr
    plan = json.loads(out.read_text()) if out.exists() else {"status": "infeasible",
                                                            "reason": res.stdout}
    return res.returncode, plan, res.stdout


def forceful_contact(plan: dict) -> dict:
    return [a for a in plan["actions"] if a["contact"]][-1]


@pytest.fixture(scope="module")
def two_arm(tmp_path_factory):
    return _solve(tmp_path_factory.mktemp("two_arm"))


@pytest.fixture(scope="module")
def one_arm(tmp_path_factory):
    return _solve(tmp_path_factory.mktemp("one_arm"), "--without", "second_arm")


def test_friction_alone_cannot_hold_the_twist(tmp_path):
    """0.3 * 3.43 N * 0.40 m = 0.41 N m < 1.2 N m: certified, with the beam's friction and
    the torque in the reason."""
    code, plan, out = _solve(tmp_path, "--without", "second_arm,weights")
    assert code == 1 and plan["status"] == "infeasible"
    assert "table friction resists at most 0.412 N m" in plan["reason"]
    assert "1.200 N m of tightening torque" in plan["reason"]
    assert "friction.beam.table = 0.3" in plan["reason"]


def test_two_arms_the_second_arm_holds_the_beam_and_the_spanner_turns_the_nut(two_arm):
    code, plan, out = two_arm
    assert code == 0, plan["reason"]
    act = forceful_contact(plan)
    assert act["fixture"] == "second_arm" and act["contact"] == "tool"
    assert act["name"] == "twist_nut_tool" and "spanner" in act["args"]
    holder = [a for a in plan["actions"] if a["name"] == "hold"][0]
    assert holder["robot"] != act["robot"]
    # the chain: the spanner's rigid jaw on the nut, the hand's grasp on its handle, the
    # holding arm's grasp on the beam with the table's support
    links = {(ln["model"], tuple(ln["between"])) for ch in act["keyframe"]["chains"]
             for ln in ch["links"]}
    assert ("rigid", ("spanner", "beam")) in links
    assert ("grasp", (act["robot"], "spanner")) in links
    assert ("grasp", (holder["robot"], "beam")) in links
    assert_executable(plan)


def test_one_arm_carries_a_weight_onto_the_beam(one_arm):
    code, plan, out = one_arm
    assert code == 0, plan["reason"]
    act = forceful_contact(plan)
    assert act["fixture"].startswith("weight:") and act["contact"] == "tool"
    weight = act["fixture"].split(":", 1)[1]
    names = [a["name"] for a in plan["actions"]]
    assert names == ["pick", "place", "pick", "twist_nut_tool"], names
    assert plan["actions"][1]["args"] == ["left", weight, "beam_top"]
    # the beam's footprint holds through the cone hull: the weight presses on it, and
    # the corner normal forces carry the beam's and the weight's weight
    links = [ln for ch in act["keyframe"]["chains"] for ln in ch["links"]]
    hull = [ln for ln in links if ln["model"] == "cone_hull"]
    assert len(hull) == 1 and hull[0]["between"] == ["table", "beam"]
    m = nut.scene.default_params()
    total = 9.81 * (m["mass.beam"] + m[f"mass.{weight}"])
    assert sum(hull[0]["params"]["normal_forces"]) == pytest.approx(total, rel=1e-6)
    assert any(ln["model"] == "support" and ln["between"] == [weight, "beam"] for ln in links)
    # the spanner's grasp (issue 25): the 1.2 N m about its approach axis exceeds what the
    # pads' pressure holds at any grip (2 N r = 2 x 70 x 0.008 = 1.12 N m); with the pads'
    # friction couple across the 0.02 m handle, N (2 r + mu w) >= 1.2 needs N >= 42.9 N
    grasp = next(ln for ln in links if ln["model"] == "grasp")
    assert grasp["between"] == [act["robot"], "spanner"] and grasp["params"]["gap"] == 0.02
    assert math.hypot(grasp["w"][3], grasp["w"][5]) == pytest.approx(1.2, abs=1e-6)
    assert 2 * 70.0 * 0.008 < 1.2
    assert act["forces"][f"grip_{act['robot']}"] >= 1.2 / (2 * 0.008 + 0.6 * 0.02) - 1e-6
    assert_executable(plan)


def test_one_arm_plan_is_the_same_whatever_the_hash_seed(one_arm, tmp_path):
    """Determinism for a seed: the same plan from a process with another string-hash seed
    (an iteration over a set of names once reordered the collision pairs, and with them
    IPOPT's path to a different plan)."""
    out = tmp_path / "plan.json"
    again = []
    for h in ("1", "2"):
        res = run_cli("solve", "nut", "--setting", "fixturing", "--quiet", "--without",
                      "second_arm", "--json", str(out), env={"PYTHONHASHSEED": h})
        assert res.returncode == 0, res.stdout + res.stderr
        again.append(json.loads(out.read_text()))
    for plan in (one_arm[1], *again[1:]):
        a, b = again[0], plan
        assert [x["args"] for x in a["actions"]] == [x["args"] for x in b["actions"]]
        for ma, mb in zip(a["motions"], b["motions"], strict=True):
            np.testing.assert_allclose(ma["q"], mb["q"], atol=1e-9)


def test_a_weight_too_light_fails_naming_the_beams_friction():
    """0.5 kg at the place nearest the beam's centre: the smaller end reaction 3.43 + 4.9 *
    0.375 = 5.27 N; the conic solver's bound (width share included) stays below 1.2 N m."""
    p = nut.problem("fixturing", without=("second_arm",), overrides={"mass.weight_light": 0.5})
    r = check_action(p, "tool", FixtureState("table", loads=("weight_light",)))
    assert not r.feasible and r.proven
    assert "table friction" in r.reason and "friction.beam.table = 0.3" in r.reason
    assert r.capacity < 1.2
    for w in ("weight_medium", "weight_heavy"):  # the others still hold nominally
        assert check_action(p, "tool", FixtureState("table", loads=(w,))).feasible


def test_every_weight_holds_nominally_and_heavier_holds_more():
    p = nut.problem("fixturing", without=("second_arm",))
    caps = [check_action(p, "tool", FixtureState("table", loads=(w,))).capacity
            for w in nut.scene.WEIGHTS]
    # heavier holds more, until the spanner's grasp binds (issue 25, its tilt limit): at
    # 70 N the pads' pressure holds 2 N r = 1.12 N m and their friction couple across the
    # 0.02 m handle (w/2) sqrt((2 mu N)^2 - (m_s g)^2) = 0.01 sqrt(84^2 - 1.962^2) =
    # 0.8398 N m: 1.9598 N m, which the medium and the heavy weight's beam both exceed
    spanner_cap = 2 * 70 * 0.008 + 0.01 * math.sqrt(84.0 ** 2 - (0.2 * 9.81) ** 2)
    assert all(c > 1.2 for c in caps) and caps[0] < caps[1], caps
    assert caps[1] == pytest.approx(spanner_cap, rel=1e-6), caps
    assert caps[2] == pytest.approx(spanner_cap, rel=1e-6), caps
    # lower bound by hand (the two end reactions' couple alone, weight at x_B = 0.05; the
    # action holds the smaller of that and the spanner's grasp)
    for w, c in zip(nut.scene.WEIGHTS, caps, strict=True):
        R0 = 0.5 * 9.81 * 0.7 + 9.81 * nut.scene.WEIGHTS[w] * 0.375
        assert c >= min(0.3 * R0 * 0.40, spanner_cap) - 1e-6


def test_the_fingers_slip_on_a_tight_nut(tmp_path):
    """2 mu N R = 2 * 0.5 * 70 * 0.012 = 0.84 N m < 1.2 N m: without the spanner, nothing."""
    code, plan, out = _solve(tmp_path, "--without", "spanner")
    assert code == 1
    assert "the grasp on the nut resists at most 0.840 N m" in plan["reason"]
    assert "friction.pad.nut = 0.5" in plan["reason"]


def test_a_loose_nut_is_turned_by_the_fingers(tmp_path):
    """0.5 N m needs N >= 0.5 / (2 * 0.5 * 0.012) = 41.7 N per pad (of 70)."""
    code, plan, out = _solve(tmp_path, "--without", "spanner", "--set", "task.torque=0.5")
    assert code == 0, plan["reason"]
    act = forceful_contact(plan)
    assert act["contact"] == "grasp" and act["fixture"] == "second_arm"
    grip = act["forces"][f"grip_{act['robot']}"]
    assert grip >= 0.5 / (2 * 0.5 * 0.012) - 1e-3
    assert_executable(plan)


def test_strategies_list_every_weight_with_the_spanner(tmp_path):
    out = tmp_path / "strategies.json"
    res = run_cli("strategies", "nut", "--setting", "fixturing", "--without", "second_arm",
                  "--max-depth", "4", "--quiet", "--json", str(out), timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    plans = json.loads(out.read_text())["plans"]
    found = {(forceful_contact(p)["contact"], forceful_contact(p)["fixture"]) for p in plans}
    assert found == {("tool", f"weight:{w}") for w in nut.scene.WEIGHTS}, found
    for p in plans:
        assert_executable(p)
