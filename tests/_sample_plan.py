"""Hand-built plans in the ``lgp-force/plan@1`` JSON format, with known content.

``tests/test_viz.py`` checks the playback's logic on them (a carried bottle, the cap's
twist, arrow colours from known margins); its HTML and browser tests use a real solved
plan and fall back to :func:`sample_plan` only while ``lgp_force.solve`` does not exist
(TEMPORARY, marked there).

The plans follow the bottle domain's layout (``domains/bottle/scene.py``): two Pandas at
(0, +-0.30, 0) facing +x ("left" at +y), table top at z = 0, the bottle at (0.5, 0, 0),
mats, a vise and the pusher tool. Arm configurations come from a damped-least-squares IK
on the real Panda model, so hands really are at the bottle in every keyframe; motions are
straight lines in joint space (through a lift pose while carrying).

Variants:

* ``"hold"``: ``hold(left, bottle)`` then ``push_twist(right, bottle)`` with a grasp on the
  cap, fixtured by the second arm (the fixturing setting's two-arm strategy).
* ``"relocate"``: ``pick(right, bottle)``, ``place(right, bottle, red_mat)``, then
  ``push_twist(right, bottle)`` fixtured by the red mat's friction: the bottle is carried.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lgp_force.robot import load_panda

BASES = {"left": (0.0, 0.30, 0.0), "right": (0.0, -0.30, 0.0)}
Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
BOTTLE_XY = (0.5, 0.0)
RED_MAT_XY = (0.40, -0.22)
R_BODY, R_CAP, H_BODY, H_CAP, FOOT = 0.035, 0.02, 0.17, 0.025, 0.01
MAT_T = 0.005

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


def _static_bodies() -> list[dict]:
    jaw = [0.05, 0.02, 0.06]
    bodies = [
        {"name": "table", "shape": "box", "dims": [0.7, 1.2, 0.04],
         "X_W": _pose(_tr(0.55, 0.0, -0.02)), "material": "wood"},
        {"name": "blue_mat", "shape": "box", "dims": [0.14, 0.14, MAT_T],
         "X_W": _pose(_tr(0.40, 0.25, MAT_T / 2)), "material": "rubber_blue"},
        {"name": "red_mat", "shape": "box", "dims": [0.14, 0.14, MAT_T],
         "X_W": _pose(_tr(*RED_MAT_XY, MAT_T / 2)), "material": "rubber_red"},
        {"name": "pusher/tip", "shape": "cylinder", "dims": [0.02, 0.01],
         "X_W": _pose(_tr(0.30, 0.0, 0.005)), "material": "rubber"},
        {"name": "pusher/rod", "shape": "cylinder", "dims": [0.012, 0.14],
         "X_W": _pose(_tr(0.30, 0.0, 0.08)), "material": "plastic"},
    ]
    for side, s in (("a", 1.0), ("b", -1.0)):
        bodies.append({"name": f"vise/jaw_{side}", "shape": "box", "dims": jaw,
                       "X_W": _pose(_tr(0.62, 0.24 + s * (R_BODY + jaw[1] / 2), 0.045)),
                       "material": "steel"})
    return bodies


def _bottle_bodies(X_WB: pin.SE3, cap_yaw: float = 0.0) -> list[dict]:
    """Bottle parts at bottle pose ``X_WB`` (origin at the base centre, z up)."""
    Rz = pin.rpy.rpyToMatrix(0.0, 0.0, cap_yaw)
    return [
        {"name": "bottle/foot", "shape": "cylinder", "dims": [0.04, FOOT],
         "X_W": _pose(X_WB * _tr(0, 0, FOOT / 2)), "material": "glass"},
        {"name": "bottle/body", "shape": "cylinder", "dims": [R_BODY, H_BODY - FOOT],
         "X_W": _pose(X_WB * _tr(0, 0, FOOT + (H_BODY - FOOT) / 2)), "material": "glass"},
        {"name": "bottle/cap", "shape": "cylinder", "dims": [R_CAP, H_CAP],
         "X_W": _pose(X_WB * _tr(0, 0, H_BODY + H_CAP / 2, Rz)), "material": "plastic"},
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


def _line(q0: np.ndarray, q1: np.ndarray, n: int = 12) -> list[list[float]]:
    return [[float(v) for v in (1 - s) * q0 + s * q1] for s in np.linspace(0.0, 1.0, n)]


def _path(*qs: np.ndarray, n: int = 8) -> list[list[float]]:
    out: list[list[float]] = []
    for a, b in zip(qs[:-1], qs[1:], strict=True):
        seg = _line(a, b, n)
        out.extend(seg if not out else seg[1:])
    return out


def _zero_wrench() -> list[float]:
    return [0.0] * 6


def _keyframe(q: dict[str, np.ndarray], bodies: list[dict], *, contacts=(), task=None,
              frame=None, ee=None, terms=()) -> dict:
    ee = ee or {}
    return {
        "q": {r: [float(v) for v in qr] for r, qr in q.items()},
        "bodies": bodies,
        "contacts": [list(c) for c in contacts],
        "task_wrench_W": None if task is None else [float(v) for v in task],
        "task_frame_W": None if frame is None else _pose(frame),
        "ee_wrench_W": {r: [float(v) for v in ee.get(r, _zero_wrench())] for r in q},
        "joint_torques": {r: _torques(r, q[r], np.array(ee.get(r, _zero_wrench())))
                          for r in q},
        "terms": [{"name": n, "kind": k, "margin": float(m)} for n, k, m in terms],
    }


def _header(strategy: list[str]) -> dict:
    return {
        "format": "lgp-force/plan@1",
        "status": "solved",
        "reason": "",
        "domain": "bottle",
        "setting": "fixturing",
        "seed": 0,
        "strategy": strategy,
        "scene": {"robots": [
            {"name": r, "model": "panda", "X_W_base": _pose(_tr(*BASES[r])),
             "ee_frame": "panda_hand_tcp"} for r in ("left", "right")
        ]},
        "timing": {"keyframes_s": 0.41, "motions_s": 0.87, "total_s": 1.42},
        "tried": [{"strategy": ["push_twist(right, bottle, grasp, surface:table)"],
                   "status": "infeasible",
                   "reason": "table friction can resist 0.15 N m at the largest push of 40 N; "
                             "0.25 N m is required"}],
    }


def _hold_plan() -> dict:
    X_WB = _tr(*BOTTLE_XY, 0.0)
    q_hold = ik("left", _side_grasp("left", X_WB))
    X_cap = _top_grasp(X_WB)
    q_pre = ik("right", X_cap * _tr(0, 0, -0.08))
    q_twist = ik("right", X_cap, q_pre)
    bodies = _static_bodies() + _bottle_bodies(X_WB)
    push, twist = 20.0, 0.25
    task = [0.0, 0.0, -push, 0.0, 0.0, twist]
    cap_top = _tr(BOTTLE_XY[0], BOTTLE_XY[1], H_BODY + H_CAP)
    plan = _header(["hold(left, bottle, table)", "push_twist(right, bottle, grasp, left)"])
    plan["initial"] = {"q": {"left": Q_HOME.tolist(), "right": Q_HOME.tolist()},
                       "bodies": bodies}
    plan["actions"] = [
        {"name": "hold", "args": ["left", "bottle", "table"], "robot": "left", "contact": None,
         "fixture": None,
         "keyframe": _keyframe({"left": q_hold, "right": Q_HOME}, bodies,
                               contacts=[("left", "bottle/body")],
                               terms=[("k0/hold/left/grasp_ellipsoid", "grasp", 0.93),
                                      ("k0/left/joint_torque", "torque", 0.88)])},
        {"name": "push_twist", "args": ["right", "bottle", "grasp", "left"],
         "robot": "right", "contact": "grasp", "fixture": "second_arm",
         "keyframe": _keyframe(
             {"left": q_hold, "right": q_twist}, bodies,
             contacts=[("right", "bottle/cap"), ("left", "bottle/body"),
                       ("bottle/foot", "table")],
             task=task, frame=cap_top,
             ee={"right": task, "left": [0.0, 0.0, 4.0, 0.0, 0.0, -twist]},
             terms=[("k1/push_twist/grasp_ellipsoid", "grasp", 0.31),
                    ("k1/right/joint_torque", "torque", 0.74),
                    ("k1/hold/left/grasp_ellipsoid", "grasp", 0.12),
                    ("k1/left/joint_torque", "torque", 0.69)])},
    ]
    plan["motions"] = [
        {"robot": "left", "after_action": -1, "q": _line(Q_HOME, q_hold, 14)},
        {"robot": "right", "after_action": 0, "q": _path(Q_HOME, q_pre, q_twist, n=8)},
    ]
    return plan


def _relocate_plan() -> dict:
    X_start = _tr(*BOTTLE_XY, 0.0)
    X_goal = _tr(*RED_MAT_XY, MAT_T)
    lift = _tr(0, 0, 0.15)
    G_start = _side_grasp("right", X_start)
    q_pick = ik("right", G_start)
    q_lift = ik("right", lift * G_start, q_pick)
    X_EB = G_start.actInv(X_start)  # bottle in the hand, kept while carried
    G_goal = X_goal * X_EB.inverse()
    q_above = ik("right", lift * G_goal, q_lift)
    q_place = ik("right", G_goal, q_above)
    X_cap = _top_grasp(X_goal)
    q_pre = ik("right", X_cap * _tr(0, 0, -0.08), q_above)
    q_twist = ik("right", X_cap, q_pre)
    at_start = _static_bodies() + _bottle_bodies(X_start)
    at_goal = _static_bodies() + _bottle_bodies(X_goal)
    push, twist = 25.0, 0.25
    task = [0.0, 0.0, -push, 0.0, 0.0, twist]
    cap_top = _tr(RED_MAT_XY[0], RED_MAT_XY[1], MAT_T + H_BODY + H_CAP)
    plan = _header(["pick(right, bottle)", "place(right, bottle, red_mat)",
                    "push_twist(right, bottle, grasp, red_mat)"])
    plan["initial"] = {"q": {"left": Q_HOME.tolist(), "right": Q_HOME.tolist()},
                       "bodies": at_start}
    q_pick_all = {"left": Q_HOME, "right": q_pick}
    q_place_all = {"left": Q_HOME, "right": q_place}
    plan["actions"] = [
        {"name": "pick", "args": ["right", "bottle"], "robot": "right", "contact": None,
         "fixture": None,
         "keyframe": _keyframe(q_pick_all, at_start, contacts=[("right", "bottle/body")],
                               terms=[("k0/right/joint_torque", "torque", 0.9)])},
        {"name": "place", "args": ["right", "bottle", "red_mat"], "robot": "right",
         "contact": None, "fixture": None,
         "keyframe": _keyframe(q_place_all, at_goal,
                               contacts=[("right", "bottle/body"), ("bottle/foot", "red_mat")],
                               terms=[("k1/right/joint_torque", "torque", 0.85)])},
        {"name": "push_twist", "args": ["right", "bottle", "grasp", "red_mat"],
         "robot": "right", "contact": "grasp", "fixture": "surface:red_mat",
         "keyframe": _keyframe(
             {"left": Q_HOME, "right": q_twist}, at_goal,
             contacts=[("right", "bottle/cap"), ("bottle/foot", "red_mat")],
             task=task, frame=cap_top, ee={"right": task},
             terms=[("k2/push_twist/grasp_ellipsoid", "grasp", 0.55),
                    ("k2/bottle/red_mat/patch_friction", "patch", 0.04),
                    ("k2/right/joint_torque", "torque", 0.7)])},
    ]
    plan["motions"] = [
        {"robot": "right", "after_action": -1, "q": _line(Q_HOME, q_pick, 14)},
        {"robot": "right", "after_action": 0, "q": _path(q_pick, q_lift, q_above, q_place)},
        {"robot": "right", "after_action": 1, "q": _path(q_place, q_above, q_pre, q_twist)},
    ]
    return plan


def sample_plan(variant: str = "hold") -> dict:
    """A realistic ``lgp-force/plan@1`` dict built by hand (see the module docstring)."""
    if variant == "hold":
        return _hold_plan()
    if variant == "relocate":
        return _relocate_plan()
    raise ValueError(f"unknown sample plan variant {variant!r} (hold, relocate)")
