"""Plans a Panda can execute: approach/retreat lines, an opening vise, gripper openings,
executed trajectories within the limits, the independent checker and its command, time
limits, clutter."""

import json
import time

import numpy as np
import pinocchio as pin
import pytest

import domains.bottle as bottle
import lgp_force
from lgp_force.check.plan_check import check_plan
from lgp_force.model.plan import Status
from lgp_force.model.robot import PANDA_ACCEL_LIMITS
from tests.checking import assert_executable, run_cli, tcp


def _phases(d, robot):
    return [(m["after_action"], m["phase"]) for m in d["motions"] if m["robot"] == robot]


def _tcp_path(d, m):
    return np.array([tcp(d, m["robot"], q).translation for q in m["q"]])


def test_every_contact_is_made_and_broken_along_a_straight_line(vise_plan, two_arm_plan):
    """pick: approach (z_T) then lift (z_W); place: lower (z_W) then retreat (z_T); a push
    with a grasp on the cap: approach and retreat. Each line >= 5 cm, straight within 5 mm
    at its waypoints and at every sample of its executed trajectory, orientation held
    within 2 degrees (the checker samples densely)."""
    d = vise_plan.to_json()
    assert _phases(d, "left") == [
        (-1, "transit"), (-1, "approach"),            # to the bottle, onto its body
        (0, "retreat"), (0, "transfer"), (0, "approach"),  # lift, carry, lower into the vise
        (1, "retreat"),                               # let go, back off (jaws still open)
        (2, "transit"), (2, "approach"),              # to the cap (vise closed)
        (3, "retreat")]                               # after the twist
    for m in d["motions"]:
        if m["phase"] not in ("approach", "retreat"):
            continue
        P = _tcp_path(d, m)
        seg = P[-1] - P[0]
        L = np.linalg.norm(seg)
        assert 0.05 - 1e-4 <= L <= 0.12 + 1e-4
        u = seg / L
        executed = np.array([tcp(d, m["robot"], q).translation for q in m["traj"]["q"]])
        for pts in (P, executed):  # the waypoints and every sample of the trajectory
            off = (pts - P[0]) - np.outer((pts - P[0]) @ u, u)
            assert np.max(np.linalg.norm(off, axis=1)) < 5e-3
        R0 = tcp(d, m["robot"], m["q"][0]).rotation
        for q in m["q"] + m["traj"]["q"]:
            dR = R0.T @ tcp(d, m["robot"], q).rotation
            assert np.degrees(np.linalg.norm(pin.log3(dR))) < 2.0
    two = two_arm_plan.to_json()
    assert ("left" in {m["robot"] for m in two["motions"]} and
            _phases(two, "right")[-1][1] == "retreat")
    assert_executable(vise_plan)


def test_vise_jaws_open_until_close_vise(vise_plan):
    """Before close_vise the jaws stand vise.open_width apart (the bottle's foot passes
    between them), after it they touch the body (2 * radius.bottle_body)."""
    P = bottle.problem("fixturing", without=("second_arm", "mats")).scene.params
    d = vise_plan.to_json()

    def gap(bodies):
        jaws = {b["name"]: b for b in bodies if b["name"].startswith("vise/jaw_")}
        ya, yb = (jaws[n]["X_W"][1] for n in ("vise/jaw_a", "vise/jaw_b"))
        return abs(ya - yb) - jaws["vise/jaw_a"]["dims"][1]

    names = [a["name"] for a in d["actions"]]
    i_close = names.index("close_vise")
    assert gap(d["initial"]["bodies"]) == pytest.approx(P["vise.open_width"])
    for i, a in enumerate(d["actions"]):
        want = 2 * P["radius.bottle_body"] if i >= i_close else P["vise.open_width"]
        assert gap(a["keyframe"]["bodies"]) == pytest.approx(want)


def test_gripper_closes_on_the_part_it_grasps(two_arm_plan, push_twist_plans):
    """Opening at a grasp = the chord of the part at the pads (the cap: its diameter; the
    body, whose axis lies GraspSpec.depth beyond the TCP: 2 sqrt(R^2 - depth^2)); fingers
    fully open for the palm, closed (0) for the fingertips; 0.08 m while approaching."""
    p = bottle.problem("fixturing")
    cap, body = p.data.task.grasp, p.data.grasps["bottle"]
    d = two_arm_plan.to_json()
    push = [a for a in d["actions"] if a["contact"] == "grasp"][-1]
    hold = d["actions"][0]
    assert push["keyframe"]["gripper_opening"][push["robot"]] == pytest.approx(
        2 * cap.round_radius)
    assert hold["keyframe"]["gripper_opening"][hold["robot"]] == pytest.approx(
        2 * np.sqrt(body.round_radius ** 2 - body.depth ** 2))
    assert all(m["gripper_opening"] == pytest.approx(0.08) for m in d["motions"]
               if m["phase"] == "approach")
    by = {}
    for plan in push_twist_plans:
        a = [a for a in plan.to_json()["actions"] if a["contact"]][-1]
        by[a["contact"]] = a["keyframe"]["gripper_opening"][a["robot"]]
    assert by["palm"] == pytest.approx(0.08) and by["fingertips"] == pytest.approx(0.0)


def test_executed_trajectories_keep_the_joint_limits(two_arm_plan, one_arm_plan):
    """Every arm over the whole plan, from the JSON samples alone (the arm standing still
    between its motions): speeds ``qd`` within the URDF's, and the finite differences of
    the samples -- velocity, acceleration, jerk -- within the URDF / datasheet limits
    (each a mean of the true derivative over its stencil); ``qd`` the derivative of ``q``
    (the trapezoid rule within its error bound a dt^2 / 4); at rest at both ends of each
    motion; the makespan shorter than the motions one after another."""
    v = np.array([2.175] * 4 + [2.61] * 3)
    a = np.array(PANDA_ACCEL_LIMITS)
    j = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
    for plan in (two_arm_plan, one_arm_plan):
        d = plan.to_json()
        dt = d["motions"][0]["traj"]["dt"]
        n = int(round(d["execution_time_s"] / dt))
        for r in {m["robot"] for m in d["motions"]}:
            Q = np.repeat(np.array(d["initial"]["q"][r])[None], n + 1, axis=0)
            Qd = np.zeros_like(Q)
            for m in (m for m in d["motions"] if m["robot"] == r):
                k = int(round(m["t0_s"] / dt))
                q, qd = np.array(m["traj"]["q"]), np.array(m["traj"]["qd"])
                assert np.allclose(qd[[0, -1]], 0.0) and np.allclose(q[0], Q[k], atol=1e-6)
                Q[k:k + len(q)], Qd[k:k + len(q)] = q, qd
                Q[k + len(q):] = q[-1]
            tol = 1 + 1e-6
            assert np.all(np.abs(Qd) <= v * tol)
            assert np.all(np.abs(np.diff(Q, axis=0)) / dt <= v * tol)
            assert np.all(np.abs(np.diff(Qd, axis=0)) / dt <= a * tol)
            assert np.all(np.abs(np.diff(Q, 2, axis=0)) / dt ** 2 <= a * tol)
            assert np.all(np.abs(np.diff(Q, 3, axis=0)) / dt ** 3 <= j * tol)
            err = np.abs(np.diff(Q, axis=0) - 0.5 * dt * (Qd[1:] + Qd[:-1]))
            assert np.all(err <= a * dt * dt / 4 + 1e-9)
        total = sum(m["duration_s"] for m in d["motions"])
        assert d["execution_time_s"] <= total + 1e-9 and d["execution_time_s"] > 1.0
    two = two_arm_plan.to_json()  # the two arms move together there
    assert two["execution_time_s"] < sum(m["duration_s"] for m in two["motions"]) - 0.3


def test_check_command_passes_a_plan_and_names_a_collision(two_arm_plan, tmp_path):
    good = tmp_path / "plan.json"
    two_arm_plan.dump(str(good))
    r = run_cli("check", str(good))
    assert r.returncode == 0, r.stdout + r.stderr
    d = json.loads(good.read_text())
    # a sample of the first transit's trajectory moved into the table: shoulder forward,
    # elbow bent (Pinocchio FK: the TCP 3.6 cm below the table top at x = 0.44 m)
    m = next(m for m in d["motions"] if m["phase"] == "transit" and len(m["q"]) > 2)
    m["traj"]["q"][len(m["traj"]["q"]) // 2] = [0.0, 1.0, 0.0, -1.6, 0.0, 1.571, 0.785]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    r = run_cli("check", str(bad))
    assert r.returncode == 1
    assert "table" in r.stdout and "collision" in r.stdout
    r = run_cli("check", str(tmp_path / "missing.json"))
    assert r.returncode == 2


@pytest.fixture(scope="module")
def vise_solve_s():
    """The vise cutting problem's (seed 0; 8 actions, 58 skeletons) full solve time here,
    measured after a warm-up solve: the time limits below are fractions of it, so they
    fall inside the search whatever this machine's speed (and the planner's)."""
    import domains.cutting as cutting

    lgp_force.solve(cutting.problem("vise", seed=1), seed=1, max_depth=cutting.MAX_DEPTH)
    t0 = time.perf_counter()
    plan = lgp_force.solve(cutting.problem("vise", seed=0), seed=0,
                           max_depth=cutting.MAX_DEPTH)
    assert plan.solved
    return time.perf_counter() - t0


@pytest.mark.parametrize("fraction", [0.35, 0.7])
def test_time_limit_is_honoured_within_ten_percent(fraction, vise_solve_s):
    """Every solve stops at the deadline (an IPOPT iteration callback) and no solver is
    built that would end past it: with a limit short of the vise cutting problem's solve
    time (during the keyframe NLP, then during the motions) the planner returns TIMEOUT
    (never a false INFEASIBLE) within 10 % of it."""
    import domains.cutting as cutting

    limit = fraction * vise_solve_s
    problem = cutting.problem("vise", seed=0)
    t0 = time.perf_counter()
    plan = lgp_force.solve(problem, seed=0, time_limit_s=limit, max_depth=cutting.MAX_DEPTH)
    elapsed = time.perf_counter() - t0
    assert plan.status is Status.TIMEOUT and elapsed <= 1.1 * limit, (elapsed, limit)


def test_clutter_keeps_the_strategy(two_arm_plan):
    """16 boxes on the table away from the bottle: same strategy, plan still checks."""
    plan = lgp_force.solve(bottle.problem("fixturing", seed=0, distractors=16), seed=0)
    assert plan.solved and plan.strategy == two_arm_plan.strategy
    d = plan.to_json()
    assert sum(b["name"].startswith("box_") for b in d["initial"]["bodies"]) == 16
    report = check_plan(d)
    assert report.ok, report.violations[:5]


def test_plans_carry_their_chains_and_the_checker_recomputes_them(two_arm_plan,
                                                                   push_twist_plans):
    """keyframe.chains: every joint of both forceful chains with its frame, wrench and
    numbers; the checker recomputes each limit and each body's equilibrium from them."""
    d = two_arm_plan.to_json()
    kf = [a for a in d["actions"] if a["contact"]][-1]["keyframe"]
    models = {(c["name"], ln["model"]) for c in kf["chains"] for ln in c["links"]}
    assert {("exertion", "grasp"), ("fixturing", "grasp"), ("fixturing", "support")} <= models
    # the hand on the cap transmits the task: the 0.25 N m twist about the cap axis
    ex = next(c for c in kf["chains"] if c["name"] == "exertion")["links"][0]
    assert abs(ex["w"][5]) == pytest.approx(0.25, abs=1e-6)
    assert check_plan(d).ok
    # a heavier bottle than the chains carried: not in equilibrium
    heavy = json.loads(json.dumps(d))
    kfh = [a for a in heavy["actions"] if a["contact"]][-1]["keyframe"]
    for c in kfh["chains"]:
        for b in c["bodies"]:
            b["mass"] *= 2.0
    assert any("not in equilibrium" in v for v in check_plan(heavy).violations)
    # a grip four times weaker than claimed: the cap grasp slips
    weak = json.loads(json.dumps(d))
    kfw = [a for a in weak["actions"] if a["contact"]][-1]["keyframe"]
    link = next(c for c in kfw["chains"] if c["name"] == "exertion")["links"][0]
    link["params"]["N"] = 2.0
    assert any("grasp limit surface" in v for v in check_plan(weak).violations)
    # patch contacts carry their chains too (fingertips: friction with N = the push)
    for plan in push_twist_plans:
        a = [a for a in plan.to_json()["actions"] if a["contact"]][-1]
        if a["contact"] == "fingertips":
            ln = next(c for c in a["keyframe"]["chains"] if c["name"] == "exertion")["links"][0]
            assert ln["model"] == "patch" and ln["w"][2] == pytest.approx(a["forces"]["push"])
