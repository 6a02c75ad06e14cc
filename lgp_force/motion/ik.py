"""Numeric inverse kinematics (damped least squares with Pinocchio) for NLP seeds.

Minimises the SE(3) error ``log6(X_WT(q)^-1 X_target)`` of the TCP frame by
``dq = J^T (J J^T + lambda I)^-1 e`` (local Jacobian), clamping to the joint limits.
Used only to seed the keyframe NLP (DESIGN section 4: seeded restarts from numeric IK).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from lgp_force.model.robot import RobotModel

#: ``np.linalg.solve``'s own kernel for one right-hand side (LAPACK ``gesv``), without
#: its argument checks: the same numbers, ~2 us instead of ~7 us of an iteration's ~19 us
#: (measured on the Panda). ``J J^T + damping I`` is positive definite: never singular.
_SOLVE1 = getattr(getattr(np.linalg, "_umath_linalg", None), "solve1", None)


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    if _SOLVE1 is None:
        return np.linalg.solve(A, b)
    return _SOLVE1(A, b, signature="dd->d")


def solve_ik(robot: RobotModel, X_target: pin.SE3, q0: np.ndarray, *, iters: int = 150,
             damping: float = 1e-4, tol: float = 1e-6) -> tuple[np.ndarray, float]:
    """Return (q, final error norm) for the TCP to reach ``X_target``."""
    model = robot.model
    data = robot.scratch_data
    fid = robot.frame_id(robot.ee_frame)
    lo, hi = robot.q_lower, robot.q_upper
    q = np.clip(np.asarray(q0, float).copy(), lo, hi)
    reg = damping * np.eye(6)
    err = np.inf
    # np.minimum / np.maximum and sqrt(e.e) are np.clip's and np.linalg.norm's own
    # arithmetic without their per-call overhead (the same numbers; ~6 of an iteration's
    # ~19 us, measured on the Panda)
    for _ in range(iters):
        pin.framesForwardKinematics(model, data, q)
        e = pin.log6(data.oMf[fid].actInv(X_target)).vector
        e[3:] *= 0.3  # weight orientation (rad) against position (m)
        err = math.sqrt(float(e.dot(e)))
        if err < tol:
            break
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        J[3:] *= 0.3
        dq = J.T @ _solve(J @ J.T + reg, e)
        q = np.minimum(np.maximum(q + np.minimum(np.maximum(dq, -0.3), 0.3), lo), hi)
    return q, err


def best_ik(robot: RobotModel, X_target: pin.SE3, starts: list[np.ndarray], *,
            memo: dict | None = None, **kw):
    """Run ``solve_ik`` (options ``kw``) from several starts and keep the best (lowest
    error); stops at the first start that reaches 1e-4. ``memo``: a dict keeping each
    (robot, target, start) solve, so a repeated one is not run again (the result is
    the same: the solve is deterministic)."""
    best = None
    for q0 in starts:
        key = None if memo is None else (
            robot.name, X_target.homogeneous.tobytes(), np.asarray(q0, float).tobytes(),
            tuple(sorted(kw.items())))
        hit = None if key is None else memo.get(key)
        q, e = hit if hit is not None else solve_ik(robot, X_target, q0, **kw)
        if key is not None and hit is None:
            memo[key] = (q, e)
        if best is None or e < best[1]:
            best = (q, e)
        if e < 1e-4:
            break
    return best
