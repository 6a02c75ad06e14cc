"""Independent re-check of a plan JSON with plain Pinocchio and coal (no lgp_force NLP code).

Used by the planner tests: joint torques recomputed as g(q) + J(q)^T w with
``pin.computeGeneralizedGravity`` and ``pin.computeFrameJacobian`` (LOCAL_WORLD_ALIGNED),
distances from coal between the robots' capsules and the bodies listed in the JSON.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from lgp_force.robot import load_panda, self_collision_link_pairs

HAND = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_link7")
BASE = ("panda_link0", "panda_link1")


def _shape(body):
    d = body["dims"]
    return {"box": lambda: coal.Box(np.array(d)), "cylinder": lambda: coal.Cylinder(d[0], d[1]),
            "sphere": lambda: coal.Sphere(d[0]),
            "capsule": lambda: coal.Capsule(d[0], d[1])}[body["shape"]]()


def robots_of(plan):
    return {r["name"]: load_panda(r["name"], pin.XYZQUATToSE3(np.array(r["X_W_base"])))
            for r in plan["scene"]["robots"]}


def capsule_poses(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, float))
    return [(c, data.oMf[robot.frame_id(c.frame)] * c.X_FC) for c in robot.capsules
            if c.frame not in BASE]


def _dist(g1, X1, g2, X2):
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    res = coal.DistanceResult()
    return coal.distance(g1, coal.Transform3s(X1.rotation, X1.translation), g2,
                         coal.Transform3s(X2.rotation, X2.translation), req, res)


def min_distances(robots, q, bodies, touching: set[tuple[str, str]], skip_bodies=()):
    """Smallest signed distance robot-vs-body and robot-vs-robot, outside declared contacts.

    ``touching``: (robot, object) pairs whose hand capsules may touch the object's parts
    (object = the prefix of a body name before '/').
    """
    worst = (np.inf, "")
    caps = {n: capsule_poses(r, q[n]) for n, r in robots.items()}
    for rname, cl in caps.items():
        for c, X in cl:
            g = c.coal_geometry()
            for b in bodies:
                owner = b["name"].split("/")[0]
                if b["name"] in skip_bodies or owner in skip_bodies:
                    continue
                if b["shape"] == "box" and b["dims"][2] < 0.01 and b["name"] != "table":
                    continue  # mats: thin pads on the table top
                if (rname, owner) in touching and c.frame in HAND:
                    continue
                d = _dist(g, X, _shape(b), pin.XYZQUATToSE3(np.array(b["X_W"])))
                if d < worst[0]:
                    worst = (d, f"{c.name}|{b['name']}")
    for rname, robot in robots.items():  # self-collision: link pairs the SRDF leaves enabled
        X = {c.name: Xc for c, Xc in caps[rname]}
        for a, b in self_collision_link_pairs(robot, BASE):
            d = _dist(a.coal_geometry(), X[a.name], b.coal_geometry(), X[b.name])
            if d < worst[0]:
                worst = (d, f"{a.name}|{b.name}")
    names = list(caps)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            for ca_, Xa in caps[a]:
                for cb, Xb in caps[b]:
                    d = _dist(ca_.coal_geometry(), Xa, cb.coal_geometry(), Xb)
                    if d < worst[0]:
                        worst = (d, f"{ca_.name}|{cb.name}")
    return worst


def _tcp(robot, q) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, float))
    return data.oMf[robot.frame_id(robot.ee_frame)]


def _carried_clearance(robot, path, start, obj) -> float:
    """Smallest distance between a carried object's parts (rigidly attached to the hand
    at the start keyframe) and the table / vise jaws along a motion's interior waypoints."""
    parts = [b for b in start["bodies"] if b["name"].split("/")[0] == obj]
    fixed = [b for b in start["bodies"] if b["name"] == "table" or b["name"].startswith("vise/")]
    X_T0 = _tcp(robot, path[0])
    rel = [(b, X_T0.actInv(pin.XYZQUATToSE3(np.array(b["X_W"])))) for b in parts]
    worst = np.inf
    for q in path[1:-1]:
        X_T = _tcp(robot, q)
        for b, X_TB in rel:
            for f in fixed:
                worst = min(worst, _dist(_shape(b), X_T * X_TB, _shape(f),
                                         pin.XYZQUATToSE3(np.array(f["X_W"]))))
    return worst


def check_torques(robots, keyframe):
    """Recompute joint torques; return max |difference| and the worst limit ratio."""
    diff, ratio = 0.0, 0.0
    for rname, w in keyframe["ee_wrench_W"].items():
        robot = robots[rname]
        q = np.array(keyframe["q"][rname])
        data = robot.model.createData()
        g = pin.computeGeneralizedGravity(robot.model, data, q)
        pin.computeJointJacobians(robot.model, data, q)
        pin.framesForwardKinematics(robot.model, data, q)
        J = pin.getFrameJacobian(robot.model, data, robot.frame_id(robot.ee_frame),
                                 pin.LOCAL_WORLD_ALIGNED)
        tau = g + J.T @ np.array(w)
        diff = max(diff, float(np.abs(tau - np.array(keyframe["joint_torques"][rname])).max()))
        ratio = max(ratio, float(np.max(np.abs(tau) / robot.tau_max)))
    return diff, ratio


def check_plan(plan, *, penetration=0.002, term_tol=1e-5):
    """Assert every physical fact a solved plan must satisfy; returns a summary dict."""
    robots = robots_of(plan)
    out = {"min_keyframe_distance": np.inf, "min_motion_distance": np.inf,
           "torque_ratio": 0.0}
    frames = [plan["initial"]] + [a["keyframe"] for a in plan["actions"]]
    for i, a in enumerate(plan["actions"]):
        kf = a["keyframe"]
        diff, ratio = check_torques(robots, kf)
        assert diff < 1e-6, (a["name"], diff)
        assert ratio <= 1.0 + 1e-6, (a["name"], ratio)
        out["torque_ratio"] = max(out["torque_ratio"], ratio)
        touching = {tuple(c) for c in kf["contacts"]}
        prev = frames[i]
        touching |= {tuple(c) for c in prev.get("contacts", [])}
        d, pair = min_distances(robots, kf["q"], kf["bodies"], touching)
        assert d > -penetration, (a["name"], pair, d)
        out["min_keyframe_distance"] = min(out["min_keyframe_distance"], d)
        for t in kf["terms"]:
            assert t["margin"] >= -term_tol, (a["name"], t)
    # what each robot carries after each action (from the strategy: pick ... place)
    carrying_after: list[dict] = [{}]
    for a in plan["actions"]:
        c = dict(carrying_after[-1])
        if a["name"] == "pick":
            c[a["robot"]] = a["args"][1]
        elif a["name"] in ("place", "place_in_vise"):
            c.pop(a["robot"], None)
        carrying_after.append(c)
    moved: dict[int, set] = {}  # robots that already moved in the step after keyframe k
    for m in plan["motions"]:
        k = m["after_action"]
        start = frames[k + 1]
        end = frames[k + 2]
        touching = {tuple(c) for c in start.get("contacts", [])} | {
            tuple(c) for c in end.get("contacts", [])}
        carried = {o for (r, o) in touching if r == m["robot"]}
        done = moved.setdefault(k, set())
        q_others = {n: (end if n in done else start)["q"][n] for n in robots if n != m["robot"]}
        done.add(m["robot"])
        for qw in m["q"]:
            q = dict(q_others)
            q[m["robot"]] = qw
            d, pair = min_distances(robots, q, start["bodies"], touching, skip_bodies=carried)
            assert d > -penetration, (m["robot"], k, pair, d)
            out["min_motion_distance"] = min(out["min_motion_distance"], d)
        carried_obj = carrying_after[k + 1].get(m["robot"])
        if carried_obj is not None:
            d = _carried_clearance(robots[m["robot"]], m["q"], start, carried_obj)
            assert d > -penetration, (m["robot"], k, carried_obj, d)
            out["min_carried_distance"] = min(out.get("min_carried_distance", np.inf), d)
        assert np.allclose(m["q"][0], start["q"][m["robot"]], atol=1e-9)
        assert np.allclose(m["q"][-1], end["q"][m["robot"]], atol=1e-9)
    return out
