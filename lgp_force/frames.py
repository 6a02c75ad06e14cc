"""Symbolic rigid transforms as (p, R) pairs of CasADi SX (or numeric DM) matrices.

``X_AB = (p_AB, R_AB)`` is the pose of frame B in frame A; ``compose(X_AB, X_BC) = X_AC``.
Helpers also move a wrench between points: a wrench ``(f, tau_a)`` known at point a (world
axes) is ``(f, tau_a + (a - b) x f)`` at point b (DESIGN section 3, via
``mechanics.transport_wrench``).
"""

from __future__ import annotations

import casadi as ca
import pinocchio as pin

from lgp_force.mechanics import transport_wrench

Pose = tuple[ca.SX, ca.SX]


def const(X: pin.SE3) -> Pose:
    return ca.SX(ca.DM(X.translation)), ca.SX(ca.DM(X.rotation))


def compose(A: Pose, B: Pose) -> Pose:
    return A[0] + A[1] @ B[0], A[1] @ B[1]


def inverse(A: Pose) -> Pose:
    return -A[1].T @ A[0], A[1].T


def move_wrench(w_W, a, b):
    """Wrench in world axes about point a -> about point b (world axes)."""
    return transport_wrench(w_W, ca.SX.eye(3), a - b)


def in_frame(w_W, X_WF: Pose):
    """World-axes wrench about F's origin -> F's axes (rotation only)."""
    return transport_wrench(w_W, X_WF[1].T, ca.SX.zeros(3))

