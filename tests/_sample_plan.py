"""Hand-built plans in the ``lgp-force/plan@2`` JSON format (``docs/plan_format.md``), with
known content.

``tests/test_viz.py`` checks the playback's logic on them (a carried bottle, the cap's
twist, the grippers, the vise jaws, real-time motions, arrow colours from known margins);
its HTML and browser tests use a real solved plan. :func:`as_plan1` turns a sample into the
older ``lgp-force/plan@1`` form (untimed motions, nothing about carried objects or grippers)
to check that such files still play.

The plans follow the bottle domain's layout (``domains/bottle/scene.py``): two Pandas at
(0, +-0.30, 0) facing +x ("left" at +y) on pedestals, table top at z = 0, the bottle at
(0.5, 0, 0), mats, a vise and the pusher tool. Arm configurations come from a
damped-least-squares IK on the real Panda model, so hands really are at the bottle in
every keyframe. Motions: transits and transfers are straight lines in joint space,
approaches and retreats follow straight TCP lines (IK at each waypoint); their waypoint
times stop at every waypoint, each segment rest-to-rest within the URDF's joint velocity
limits and the datasheet's acceleration limits (the contract's execution model).

Variants:

* ``"hold"``: ``hold(left, bottle)`` then ``push_twist(right, bottle)`` with a grasp on the
  cap, fixtured by the second arm (the fixturing setting's two-arm strategy).
* ``"relocate"``: ``pick(right, bottle)``, ``place(right, bottle, red_mat)``, then
  ``push_twist(right, bottle)`` fixtured by the red mat's friction, and a retreat: the
  bottle is carried.
* ``"vise"``: the bottle stands between the open vise jaws; ``close_vise(vise, bottle)``,
  then ``push_twist(left, bottle)`` fixtured by the vise, and a retreat.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin

from lgp_force.model.robot import load_panda

FORMAT = "lgp-force/plan@2"
BASES = {"left": (0.0, 0.30, 0.0), "right": (0.0, -0.30, 0.0)}
Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
BOTTLE_XY = (0.5, 0.0)
RED_MAT_XY = (0.40, -0.22)
VISE_XY = (0.62, 0.24)
R_BODY, R_CAP, H_BODY, H_CAP, FOOT = 0.035, 0.02, 0.17, 0.025, 0.01
MAT_T = 0.005
JAW = (0.05, 0.02, 0.06)
#: How far each vise jaw stands back from the bottle when the vise is open [m].
JAW_OPEN = 0.02
#: Gripper openings [m]: fully open; on the bottle body; on the cap.
OPEN, ON_BODY, ON_CAP = 0.08, 2 * R_BODY, 2 * R_CAP
#: Pre-grasp distance along the TCP z axis, and the lift of a carried bottle [m].
STANDOFF, LIFT = 0.08, 0.15
#: Joint acceleration limits [rad/s^2] (Franka datasheet); velocities come from the URDF.
ACCEL_LIMITS = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])

_ROBOTS: dict[str, object] = {}


def _robot(name: str):
    if name not in _ROBOTS:
        _ROBOTS[name] = load_panda(name, pin.SE3(np.eye(3), np.array(BASES[name])))
    return _ROBOTS[name]


def _pose(X: pin.SE3) -> list[float]:
    return [float(v) for v in pin.SE3ToXYZQUAT(X)]


def _tr(x: float, y: float, z: float, R: np.ndarray | None = None) -> pin.SE3:
    return pin.SE3(np.eye(3) if R is None else R, np.array([x, y, z], dtype=float))


def _dls(rob, X_target: pin.SE3, q: np.ndarray) -> tuple[np.ndarray, float]:
    model = rob.model
    data = model.createData()
    fid = rob.frame_id(rob.ee_frame)
    err = np.full(6, np.inf)
    for _ in range(300):
        pin.framesForwardKinematics(model, data, q)
        err = pin.log6(data.oMf[fid].actInv(X_target)).vector
        if np.linalg.norm(err) < 1e-6:
            break
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), err)
        q = np.clip(q + 0.5 * dq, rob.q_lower + 1e-3, rob.q_upper - 1e-3)
    return q, float(np.linalg.norm(err))


def ik(robot_name: str, X_target: pin.SE3, q0: np.ndarray | None = None) -> np.ndarray:
    """Damped-least-squares IK of the TCP frame to ``X_target`` from ``q0`` (default: home).

    Restarts from a few deterministic seeds near the start; returns the converged solution
    closest to the start, raises if none converges.
    """
    rob = _robot(robot_name)
    start = (Q_HOME if q0 is None else q0).copy()
    rng = np.random.default_rng(0)
    best = None
    for k in range(30):
        seed = start if k == 0 else np.clip(start + rng.normal(0.0, 0.6, 7), rob.q_lower,
                                             rob.q_upper)
        q, e = _dls(rob, X_target, seed)
        if e < 1e-5 and (best is None or np.linalg.norm(q - start) < np.linalg.norm(best - start)):
            best = q
            if k == 0:
                break
    if best is None:
        raise RuntimeError(f"IK for {robot_name} did not converge")
    return best


def _ee(robot_name: str, q: np.ndarray) -> pin.SE3:
    rob = _robot(robot_name)
    data = rob.model.createData()
    pin.framesForwardKinematics(rob.model, data, q)
    return data.oMf[rob.frame_id(rob.ee_frame)].copy()


def _torques(robot_name: str, q: np.ndarray, w_ee: np.ndarray) -> list[float]:
    """tau = g(q) + J^T w (w exerted by the hand, world axes at the TCP)."""
    rob = _robot(robot_name)
    data = rob.model.createData()
    g = pin.computeGeneralizedGravity(rob.model, data, q)
    J = pin.computeFrameJacobian(rob.model, data, q, rob.frame_id(rob.ee_frame),
                                 pin.LOCAL_WORLD_ALIGNED)
    return [float(v) for v in g + J.T @ w_ee]


def _body(name: str, obj: str | None, shape: str, dims, X: pin.SE3, material: str) -> dict:
    return {"name": name, "object": obj, "shape": shape, "dims": [float(d) for d in dims],
            "X_W": _pose(X), "material": material}


def jaw_poses(open_: bool) -> dict[str, pin.SE3]:
    """The vise jaws' poses: closed on a bottle at ``VISE_XY``, or ``JAW_OPEN`` further out."""
    gap = R_BODY + JAW[1] / 2 + (JAW_OPEN if open_ else 0.0)
    return {f"vise/jaw_{side}": _tr(VISE_XY[0], VISE_XY[1] + s * gap, 0.015 + JAW[2] / 2)
            for side, s in (("a", 1.0), ("b", -1.0))}


def _static_bodies(jaws_open: bool = True) -> list[dict]:
    bodies = [
        _body("table", None, "box", [0.7, 1.2, 0.04], _tr(0.55, 0.0, -0.02), "wood"),
        _body("blue_mat", None, "box", [0.14, 0.14, MAT_T], _tr(0.40, 0.25, MAT_T / 2),
              "rubber_blue"),
        _body("red_mat", None, "box", [0.14, 0.14, MAT_T], _tr(*RED_MAT_XY, MAT_T / 2),
              "rubber_red"),
        _body("pusher/tip", "pusher", "cylinder", [0.02, 0.01], _tr(0.30, 0.0, 0.005),
              "rubber"),
        _body("pusher/rod", "pusher", "cylinder", [0.012, 0.14], _tr(0.30, 0.0, 0.08),
              "plastic"),
    ]
    for r, (x, y, _) in BASES.items():
        bodies.append(_body(f"pedestal_{r}", None, "box", [0.2, 0.2, 0.3],
                            _tr(x, y, -0.15), "alu"))
    for name, X in jaw_poses(jaws_open).items():
        bodies.append(_body(name, None, "box", JAW, X, "steel"))
    return bodies


def _bottle_bodies(X_WB: pin.SE3) -> list[dict]:
    """Bottle parts at bottle pose ``X_WB`` (origin at the base centre, z up)."""
    return [
        _body("bottle/foot", "bottle", "cylinder", [0.04, FOOT], X_WB * _tr(0, 0, FOOT / 2),
              "glass"),
        _body("bottle/body", "bottle", "cylinder", [R_BODY, H_BODY - FOOT],
              X_WB * _tr(0, 0, FOOT + (H_BODY - FOOT) / 2), "glass"),
        _body("bottle/cap", "bottle", "cylinder", [R_CAP, H_CAP],
              X_WB * _tr(0, 0, H_BODY + H_CAP / 2), "plastic"),
    ]


def _side_grasp(robot_name: str, X_WB: pin.SE3, z: float = 0.12, pitch: float = 0.9) -> pin.SE3:
    """TCP on the bottle axis at height ``z``, approaching from the arm's base, pitched down.

    Grasp frame: z = approach (``pitch`` [rad] below horizontal), y = closing direction
    (horizontal), x = y cross z (pointing up and away).
    """
    c = X_WB.translation + np.array([0.0, 0.0, z])
    h = c - np.array(BASES[robot_name])
    h[2] = 0.0
    h /= np.linalg.norm(h)
    up = np.array([0.0, 0.0, 1.0])
    d = np.cos(pitch) * h - np.sin(pitch) * up
    x = np.cos(pitch) * up + np.sin(pitch) * h
    return pin.SE3(np.column_stack([x, np.cross(d, x), d]), c)


def _top_grasp(X_WB: pin.SE3) -> pin.SE3:
    """TCP at the cap centre, approaching straight down."""
    c = X_WB.translation + np.array([0.0, 0.0, H_BODY + H_CAP / 2])
    return pin.SE3(np.diag([1.0, -1.0, -1.0]), c)


# -- motions ----------------------------------------------------------------------------


def _joint_line(q0: np.ndarray, q1: np.ndarray, n: int = 8) -> list[np.ndarray]:
    return [(1 - s) * q0 + s * q1 for s in np.linspace(0.0, 1.0, n)]


def _tcp_line(robot_name: str, q0: np.ndarray, X1: pin.SE3, n: int = 6) -> list[np.ndarray]:
    """Waypoints along the straight TCP line from the hand at ``q0`` to ``X1`` (same
    orientation), by IK from the previous waypoint."""
    X0 = _ee(robot_name, q0)
    out = [q0]
    for s in np.linspace(0.0, 1.0, n)[1:]:
        out.append(ik(robot_name, X0 * pin.exp6(s * pin.log6(X0.actInv(X1))), out[-1]))
    return out


def waypoint_times(robot_name: str, W: np.ndarray) -> list[float]:
    """Time at each waypoint [s]: every segment rest-to-rest, time-optimal for its slowest
    joint (triangular or trapezoidal velocity profile) within the velocity limits of the
    URDF and the acceleration limits of the datasheet."""
    v = np.asarray(_robot(robot_name).model.velocityLimit, dtype=float)
    a = ACCEL_LIMITS
    t = [0.0]
    for qa, qb in zip(W[:-1], W[1:], strict=True):
        d = np.abs(qb - qa)
        T = np.where(d <= v * v / a, 2.0 * np.sqrt(d / a), d / v + v / a)
        t.append(t[-1] + float(T.max()))
    return t


def _motion(robot: str, after: int, phase: str, qs: list[np.ndarray], opening: float, *,
            carried: str | None = None, touch: str | None = None,
            payload: dict | None = None) -> dict:
    W = np.asarray(qs, dtype=float)
    t = waypoint_times(robot, W)
    return {"robot": robot, "after_action": after, "phase": phase,
            "q": [[float(v) for v in q] for q in W], "t": t, "duration_s": t[-1],
            "gripper_opening": float(opening), "carried": carried, "touch": touch,
            "payload": payload}


def _payload(X_EB: pin.SE3) -> dict:
    """The carried bottle's payload (its centre of mass in the TCP frame)."""
    com_T = X_EB.act(np.array([0.0, 0.0, H_BODY / 2]))
    return {"object": "bottle", "mass": 0.3, "com_T": [float(v) for v in com_T],
            "grip_N": 20.0, "mu": 0.8, "pad_radius": 0.008, "c": 0.6, "round_axis": "z",
            "round_radius": R_BODY}


# -- keyframes --------------------------------------------------------------------------


def _zero_wrench() -> list[float]:
    return [0.0] * 6


def _grasp(robot: str, part: str) -> dict:
    return {"kind": "grasp", "robot": robot, "object": part.split("/")[0], "part": part}


def _keyframe(q: dict[str, np.ndarray], bodies: list[dict], *, opening=None, carried=None,
              contacts=(), geometry=(), task=None, frame=None, ee=None, terms=()) -> dict:
    ee = ee or {}
    opening = {r: OPEN for r in q} | (opening or {})
    return {
        "q": {r: [float(v) for v in qr] for r, qr in q.items()},
        "gripper_opening": {r: float(o) for r, o in opening.items()},
        "bodies": copy.deepcopy(bodies),
        "contacts": [list(c) for c in contacts],
        "contact_geometry": list(geometry),
        "carried": dict(carried or {}),
        "task_wrench_W": None if task is None else [float(v) for v in task],
        "task_frame_W": None if frame is None else _pose(frame),
        "ee_wrench_W": {r: [float(v) for v in ee.get(r, _zero_wrench())] for r in q},
        "joint_torques": {r: _torques(r, q[r], np.array(ee.get(r, _zero_wrench())))
                          for r in q},
        "terms": [{"name": n, "kind": k, "margin": float(m)} for n, k, m in terms],
    }


def _header(strategy: list[str], setting: str = "fixturing") -> dict:
    return {
        "format": FORMAT,
        "status": "solved",
        "reason": "",
        "domain": "bottle",
        "setting": setting,
        "seed": 0,
        "strategy": strategy,
        "scene": {"robots": [
            {"name": r, "model": "panda", "X_W_base": _pose(_tr(*BASES[r])),
             "ee_frame": "panda_hand_tcp", "pedestal": f"pedestal_{r}"}
            for r in ("left", "right")
        ]},
        "timing": {"keyframes_s": 0.41, "motions_s": 0.87, "total_s": 1.42},
        "tried": [{"strategy": ["push_twist(right, bottle, grasp, surface:table)"],
                   "status": "infeasible",
                   "reason": "table friction can resist 0.15 N m at the largest push of 40 N; "
                             "0.25 N m is required"}],
    }


def _initial(bodies: list[dict]) -> dict:
    return {"q": {"left": Q_HOME.tolist(), "right": Q_HOME.tolist()},
            "gripper_opening": {"left": OPEN, "right": OPEN}, "bodies": copy.deepcopy(bodies)}


def _finish(plan: dict) -> dict:
    plan["execution_time_s"] = float(sum(m["duration_s"] for m in plan["motions"]))
    return plan


def _hold_plan() -> dict:
    X_WB = _tr(*BOTTLE_XY, 0.0)
    G_hold = _side_grasp("left", X_WB)
    q_pre_hold = ik("left", G_hold * _tr(0, 0, -STANDOFF))
    in_hold = _tcp_line("left", q_pre_hold, G_hold)
    q_hold = in_hold[-1]
    X_cap = _top_grasp(X_WB)
    q_pre = ik("right", X_cap * _tr(0, 0, -STANDOFF))
    in_cap = _tcp_line("right", q_pre, X_cap)
    q_twist = in_cap[-1]
    bodies = _static_bodies() + _bottle_bodies(X_WB)
    push, twist = 20.0, 0.25
    task = [0.0, 0.0, -push, 0.0, 0.0, twist]
    cap_top = _tr(BOTTLE_XY[0], BOTTLE_XY[1], H_BODY + H_CAP)
    plan = _header(["hold(left, bottle, table)", "push_twist(right, bottle, grasp, left)"])
    plan["initial"] = _initial(bodies)
    plan["actions"] = [
        {"name": "hold", "args": ["left", "bottle", "table"], "robot": "left", "contact": None,
         "fixture": None, "forces": {},
         "keyframe": _keyframe({"left": q_hold, "right": Q_HOME}, bodies,
                               opening={"left": ON_BODY},
                               contacts=[("left", "bottle/body")],
                               geometry=[_grasp("left", "bottle/body")],
                               terms=[("k0/hold/left/grasp_ellipsoid", "grasp", 0.93),
                                      ("k0/left/joint_torque", "torque", 0.88)])},
        {"name": "push_twist", "args": ["right", "bottle", "grasp", "left"],
         "robot": "right", "contact": "grasp", "fixture": "second_arm", "forces": {"push": push},
         "keyframe": _keyframe(
             {"left": q_hold, "right": q_twist}, bodies,
             opening={"left": ON_BODY, "right": ON_CAP},
             contacts=[("right", "bottle/cap"), ("left", "bottle/body"),
                       ("bottle/foot", "table")],
             geometry=[_grasp("right", "bottle/cap"), _grasp("left", "bottle/body")],
             task=task, frame=cap_top,
             ee={"right": task, "left": [0.0, 0.0, 4.0, 0.0, 0.0, -twist]},
             terms=[("k1/push_twist/grasp_ellipsoid", "grasp", 0.31),
                    ("k1/right/joint_torque", "torque", 0.74),
                    ("k1/hold/left/grasp_ellipsoid", "grasp", 0.12),
                    ("k1/left/joint_torque", "torque", 0.69)])},
    ]
    plan["motions"] = [
        _motion("left", -1, "transit", _joint_line(Q_HOME, q_pre_hold, 10), OPEN),
        _motion("left", -1, "approach", in_hold, OPEN, touch="bottle"),
        _motion("right", 0, "transit", _joint_line(Q_HOME, q_pre, 10), OPEN),
        _motion("right", 0, "approach", in_cap, OPEN, touch="bottle"),
    ]
    return _finish(plan)


def _relocate_plan() -> dict:
    X_start = _tr(*BOTTLE_XY, 0.0)
    X_goal = _tr(*RED_MAT_XY, MAT_T)
    lift = _tr(0, 0, LIFT)
    G_start = _side_grasp("right", X_start)
    q_pre_pick = ik("right", G_start * _tr(0, 0, -STANDOFF))
    in_pick = _tcp_line("right", q_pre_pick, G_start)
    q_pick = in_pick[-1]
    up = _tcp_line("right", q_pick, lift * G_start)  # lifted along the world z axis
    X_EB = G_start.actInv(X_start)  # bottle in the hand, kept while carried
    G_goal = X_goal * X_EB.inverse()
    q_above = ik("right", lift * G_goal, up[-1])
    down = _tcp_line("right", q_above, G_goal)
    q_place = down[-1]
    out_place = _tcp_line("right", q_place, G_goal * _tr(0, 0, -STANDOFF))
    X_cap = _top_grasp(X_goal)
    q_pre = ik("right", X_cap * _tr(0, 0, -STANDOFF), out_place[-1])
    in_cap = _tcp_line("right", q_pre, X_cap)
    q_twist = in_cap[-1]
    out_cap = _tcp_line("right", q_twist, X_cap * _tr(0, 0, -STANDOFF))
    at_start = _static_bodies() + _bottle_bodies(X_start)
    at_goal = _static_bodies() + _bottle_bodies(X_goal)
    push, twist = 25.0, 0.25
    task = [0.0, 0.0, -push, 0.0, 0.0, twist]
    cap_top = _tr(RED_MAT_XY[0], RED_MAT_XY[1], MAT_T + H_BODY + H_CAP)
    plan = _header(["pick(right, bottle)", "place(right, bottle, red_mat)",
                    "push_twist(right, bottle, grasp, red_mat)"])
    plan["initial"] = _initial(at_start)
    q_pick_all = {"left": Q_HOME, "right": q_pick}
    q_place_all = {"left": Q_HOME, "right": q_place}
    plan["actions"] = [
        {"name": "pick", "args": ["right", "bottle"], "robot": "right", "contact": None,
         "fixture": None, "forces": {},
         "keyframe": _keyframe(q_pick_all, at_start, opening={"right": ON_BODY},
                               carried={"right": "bottle"},
                               contacts=[("right", "bottle/body")],
                               geometry=[_grasp("right", "bottle/body")],
                               terms=[("k0/right/joint_torque", "torque", 0.9)])},
        {"name": "place", "args": ["right", "bottle", "red_mat"], "robot": "right",
         "contact": None, "fixture": None, "forces": {},
         "keyframe": _keyframe(q_place_all, at_goal, opening={"right": ON_BODY},
                               contacts=[("right", "bottle/body"), ("bottle/foot", "red_mat")],
                               geometry=[_grasp("right", "bottle/body")],
                               terms=[("k1/right/joint_torque", "torque", 0.85)])},
        {"name": "push_twist", "args": ["right", "bottle", "grasp", "red_mat"],
         "robot": "right", "contact": "grasp", "fixture": "surface:red_mat",
         "forces": {"push": push},
         "keyframe": _keyframe(
             {"left": Q_HOME, "right": q_twist}, at_goal, opening={"right": ON_CAP},
             contacts=[("right", "bottle/cap"), ("bottle/foot", "red_mat")],
             geometry=[_grasp("right", "bottle/cap")],
             task=task, frame=cap_top, ee={"right": task},
             terms=[("k2/push_twist/grasp_ellipsoid", "grasp", 0.55),
                    ("k2/bottle/red_mat/patch_friction", "patch", 0.04),
                    ("k2/right/joint_torque", "torque", 0.7)])},
    ]
    load = _payload(X_EB)
    plan["motions"] = [
        _motion("right", -1, "transit", _joint_line(Q_HOME, q_pre_pick, 10), OPEN),
        _motion("right", -1, "approach", in_pick, OPEN, touch="bottle"),
        _motion("right", 0, "retreat", up, ON_BODY, carried="bottle", payload=load),
        _motion("right", 0, "transfer", _joint_line(up[-1], q_above, 10), ON_BODY,
                carried="bottle", payload=load),
        _motion("right", 0, "approach", down, ON_BODY, carried="bottle", payload=load),
        _motion("right", 1, "retreat", out_place, OPEN, touch="bottle"),
        _motion("right", 1, "transit", _joint_line(out_place[-1], q_pre, 8), OPEN),
        _motion("right", 1, "approach", in_cap, OPEN, touch="bottle"),
        _motion("right", 2, "retreat", out_cap, OPEN, touch="bottle"),
    ]
    return _finish(plan)


def _vise_plan() -> dict:
    X_WB = _tr(*VISE_XY, 0.0)
    X_cap = _top_grasp(X_WB)
    q_pre = ik("left", X_cap * _tr(0, 0, -STANDOFF))
    in_cap = _tcp_line("left", q_pre, X_cap)
    q_twist = in_cap[-1]
    out_cap = _tcp_line("left", q_twist, X_cap * _tr(0, 0, -STANDOFF))
    jaws_open = _static_bodies(jaws_open=True) + _bottle_bodies(X_WB)
    jaws_closed = _static_bodies(jaws_open=False) + _bottle_bodies(X_WB)
    push, twist = 15.0, 0.3
    task = [0.0, 0.0, -push, 0.0, 0.0, twist]
    cap_top = _tr(VISE_XY[0], VISE_XY[1], H_BODY + H_CAP)
    home = {"left": Q_HOME, "right": Q_HOME}
    plan = _header(["close_vise(vise, bottle)", "push_twist(left, bottle, grasp, vise)"],
                   setting="vise")
    plan["initial"] = _initial(jaws_open)
    plan["actions"] = [
        {"name": "close_vise", "args": ["vise", "bottle"], "robot": None, "contact": None,
         "fixture": None, "forces": {},
         "keyframe": _keyframe(home, jaws_closed,
                               contacts=[("vise/jaw_a", "bottle/body"),
                                         ("vise/jaw_b", "bottle/body")],
                               terms=[("k0/vise/clamp_friction", "patch", 0.8)])},
        {"name": "push_twist", "args": ["left", "bottle", "grasp", "vise"], "robot": "left",
         "contact": "grasp", "fixture": "vise", "forces": {"push": push},
         "keyframe": _keyframe(
             {"left": q_twist, "right": Q_HOME}, jaws_closed, opening={"left": ON_CAP},
             contacts=[("left", "bottle/cap"), ("vise/jaw_a", "bottle/body"),
                       ("vise/jaw_b", "bottle/body")],
             geometry=[_grasp("left", "bottle/cap")],
             task=task, frame=cap_top, ee={"left": task},
             terms=[("k1/push_twist/grasp_ellipsoid", "grasp", 0.45),
                    ("k1/vise/clamp_friction", "patch", 0.6),
                    ("k1/left/joint_torque", "torque", 0.8)])},
    ]
    plan["motions"] = [
        _motion("left", 0, "transit", _joint_line(Q_HOME, q_pre, 10), OPEN),
        _motion("left", 0, "approach", in_cap, OPEN, touch="bottle"),
        _motion("left", 1, "retreat", out_cap, OPEN, touch="bottle"),
    ]
    return _finish(plan)


_VARIANTS = {"hold": _hold_plan, "relocate": _relocate_plan, "vise": _vise_plan}
_CACHE: dict[str, dict] = {}


def sample_plan(variant: str = "hold") -> dict:
    """A realistic ``lgp-force/plan@2`` dict built by hand (see the module docstring); a
    fresh copy on every call."""
    if variant not in _VARIANTS:
        raise ValueError(f"unknown sample plan variant {variant!r} ({', '.join(_VARIANTS)})")
    if variant not in _CACHE:
        _CACHE[variant] = _VARIANTS[variant]()
    return copy.deepcopy(_CACHE[variant])


def as_plan1(plan: dict) -> dict:
    """The ``lgp-force/plan@1`` form of a plan@2 dict: untimed motions (one per robot and
    gap, its waypoints joined), no gripper openings, carried objects, contact geometry or
    body owners."""
    old = copy.deepcopy(plan)
    old["format"] = "lgp-force/plan@1"
    old.pop("execution_time_s", None)
    old["initial"].pop("gripper_opening", None)
    for r in old["scene"]["robots"]:
        r.pop("pedestal", None)
    for src in [old["initial"]] + [a["keyframe"] for a in old["actions"]]:
        for b in src.get("bodies") or []:
            b.pop("object", None)
    for a in old["actions"]:
        for k in ("gripper_opening", "carried", "contact_geometry"):
            a["keyframe"].pop(k, None)
    merged: dict[tuple[int, str], dict] = {}
    for m in old["motions"]:
        key = (m["after_action"], m["robot"])
        if key in merged:
            merged[key]["q"].extend(m["q"][1:])
        else:
            merged[key] = {"robot": m["robot"], "after_action": m["after_action"],
                           "q": list(m["q"])}
    old["motions"] = list(merged.values())
    return old
