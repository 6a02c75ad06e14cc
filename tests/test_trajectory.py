"""Executed trajectories (``lgp_force.motion.trajectory``), the schedule of both arms
(``lgp_force.motion.schedule``), and the independent checker on tampered trajectories.

Expected values come from the limits (URDF, Franka datasheet), closed-form time-optimal
profiles, finite differences of the samples and Pinocchio's own kinematics and dynamics.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pinocchio as pin
import pytest

from lgp_force.check.plan_check import check_plan
from lgp_force.model.robot import PANDA_ACCEL_LIMITS, load_panda
from lgp_force.motion import schedule, trajectory
from lgp_force.motion.trajectory import (
    HUG_EPS,
    STOP_LEVEL,
    ArmDynamics,
    ArmLimits,
    BSplinePath,
    PayloadModel,
    TimingOptions,
    control_polygon,
    time_motion,
)
from lgp_force.physics import mechanics as mech

Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
V = np.array([2.175] * 4 + [2.61] * 3)
A = np.array(PANDA_ACCEL_LIMITS)
J = np.array(trajectory.PANDA_JERK_LIMITS)


@pytest.fixture(scope="module")
def arm():
    return load_panda("left", pin.SE3(np.eye(3), np.array([0.0, 0.3, 0.0])))


def _timed(arm, W, payload=None, **kw):
    dyn = ArmDynamics.build(arm, payload)
    return time_motion(np.asarray(W, float), limits=ArmLimits.of(arm), dyn=dyn, **kw), dyn


def _fd(tr):
    dt = tr.dt
    return (np.diff(tr.q, axis=0) / dt, np.diff(tr.qd, axis=0) / dt,
            np.diff(tr.q, 2, axis=0) / dt ** 2, np.diff(tr.q, 3, axis=0) / dt ** 3)


# ---------------------------------------------------------------------------- one motion


@pytest.mark.parametrize("joint", [0, 1])
def test_a_single_joint_line_is_time_optimal(arm, joint):
    """One joint turning 1 rad: the time-optimal rest-to-rest profile is bang-coast-bang,
    ``T = d/v + v/a`` (joint 1: 0.605 s; joint 2 with 7.5 rad/s^2: 0.750 s); the timed
    trajectory takes that at the planning share of the limits, within 3 % (TOPP-RA's
    gridpoints: its switches fall on them), plus the jerk window and at most one step of
    rounding -- and never less."""
    W = np.stack([Q_HOME, Q_HOME])
    W[1, joint] += 1.0
    tr, _ = _timed(arm, W)
    v, a = V[joint], A[joint]
    T = 1.0 / v + v / a
    share = TimingOptions().plan_share
    T_plan = 1.0 / (share * v) + v / (share * a)
    assert T <= tr.duration <= 1.03 * T_plan + TimingOptions().jerk_window_s + tr.dt
    assert tr.stops == 0 and tr.peaks.v <= 1.0 and tr.peaks.v > 0.98


def test_limits_hold_at_every_sample_and_one_binds(arm):
    """A curved transit through 9 waypoints: speeds, finite-difference accelerations and
    jerks within the limits everywhere; at rest at both ends; a limit active somewhere
    (the law is as fast as the limits allow); the ends are exactly the waypoints'."""
    rng = np.random.default_rng(3)
    W = Q_HOME + np.cumsum(rng.uniform(-0.15, 0.15, size=(9, 7)), axis=0)
    W[0] = Q_HOME
    tr, _ = _timed(arm, W)
    v, a1, a2, j3 = _fd(tr)
    tol = 1 + 1e-6
    assert np.all(np.abs(tr.qd) <= V * tol) and np.all(np.abs(v) <= V * tol)
    assert np.all(np.abs(a1) <= A * tol) and np.all(np.abs(a2) <= A * tol)
    assert np.all(np.abs(j3) <= J * tol)
    assert np.allclose(tr.q[0], W[0]) and np.allclose(tr.q[-1], W[-1])
    assert np.allclose(tr.qd[[0, -1]], 0.0)
    assert max(tr.peaks.v, tr.peaks.a) > 0.95


def test_the_spline_cuts_corners_by_a_bounded_amount_and_hugs_on_demand(arm):
    """A right-angled corner between legs of four 0.05 rad steps (joints 1 and 2). The path
    always stays in the convex hull of the waypoints (never farther out than the
    polyline's corner). Hug level 1 (the waypoints as control points) passes the corner at
    about |P_i-1 - 2 P_i + P_i+1| / 6 (0.012 rad; the value at a knot of a uniform cubic
    B-spline); level 0 (the default) cuts a corner this sharp more, by moving its control
    point CORNER_CUT towards its neighbours' midpoint; levels 2 and 3 put control points
    HUG_EPS of a leg from it, cutting it about eps times as much as level 1; at
    STOP_LEVEL the motion stops on the corner itself."""
    e1, e2 = np.eye(7)[0], np.eye(7)[1]
    W = np.stack([Q_HOME + 0.05 * i * e1 for i in range(5)]
                 + [Q_HOME + 0.2 * e1 + 0.05 * i * e2 for i in range(1, 5)])
    corner = W[4]

    def corner_distance(level):
        hug = np.zeros(9, int)
        hug[4] = level
        hug[[3, 5]] = min(level, 1)  # the neighbours are no corners: levels 0 and 1 agree
        P, _ = control_polygon(W, hug)
        path = BSplinePath(P)
        q = path(np.linspace(0, path.u_end, 4001))
        lo, hi = W.min(axis=0), W.max(axis=0)
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)  # in the hull
        return float(np.min(np.linalg.norm(q - corner, axis=1)))

    bound = np.linalg.norm(W[3] - 2 * W[4] + W[5]) / 6
    d1 = corner_distance(1)
    assert 0.8 * bound < d1 <= 1.2 * bound
    assert d1 < corner_distance(0) <= (1 + 3 * trajectory.CORNER_CUT) * 1.2 * bound
    assert corner_distance(2) <= 1.2 * HUG_EPS[0] * bound
    assert corner_distance(3) <= 1.2 * HUG_EPS[1] * bound
    tr, _ = _timed(arm, W, hug=[0, 0, 0, 0, STOP_LEVEL, 0, 0, 0, 0])
    k = tr.pieces[0].steps
    assert tr.stops == 1 and np.allclose(tr.q[k], corner) and np.allclose(tr.qd[k], 0.0)


def test_the_corners_next_to_a_time_are_found(arm):
    """``corners_at``: the interior waypoints whose control points shape the trajectory at
    a time (a cubic B-spline point depends on four control points); none on a line."""
    W = Q_HOME + np.outer(np.linspace(0, 1, 7), np.r_[1.0, 0.5, 0, 0, 0, 0, 0])
    W[3, 2] += 0.1  # a bump at the middle waypoint
    tr, _ = _timed(arm, W)
    middle = tr.corners_at(tr.duration / 2)
    assert 3 in middle and set(middle) <= {1, 2, 3, 4, 5}
    line, _ = _timed(arm, W[[0, -1]])
    assert line.corners_at(line.duration / 2) == []


def test_torques_with_a_heavy_payload_stay_within_the_efforts(arm):
    """4 kg held 0.2 m in front of the hand through a fast swing of shoulder and elbow:
    RNEA (Pinocchio, the payload a point mass) at every sample within the URDF's efforts
    -- the torque rows bind (the trajectory is slower than without the payload)."""
    W = np.stack([Q_HOME + np.r_[0, 0.9, 0, 1.2, 0, 0, 0], Q_HOME + np.r_[0, -0.3, 0, -0.2,
                                                                              0, 0, 0]])
    heavy = PayloadModel(4.0, (0.0, 0.0, 0.2), 500.0, 1.0, 0.02, 0.6)
    tr, dyn = _timed(arm, W, heavy)
    free, _ = _timed(arm, W)
    data = dyn.model.createData()
    qdd = np.zeros_like(tr.qd)
    qdd[1:-1] = (tr.qd[2:] - tr.qd[:-2]) / (2 * tr.dt)
    tau = np.array([pin.rnea(dyn.model, data, q, v, a) for q, v, a in zip(tr.q, tr.qd, qdd,
                                                                          strict=True)])
    assert np.all(np.abs(tau) <= arm.tau_max + 1e-6)
    assert np.max(np.abs(tau) / arm.tau_max) > 0.95
    assert tr.duration > free.duration


def test_the_payload_grasp_holds_weight_and_inertia(arm):
    """A 2.6 kg weight (the nut domain's) held at 45 N per pad with mu 0.42: at rest the
    pads use 45 % of their friction; through a fast swing of shoulder, elbow and wrist
    the timed trajectory keeps the utilisation of the wrench ``m (a_c - g)`` (a_c: second
    differences of the centre of mass positions, Pinocchio FK) below 1 at every sample,
    uses most of it when planning with the whole grasp (``grasp_share`` 1), and is slower
    than without the weight. With the default share s the inertia takes at most s of the
    force headroom above the weight's share r_0 = sqrt(U_0) at rest: max sqrt(U) <= r_0 +
    s (1 - r_0), and the motion is slower still."""
    W = np.stack([Q_HOME + np.r_[0, 0.3, 0, 0.9, 0, -0.6, 0], Q_HOME + np.r_[0, -0.3, 0,
                                                                               -0.7, 0, 0.5, 0]])
    weight = PayloadModel(2.6, (0.0, 0.0, 0.02), 45.0, 0.42, 0.015, 0.6, "z", 0.03)
    full, _ = _timed(arm, W, weight, opts=TimingOptions(grasp_share=1.0))
    shared, _ = _timed(arm, W, weight)
    free, _ = _timed(arm, W)
    data = arm.model.createData()
    fid = arm.frame_id(arm.ee_frame)

    def utilisation(tr, inertia=True):
        P, R, U = [], [], []
        for q in tr.q:
            pin.framesForwardKinematics(arm.model, data, q)
            X = data.oMf[fid]
            R.append(X.rotation.copy())
            P.append(X.translation + X.rotation @ np.array(weight.com_T))
        P = np.array(P)
        acc = np.zeros_like(P)
        if inertia:
            acc[1:-1] = (P[2:] - 2 * P[1:-1] + P[:-2]) / tr.dt ** 2
        for Rk, ak in zip(R, acc, strict=True):
            f = Rk.T @ (weight.mass * (ak - np.array([0, 0, -9.81])))
            w = np.r_[f, np.cross(weight.com_T, f)]
            U.append(mech.grasp_utilisation(w, weight.grip_N, mu=weight.mu,
                                            r=weight.pad_radius, c=weight.c, round_axis="z",
                                            part_radius=0.03).u)
        return np.array(U)

    U, U_shared = utilisation(full), utilisation(shared)
    assert 0.4 < U[0] < 0.5
    assert max(U) <= 1.0 + 1e-9 and max(U) > 0.85
    assert full.duration > free.duration
    s = TimingOptions().grasp_share
    r_rest = math.sqrt(max(utilisation(shared, inertia=False)))  # its weight alone
    assert math.sqrt(max(U_shared)) <= r_rest + s * (1.0 - r_rest) + 0.01
    assert shared.duration > full.duration


def test_payload_weights_are_the_mechanics_grasp_model():
    rng = np.random.default_rng(0)
    for axis, R in ((None, None), ("x", 0.04), ("z", 0.02)):
        pl = PayloadModel(0.3, (0.0, 0.01, 0.03), 30.0, 0.6, 0.012, 0.6, axis, R)
        W = rng.normal(size=(20, 6))
        ref = [mech.grasp_utilisation(w, 30.0, mu=0.6, r=0.012, c=0.6, round_axis=axis,
                                      part_radius=R).u for w in W]
        assert np.allclose(pl.utilisation(W), ref)


def test_bad_timing_options_are_refused():
    with pytest.raises(ValueError, match="dt must be <= 0.01"):
        TimingOptions(dt=0.02)
    with pytest.raises(ValueError, match="jerk_window_s must be a positive number"):
        TimingOptions(jerk_window_s=-1.0)
    with pytest.raises(ValueError, match="plan_share"):
        TimingOptions(plan_share=1.2)


# --------------------------------------------------------------------------- both arms


def _intervals(d):
    return [(m["t0_s"], m["t0_s"] + m["duration_s"]) for m in d["motions"]]


def test_independent_motions_of_the_two_arms_run_at_once(two_arm_plan):
    """The two-arm bottle plan: the right arm steps aside and moves to its pre-grasp pose
    while the left arm goes to hold the bottle; the right arm's approach onto the bottle
    waits for the hold (they share the bottle); at each action its participants stand at
    their keyframe at rest; the makespan is the last end."""
    d = two_arm_plan.to_json()
    ms, iv = d["motions"], _intervals(d)
    left = [i for i, m in enumerate(ms) if m["robot"] == "left"]
    right = [i for i, m in enumerate(ms) if m["robot"] == "right"]
    assert any(iv[i][0] < iv[j][1] and iv[j][0] < iv[i][1] for i in left for j in right)
    hold = d["actions"][0]
    assert hold["name"] == "hold"
    approach = next(i for i in right if ms[i]["phase"] == "approach")
    assert iv[approach][0] >= hold["t_s"] - 1e-9
    for k, a in enumerate(d["actions"]):
        for r in schedule.participants(d, k):
            for i, m in enumerate(ms):
                if m["robot"] == r:
                    assert iv[i][1] <= a["t_s"] + 1e-9 or iv[i][0] >= a["t_s"] - 1e-9
    assert d["execution_time_s"] == pytest.approx(max(e for _, e in iv))
    assert d["execution_time_s"] < 2.5


def _data(actions, robots=("left", "right")):
    """A plan body with the given actions (name, robot, contacts, carried, args)."""
    body = {"name": "box", "object": "box", "shape": "box", "dims": [0.1, 0.1, 0.1],
            "X_W": [0.5, 0, 0.05, 0, 0, 0, 1]}
    acts = [{"name": n, "robot": r, "args": list(args), "fixture": None,
             "keyframe": {"contacts": c, "carried": carr, "bodies": [body]}}
            for n, r, c, carr, args in actions]
    return {"scene": {"robots": [{"name": r} for r in robots]}, "initial": {"bodies": [body]},
            "actions": acts}


def test_dependencies_follow_arms_objects_and_participants():
    """Left picks the box (action 0), right presses it (action 1). The right arm's first
    transit waits for nothing; its approach onto the box waits for its transit, the pick
    and the left arm's approach (the box); the left arm's retreat after the pick waits for
    it (it takes part) and the press waits for it (the left arm carries the box into it)."""
    d = _data([("pick", "left", [["left", "box"]], {"left": "box"}, ["left", "box"]),
               ("press", "right", [["right", "box"], ["left", "box"]], {"left": "box"},
                ["right", "box"])])
    m = [{"robot": "left", "after_action": -1, "phase": "approach", "touch": "box"},
         {"robot": "right", "after_action": -1, "phase": "transit"},
         {"robot": "left", "after_action": 0, "phase": "retreat", "carried": "box"},
         {"robot": "right", "after_action": 0, "phase": "approach", "touch": "box"}]
    deps = schedule.dependencies(d, m, schedule.Repairs())
    assert deps[("m", 1)] == []
    assert {("e", 0), ("m", 0), ("m", 1)} <= set(deps[("m", 3)])
    assert ("e", 0) in deps[("m", 2)]
    assert {("m", 2), ("m", 3), ("e", 0)} <= set(deps[("e", 1)])
    seq = schedule.dependencies(d, m, schedule.Repairs(sequential=True))
    assert seq[("m", 1)] == [("m", 0)]


def test_repairs_order_conflicts_then_hug_corners_then_give_up(arm):
    """A conflict (two arms colliding while running at once) orders them; a motion failing
    out of its sequential context becomes a barrier; one failing in it hugs the corners
    where it fails, a level a round, up to stops; a straight line failing is its
    waypoints' fault."""
    W = Q_HOME + np.outer(np.linspace(0, 1, 5), np.r_[0.8, 0.4, 0, 0, 0, 0, 0])
    W[2, 2] += 0.15
    tr, _ = _timed(arm, W)
    line, _ = _timed(arm, W[[0, -1]])
    motions = [{"robot": "left", "after_action": -1, "q": W.tolist(), "phase": "transit"},
               {"robot": "right", "after_action": -1, "q": W[[0, -1]].tolist(),
                "phase": "transit"}]
    steps = len(tr.q) - 1
    ex = schedule.Execution(motions, (), 0.0, (tr, line), (0, 0), (), tr.dt)
    seq = schedule.Execution(motions, (), 0.0, (tr, line), (0, steps), (), tr.dt)

    class Report:
        def __init__(self, conflicts=(), faults=()):
            self.conflicts, self.fault_times = frozenset(conflicts), tuple(faults)
            self.failed_motions = frozenset(i for i, _ in faults)

    out = schedule.repair(ex, motions, Report(conflicts={(0, 1)}), schedule.Repairs())
    assert out.changed and out.repairs.edges == {(0, 1)}
    out = schedule.repair(ex, motions, Report(faults=[(0, tr.duration / 2)]),
                          schedule.Repairs())
    assert out.changed and out.repairs.barriers == {0}
    rep = schedule.Repairs()
    for level in range(1, STOP_LEVEL + 1):  # one level a round, at the last a stop
        out = schedule.repair(seq, motions, Report(faults=[(0, tr.duration / 2)]), rep)
        assert out.changed and out.repairs.hug_of(0, 5)[2] == level
        rep = out.repairs
    out = schedule.repair(seq, motions, Report(faults=[(0, tr.duration / 2)]), rep)
    assert out.replan == {0}
    out = schedule.repair(seq, motions, Report(faults=[(1, steps * tr.dt + 0.1)]),
                          schedule.Repairs())
    assert out.replan == {1}


# ----------------------------------------------------------------- tampered trajectories


def _shift_after(d, i, saved):
    for m in d["motions"][i + 1:]:
        m["t0_s"] = round(m["t0_s"] - saved, 9)
    for a in d["actions"]:
        if a["t_s"] > d["motions"][i]["t0_s"] + 1e-9:
            a["t_s"] = round(a["t_s"] - saved, 9)


def test_tampered_trajectories_are_caught(one_arm_plan):
    """The one-arm bottle plan passes; (a) its first transit's samples pushed into the
    table, (b) a transit run twice as fast, (c) the bottle's grip reduced until it holds
    the bottle's weight (95 % of the pads' friction at rest) but not its accelerations:
    each is caught, as what it is."""
    d = one_arm_plan.to_json()
    assert check_plan(d).ok
    # (a) a sample (and its neighbours, smoothly) into the table: the hand 3.6 cm below it
    a = copy.deepcopy(d)
    m = next(m for m in a["motions"] if m["phase"] == "transit")
    Q = np.array(m["traj"]["q"])
    k = len(Q) // 2
    dip = np.array([0.0, 1.0, 0.0, -1.6, 0.0, 1.571, 0.785]) - Q[k]
    for j in range(max(1, k - 10), min(len(Q) - 1, k + 11)):
        Q[j] += dip * math.cos(math.pi * (j - k) / 22) ** 2
    m["traj"]["q"] = Q.tolist()
    v = check_plan(a).violations
    assert any("collision" in s and "table" in s for s in v), v
    # (b) twice as fast: every other sample, speeds doubled
    b = copy.deepcopy(d)
    i = next(i for i, m in enumerate(b["motions"]) if m["phase"] == "transit")
    tr = b["motions"][i]["traj"]
    n = len(tr["q"]) - 1
    keep = list(range(0, n + 1, 2)) + ([n] if n % 2 else [])
    tr["q"] = [tr["q"][j] for j in keep]
    tr["qd"] = [[2 * x for x in tr["qd"][j]] for j in keep]
    saved = b["motions"][i]["duration_s"] - (len(keep) - 1) * tr["dt"]
    b["motions"][i]["duration_s"] -= saved
    _shift_after(b, i, saved)
    b["execution_time_s"] -= saved
    v = check_plan(b).violations
    assert any("speed qd" in s and "rad/s >" in s for s in v), v
    # (c) the grip: static utilisation (Pinocchio FK of the TCP) scaled to 0.95
    c = copy.deepcopy(d)
    m = next(m for m in c["motions"] if m["phase"] == "transfer" and m["payload"])
    pl = m["payload"]
    spec = next(r for r in c["scene"]["robots"] if r["name"] == m["robot"])
    rm = load_panda(m["robot"], pin.XYZQUATToSE3(np.array(spec["X_W_base"])))
    data = rm.model.createData()
    fid = rm.frame_id(rm.ee_frame)
    Q = np.array(m["traj"]["q"])
    Rs, P = [], []
    for q in Q:
        pin.framesForwardKinematics(rm.model, data, q)
        X = data.oMf[fid]
        Rs.append(X.rotation.copy())
        P.append(X.translation + X.rotation @ np.array(pl["com_T"]))
    P = np.array(P)
    acc = np.zeros_like(P)
    acc[1:-1] = (P[2:] - 2 * P[1:-1] + P[:-2]) / m["traj"]["dt"] ** 2

    def worst(N, with_inertia):
        out = 0.0
        for R, ak in zip(Rs, acc, strict=True):
            f = R.T @ (pl["mass"] * ((ak if with_inertia else 0) - np.array([0, 0, -9.81])))
            w = np.r_[f, np.cross(pl["com_T"], f)]
            out = max(out, mech.grasp_utilisation(
                w, N, mu=pl["mu"], r=pl["pad_radius"], c=pl["c"],
                round_axis=pl["round_axis"], part_radius=pl["round_radius"]).u)
        return out

    N = pl["grip_N"] * math.sqrt(worst(pl["grip_N"], False) / 0.95)
    assert worst(N, False) == pytest.approx(0.95) and worst(N, True) > 1.02
    pl["grip_N"] = N
    v = check_plan(c).violations
    assert any("grasp limit surface" in s and "weight and inertia" in s for s in v), v


def test_corners_are_cut_on_empty_transits_only():
    """An empty hand's transit starts with its sharp corners cut (hug level 0); a motion
    carrying something (its lifted corners clear what it carries) and an approach or
    retreat line start on the waypoints themselves (level 1)."""
    assert schedule.base_hug({"phase": "transit", "carried": None}) == 0
    assert schedule.base_hug({"phase": "transfer", "carried": "bottle"}) == 1
    assert schedule.base_hug({"phase": "approach", "touch": "bottle"}) == 1
    assert schedule.base_hug({"phase": "retreat", "carried": "knife"}) == 1


def test_concurrent_arms_that_collide_are_ordered():
    """Each arm swings its shoulder 1 rad towards the other one and back (two straight
    motions each; ``tests/test_check.py``'s hand-built scene): the schedule runs the arms
    at once (different arms, no shared object, only the left arm takes part in the
    action); the check finds them meeting in the middle; the repairs order them, and the
    executed plan passes."""
    from lgp_force.check.plan_check import PandaDescription
    from lgp_force.model.plan import PLAN_FORMAT
    from lgp_force.model.robot import panda_urdf_path
    from tests import test_check as tc

    model = pin.buildModelFromUrdf(panda_urdf_path(True))
    home = {"left": tc.Q_HOME, "right": tc.Q_HOME}
    to_left, to_right = list(tc.Q_HOME), list(tc.Q_HOME)
    to_left[0], to_right[0] = -1.0, 1.0
    bodies = tc._scene_bodies()
    plan = tc._plan(home, bodies, [tc._action("wait", "left", tc._keyframe(model, home,
                                                                            bodies))],
                    [tc._motion("left", -1, [tc.Q_HOME, to_left]),
                     tc._motion("left", -1, [to_left, tc.Q_HOME]),
                     tc._motion("right", -1, [tc.Q_HOME, to_right]),
                     tc._motion("right", -1, [to_right, tc.Q_HOME])])
    body = {k: v for k, v in plan.items() if k not in ("format", "status")}
    motions = [{k: v for k, v in m.items() if k not in ("traj", "t0_s")}
               for m in plan["motions"]]
    robots = schedule.robots_of(body, load_panda)
    first = schedule.execute(body, motions, robots)
    assert first.start[0] == first.start[2] == 0  # at once
    panda = PandaDescription.load()

    def chk(p):
        return check_plan(p, panda=panda)

    assert not chk({"format": PLAN_FORMAT, "status": "solved", **first.apply(body)}).ok
    run = schedule.execute_and_check(body, motions, robots, check=chk,
                                     plan_format=PLAN_FORMAT)
    assert run.ok and run.rounds >= 2
    ex = run.execution
    out_l = (ex.start[0], ex.start[0] + len(ex.trajectories[0].q) - 1)
    out_r = (ex.start[2], ex.start[2] + len(ex.trajectories[2].q) - 1)
    assert out_l[1] <= out_r[0] or out_r[1] <= out_l[0]  # the swings out not together
