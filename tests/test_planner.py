"""End-to-end outcomes of the bottle domain (DESIGN section 8), re-checked independently."""

import json

import numpy as np
import pytest

import domains.bottle as bottle
import lgp_force
from lgp_force.model.plan import Status
from tests.checking import assert_executable, run_cli, tcp


def forceful_contact(plan):
    return [a for a in plan.to_json()["actions"] if a["contact"]][-1]


def test_two_arms_table_friction_proven_infeasible_second_arm_fixtures(two_arm_plan):
    plan = two_arm_plan
    assert plan.status is Status.SOLVED
    table = [t for t in plan.tried if t.strategy == (t.strategy[-1],) and
             t.strategy[-1].endswith("table)")]
    assert table and all(t.status is Status.INFEASIBLE for t in table)
    assert all("table friction resists at most" in t.reason for t in table)
    # the hand calculation: 0.6 * 0.04 * 0.15 * (40 + 0.3 * 9.81) = 0.1546 N m
    assert "0.155 N m" in table[0].reason and "40.0 N" in table[0].reason
    assert plan.strategy[0].startswith("hold(")
    act = forceful_contact(plan)
    assert act["fixture"] == "second_arm" and act["contact"] == "grasp"
    assert_executable(plan)


def test_second_arm_removed_relocates_to_mat_or_vise(one_arm_plan):
    plan = one_arm_plan
    assert plan.status is Status.SOLVED
    names = [s.split("(")[0] for s in plan.strategy]
    assert names[0] == "pick" and names[1] in ("place", "place_in_vise")
    fixture = forceful_contact(plan)["fixture"]
    assert fixture in ("surface:blue_mat", "surface:red_mat", "vise")
    assert_executable(plan)


def test_mats_removed_uses_the_vise(vise_plan):
    plan = vise_plan
    assert plan.status is Status.SOLVED
    assert [s.split("(")[0] for s in plan.strategy] == [
        "pick", "place_in_vise", "close_vise", "push_twist"]
    assert forceful_contact(plan)["fixture"] == "vise"
    assert_executable(plan)


def test_push_twist_setting_all_contacts_fingertips_narrow(push_twist_plans):
    plans = push_twist_plans
    by_contact = {}
    for p in plans:
        a = forceful_contact(p)
        if a["fixture"] == "surface:red_mat":
            by_contact.setdefault(a["contact"], a)
    assert {"grasp", "fingertips", "palm", "tool"} <= set(by_contact)
    assert all(a["band"]["param"] == "push" and a["band"]["unit"] == "N"
               for a in by_contact.values())
    bands = {c: a["band"]["verified"] for c, a in by_contact.items()}
    assert all(b is not None for b in bands.values()), bands  # verified by the full NLP
    for a in by_contact.values():  # the verified band lies inside the statics outer bound
        b = a["band"]
        assert b["statics"][0] <= b["verified"][0] <= b["verified"][1] <= b["statics"][1]
    # hand calculations: fingertips F >= 0.25 / (0.6 * 0.012 * 1.0) = 34.7 N, palm 26.0 N,
    # tool 23.1 N, grasp: the 10 N task minimum; all capped by the 40 N controller limit
    assert bands["fingertips"][0] == pytest.approx(34.72, abs=0.05)
    assert bands["palm"][0] == pytest.approx(26.04, abs=0.05)
    assert bands["tool"][0] == pytest.approx(23.15, abs=0.05)
    assert bands["grasp"][0] == pytest.approx(10.0, abs=0.05)
    width = {c: b[1] - b[0] for c, b in bands.items()}
    assert width["fingertips"] == min(width.values()) and width["fingertips"] < 6.0
    assert [len(p.strategy) for p in plans] == sorted(len(p.strategy) for p in plans)
    for p in plans:
        assert_executable(p)


def test_json_format(two_arm_plan, tmp_path):
    path = tmp_path / "plan.json"
    two_arm_plan.dump(str(path))
    d = json.loads(path.read_text())
    assert d["format"] == "lgp-force/plan@3" and d["status"] == "solved"
    assert {r["name"] for r in d["scene"]["robots"]} == {"left", "right"}
    for r in d["scene"]["robots"]:
        assert len(r["X_W_base"]) == 7 and r["model"] == "panda"
    for a in d["actions"]:
        kf = a["keyframe"]
        assert set(kf) >= {"q", "bodies", "contacts", "task_wrench_W", "task_frame_W",
                           "ee_wrench_W", "joint_torques", "terms"}
        assert all(len(q) == 7 for q in kf["q"].values())
        for b in kf["bodies"]:
            assert b["shape"] in ("box", "cylinder", "sphere", "capsule") and len(b["X_W"]) == 7
    assert d["motions"] and all(len(m["q"]) >= 2 for m in d["motions"])
    for m in d["motions"]:  # the executed trajectory: one clock, from first to last waypoint
        tr = m["traj"]
        assert tr["dt"] == 0.01 and len(tr["q"]) == len(tr["qd"]) >= 2
        assert m["duration_s"] == pytest.approx((len(tr["q"]) - 1) * tr["dt"])
        assert tr["q"][0] == pytest.approx(m["q"][0]) and tr["q"][-1] == pytest.approx(m["q"][-1])
        assert round(m["t0_s"] / tr["dt"], 6) == round(m["t0_s"] / tr["dt"])
    ends = [m["t0_s"] + m["duration_s"] for m in d["motions"]]
    assert d["execution_time_s"] == pytest.approx(max(ends + [a["t_s"] for a in d["actions"]]))
    assert set(d["timing"]) >= {"total_s", "search_s", "nlp_build_s", "nlp_solve_s",
                                "skeletons_tried", "nlps_solved"}
    assert len(d["tried"]) == d["timing"]["skeletons_tried"]


def test_same_seed_same_plan(two_arm_plan):
    again = lgp_force.solve(bottle.problem("fixturing", seed=0), seed=0)
    a, b = two_arm_plan.to_json(), again.to_json()
    assert a["strategy"] == b["strategy"]
    for x, y in zip(a["actions"], b["actions"], strict=True):
        for r in x["keyframe"]["q"]:
            assert np.allclose(x["keyframe"]["q"][r], y["keyframe"]["q"][r], atol=1e-9)


def test_nothing_but_table_friction_is_infeasible_with_reason():
    plan = lgp_force.solve(bottle.problem("fixturing", without=("second_arm", "mats", "vise")),
                           seed=0)
    assert plan.status is Status.INFEASIBLE
    assert "table friction resists at most" in plan.reason


@pytest.mark.parametrize("args,needle", [
    (["solve", "kettle"], "kettle"),
    (["solve", "bottle", "--setting", "upside-down"], "upside-down"),
    (["solve", "bottle", "--without", "third_arm"], "third_arm"),
    (["solve", "bottle", "--set", "friction.bottle.table=7"], "friction.bottle.table=7"),
    (["solve", "bottle", "--set", "mass.bottle=-0.3"], "mass.bottle=-0.3"),
    (["solve", "bottle", "--set", "mass.unicorn=1"], "mass.unicorn"),
])
def test_cli_bad_input_exit_2_one_line(args, needle):
    r = run_cli(*args)
    assert r.returncode == 2, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and needle in lines[0]


def test_cli_infeasible_exit_1_and_params():
    r = run_cli("solve", "bottle", "--without", "second_arm,mats,vise", "--quiet")
    assert r.returncode == 1 and "table friction resists at most" in r.stdout
    r = run_cli("params", "bottle")
    assert r.returncode == 0
    rows = dict(line.split(" ", 1) for line in r.stdout.splitlines())
    assert rows["friction.bottle.table"] == "0.15 - normal(0.15, 0.03)"  # + distribution
    assert rows["friction.pad.cap"] == "0.6 - fixed(0.6)" and rows["mass.bottle"] == "0.3 kg"


def test_time_limit_gives_typed_timeout():
    plan = lgp_force.solve(bottle.problem("fixturing"), seed=0, time_limit_s=0.0)
    assert plan.status is Status.TIMEOUT and "time limit" in plan.reason


def _wrench_about(w, p_from, p_to):
    """World-axes wrench about p_from -> about p_to (tau + (p_from - p_to) x f)."""
    w = np.asarray(w, float)
    return np.concatenate([w[:3], w[3:] + np.cross(np.asarray(p_from) - p_to, w[:3])])


def test_two_arm_plan_balances_the_bottle(two_arm_plan):
    """Statics of the bottle, recomputed with Pinocchio FK from the plan's q: the two hands'
    wrenches plus the bottle's weight leave only a vertical compressive force for the table
    (which carries the normal load and no friction when the second arm is the fixture)."""
    import pinocchio as pin

    d = two_arm_plan.to_json()
    kf = [a for a in d["actions"] if a["contact"]][-1]["keyframe"]
    bodies = {b["name"]: b for b in kf["bodies"]}
    p_B = np.array(bodies["bottle/foot"]["X_W"][:3]) - np.array([0, 0, 0.005])
    total = np.zeros(6)
    for r, w in kf["ee_wrench_W"].items():
        p_T = tcp(d, r, kf["q"][r]).translation
        total += _wrench_about(w, p_T, p_B)
    p = bottle.problem("fixturing", seed=0)
    m = p.scene.movable("bottle")
    X_WO = pin.XYZQUATToSE3(np.array(bodies["bottle/foot"]["X_W"])) * m.parts[0].X_OP.inverse()
    p_com = X_WO.act(np.array(m.com_O))
    total += _wrench_about([0, 0, -9.81 * m.mass, 0, 0, 0], p_com, p_B)
    # what is left must be -(surface reaction): a pure push down on the table
    assert np.allclose(total[[0, 1, 3, 4, 5]], 0.0, atol=1e-5), total
    assert total[2] < 0.0  # compressive
    # the hand on the cap applies the required 0.25 N m twist about the bottle axis
    pusher = forceful_contact(two_arm_plan)["robot"]
    w_push = _wrench_about(kf["ee_wrench_W"][pusher],
                           tcp(d, pusher, kf["q"][pusher]).translation, p_B)
    assert w_push[5] == pytest.approx(0.25, abs=1e-6)


def test_mat_friction_holds_by_hand_calculation(push_twist_plans):
    """On the red mat (no fixture arm) the hand's wrench plus the weight must lie inside the
    mat's patch limit surface: (f_x^2+f_y^2)/(mu N)^2 + tau_z^2/(mu N c r)^2 <= 1."""
    p = bottle.problem("push-twist", without=("second_arm",), seed=0)
    mu, m = p.scene.params["friction.bottle.red_mat"], p.scene.movable("bottle")
    for plan in push_twist_plans:
        d = plan.to_json()
        kf = [a for a in d["actions"] if a["contact"]][-1]["keyframe"]
        bodies = {b["name"]: b for b in kf["bodies"]}
        p_B = np.array(bodies["bottle/foot"]["X_W"][:3]) - np.array([0, 0, 0.005])
        (r, w), = kf["ee_wrench_W"].items()
        total = _wrench_about(w, tcp(d, r, kf["q"][r]).translation, p_B)
        if "pusher" in [mv.name for mv in p.scene.movables] and any(
                a["contact"] == "tool" for a in d["actions"]):
            # the hand's wrench also carries the tool's weight (vertical: no tau_z, no shear)
            total[2] -= 9.81 * p.scene.movable("pusher").mass
        N = -(total[2] - 9.81 * m.mass)  # table normal force (push + weight)
        lhs = (total[0] ** 2 + total[1] ** 2) / (mu * N) ** 2 + \
            total[5] ** 2 / (mu * N * 0.6 * m.footprint.radius) ** 2
        assert N > 0 and lhs <= 1.0 + 1e-6, (plan.strategy, lhs)


def test_higher_table_friction_makes_table_fixturing_feasible():
    """--set friction.bottle.table=0.3: the one-action table strategy appears, with a push
    band starting at the hand-calculated 0.25 / (0.6 * 0.04 * 0.3) - 0.3 * 9.81 = 31.78 N."""
    plan = lgp_force.solve(bottle.problem("fixturing", overrides={"friction.bottle.table": 0.3}),
                           seed=0)
    assert plan.status is Status.SOLVED and len(plan.strategy) == 1
    act = forceful_contact(plan)
    assert act["fixture"] == "surface:table"
    band = act["band"]
    assert band["statics"][0] == pytest.approx(0.25 / (0.6 * 0.04 * 0.3) - 0.3 * 9.81, abs=0.01)
    assert band["verified"] is not None and band["verified"][0] >= band["statics"][0]
    assert_executable(plan)
