"""Tests of the independent plan checker (``lgp_force.check``) on hand-built plan@3 dicts.

The plans follow the bottle domain's layout: Pandas at (0, +-0.30, 0) facing +x on steel
pedestals (0.24 x 0.24 x 0.70, top at z = 0), a table (0.7 x 1.2 x 0.04, centred at
x = 0.55, top at z = 0). Configurations come from Pinocchio forward kinematics and a small
damped-least-squares IK written here (no planner code); joint torques from ``pin.rnea`` at
zero velocity and acceleration (an independent route to g(q)); executed trajectories of
quintic rest-to-rest segments within the Franka limits (``tests/_traj.py``), the motions in
the plan's sequence.
"""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pinocchio as pin
import pytest

from lgp_force.check import command
from lgp_force.check import plan_check as check
from lgp_force.model.robot import panda_urdf_path
from tests import _traj

Q_HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
BASES = {"left": (0.0, 0.30, 0.0), "right": (0.0, -0.30, 0.0)}
OPEN = 0.08
DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z pointing down, y along -world y


# ------------------------------------------------------------------------- helpers


@pytest.fixture(scope="module")
def panda() -> check.PandaDescription:
    return check.PandaDescription.load()


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return pin.buildModelFromUrdf(panda_urdf_path(True))


def _pose(xyz, R=None) -> list[float]:
    R = np.eye(3) if R is None else R
    return [float(v) for v in pin.SE3ToXYZQUAT(pin.SE3(R, np.asarray(xyz, float)))]


def _box(name, dims, xyz, obj=None, material="wood", R=None) -> dict:
    return {"name": name, "object": obj, "shape": "box", "dims": list(dims),
            "X_W": _pose(xyz, R), "material": material}


def _scene_bodies(robots=("left", "right")) -> list[dict]:
    out = [_box("table", (0.7, 1.2, 0.04), (0.55, 0.0, -0.02))]
    out += [_box(f"pedestal_{r}", (0.24, 0.24, 0.70), (BASES[r][0], BASES[r][1], -0.35),
                 material="steel") for r in robots]
    return out


def _qfull(model, q, opening=OPEN):
    return np.r_[np.asarray(q, float), opening / 2, opening / 2]


def _tcp(model, robot, q, opening=OPEN) -> pin.SE3:
    data = model.createData()
    pin.framesForwardKinematics(model, data, _qfull(model, q, opening))
    base = pin.SE3(np.eye(3), np.array(BASES[robot]))
    return base * data.oMf[model.getFrameId("panda_hand_tcp")]


def _link(model, robot, q, link) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, _qfull(model, q))
    return np.array(BASES[robot]) + data.oMf[model.getFrameId(link)].translation


def _ik(model, robot, X_target: pin.SE3, q0) -> list[float]:
    """Damped least squares on the TCP pose (world), fingers at OPEN / 2."""
    data = model.createData()
    fid = model.getFrameId("panda_hand_tcp")
    base = pin.SE3(np.eye(3), np.array(BASES[robot]))
    X_B = base.actInv(X_target)
    q = _qfull(model, q0)
    for _ in range(200):
        pin.framesForwardKinematics(model, data, q)
        err = pin.log6(data.oMf[fid].actInv(X_B)).vector
        if np.linalg.norm(err) < 1e-10:
            break
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[:, :7]
        q[:7] += J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), err)
        q[:7] = np.clip(q[:7], model.lowerPositionLimit[:7], model.upperPositionLimit[:7])
    assert np.linalg.norm(err) < 1e-8
    return q[:7].tolist()


def _motion(robot, k, qs, phase="transit", opening=OPEN, **kw) -> dict:
    m = {"robot": robot, "after_action": k, "phase": phase, "q": [list(q) for q in qs],
         "gripper_opening": opening, "carried": None, "touch": None, "payload": None}
    m.update(kw)
    return m


def _retimed(plan) -> dict:
    """The plan's trajectories made again from its (edited) waypoints."""
    return _traj.timed(plan)


def _torques(model, robot, q, w, opening=OPEN) -> list[float]:
    """g(q) + J^T w with g from RNEA at zero velocity / acceleration (bases unrotated)."""
    data = model.createData()
    qf = _qfull(model, q, opening)
    g = pin.rnea(model, data, qf, np.zeros(model.nv), np.zeros(model.nv))[:7]
    pin.computeJointJacobians(model, data, qf)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, model.getFrameId("panda_hand_tcp"),
                             pin.LOCAL_WORLD_ALIGNED)[:, :7]
    return (g + J.T @ np.asarray(w, float)).tolist()


def _keyframe(model, q, bodies, *, opening=None, **kw) -> dict:
    opening = opening or {r: OPEN for r in q}
    kf = {"q": {r: list(v) for r, v in q.items()}, "gripper_opening": dict(opening),
          "bodies": copy.deepcopy(bodies), "contacts": [], "contact_geometry": [],
          "carried": {}, "task_wrench_W": None, "task_frame_W": None, "ee_wrench_W": {},
          "joint_torques": {}, "terms": []}
    kf.update(kw)
    for r, w in kf["ee_wrench_W"].items():
        kf["joint_torques"].setdefault(r, _torques(model, r, kf["q"][r], w, opening[r]))
    return kf


def _plan(initial_q, bodies, actions=(), motions=(), robots=("left", "right")) -> dict:
    motions = list(motions)
    return _traj.timed({
        "format": "lgp-force/plan@3", "status": "solved", "reason": "", "domain": "test",
        "setting": "test", "seed": 0, "strategy": [a["name"] for a in actions],
        "scene": {"robots": [{"name": r, "model": "panda", "X_W_base": _pose(BASES[r]),
                              "ee_frame": "panda_hand_tcp", "pedestal": f"pedestal_{r}"}
                             for r in robots]},
        "initial": {"q": {r: list(v) for r, v in initial_q.items()},
                    "gripper_opening": {r: OPEN for r in robots},
                    "bodies": copy.deepcopy(bodies)},
        "actions": list(actions),
        "motions": motions,
    })


def _action(name, robot, kf) -> dict:
    return {"name": name, "args": [robot], "robot": robot, "contact": None, "fixture": None,
            "forces": {}, "keyframe": kf}


def _reach_plan(model, q_right, extra_bodies=(), waypoints=None) -> dict:
    """Right arm moves from home to ``q_right`` (one action), left arm stays at home."""
    bodies = _scene_bodies() + list(extra_bodies)
    home = {"left": Q_HOME, "right": Q_HOME}
    end = {"left": Q_HOME, "right": q_right}
    kf = _keyframe(model, end, bodies, ee_wrench_W={"right": [0, 0, -5.0, 0, 0, 0]})
    qs = [Q_HOME] + list(waypoints or []) + [q_right]
    return _plan(home, bodies, [_action("reach", "right", kf)], [_motion("right", -1, qs)])


def _violations(plan, panda, **kw) -> tuple[str, ...]:
    return check.check_plan(plan, panda=panda, **kw).violations


# -------------------------------------------------------- a realistic pick and place


BLOCK = (0.05, 0.04, 0.08)  # [m], grasped across its 4 cm (y) faces from above


def _pick_place_plan(model) -> dict:
    """Right arm: transit, approach (TCP z), pick a block, retreat (world z, carrying),
    transfer, approach (world z), place on a mat, retreat (TCP z), transit home; the left
    arm turns away and back (9 motions, ~6 rad of joint travel in all). 14 bodies
    (table, pedestals, mats, a vise's jaws, a pusher tool, a bottle, an obstacle, the block)."""
    x0, x1 = np.array([0.45, -0.15, 0.04]), np.array([0.40, 0.10, 0.045])  # block centres
    world = _scene_bodies() + [
        _box("red_mat", (0.14, 0.14, 0.005), (0.40, 0.10, 0.0025), material="red_mat"),
        _box("blue_mat", (0.14, 0.14, 0.005), (0.40, 0.25, 0.0025), material="blue_mat"),
        _box("vise/jaw_a", (0.05, 0.02, 0.06), (0.62, 0.305, 0.045), material="steel"),
        _box("vise/jaw_b", (0.05, 0.02, 0.06), (0.62, 0.175, 0.045), material="steel"),
        _box("obstacle", (0.10, 0.10, 0.30), (0.75, -0.30, 0.15)),
    ]
    cyl = [("pusher/tip", "pusher", 0.02, 0.01, (0.30, -0.40, 0.005)),
           ("pusher/rod", "pusher", 0.008, 0.14, (0.30, -0.40, 0.08)),
           ("bottle/foot", "bottle", 0.03, 0.01, (0.70, 0.0, 0.005)),
           ("bottle/body", "bottle", 0.035, 0.16, (0.70, 0.0, 0.09)),
           ("bottle/cap", "bottle", 0.02, 0.025, (0.70, 0.0, 0.1825))]
    world += [{"name": n, "object": o, "shape": "cylinder", "dims": [r, h], "X_W": _pose(p),
               "material": o} for n, o, r, h, p in cyl]

    def block_at(c):
        return _box("block", BLOCK, c, obj="block")

    grip = BLOCK[1]
    X_g = pin.SE3(DOWN, x0 + [0, 0, BLOCK[2] / 2 - 0.02])  # TCP 2 cm below the block top
    X_p = pin.SE3(DOWN, x1 + [0, 0, BLOCK[2] / 2 - 0.02])
    up = np.array([0.0, 0.0, 0.08])

    def line(X_a, X_b, q0, n=4):
        qs, q = [], q0
        for u in np.linspace(0.0, 1.0, n + 1):
            q = _ik(model, "right", pin.SE3(X_a.rotation, (1 - u) * X_a.translation
                                            + u * X_b.translation), q)
            qs.append(q)
        return qs

    pre_g = pin.SE3(X_g.rotation, X_g.translation + up)
    pre_p = pin.SE3(X_p.rotation, X_p.translation + up)
    q_pre_g = _ik(model, "right", pre_g, Q_HOME)
    approach1 = line(pre_g, X_g, q_pre_g)
    q_g = approach1[-1]
    retreat1 = line(X_g, pre_g, q_g)
    q_pre_p = _ik(model, "right", pre_p, retreat1[-1])
    approach2 = line(pre_p, X_p, q_pre_p)
    q_p = approach2[-1]
    retreat2 = line(X_p, pre_p, q_p)
    mid = (np.add(retreat1[-1], q_pre_p) / 2 + [0, -0.4, 0, 0.5, 0, 0, 0]).tolist()
    aside = list(Q_HOME)
    aside[0] = 1.0  # the left arm turns away (+y) meanwhile

    bodies0 = world + [block_at(x0)]
    bodies1 = world + [block_at(x1)]
    w_hold = [0.0, 0.0, 0.3 * 9.81, 0.0, 0.0, 0.0]
    kf0 = _keyframe(model, {"left": aside, "right": q_g}, bodies0,
                    opening={"left": OPEN, "right": grip},
                    contacts=[["right", "block"], ["block", "table"]],
                    contact_geometry=[{"kind": "grasp", "robot": "right", "object": "block",
                                       "part": "block"}],
                    carried={"right": "block"}, ee_wrench_W={"right": [0.0] * 6},
                    terms=[{"name": "k0/pick/grasp", "kind": "ellipsoid", "margin": 0.3}])
    kf1 = _keyframe(model, {"left": aside, "right": q_p}, bodies1,
                    opening={"left": OPEN, "right": grip},
                    contacts=[["right", "block"], ["block", "red_mat"]],
                    contact_geometry=[{"kind": "grasp", "robot": "right", "object": "block",
                                       "part": "block"}],
                    ee_wrench_W={"right": w_hold})
    payload = {"object": "block", "mass": 0.3, "com_T": [0.0, 0.0, 0.02], "grip_N": 20.0,
               "mu": 0.5, "pad_radius": 0.01, "c": 0.6, "round_axis": None,
               "round_radius": None}
    carry = {"carried": "block", "payload": payload}
    motions = [
        _motion("left", -1, [Q_HOME, aside]),
        _motion("right", -1, [Q_HOME, q_pre_g], opening=0.06),
        _motion("right", -1, approach1, "approach", opening=0.06, touch="block"),
        _motion("right", 0, retreat1, "retreat", opening=grip, **carry),
        _motion("right", 0, [retreat1[-1], mid, q_pre_p], "transfer", opening=grip, **carry),
        _motion("right", 0, approach2, "approach", opening=grip, **carry),
        _motion("right", 1, retreat2, "retreat", opening=0.06, touch="block"),
        _motion("right", 1, [retreat2[-1], Q_HOME], opening=0.06),
        _motion("left", 1, [aside, Q_HOME]),
    ]
    home = {"left": Q_HOME, "right": Q_HOME}
    return _plan(home, bodies0, [_action("pick", "right", kf0), _action("place", "right", kf1)],
                 motions)


@pytest.fixture(scope="module")
def pick_place(model) -> dict:
    return _pick_place_plan(model)


# --------------------------------------------------------------------------- tests


def test_clean_plan_passes(panda, model):
    q = list(Q_HOME)
    q[0] = 0.8
    plan = _reach_plan(model, q)
    report = check.check_plan(plan, panda=panda)
    assert report.ok, report.violations
    # every trajectory sample, and between two samples one more every 0.02 rad
    Q = np.array(plan["motions"][0]["traj"]["q"])
    steps = np.max(np.abs(np.diff(Q, axis=0)), axis=1)
    assert report.n_keyframes == 2
    assert report.n_samples == 1 + int(np.sum(np.maximum(1, np.ceil(steps / 0.02 - 1e-9))))
    assert 0.05 < report.keyframe_clearance.distance < 0.2
    assert report.motion_clearance is not None


def test_realistic_pick_place_passes_fast(panda, pick_place):
    report = check.check_plan(pick_place, panda=panda)
    assert report.ok, report.violations
    times = [check.check_plan(pick_place, panda=panda).seconds for _ in range(3)]
    print(f"\n{report.summary()}\nbest of 3: {min(times):.3f} s")
    assert report.n_samples > 300
    assert min(times) < 1.0  # target 0.3 s on the development machine


def test_link_penetrating_box_at_keyframe(panda, model):
    elbow = _link(model, "right", Q_HOME, "panda_link4")
    plan = _reach_plan(model, Q_HOME, [_box("crate", (0.1, 0.1, 0.1), elbow + [0.0, 0.0, 0.1])])
    v = _violations(plan, panda)
    assert any(s.startswith("initial state: collision right/panda_link4") and "crate" in s
               for s in v), v


def test_collision_only_between_waypoints(panda, model):
    """A post where the hand passes halfway between two clear waypoints: found along the
    middle of the trajectory (around the middle, where the post would stand between the
    open fingers, the fingers hit it before and after), also with no points added between
    samples (every sample is checked)."""
    a, b = list(Q_HOME), list(Q_HOME)
    a[0], b[0] = -0.8, 0.8
    hand = _tcp(model, "right", Q_HOME).translation
    plan = _reach_plan(model, b, [_box("post", (0.04, 0.04, 0.04), hand)])
    plan["initial"]["q"]["right"] = a
    plan["motions"][0]["q"][0] = a
    plan = _retimed(plan)
    T = plan["motions"][0]["duration_s"]
    report = check.check_plan(plan, panda=panda)
    v = report.violations
    assert v and all(s.startswith("motion 0") and "post" in s for s in v), v
    faults = [t for i, t in report.fault_times]
    assert {i for i, t in report.fault_times} == {0} and report.failed_motions == {0}
    # the fingers pass the post around the middle of the (symmetric) trajectory
    assert all(abs(t - T / 2) < 0.25 * T for t in faults), (T, faults)
    assert min(faults) + max(faults) == pytest.approx(T, abs=0.02), (T, faults)
    coarse = _violations(plan, panda, step_rad=2.0)  # the samples alone (fewer points)
    def pair(x):  # the colliding shapes
        return re.search(r"collision (\S+ vs \S+):", x).group(1)

    assert [pair(x) for x in coarse] == [pair(x) for x in v], coarse


def test_link1_checked_pedestal_exempt(panda, model):
    shoulder = _link(model, "right", Q_HOME, "panda_link1")
    plan = _reach_plan(model, Q_HOME, [_box("pole", (0.04, 0.04, 0.3), [0.1, shoulder[1], 0.2])])
    v = _violations(plan, panda)
    assert any("right/panda_link1" in s and "pole" in s for s in v), v
    assert not any("pedestal" in s for s in v), v
    # without the pole the arm stands on (and its link0 cylinder dips into) its pedestal: OK
    assert _violations(_reach_plan(model, Q_HOME), panda) == ()


def test_arm_arm_collision(panda, model):
    q_left = [-1.3, 0.5, 0.0, -1.6, 0.0, 1.9, 0.785]  # shoulder turned towards the right arm
    plan = _reach_plan(model, Q_HOME)
    plan["initial"]["q"]["left"] = q_left
    plan["actions"][0]["keyframe"]["q"]["left"] = q_left
    v = _violations(plan, panda)
    arm_arm = [s for s in v if "collision left/" in s and " vs right/" in s]
    assert any("panda_link2" in s or "panda_link3" in s for s in arm_arm), v


def test_wrong_joint_torque(panda, model):
    plan = _reach_plan(model, Q_HOME)
    assert _violations(plan, panda) == ()  # RNEA-based torques agree with g + J^T w
    plan["actions"][0]["keyframe"]["joint_torques"]["right"][1] += 0.01
    v = _violations(plan, panda)
    assert len(v) == 1 and "joint_torques[1]" in v[0] and "keyframe 0" in v[0], v


def test_torque_limit(panda, model):
    w = [0.0, 0.0, -200.0, 0.0, 0.0, 0.0]  # 200 N pushing down at full reach
    plan = _reach_plan(model, Q_HOME)
    kf = plan["actions"][0]["keyframe"]
    kf["ee_wrench_W"]["right"] = w
    kf["joint_torques"]["right"] = _torques(model, "right", Q_HOME, w)
    v = _violations(plan, panda)
    assert any("torque" in s and "exceeds" in s for s in v), v


def test_joint_limit(panda, model):
    q = list(Q_HOME)
    q[3] = -0.05  # joint 4 upper limit is -0.0698
    v = _violations(_reach_plan(model, q), panda)
    assert any("panda_joint4 = -0.0500 rad outside" in s for s in v), v


def _compressed(plan, i: int, factor: int) -> dict:
    """Motion i run ``factor`` times faster: every factor-th sample kept (speeds times
    factor), the later motions and actions earlier by the time saved."""
    plan = copy.deepcopy(plan)
    m = plan["motions"][i]
    tr = m["traj"]
    n = len(tr["q"]) - 1
    keep = list(range(0, n + 1, factor)) + ([n] if n % factor else [])
    tr["q"] = [tr["q"][k] for k in keep]
    tr["qd"] = [[factor * x for x in tr["qd"][k]] for k in keep]
    saved = m["duration_s"] - (len(keep) - 1) * tr["dt"]
    m["duration_s"] -= saved
    for other in plan["motions"][i + 1:]:
        other["t0_s"] -= saved
    for a in plan["actions"]:
        if a["t_s"] > m["t0_s"]:
            a["t_s"] -= saved
    plan["execution_time_s"] -= saved
    return plan


def test_too_fast_timing(panda, model):
    """Joint 1 turning 0.8 rad, timed at 1.05 times its speed limit's minimum: within its
    limits; run twice as fast (every other sample), its speed is over 2.175 rad/s (the
    samples' ``qd`` and their finite differences) and so is its acceleration."""
    q = list(Q_HOME)
    q[0] = 0.8
    plan = _reach_plan(model, q)
    assert _violations(plan, panda) == ()
    v = _violations(_compressed(plan, 0, 2), panda)
    assert any("panda_joint1 speed qd" in s and "> 2.175 rad/s" in s for s in v), v
    assert any("panda_joint1 speed |dq|/dt" in s for s in v), v
    assert any("panda_joint1 acceleration" in s for s in v), v
    assert all(s.startswith("right at t = ") and "(motion 0)" in s for s in v), v


def test_trapezoid_min_time():
    v, a = [2.0], [10.0]
    assert check.trapezoid_min_time(np.array([0.1]), v, a) == pytest.approx(2 * math.sqrt(0.01))
    assert check.trapezoid_min_time(np.array([1.0]), v, a) == pytest.approx(0.5 + 0.2)


def test_approach_not_straight(panda, model, pick_place):
    plan = copy.deepcopy(pick_place)
    assert _violations(plan, panda) == ()
    m = plan["motions"][2]  # approach to the grasp along the TCP z axis
    X = _tcp(model, "right", m["q"][2])
    X_off = pin.SE3(X.rotation, X.translation + [0.0, 0.02, 0.0])
    m["q"][2] = _ik(model, "right", X_off, m["q"][2])
    v = _violations(_retimed(plan), panda)
    assert any(s.startswith("motion 2") and "off the straight line" in s for s in v), v


def test_grasp_pads_off_the_part(panda, pick_place):
    plan = copy.deepcopy(pick_place)
    for fr in [plan["initial"]] + [a["keyframe"] for a in plan["actions"]]:
        for b in fr["bodies"]:
            if b["name"] == "block":
                b["dims"][1] = BLOCK[1] - 0.01  # its faces 5 mm short of each pad
    v = _violations(plan, panda)
    assert len(v) == 4, v  # both pads, at the pick and at the place
    assert sum("grasp right" in s and "pad is +5.00 mm from the surface of block" in s
               for s in v) == 4, v


def test_patch_contact(panda, model):
    """A palm-down patch on a box top: the hand's fingertips rest on it."""
    q = list(Q_HOME)
    tip_z = _tcp(model, "right", q).translation[2] - 0.015  # fingertip spheres reach 15 mm
    X = _tcp(model, "right", q)
    top = np.array([X.translation[0], X.translation[1], tip_z])
    pad = _box("pad", (0.1, 0.12, tip_z), [top[0], top[1], tip_z / 2], obj="pad")
    plan = _reach_plan(model, q, [pad])
    kf = plan["actions"][0]["keyframe"]
    kf["contacts"] = [["right", "pad"]]
    patch = {"kind": "patch", "robot": "right", "object": "pad", "part": "pad", "by": "hand",
             "X_W": _pose(top, np.diag([1.0, -1.0, -1.0]))}
    kf["contact_geometry"] = [patch]
    v = _violations(plan, panda)
    assert not any("patch" in s for s in v), v
    patch["X_W"] = _pose(top, pin.rpy.rpyToMatrix(math.pi + 0.1, 0.0, 0.0))
    v = _violations(plan, panda)
    assert any("patch right on pad: z axis is 5.73 deg" in s for s in v), v


def test_carried_object_teleports(panda, pick_place):
    plan = copy.deepcopy(pick_place)
    for b in plan["actions"][1]["keyframe"]["bodies"]:
        if b["name"] == "block":
            b["X_W"][0] += 0.05
    v = _violations(plan, panda)
    assert any("carried body block is 50.00 mm" in s for s in v), v


def test_object_moves_without_being_carried(panda, pick_place):
    plan = copy.deepcopy(pick_place)
    for b in plan["actions"][1]["keyframe"]["bodies"]:
        if b["name"] == "bottle/body":
            b["X_W"][1] += 0.01
    v = _violations(plan, panda)
    assert any("body bottle/body moved" in s for s in v), v


def test_carried_object_hits_the_table(panda, model, pick_place):
    plan = copy.deepcopy(pick_place)
    m = plan["motions"][4]  # transfer: its middle waypoint brings the block 2 cm into the table
    X = _tcp(model, "right", m["q"][-1])
    m["q"][1] = _ik(model, "right", pin.SE3(DOWN, X.translation + [0.1, 0.0, -0.12]), m["q"][-1])
    v = _violations(_retimed(plan), panda)
    assert any(s.startswith("motion 4") and "block (carried) vs table" in s for s in v), v


def test_motion_must_start_where_the_robot_is(panda, pick_place):
    plan = copy.deepcopy(pick_place)
    plan["motions"][3]["q"][0][0] += 0.01
    v = _violations(_retimed(plan), panda)
    assert any(s.startswith("motion 3") and "starts at" in s for s in v), v


def test_payload_limit_surface(panda, pick_place):
    plan = copy.deepcopy(pick_place)
    for m in plan["motions"]:
        if m["payload"]:
            m["payload"]["grip_N"] = 1.0  # 2 mu N = 1 N < 2.94 N of weight
    v = _violations(plan, panda)
    assert any("grasp limit surface" in s for s in v), v


def test_grasp_utilisation_closed_form():
    kw = {"grip_N": 10.0, "mu": 0.5, "pad_radius": 0.01, "c": 0.6}
    assert check.grasp_utilisation(np.array([10.0, 99, 0, 0, 0, 0]), **kw) == pytest.approx(1.0)
    assert check.grasp_utilisation(np.array([0, 0, 0, 0, 0.06, 0]), **kw) == pytest.approx(1.0)
    w = np.array([0, 0, 0, 0, 0, 0.3])
    # a flat part tilted about the approach axis (DESIGN 3(a) revised, issue 25): the pads'
    # pressure holds 2 N r = 2 x 10 x 0.01 = 0.2 N m without friction (this assertion was
    # "0.3 N m at utilisation 0", the unlimited tilt of the first model); the 0.1 N m rest
    # is a friction couple across the pads' gap w, at most 2 mu N (w/2) = 0.1 N m at w =
    # 0.02 m (utilisation 1), and nothing without a gap
    assert check.grasp_utilisation(np.array([0, 0, 0, 0, 0, 0.2]), **kw) == 0.0
    assert check.grasp_utilisation(w, **kw) == math.inf
    assert check.grasp_utilisation(w, **kw, pad_gap=0.02) == pytest.approx(1.0)
    assert check.grasp_utilisation(w, **kw, round_axis="z", round_radius=0.03) == \
        pytest.approx(1.0)


def test_negative_term_margin(panda, pick_place):
    plan = copy.deepcopy(pick_place)
    plan["actions"][0]["keyframe"]["terms"][0]["margin"] = -0.01
    v = _violations(plan, panda)
    assert v == ("keyframe 0 (pick): term k0/pick/grasp (ellipsoid) margin -0.01 < 0",), v


def test_format_errors(panda, model):
    plan = _reach_plan(model, Q_HOME)
    with pytest.raises(check.PlanFormatError, match="status"):
        check.check_plan({**plan, "status": "infeasible"}, panda=panda)
    with pytest.raises(check.PlanFormatError, match="format"):
        check.check_plan({**plan, "format": "lgp-force/plan@1"}, panda=panda)
    with pytest.raises(check.PlanFormatError, match="rest-to-rest polylines.*plan it again"):
        check.check_plan({**plan, "format": "lgp-force/plan@2"}, panda=panda)
    bad = copy.deepcopy(plan)
    del bad["motions"][0]["traj"]
    with pytest.raises(check.PlanFormatError, match=r"motions\[0\].traj .*missing"):
        check.check_plan(bad, panda=panda)
    bad = copy.deepcopy(plan)
    bad["motions"][0]["traj"]["dt"] = 0.02
    with pytest.raises(check.PlanFormatError, match=r"traj.dt 0.02 is not a step in"):
        check.check_plan(bad, panda=panda)
    bad = copy.deepcopy(plan)
    del bad["actions"][0]["t_s"]
    with pytest.raises(check.PlanFormatError, match=r"actions\[0\].t_s"):
        check.check_plan(bad, panda=panda)


def test_cli_subcommand_wiring(tmp_path, model):
    import argparse

    path = tmp_path / "plan.json"
    path.write_text(json.dumps(_reach_plan(model, Q_HOME)))
    ap = argparse.ArgumentParser(prog="lgp-force")
    command.add_parser(ap.add_subparsers(dest="cmd", required=True))
    args = ap.parse_args(["check", str(path), "--step", "0.05", "--quiet"])
    assert args.step == 0.05 and args.fn(args) == 0


def test_cli_exit_codes(tmp_path, model, capsys):
    good = _reach_plan(model, Q_HOME)
    bad = copy.deepcopy(good)
    bad["execution_time_s"] += 1.0
    paths = {}
    for name, plan in (("good", good), ("bad", bad), ("unsolved", {**good, "status": "timeout"})):
        paths[name] = tmp_path / f"{name}.json"
        paths[name].write_text(json.dumps(plan))
    assert command.main([str(paths["good"])]) == 0
    assert command.main([str(paths["bad"]), "--quiet"]) == 1
    assert command.main([str(paths["bad"])]) == 1
    out = capsys.readouterr().out
    assert "execution_time_s" in out and out.count("plan check:") == 3
    assert command.main([str(paths["unsolved"])]) == 2
    assert command.main([str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err
    assert "missing.json" in err and "timeout" in err


def test_batched_forward_kinematics_is_pinocchios(panda):
    """The checker's batched forward kinematics (every sample at once, numpy) against
    ``pin.forwardKinematics`` one sample at a time: joint and TCP poses, shape centres, at
    two gripper openings in one batch."""
    arm = check._make_arm(panda, {"name": "left", "X_W_base": _pose((0.1, 0.3, 0.0),
                                                                     pin.rpy.rpyToMatrix(
                                                                         0.0, 0.0, 0.4))})
    data = arm.model.createData()
    rng = np.random.default_rng(1)
    Q = rng.uniform(panda.q_lower, panda.q_upper, size=(25, 7))
    ops = np.where(np.arange(25) < 12, 0.02, 0.08)
    J, T = check._forward(panda, arm, data, Q, ops)
    for op in (0.02, 0.08):
        sel = ops == op
        J_ref, T_ref = check._forward_reference(panda, arm, data, Q[sel], op)
        assert np.allclose(J[sel], J_ref, atol=1e-12) and np.allclose(T[sel], T_ref, atol=1e-12)
        shapes = check._robot_shapes(panda, arm, J[sel])
        G = J_ref[:, panda.geom_joint] @ panda.geom_X_J
        assert np.allclose(shapes.C, G[..., :3, 3], atol=1e-12)
        assert np.allclose(shapes.pose(3, 20), G[3, 20], atol=1e-12)
    from dataclasses import replace

    J_slow, T_slow = check._forward(replace(panda, arm_rz=False), arm, data, Q, ops)
    assert np.allclose(J_slow, J, atol=1e-12) and np.allclose(T_slow, T, atol=1e-12)


def test_arms_moving_together_are_checked_against_each_other(panda, model):
    """Each arm swings its shoulder 1 rad towards the other one and back. One after the
    other they pass clear; started at the same time they meet in the middle: the checker
    compares them at every common sample, names the two links, and reports the two
    motions as a conflict (running at once where the plan's sequence has them apart)."""
    home = {"left": Q_HOME, "right": Q_HOME}
    to_left, to_right = list(Q_HOME), list(Q_HOME)
    to_left[0], to_right[0] = -1.0, 1.0
    bodies = _scene_bodies()
    plan = _plan(home, bodies, [_action("wait", "left", _keyframe(model, home, bodies))],
                 [_motion("left", -1, [Q_HOME, to_left, Q_HOME]),
                  _motion("right", -1, [Q_HOME, to_right, Q_HOME])])
    assert check.check_plan(plan, panda=panda).ok
    together = copy.deepcopy(plan)
    together["motions"][1]["t0_s"] = 0.0
    end = max(m["t0_s"] + m["duration_s"] for m in together["motions"])
    together["actions"][0]["t_s"] = together["execution_time_s"] = end
    report = check.check_plan(together, panda=panda)
    assert any(s.startswith("motion 0 (left") and " vs right/panda_link" in s
               for s in report.violations), report.violations
    assert report.conflicts == {(0, 1)}
    # the action (its participant: the left arm) while the left arm is still moving
    early = copy.deepcopy(plan)
    early["actions"][0]["t_s"] = round(plan["motions"][0]["duration_s"] / 2, 2)
    v = _violations(early, panda)
    assert any("keyframe 0 (wait) at t = " in s and "left takes part but is at" in s
               for s in v), v
    assert any(s.startswith("motion 0 (left") and "ends at t = " in s and "after keyframe 0"
               in s for s in v), v
