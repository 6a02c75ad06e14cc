"""Symbolic rigid transforms as (p, R) pairs of CasADi SX (or numeric DM) matrices.

``X_AB = (p_AB, R_AB)`` is the pose of frame B in frame A; ``compose(X_AB, X_BC) = X_AC``.
Helpers also move a wrench between points: a wrench ``(f, tau_a)`` known at point a (world
axes) is ``(f, tau_a + (a - b) x f)`` at point b (DESIGN section 3; the general transport
is ``mechanics.transport_wrench``).
"""

from __future__ import annotations

import casadi as ca
import pinocchio as pin

Pose = tuple[ca.SX, ca.SX]


def const(X: pin.SE3) -> Pose:
    return ca.SX(ca.DM(X.translation)), ca.SX(ca.DM(X.rotation))


def compose(A: Pose, B: Pose) -> Pose:
    return A[0] + A[1] @ B[0], A[1] @ B[1]


def inverse(A: Pose) -> Pose:
    return -A[1].T @ A[0], A[1].T


def move_wrench(w_W, a, b):
    """Wrench in world axes about point a -> about point b (world axes):
    ``(f, tau + (a - b) x f)`` (``transport_wrench`` with the identity rotation)."""
    w = ca.vec(ca.SX(w_W))
    return ca.vertcat(w[0:3], w[3:6] + ca.cross(ca.vec(ca.SX(a - b)), w[0:3]))


def in_frame(w_W, X_WF: Pose):
    """World-axes wrench about F's origin -> F's axes (rotation only):
    ``(R_WF^T f, R_WF^T tau)``."""
    w = ca.vec(ca.SX(w_W))
    R_FW = ca.SX(X_WF[1]).T
    return ca.vertcat(ca.mtimes(R_FW, w[0:3]), ca.mtimes(R_FW, w[3:6]))

