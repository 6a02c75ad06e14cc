"""Independent checker of solved plans (``lgp-force/plan@3``, contract: ``docs/plan_format.md``).

``check_plan(plan)`` re-verifies, from first principles, every promise a solved plan makes.
What it checks along motions is the executed trajectory (``motions[].traj``: joints and
speeds every ``dt``, on the plan's clock, several arms at once), not the waypoints:

1. joint limits (URDF) at every keyframe, waypoint and trajectory sample, finger joints at
   ``opening / 2``;
2. keyframe joint torques ``tau = g(q) + J(q)^T w`` (recomputed) and their limits;
3. collisions at every keyframe, and at every trajectory sample and every ``step_rad``
   between two samples (the URDF's own collision cylinders and spheres, the SRDF's
   self-collision pairs, every body as it is at that time -- the state after the last
   action, carried objects riding on their hands --, every other robot where it is then,
   and what it carries), with the exemptions of the contract;
4. approach / retreat motions are straight TCP lines with the orientation held, at every
   sample;
5. contact geometry (grasp pads and patch contacts lie on the part's surface);
6. carried objects ride rigidly and nothing else moves between keyframes (a world-fixed
   body only when the next action names its owner, e.g. ``close_vise(vise, ...)`` moving
   ``vise/jaw_*``; a shape turned about its own symmetry axis, e.g. a twisted cap, has not
   moved);
7. execution: per arm over the whole plan, speeds ``qd`` and the samples' finite
   differences (velocity, acceleration, jerk) within the URDF / Franka datasheet limits,
   ``qd`` consistent with ``q``; joint torques by RNEA at every sample (payload on the
   hand); at each action its participants at their keyframe, at rest, their motions
   before it over and after it not begun; an arm's motions in order and apart in time;
   ``execution_time_s`` the makespan;
8. payload along carrying motions: the grasp limit surface (DESIGN 3(a)) under the wrench
   ``m (a_c - g)`` the hand exerts on it (a_c by finite differences), and the torques;
9. the planner's own term margins;
10. the forceful chains (``keyframe.chains``): every link's model (grasp, patch, support,
    cone hull with its load model, rigid) and every listed body's equilibrium.

Independence: nothing of the planner is used. The checker reads only the plan JSON, the
Panda URDF / SRDF of ``example-robot-data`` (the FULL 9-joint model, finger joints set to
``gripper_opening / 2``), and evaluates the physics with Pinocchio, coal and numpy (the
friction-cone hull with its own HiGHS LP, ``scipy.optimize.linprog``).

Collision rules as implemented (signed distance >= -1e-4 m unless said otherwise):

* skipped: an arm's link0/link1 shapes vs its own pedestal; SRDF-disabled and same-link
  self pairs; pairs of bodies that are not carried (resting contacts are the NLP's matter);
* >= -1e-3 m (touching allowed): hand shapes (hand, fingers; not link7) vs the bodies of
  objects in the robot's ``contacts`` at a keyframe, of what it carries after / carried into
  that keyframe, and of ``touch`` of the approach into / retreat out of it; along a motion,
  hand vs the carried object, hand vs ``touch`` on approach / retreat; a carried object on
  approach / retreat vs world bodies, ``touch`` and the objects it is in contact with at
  either end keyframe;
* along a motion only what moves is checked: the moving arm against everything (bodies,
  other arms, itself) and its carried object against everything; an arm standing away
  from its keyframe configuration when an action changes the world is checked against
  the new world; pairs of things standing still are those of an already checked state.

A contact element (``contacts``, ``touch``, ``carried``) names the bodies whose ``object``
equals it, whose name equals it, or whose name starts with it and a ``/``.

Frames and units: W is the world (z up, table top at z = 0); a robot's URDF root sits at
``scene.robots[i].X_W_base``; the TCP is the URDF frame ``panda_hand_tcp``. Metres, radians,
seconds, newtons, newton metres, kilograms. Poses in the JSON are ``[x, y, z, qx, qy, qz,
qw]``; internally they are 4x4 homogeneous matrices.

Command line: ``lgp-force check PLAN.json [--step RAD] [--quiet] [--mc [N]] [--seed S]``
(exit 0 clean, 1 on any violation, 2 if the file is not a readable solved plan@3);
``--mc`` adds :mod:`lgp_force.check.montecarlo`'s estimate of the probability that the chains hold
under the plan's friction distributions (N samples, default 10^4).
"""

from __future__ import annotations

import json
import math
import os
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import coal
import numpy as np
import pinocchio as pin

import lgp_force.inputs as inputs  # the input contract's leaf modules: no planner code
import lgp_force.model.plan_schema as plan_schema
from lgp_force.errors import PlanFormatError
from lgp_force.model.robot import example_robot_data_share, panda_urdf_path

PLAN_FORMAT = "lgp-force/plan@3"
#: the rest-to-rest polyline format before executed trajectories (not checked any more)
PLAN_FORMAT_V2 = "lgp-force/plan@2"
EE_FRAME = "panda_hand_tcp"
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
#: Links whose shapes may touch the objects the hand is in contact with (not panda_link7).
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
#: Links that may touch the arm's own pedestal.
BASE_LINKS = ("panda_link0", "panda_link1")
#: Joint acceleration limits [rad/s^2] of the Franka Emika Panda, from the Franka Control
#: Interface datasheet ("Robot and interface specifications", limits for Panda:
#: https://frankaemika.github.io/docs/control_parameters.html#limits-for-panda).
FRANKA_ACC_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
#: Joint jerk limits [rad/s^3] of the Franka Emika Panda, same table.
FRANKA_JERK_MAX = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
#: Largest trajectory step [s].
MAX_DT = 0.01
GRAVITY = 9.81  # [m/s^2], Pinocchio's default |g|

PENETRATION_TOL = 1e-4  # [m] signed distance >= -this for every checked pair
TOUCH_TOL = 1e-3  # [m] allowed penetration of declared (touching) contacts
CONTACT_TOL = 1e-3  # [m] contact points / toucher distance to the part's surface
TORQUE_TOL = 1e-6  # [N m] recomputed vs reported joint torques
LIMIT_TOL = 1e-6  # joint positions [rad, m], torques [N m]
START_TOL = 1e-6  # [rad] motion start / end vs the robot's current configuration
TIME_TOL = 1e-6  # [s]
LINE_TOL = 5e-3  # [m] approach / retreat TCP deviation from its straight line
LINE_MIN = 0.05 - 1e-4  # [m] approach / retreat minimum length
ANGLE_TOL = math.radians(2.0)  # approach orientation / direction, patch normals
RIDE_POS_TOL, RIDE_ROT_TOL = 1e-3, math.radians(1.0)  # carried object at the next keyframe
STILL_TOL = 1e-6  # [m] bodies not carried do not move between keyframes
SURFACE_TOL = 1e-6  # limit surface utilisation <= 1 + this
MARGIN_TOL = 1e-5  # planner term margins >= -this
BROAD_SLACK = 1e-5  # [m] broad phase skips a pair only if its bound > threshold + this
FD_REL_TOL, FD_ABS_TOL = 1e-6, 1e-6  # finite-difference limit checks: x <= lim (1 + rel) + abs

_HUGE = 1e9


# ------------------------------------------------------------------------------ results


@dataclass(frozen=True)
class Clearance:
    """Smallest signed distance [m] found between two named shapes, and where."""

    distance: float
    pair: str
    where: str

    def __str__(self) -> str:
        return f"{self.distance * 1e3:.1f} mm ({self.pair} at {self.where})"


@dataclass(frozen=True)
class CheckReport:
    """Result of :func:`check_plan`.

    Attributes:
        violations: one human-readable line per failed check.
        keyframe_clearance / motion_clearance: smallest robot-vs-scene signed distance over
            the pairs held to the strict threshold (robot links vs bodies and vs other
            robots; touching contacts and exempt pairs excluded), at keyframes (initial
            state included) and along motions; ``None`` if nothing was checked.
        n_keyframes: states checked as keyframes (initial state + one per action).
        n_samples: dense motion samples checked (waypoints included).
        n_distance_calls: exact coal distance evaluations after the broad phase.
        seconds: wall time of the check (model loading included unless passed in).
    """

    violations: tuple[str, ...]
    keyframe_clearance: Clearance | None
    motion_clearance: Clearance | None
    n_keyframes: int
    n_samples: int
    n_distance_calls: int
    seconds: float
    #: indices of the motions with a collision somewhere along them
    failed_motions: frozenset = frozenset()
    #: pairs (i, j), i < j, of motions of different arms that collide with each other (or
    #: with what the other carries) while their timing disagrees with the plan's sequence
    #: (running at once, or one ahead of the other)
    conflicts: frozenset = frozenset()
    #: (motion, plan time [s]) of every failing sample along a motion (collisions, lines,
    #: limits): where a trajectory needs repair
    fault_times: tuple = ()

    @property
    def ok(self) -> bool:
        return not self.violations

    def summary(self) -> str:
        verdict = "OK" if self.ok else f"{len(self.violations)} violation(s)"
        return (f"plan check: {verdict}; {self.n_keyframes} keyframes, {self.n_samples} motion "
                f"samples, {self.n_distance_calls} exact distances in {self.seconds:.3f} s; "
                f"min clearance keyframes {self.keyframe_clearance or '-'}, "
                f"motions {self.motion_clearance or '-'}")


# ------------------------------------------------------------------------- robot model


@dataclass(frozen=True)
class PandaDescription:
    """The Franka Panda as example-robot-data describes it (root frame at the origin).

    Attributes:
        model: full Pinocchio model of ``panda_collision.urdf`` (7 arm + 2 finger joints).
        geom_names / geom_links: URDF collision geometries and the link each belongs to.
        geoms: their coal shapes (the URDF's cylinders and spheres, not merged).
        geom_joint / geom_X_J: parent joint index and placement in it (4x4) per geometry.
        geom_radius: bounding-sphere radius [m] about each geometry's origin.
        hand: mask of hand shapes (``HAND_LINKS``); base: mask of ``BASE_LINKS`` shapes.
        self_pairs: (P, 2) geometry index pairs of different links the SRDF leaves enabled.
        arm_q / finger_q: configuration indices (== velocity indices) of the joints.
        q_lower / q_upper / effort / velocity: URDF limits of the 7 arm joints.
        finger_upper: URDF upper limit of a finger joint [m].
        arm_rz: every arm joint turns about its own z axis (batched kinematics).
    """

    model: pin.Model
    geom_names: tuple[str, ...]
    geom_links: tuple[str, ...]
    geoms: tuple
    geom_joint: np.ndarray
    geom_X_J: np.ndarray
    geom_radius: np.ndarray
    hand: np.ndarray
    base: np.ndarray
    self_pairs: np.ndarray
    arm_q: np.ndarray
    finger_q: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    effort: np.ndarray
    velocity: np.ndarray
    finger_upper: float
    arm_rz: bool = False

    @staticmethod
    def load() -> PandaDescription:
        """Read the URDF (model + collision geometry) and the SRDF (~30 ms)."""
        share = example_robot_data_share()
        urdf = panda_urdf_path(True)
        model = pin.buildModelFromUrdf(urdf)
        gm = pin.buildGeomFromUrdf(model, urdf, pin.COLLISION, package_dirs=[share])
        names, links, geoms, joints, X_J, radius = [], [], [], [], [], []
        for g in gm.geometryObjects:
            shape = g.geometry
            if isinstance(shape, coal.Cylinder):
                rad = math.hypot(shape.radius, shape.halfLength)
            elif isinstance(shape, coal.Sphere):
                rad = shape.radius
            else:
                raise PlanFormatError(f"unexpected collision shape {type(shape).__name__} "
                                      f"of {g.name} in {urdf}")
            names.append(g.name)
            links.append(model.frames[g.parentFrame].name)
            geoms.append(shape)
            joints.append(g.parentJoint)
            X_J.append(g.placement.homogeneous)
            radius.append(rad)
        srdf = os.path.join(share, "example-robot-data", "robots", "panda_description", "srdf",
                            "panda.srdf")
        disabled = {frozenset((e.get("link1"), e.get("link2")))
                    for e in ET.parse(srdf).getroot().iter("disable_collisions")}
        pairs = [(i, j) for i in range(len(links)) for j in range(i + 1, len(links))
                 if links[i] != links[j] and frozenset((links[i], links[j])) not in disabled]
        jid = [model.getJointId(n) for n in ARM_JOINTS]
        fid = [model.getJointId(n) for n in FINGER_JOINTS]
        arm_q = np.array([model.joints[j].idx_q for j in jid])
        return PandaDescription(
            model=model, geom_names=tuple(names), geom_links=tuple(links), geoms=tuple(geoms),
            geom_joint=np.array(joints), geom_X_J=np.array(X_J), geom_radius=np.array(radius),
            hand=np.array([lk in HAND_LINKS for lk in links]),
            base=np.array([lk in BASE_LINKS for lk in links]),
            self_pairs=np.array(pairs, dtype=int).reshape(-1, 2),
            arm_q=arm_q, finger_q=np.array([model.joints[j].idx_q for j in fid]),
            q_lower=np.array(model.lowerPositionLimit)[arm_q],
            q_upper=np.array(model.upperPositionLimit)[arm_q],
            effort=np.array(model.effortLimit)[arm_q],
            velocity=np.array(model.velocityLimit)[arm_q],
            finger_upper=float(model.upperPositionLimit[model.joints[fid[0]].idx_q]),
            arm_rz=all(model.joints[j].shortname() == "JointModelRZ" and
                       model.parents[j] == (jid[i - 1] if i else 0)
                       for i, j in enumerate(jid)),
        )


@dataclass(frozen=True)
class _Arm:
    """One robot of the plan: the Panda model with gravity expressed in its base axes."""

    name: str
    X_W_base: np.ndarray  # (4, 4) world pose of the URDF root
    pedestal: str | None
    model: pin.Model  # copy of PandaDescription.model, gravity = R_WB^T (0, 0, -9.81)
    tcp_frame: int
    tcp_joint: int
    tcp_X_J: np.ndarray  # (4, 4) TCP placement in its parent joint


def _make_arm(panda: PandaDescription, spec: dict) -> _Arm:
    model = pin.Model(panda.model)
    X = _pose(spec["X_W_base"])
    model.gravity = pin.Motion(np.r_[X[:3, :3].T @ np.array([0.0, 0.0, -GRAVITY]), 0, 0, 0])
    ee = spec.get("ee_frame", EE_FRAME)
    if not model.existFrame(ee):
        raise PlanFormatError(f"robot {spec['name']!r}: ee_frame {ee!r} is not a Panda frame")
    fid = model.getFrameId(ee)
    frame = model.frames[fid]
    return _Arm(spec["name"], X, spec.get("pedestal"), model, fid, frame.parentJoint,
                frame.placement.homogeneous)


def _full_q(panda: PandaDescription, q7: np.ndarray, opening: float) -> np.ndarray:
    qf = pin.neutral(panda.model)
    qf[panda.arm_q] = q7
    qf[panda.finger_q] = opening / 2.0
    return qf


def _forward(panda: PandaDescription, arm: _Arm, data: pin.Data, Q: np.ndarray,
             opening) -> tuple[np.ndarray, np.ndarray]:
    """World poses of every joint (S, nj, 4, 4) (:func:`_robot_shapes` places the
    collision geometries on them) and of the TCP (S, 4, 4) at the arm configurations ``Q``
    (S, 7), fingers at ``opening / 2`` (a number, or one per sample). Batched: the URDF's
    arm joints turn about their z axes (``PandaDescription.arm_rz``; else one sample at a
    time, :func:`_forward_reference`), so each joint's pose is its parent's times its
    placement times Rz(q) for all samples at once (numpy); the fingers' placements in
    the hand come from Pinocchio at each distinct opening (a test holds this equal to
    ``pin.forwardKinematics``)."""
    Q = np.atleast_2d(np.asarray(Q, float))
    S = len(Q)
    model = arm.model
    if not panda.arm_rz:
        ops = np.broadcast_to(np.asarray(opening, float), (S,))
        J, T = np.empty((S, model.njoints, 4, 4)), np.empty((S, 4, 4))
        for op in np.unique(ops):
            sel = ops == op
            J[sel], T[sel] = _forward_reference(panda, arm, data, Q[sel], float(op))
        return J, T
    ops = np.broadcast_to(np.asarray(opening, float), (S,))
    oMi = np.empty((S, model.njoints, 4, 4))
    oMi[:, 0] = np.eye(4)
    for j in range(1, model.njoints):
        if model.joints[j].idx_q not in panda.arm_q:
            continue
        c, sn = np.cos(Q[:, j - 1]), np.sin(Q[:, j - 1])
        Rz = np.zeros((S, 4, 4))
        Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1] = c, -sn, sn, c
        Rz[:, 2, 2] = Rz[:, 3, 3] = 1.0
        oMi[:, j] = (oMi[:, model.parents[j]] @ model.jointPlacements[j].homogeneous) @ Rz
    fingers = [j for j in range(1, model.njoints) if model.joints[j].idx_q in panda.finger_q]
    for op in np.unique(ops):
        qf = _full_q(panda, Q[0], float(op))
        pin.forwardKinematics(model, data, qf)
        sel = ops == op
        for j in fingers:
            oMi[sel, j] = oMi[sel, model.parents[j]] @ data.liMi[j].homogeneous
    W = arm.X_W_base @ oMi
    return W, W[:, arm.tcp_joint] @ arm.tcp_X_J


def _forward_reference(panda: PandaDescription, arm: _Arm, data: pin.Data, Q: np.ndarray,
                       opening: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_forward` one sample at a time with ``pin.forwardKinematics`` (the
    reference a test compares the batched version with): joint and TCP poses."""
    nj = arm.model.njoints
    oMi = np.empty((len(Q), nj, 4, 4))
    qf = _full_q(panda, Q[0], opening)
    for s, q in enumerate(Q):
        qf[panda.arm_q] = q
        pin.forwardKinematics(arm.model, data, qf)
        for j in range(nj):
            oMi[s, j] = data.oMi[j].homogeneous
    W = arm.X_W_base @ oMi
    return W, W[:, arm.tcp_joint] @ arm.tcp_X_J


def _gravity_jacobian(panda: PandaDescription, arm: _Arm, data: pin.Data, q7: np.ndarray,
                      opening: float) -> tuple[np.ndarray, np.ndarray]:
    """Arm joint gravity torques g(q) (7,) [N m] and the TCP Jacobian (6, 7) with
    LOCAL_WORLD_ALIGNED convention in WORLD axes (reference point: the TCP origin)."""
    qf = _full_q(panda, q7, opening)
    g = pin.computeGeneralizedGravity(arm.model, data, qf)[panda.arm_q]
    J = pin.computeFrameJacobian(arm.model, data, qf, arm.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
    R = arm.X_W_base[:3, :3]
    J = J[:, panda.arm_q]
    return np.asarray(g), np.vstack([R @ J[:3], R @ J[3:]])


# -------------------------------------------------------------------------- bodies


@dataclass(frozen=True)
class _Body:
    """A body of the plan: shape centred at its pose ``X`` (4x4, world)."""

    name: str
    owner: str | None  # movable object, None for world-fixed bodies
    kind: str
    dims: tuple[float, ...]
    X: np.ndarray
    material: str
    geometry: object  # coal shape
    radius: float  # bounding sphere about the origin [m]


_DIMS = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1}


def _make_body(b: dict, X: np.ndarray | None = None) -> _Body:
    kind, d = b["shape"], tuple(float(v) for v in b["dims"])
    if kind == "box":
        geom, rad = coal.Box(*d), 0.5 * math.sqrt(sum(v * v for v in d))
    elif kind == "cylinder":
        geom, rad = coal.Cylinder(d[0], d[1]), math.hypot(d[0], d[1] / 2)
    elif kind == "capsule":
        geom, rad = coal.Capsule(d[0], d[1]), d[0] + d[1] / 2
    else:
        geom, rad = coal.Sphere(d[0]), d[0]
    return _Body(b["name"], b.get("object"), kind, d, _pose(b["X_W"]) if X is None else X,
                 b.get("material") or "", geom, rad)


def _moved(b: _Body, X: np.ndarray) -> _Body:
    return _Body(b.name, b.owner, b.kind, b.dims, X, b.material, b.geometry, b.radius)


def _point_sd(p: np.ndarray, kind: str, dims: Sequence[float]) -> np.ndarray:
    """Exact signed distance [m] of points ``p`` (..., 3), given in the body frame, to a
    body's surface (negative inside)."""
    if kind == "box":
        q = np.abs(p) - 0.5 * np.asarray(dims)
    elif kind == "cylinder":
        q = np.stack([np.hypot(p[..., 0], p[..., 1]) - dims[0], np.abs(p[..., 2]) - dims[1] / 2],
                     axis=-1)
    elif kind == "capsule":
        z = np.clip(p[..., 2], -dims[1] / 2, dims[1] / 2)
        return np.linalg.norm(p - np.stack([0 * z, 0 * z, z], axis=-1), axis=-1) - dims[0]
    else:
        return np.linalg.norm(p, axis=-1) - dims[0]
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def _inward_normals(p: np.ndarray, kind: str, dims: Sequence[float], tol: float) -> list:
    """Inward unit normals (body frame) of the faces within ``tol`` of point ``p`` (3,)."""
    out = []
    if kind == "box":
        h = 0.5 * np.asarray(dims)
        for i in range(3):
            others = [k for k in range(3) if k != i]
            if np.all(np.abs(p[others]) <= h[others] + tol):
                for s in (1.0, -1.0):
                    if abs(p[i] - s * h[i]) <= tol:
                        n = np.zeros(3)
                        n[i] = -s
                        out.append(n)
    elif kind == "cylinder":
        r, half = dims[0], dims[1] / 2
        rho = math.hypot(p[0], p[1])
        if abs(rho - r) <= tol and abs(p[2]) <= half + tol and rho > 0:
            out.append(-np.array([p[0], p[1], 0.0]) / rho)
        for s in (1.0, -1.0):
            if abs(p[2] - s * half) <= tol and rho <= r + tol:
                out.append(np.array([0.0, 0.0, -s]))
    else:
        z = float(np.clip(p[2], -dims[1] / 2, dims[1] / 2)) if kind == "capsule" else 0.0
        v = p - np.array([0.0, 0.0, z])
        if np.linalg.norm(v) > 0:
            out.append(-v / np.linalg.norm(v))
    return out


def _occupancy_equal(a: _Body, b: _Body, tol: float) -> bool:
    """Whether two bodies of one shape occupy the same space (symmetries of the shape
    ignored, e.g. a cap turned about its own axis)."""
    if a.kind != b.kind or np.max(np.abs(np.subtract(a.dims, b.dims))) > tol:
        return False
    if np.linalg.norm(a.X[:3, 3] - b.X[:3, 3]) > tol:
        return False
    if a.kind == "sphere":
        return True
    if a.kind in ("cylinder", "capsule"):  # same axis line: points move <= radius * angle
        return float(np.linalg.norm(np.cross(a.X[:3, 2], b.X[:3, 2]))) * a.radius <= tol
    h = 0.5 * np.asarray(a.dims)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    ca = (a.X[:3, :3] @ (signs * h).T).T
    cb = (b.X[:3, :3] @ (signs * h).T).T
    return bool(np.all(np.min(np.linalg.norm(ca[:, None] - cb[None], axis=-1), axis=1) <= tol))


# ---------------------------------------------------------------------------- geometry


def _pose(x: Sequence[float]) -> np.ndarray:
    return pin.XYZQUATToSE3(np.asarray(x, dtype=float)).homogeneous


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle [rad] of the rotation between Ra and Rb (precise near 0)."""
    s = np.linalg.norm(Ra - Rb) / (2.0 * math.sqrt(2.0))
    return 2.0 * math.asin(min(1.0, float(s)))


def _line_angle(u: np.ndarray, v: np.ndarray) -> float:
    """Angle [rad] between two lines (directions up to sign)."""
    c = abs(float(u @ v)) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.acos(min(1.0, c))


def _distance(g1, T1: np.ndarray, g2, T2: np.ndarray) -> float:
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    return float(coal.distance(g1, coal.Transform3s(T1[:3, :3], T1[:3, 3]), g2,
                               coal.Transform3s(T2[:3, :3], T2[:3, 3]), req,
                               coal.DistanceResult()))


def trapezoid_min_time(dq: np.ndarray, v_max: Sequence[float], a_max: Sequence[float]) -> float:
    """Minimum duration [s] of a rest-to-rest joint-space segment ``dq`` [rad] when every
    joint follows its own trapezoidal (or triangular) velocity profile."""
    T = 0.0
    for d, v, a in zip(np.abs(dq), v_max, a_max, strict=True):
        T = max(T, 2.0 * math.sqrt(d / a) if d <= v * v / a else d / v + v / a)
    return T


def grasp_utilisation(w_T: np.ndarray, *, grip_N: float, mu: float, pad_radius: float,
                      c: float, round_axis: str | None = None,
                      round_radius: float | None = None, pad_gap: float | None = None) -> float:
    """Left side of the two-pad grasp limit surface (DESIGN 3(a)); <= 1 holds.

    ``w_T = (f, tau)`` is the wrench through the grasp in the TCP (grasp) frame, tau about
    the TCP origin (y = pad normal, z = approach): ``(f_x^2 + f_z^2)/(2 mu N)^2 +
    tau_y^2/(2 mu N c r)^2 [+ tau_a^2/(2 mu N R)^2 for a part round about axis a] [+
    e^2/(2 mu N w/2)^2]``. The torques about the other in-plane axes (tau_x, tau_z, but
    not tau_a) tilt the part between the pads: each pad's centre of pressure lies within
    its radius r, so the pressure holds a tilt vector up to ``|tau_t| <= 2 N r``; the rest
    ``e = max(0, |tau_t| - 2 N r)`` (the least remainder over every split of the tilt
    between pressure and friction) must be a friction couple of the two pads ``pad_gap``
    w apart. Without a gap (None or 0) a tilt beyond ``2 N r`` cannot be held: inf. With
    every force fixed the value scales exactly as ``(mu0 / mu)^2`` (e does not depend on
    mu).
    """
    cap = 2.0 * mu * grip_N
    u = (w_T[0] ** 2 + w_T[2] ** 2) / cap ** 2 + w_T[4] ** 2 / (cap * c * pad_radius) ** 2
    if round_axis is not None:
        u += w_T[3 if round_axis == "x" else 5] ** 2 / (cap * round_radius) ** 2
    tilt = [w_T[i] for i, a in ((3, "x"), (5, "z")) if a != round_axis]
    excess = max(0.0, math.hypot(*tilt) - 2.0 * grip_N * pad_radius)
    if excess > 0.0:
        if not pad_gap or pad_gap <= 0.0:
            return math.inf
        u += excess ** 2 / (cap * 0.5 * pad_gap) ** 2
    return float(u)


def patch_utilisation(w_C: np.ndarray, *, mu: float, r: float, c: float
                      ) -> tuple[float, float, float]:
    """Patch contact (DESIGN 3(b)) in its frame C (z = normal into the touched body):
    ``(N, friction, cop)`` with ``N = f_z`` (>= 0 holds), ``friction = (f_x^2 + f_y^2)/(mu
    N)^2 + tau_z^2/(mu N c r)^2`` and ``cop = (tau_x^2 + tau_y^2)/(r N)^2`` (<= 1 hold)."""
    N = float(w_C[2])
    if N <= 0.0:
        return N, math.inf, math.inf
    fric = (w_C[0] ** 2 + w_C[1] ** 2) / (mu * N) ** 2 + w_C[5] ** 2 / (mu * N * c * r) ** 2
    cop = (w_C[3] ** 2 + w_C[4] ** 2) / (r * N) ** 2
    return N, float(fric), float(cop)


#: Load models of the friction-cone hull's corner normal forces that the checker knows.
CONE_HULL_LOAD_MODELS = ("simply_supported_beam",)
CONE_HULL_SCALE_CAP = 1e6  # LP scale bound: hull utilisations below 1e-6 count as 1e-6
CORNER_TOL = 1e-6  # [m] cone-hull corners on the load model's supports


def _fmt_v(v) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"


def _hull_scale(P: np.ndarray, N: np.ndarray, mu: float, m: int, target: np.ndarray
                ) -> tuple[float, str]:
    """Largest s in [0, CONE_HULL_SCALE_CAP] with ``s * target`` = (f_x, f_y, tau_z) in the
    friction-cone hull of corners P (k x 2) with normal forces N >= 0 (k,) and m
    generators: an LP over lambda (k m, corner-major) and s, solved with HiGHS. Returns
    ``(s, "")`` or ``(nan, reason)`` when the LP fails."""
    from scipy.optimize import linprog

    F = mu * float(N.sum())
    if F <= 0.0:
        return 0.0, ""
    ell = max(float(np.max(np.linalg.norm(P, axis=1))), 1e-9)
    a = 2.0 * math.pi * np.arange(m) / m
    d = np.stack([np.cos(a), np.sin(a)], axis=1)  # (m, 2) generators
    fx = mu * N[:, None] * d[None, :, 0]  # (k, m) corner forces of each generator
    fy = mu * N[:, None] * d[None, :, 1]
    tz = P[:, 0, None] * fy - P[:, 1, None] * fx  # (p_i x f)_z
    k = len(N)
    scale = np.array([F, F, F * ell])  # rows normalised for conditioning
    A_eq = np.zeros((3, k * m + 1))
    A_eq[:, :-1] = np.stack([fx.ravel(), fy.ravel(), tz.ravel()]) / scale[:, None]
    A_eq[:, -1] = -target / scale
    A_ub = np.zeros((k, k * m + 1))
    for i in range(k):
        A_ub[i, i * m:(i + 1) * m] = 1.0
    c = np.zeros(k * m + 1)
    c[-1] = -1.0
    bounds = [(0.0, None)] * (k * m) + [(0.0, CONE_HULL_SCALE_CAP)]
    res = linprog(c, A_ub=A_ub, b_ub=np.ones(k), A_eq=A_eq, b_eq=np.zeros(3), bounds=bounds,
                  method="highs", options={"primal_feasibility_tolerance": 1e-10,
                                           "dual_feasibility_tolerance": 1e-10})
    if res.status != 0:
        return math.nan, f"HiGHS status {res.status}: {res.message}"
    return float(res.x[-1]), ""


def cone_hull_utilisation(w_P: np.ndarray, *, mu: float, corners, normal_forces,
                          generators: int = 8, length: float, width: float,
                          load_model: str = "simply_supported_beam") -> dict:
    """Friction-cone hull of a polygonal footprint on its support (DESIGN 3(c), paper
    section 5.2, Erdmann 1994), from the link's numbers alone.

    Frame P: origin at the footprint's centre, z = normal INTO the supported body b (up
    for a beam lying on a table), x along the footprint's length L, y across its width W
    [m]. ``w_P = (f, tau)`` is the wrench the support exerts on b, in P's axes about its
    origin [N, N m]. Corner i at ``p_i = corners[i]`` (k x 2, P's x-y plane) carries the
    normal force ``N_i = normal_forces[i]`` [N]; a normal force N at (x, y) gives the
    torque (y N, -x N, 0). Checks, forces to ``t_f = 1e-6 (1 + |f_z|)`` N:

    1. ``"normal"``: every ``N_i >= -t_f`` (no corner pulls);
    2. ``"sum"``: ``|sum_i N_i - f_z| <= t_f``;
    3. ``"load"`` (``load_model`` simply_supported_beam): supports at x = -L/2 (the corners
       with x < 0 share the reaction R_0 equally) and x = +L/2 (R_L); ``R_0 + R_L = f_z``
       and ``tau_y = (L/2)(R_0 - R_L)``, i.e. ``R_0 = f_z/2 + tau_y/L``, ``R_L = f_z/2 -
       tau_y/L``; every listed N_i within t_f of the model's. ``"corners"``: the corners
       lie on the supports, ``|x_i| = L/2`` and ``|y_i| <= W/2`` (1e-6 m);
    4. ``"tip"``: no tipping about the long edges, utilisation ``|tau_x| / ((W/2) f_z)``
       <= 1 + SURFACE_TOL;
    5. ``"hull"``: corner i with generators ``d_j = (cos 2 pi j/m, sin 2 pi j/m)``, m =
       ``generators``, supplies ``f_i = mu N_i sum_j lambda_ij d_j`` with ``lambda_ij >= 0``,
       ``sum_j lambda_ij <= 1`` (a negative N_i counts as 0). The LP ``max s  s.t.
       sum_ij mu N_i lambda_ij (d_j, p_i x d_j) = s (f_x, f_y, tau_z)``, ``0 <= s <= 1e6``
       (scipy.optimize.linprog, HiGHS) gives the utilisation ``1/s``; holds when ``s >= 1
       - 1e-6``. A zero in-plane wrench has utilisation 0; with the N_i fixed the
       utilisation scales exactly as ``mu0 / mu``.

    Returns a dict: ``normal_min`` [N], ``sum_error`` [N] (``sum N_i - f_z``), ``R_0``,
    ``R_L`` [N], ``model_normal_forces`` (k,) [N], ``load_error`` [N] (largest |listed -
    model|), ``tip`` and ``hull`` (utilisations, <= 1 hold; ``hull`` is NaN when the LP
    failed), ``scale`` (s; inf for a zero in-plane wrench) and ``failures``: ``{check name:
    message naming the numbers}`` of the failed checks (empty: the link holds; malformed
    numbers fail as ``"params"``).
    """
    w = np.asarray(w_P, float).ravel()
    P = np.asarray(corners, float)
    N = np.asarray(normal_forces, float).ravel()
    out: dict = {"normal_min": math.nan, "sum_error": math.nan, "R_0": math.nan,
                 "R_L": math.nan, "model_normal_forces": np.full(len(N), math.nan),
                 "load_error": math.nan, "tip": math.nan, "hull": math.nan,
                 "scale": math.nan, "failures": {}}
    m = int(generators) if float(generators) == int(generators) else -1
    L, W, mu = float(length), float(width), float(mu)
    bad = _hull_bad_params(w, P, N, corners, generators, m, L, W, mu, load_model)
    if bad:
        out["failures"]["params"] = "cone hull: " + "; ".join(bad)
        return out
    fz = float(w[2])
    tol = 1e-6 * (1.0 + abs(fz))
    _hull_normal_forces(out, N, fz, tol)  # checks 1 and 2
    _hull_beam_load(out, P, N, L, W, fz, float(w[4]), tol)  # check 3
    _hull_tip(out, W, fz, float(w[3]))  # check 4
    _hull_in_plane(out, np.array([w[0], w[1], w[5]]), P, N, mu, m)  # check 5
    return out


def _hull_bad_params(w, P, N, corners, generators, m: int, L: float, W: float, mu: float,
                     load_model: str) -> list[str]:
    """What is malformed in :func:`cone_hull_utilisation`'s numbers (one phrase each;
    empty: all well formed): the wrench's size, the corners' shape (k x 2, k >= 1) and
    their count against the normal forces', ``m`` (the integer generator count, -1 when
    ``generators`` is not an integer) >= 3, L, W > 0 [m], mu >= 0, a known load model,
    finite numbers."""
    bad = []
    if w.size != 6:
        bad.append(f"w has {w.size} entries, not 6")
    if P.ndim != 2 or P.shape[1:] != (2,) or len(P) == 0:
        bad.append(f"corners {np.asarray(corners).tolist()} is not a k x 2 list")
    elif len(N) != len(P):
        bad.append(f"{len(N)} normal forces for {len(P)} corners")
    if m < 3:
        bad.append(f"generators = {generators!r} (an integer >= 3)")
    if not (L > 0 and W > 0 and mu >= 0):
        bad.append(f"length {L:g} m, width {W:g} m, mu {mu:g} (need L, W > 0, mu >= 0)")
    if load_model not in CONE_HULL_LOAD_MODELS:
        bad.append(f"unknown load model {load_model!r} (known: "
                   f"{', '.join(CONE_HULL_LOAD_MODELS)})")
    if not np.all(np.isfinite(w)) or not np.all(np.isfinite(P)) or \
            not np.all(np.isfinite(N)):
        bad.append("non-finite numbers")
    return bad


def _hull_normal_forces(out: dict, N: np.ndarray, fz: float, tol: float) -> None:
    """Checks 1 and 2 of :func:`cone_hull_utilisation` into ``out``: no corner pulls
    (``normal_min = min_i N_i >= -tol`` [N]) and the corner forces carry the wrench's
    normal force (``sum_error = sum_i N_i - f_z``, ``|sum_error| <= tol`` [N])."""
    fail = out["failures"]
    i = int(np.argmin(N))
    out["normal_min"] = float(N[i])
    if N[i] < -tol:
        fail["normal"] = (f"cone hull: corner {i} pulls (N_{i} = {N[i]:.6g} N < 0; corner "
                          f"normal forces {_fmt_v(N)} N)")
    out["sum_error"] = float(N.sum()) - fz
    if abs(out["sum_error"]) > tol:
        fail["sum"] = (f"cone hull: corner normal forces {_fmt_v(N)} N sum to "
                       f"{N.sum():.6g} N, the wrench's f_z is {fz:.6g} N")


def _hull_beam_load(out: dict, P: np.ndarray, N: np.ndarray, L: float, W: float, fz: float,
                    tau_y: float, tol: float) -> None:
    """Check 3 of :func:`cone_hull_utilisation` into ``out``: the corners lie on the
    simply supported beam's supports (``|x_i| = L/2`` within ``CORNER_TOL``, ``|y_i| <=
    W/2`` [m], frame P), and the load model reproduces the listed corner forces from the
    wrench alone: the corners with x < 0 share ``R_0 = f_z/2 + tau_y/L`` equally, those
    with x > 0 share ``R_L = f_z/2 - tau_y/L`` [N] (a corner at x = 0 is on no support);
    ``load_error`` = the largest |listed - model| [N], within ``tol``."""
    fail = out["failures"]
    x, y = P[:, 0], P[:, 1]
    off_x = float(np.max(np.abs(np.abs(x) - L / 2)))
    off_y = float(np.max(np.abs(y))) - W / 2
    if off_x > CORNER_TOL or off_y > CORNER_TOL:
        fail["corners"] = (f"cone hull: corners {P.tolist()} m are not on the beam's supports "
                           f"(x = +-L/2 = +-{L / 2:g} m, |y| <= W/2 = {W / 2:g} m)")
    end0, endL = x < 0.0, x > 0.0
    R_0, R_L = 0.5 * fz + tau_y / L, 0.5 * fz - tau_y / L
    out["R_0"], out["R_L"] = R_0, R_L
    if end0.any() and endL.any():
        model = np.where(end0, R_0 / max(int(end0.sum()), 1), R_L / max(int(endL.sum()), 1))
        model[~(end0 | endL)] = math.nan  # a corner at x = 0 is on no support
        out["model_normal_forces"] = model
        err = np.abs(N - model)
        out["load_error"] = float(np.max(np.nan_to_num(err, nan=math.inf)))
        if out["load_error"] > tol:
            fail["load"] = (f"cone hull: simply supported beam (L = {L:g} m): f_z {fz:.6g} N, "
                            f"tau_y {tau_y:.6g} N m give R_0 = {R_0:.6g} N, R_L = {R_L:.6g} N, "
                            f"corner forces {_fmt_v(model)} N; listed {_fmt_v(N)} N")
    else:
        out["load_error"] = math.inf
        fail["load"] = (f"cone hull: corners {P.tolist()} m: the simply supported beam needs "
                        f"corners at both ends (x < 0 and x > 0)")


def _hull_tip(out: dict, W: float, fz: float, tau_x: float) -> None:
    """Check 4 of :func:`cone_hull_utilisation` into ``out``: no tipping about the long
    edges, ``tip = |tau_x| / ((W/2) f_z) <= 1 + SURFACE_TOL`` (W [m], f_z [N], tau_x
    [N m]; with no normal force, 0 for a zero tau_x and inf otherwise)."""
    cap = 0.5 * W * fz
    out["tip"] = abs(tau_x) / cap if cap > 0 else (0.0 if abs(tau_x) <= 1e-12 else math.inf)
    if out["tip"] > 1.0 + SURFACE_TOL:
        out["failures"]["tip"] = (
            f"cone hull: tips about a long edge: |tau_x| = {abs(tau_x):.6g} N m > "
            f"(W/2) f_z = {cap:.6g} N m (utilisation {out['tip']:.4f})")


def _hull_in_plane(out: dict, target: np.ndarray, P: np.ndarray, N: np.ndarray, mu: float,
                   m: int) -> None:
    """Check 5 of :func:`cone_hull_utilisation` into ``out``: the in-plane wrench
    ``target = (f_x, f_y, tau_z)`` [N, N, N m] lies in the friction-cone hull of the
    corners (negative N_i count as 0): ``scale`` = the LP's s (:func:`_hull_scale`; inf
    for a zero target), ``hull = 1/s`` (0 for a zero target, NaN when the LP failed);
    holds when ``s >= 1 - 1e-6``."""
    if not np.any(target):
        out["scale"], out["hull"] = math.inf, 0.0
        return
    s, why = _hull_scale(P, np.clip(N, 0.0, None), mu, m, target)
    out["scale"] = s
    if why:
        out["failures"]["hull"] = f"cone hull: the LP failed ({why})"
        return
    out["hull"] = 1.0 / s if s > 0 else math.inf
    if s < 1.0 - 1e-6:
        out["failures"]["hull"] = (
            f"cone hull: (f_x, f_y, tau_z) = {_fmt_v(target)} N, N m is "
            f"outside the friction-cone hull (mu {mu:g}, {m} generators, "
            f"corner forces {_fmt_v(N)} N): utilisation "
            f"{out['hull']:.4f} (scale {s:.4f} < 1)")


@dataclass(frozen=True)
class LinkTerm:
    """One stability term of a chain link at the plan's friction.

    ``ok``: the term holds; ``message``: what fails, with its numbers ("" when ok; the
    three terms of a patch share one message). Friction terms have ``mu_power`` p > 0 and
    the utilisation ``u`` at the link's ``mu`` (holds when ``u <= 1 + SURFACE_TOL``); with
    every force fixed it scales exactly as ``u(mu') = u (mu / mu')^p`` (p = 2: the grasp
    and patch friction ellipsoids, p = 1: the cone hull), ``pair`` naming the materials.
    Terms with p = 0 do not depend on friction.
    """

    name: str
    ok: bool
    message: str = ""
    utilisation: float | None = None
    mu_power: int = 0
    mu: float | None = None
    pair: tuple[str, str] | None = None

    def needed_mu(self) -> float:
        """The smallest friction coefficient for which the term holds: ``mu (u / (1 +
        SURFACE_TOL))^(1/p)`` (0 for u = 0, inf for an infinite or NaN u); a term with p
        = 0 needs 0 when it holds and inf (nothing helps) when it does not."""
        if self.mu_power == 0:
            return 0.0 if self.ok else math.inf
        u = self.utilisation
        if u is None or not u < math.inf:  # NaN too
            return math.inf
        return float(self.mu) * (max(u, 0.0) / (1.0 + SURFACE_TOL)) ** (1.0 / self.mu_power)


def _pair(prm: dict) -> tuple[str, str] | None:
    p = prm.get("pair")
    if isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(s, str) for s in p):
        return (p[0], p[1])
    return None


def link_terms(ln: dict) -> tuple[LinkTerm, ...]:
    """The stability terms of one ``keyframe.chains[].links[]`` entry (docs/plan_format.md)
    evaluated from its numbers alone: ``grasp`` (limit surface), ``patch`` (unilateral,
    friction, centre of pressure), ``support`` (unilateral), ``cone_hull`` (corners, normal
    forces, their sum, the load model, tipping, the friction-cone hull:
    :func:`cone_hull_utilisation`), ``rigid`` (none: a kinematic pair, its wrench enters
    the equilibrium only). An unknown model, or missing / malformed numbers, is one failing
    term."""
    model = ln.get("model")
    try:
        return _link_terms(model, np.asarray(ln["w"], float), ln.get("params") or {})
    except (KeyError, TypeError, ValueError) as exc:
        return (LinkTerm("params", False, f"{model} link: params missing or malformed "
                                          f"({type(exc).__name__}: {exc})"),)


def _tilt_note(w: np.ndarray, prm: dict) -> str:
    """How much of a grasp's tilting torque its pads' pressure holds ("" when all)."""
    tilt = math.hypot(*(w[i] for i, a in ((3, "x"), (5, "z")) if a != prm.get("round_axis")))
    cap = 2.0 * float(prm["N"]) * float(prm["r"])
    if tilt <= cap:
        return ""
    return (f" (tilt {tilt:.4g} N m: the pads' pressure holds 2 N r = {cap:.4g} N m, the rest "
            f"a friction couple across the {1e3 * float(prm.get('gap', 0.0)):.3g} mm gap)")


def _link_terms(model: str | None, w: np.ndarray, prm: dict) -> tuple[LinkTerm, ...]:
    pair = _pair(prm)
    if model == "grasp":
        u = grasp_utilisation(w, grip_N=prm["N"], mu=prm["mu"], pad_radius=prm["r"],
                              c=prm["c"], round_axis=prm.get("round_axis"),
                              round_radius=prm.get("R"), pad_gap=prm.get("gap", 0.0))
        return (LinkTerm("grasp limit surface", u <= 1.0 + SURFACE_TOL,
                         f"grasp limit surface at {u:.4f} > 1{_tilt_note(w, prm)}", u, 2,
                         float(prm["mu"]), pair),)
    if model == "patch":
        N, fric, cop = patch_utilisation(w, mu=prm["mu"], r=prm["r"], c=prm["c"])
        msg = (f"patch N {N:.4g} N, friction {fric:.4f}, centre of pressure {cop:.4f} "
               f"(limits 0, 1, 1)")
        return (LinkTerm("patch unilateral", N >= -SURFACE_TOL, msg),
                LinkTerm("patch friction", fric <= 1.0 + SURFACE_TOL, msg, fric, 2,
                         float(prm["mu"]), pair),
                LinkTerm("patch centre of pressure", cop <= 1.0 + SURFACE_TOL, msg))
    if model == "support":
        return (LinkTerm("support unilateral", w[2] >= -SURFACE_TOL,
                         f"a support pulls ({w[2]:.4g} N)"),)
    if model == "rigid":
        return ()
    if model == "cone_hull":
        r = cone_hull_utilisation(w, mu=prm["mu"], corners=prm["corners"],
                                  normal_forces=prm["normal_forces"],
                                  generators=prm.get("generators", 8), length=prm["length"],
                                  width=prm["width"],
                                  load_model=prm.get("load_model", "simply_supported_beam"))
        fail = r["failures"]
        terms = [LinkTerm(f"cone hull {n}", n not in fail, fail.get(n, ""))
                 for n in ("params", "corners", "normal", "sum", "load", "tip")]
        u = r["hull"]
        if math.isnan(u):  # malformed numbers or a failed LP: friction cannot help
            terms.append(LinkTerm("cone hull friction", False,
                                  fail.get("hull") or fail.get("params", "")))
        else:
            terms.append(LinkTerm("cone hull friction", "hull" not in fail,
                                  fail.get("hull", ""), u, 1, float(prm["mu"]), pair))
        return tuple(terms)
    return (LinkTerm("model", False, f"unknown model {model!r}"),)


# --------------------------------------------------------------------- collision sets


@dataclass(frozen=True)
class _Shapes:
    """Named collision shapes at S (or 1) samples: ``C`` (S, E, 3) their origins (the
    centres of their bounding spheres) in the world. A robot's shapes keep its joints'
    world poses ``J`` (S, nj, 4, 4) and each shape's joint ``gj`` and placement in it
    ``XJ`` (E, 4, 4), and compute a shape's pose only for an exact distance; plan bodies
    keep their poses ``T`` (S, E, 4, 4) and ``bodies`` (closed-form point distances for the
    broad phase)."""

    labels: tuple[str, ...]
    geoms: tuple
    C: np.ndarray
    radius: np.ndarray
    bodies: tuple[_Body, ...] | None = None
    T: np.ndarray | None = None
    J: np.ndarray | None = None
    gj: np.ndarray | None = None
    XJ: np.ndarray | None = None

    def pose(self, s: int, e: int) -> np.ndarray:
        """World pose (4, 4) of shape e at sample s."""
        if self.T is not None:
            return self.T[s if self.T.shape[0] > 1 else 0, e]
        return self.J[s if self.J.shape[0] > 1 else 0, self.gj[e]] @ self.XJ[e]

    def at(self, idx) -> _Shapes:
        """The same shapes at the samples ``idx`` only."""
        if self.T is not None:
            T = self.T if self.T.shape[0] == 1 else self.T[idx]
            return replace(self, T=T, C=T[..., :3, 3])
        J = self.J if self.J.shape[0] == 1 else self.J[idx]
        C = self.C if self.C.shape[0] == 1 else self.C[idx]
        return replace(self, J=J, C=C)


def _robot_shapes(panda: PandaDescription, arm: _Arm, J: np.ndarray) -> _Shapes:
    """A robot's collision shapes from its joints' world poses ``J`` (S, nj, 4, 4)
    (:func:`_forward`)."""
    C = np.empty((J.shape[0], len(panda.geoms), 3))
    off = panda.geom_X_J[:, :3, 3]
    for j in np.unique(panda.geom_joint):
        sel = np.nonzero(panda.geom_joint == j)[0]
        C[:, sel] = np.swapaxes(J[:, j, :3, :3] @ off[sel].T, 1, 2) + J[:, j, None, :3, 3]
    return _Shapes(tuple(f"{arm.name}/{n}" for n in panda.geom_names), panda.geoms, C,
                   panda.geom_radius, J=J, gj=panda.geom_joint, XJ=panda.geom_X_J)


def _body_shapes(bodies: Sequence[_Body], T: np.ndarray | None = None,
                 suffix: str = "") -> _Shapes:
    if T is None:
        T = np.array([b.X for b in bodies]).reshape(1, len(bodies), 4, 4)
    return _Shapes(tuple(b.name + suffix for b in bodies), tuple(b.geometry for b in bodies),
                   T[..., :3, 3], np.array([b.radius for b in bodies]), tuple(bodies), T=T)


#: samples per chunk of the broad phase's swept bounds
BROAD_CHUNK = 8


def _chunked(C: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners (K, E, 3) of the boxes ``C`` (S, E, 3) sweeps over K chunks
    of BROAD_CHUNK samples (the last one padded with its last sample)."""
    pad = K * BROAD_CHUNK - len(C)
    Cp = np.concatenate([C, np.repeat(C[-1:], pad, axis=0)]) if pad else C
    Cp = Cp.reshape(K, BROAD_CHUNK, *C.shape[1:])
    return Cp.min(axis=1), Cp.max(axis=1)


def _world_extents(b: _Shapes) -> np.ndarray:
    """Half extents (Sb, Eb, 3) of the bodies' world-axis bounding boxes about their
    origins: a box ``|R| d/2``; a cylinder / capsule of radius r and length h along its z
    axis ``|z| h/2 + r sqrt(1 - z^2)`` / ``|z| h/2 + r``; a sphere r."""
    R = b.T[..., :3, :3]
    out = np.empty(R.shape[:-1])
    for j, body in enumerate(b.bodies):
        d = body.dims
        if body.kind == "box":
            out[:, j] = np.einsum("sik,k->si", np.abs(R[:, j]), 0.5 * np.asarray(d))
        elif body.kind in ("cylinder", "capsule"):
            z = np.abs(R[:, j, :, 2])
            side = d[0] * np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0)) if body.kind == "cylinder" \
                else d[0]
            out[:, j] = z * d[1] / 2 + side
        else:
            out[:, j] = d[0]
    return out


def _lower_bounds(a: _Shapes, b: _Shapes, cutoff: float | None = None) -> np.ndarray:
    """Conservative lower bounds (S, Ea, Eb) of the signed distances between a's and b's
    shapes: a's bounding spheres against b's exact shapes (bodies) or bounding spheres.

    With ``cutoff``, a pair whose shapes stay apart over a chunk of BROAD_CHUNK samples --
    the boxes swept by their centres, less both bounding radii, farther than ``cutoff`` --
    gets that swept bound at each of those samples instead (still a lower bound; only
    pairs that may come within ``cutoff`` are bounded sample by sample)."""
    ca, cb = a.C, b.C  # (Sa, Ea, 3), (Sb, Eb, 3)
    S = max(ca.shape[0], cb.shape[0])
    if cutoff is None:  # every pair at every sample
        if b.bodies is None:
            diff = ca[:, :, None, :] - cb[:, None, :, :]
            d = np.sqrt(np.einsum("sabk,sabk->sab", diff, diff))
            return d - a.radius[None, :, None] - b.radius[None, None, :]
        cols = []
        for j, body in enumerate(b.bodies):
            R, t = b.T[:, j, :3, :3], b.T[:, j, :3, 3]  # (Sb, 3, 3), (Sb, 3)
            p = np.einsum("sji,saj->sai", R, ca - t[:, None, :])
            cols.append(_point_sd(p, body.kind, body.dims) - a.radius[None, :])
        return np.stack(cols, axis=-1)

    def boxes(C):  # one box per chunk of samples
        if C.shape[0] == 1:
            return C, C
        return _chunked(C, K)

    if ca.shape[0] == 1 and cb.shape[0] == 1:
        K, ch = 1, np.zeros(S, int)
    else:
        ch = np.arange(S) // BROAD_CHUNK
        K = int(ch[-1]) + 1
    lo_a, hi_a = boxes(ca)
    lo_b, hi_b = boxes(cb)
    r_b = b.radius
    if b.bodies is not None:  # the bodies' own world boxes, not their bounding spheres
        ext = _world_extents(b)  # (Sb, Eb, 3)
        ext_hi = boxes(ext)[1] if ext.shape[0] > 1 else ext
        lo_b, hi_b = lo_b - ext_hi, hi_b + ext_hi
        r_b = np.zeros_like(r_b)
    gap = np.maximum(np.maximum(lo_a[:, :, None] - hi_b[:, None], lo_b[:, None] - hi_a[
        :, :, None]), 0.0)
    coarse = np.sqrt(np.einsum("kabx,kabx->kab", gap, gap)) - a.radius[None, :, None] \
        - r_b[None, None, :]  # (K, Ea, Eb)
    near_k = coarse <= cutoff
    out = coarse[ch]
    if not near_k.any():
        return out
    near = near_k[ch]
    if b.bodies is None:
        s_i, a_i, b_i = np.nonzero(near)
        d = np.linalg.norm(ca[s_i if ca.shape[0] > 1 else 0, a_i]
                           - cb[s_i if cb.shape[0] > 1 else 0, b_i], axis=-1)
        out[s_i, a_i, b_i] = d - a.radius[a_i] - b.radius[b_i]
        return out
    for j, body in enumerate(b.bodies):
        s_i, a_i = np.nonzero(near[:, :, j])
        if not len(s_i):
            continue
        Tj = b.T[s_i if b.T.shape[0] > 1 else 0, j]  # (n, 4, 4) or (4, 4)
        R, t = Tj[..., :3, :3], Tj[..., :3, 3]
        x = ca[s_i if ca.shape[0] > 1 else 0, a_i] - t
        p = np.einsum("...ji,...j->...i", R, x)
        out[s_i, a_i, j] = _point_sd(p, body.kind, body.dims) - a.radius[a_i]
    return out


def _pair_bounds(blk, cutoff: float | None) -> np.ndarray:
    """:func:`_lower_bounds` of a block's pairs only (S, P). Sphere pairs (robot shapes
    against robot shapes) pair by pair: with ``cutoff``, first on the boxes each shape's
    centre sweeps over a chunk of BROAD_CHUNK samples, then sample by sample for the
    pairs whose boxes come within ``cutoff``."""
    if blk.b.bodies is not None:
        return _lower_bounds(blk.a, blk.b, cutoff)[:, blk.pairs[:, 0], blk.pairs[:, 1]]
    a, b, i, j = blk.a, blk.b, blk.pairs[:, 0], blk.pairs[:, 1]
    S = max(a.C.shape[0], b.C.shape[0])
    r = a.radius[i] + b.radius[j]

    def per_sample(rows, cols):
        ca = a.C[rows if a.C.shape[0] > 1 else 0, i[cols]]
        cb = b.C[rows if b.C.shape[0] > 1 else 0, j[cols]]
        return np.sqrt(np.einsum("...k,...k->...", ca - cb, ca - cb)) - r[cols]

    if cutoff is None or S == 1:
        return per_sample(np.arange(S)[:, None], np.arange(len(i))[None, :])
    K = (S - 1) // BROAD_CHUNK + 1

    def boxes(C):
        return (C, C) if C.shape[0] == 1 else _chunked(C, K)

    (la, ha), (lb, hb) = boxes(a.C), boxes(b.C)
    gap = np.maximum(np.maximum(la[:, i] - hb[:, j], lb[:, j] - ha[:, i]), 0.0)
    coarse = np.sqrt(np.einsum("kpx,kpx->kp", gap, gap)) - r  # (K, P)
    ch = np.arange(S) // BROAD_CHUNK
    out = coarse[ch] if coarse.shape[0] == K else np.repeat(coarse, S, axis=0)
    s_i, p_i = np.nonzero(out <= cutoff)
    if len(s_i):
        out[s_i, p_i] = per_sample(s_i, p_i)
    return out


@dataclass(frozen=True)
class _Block:
    """Pairs (i of ``a``, j of ``b``) to check with per-pair thresholds [m] (signed
    distance >= threshold); ``stat`` marks pairs that count for the clearance statistic."""

    a: _Shapes
    b: _Shapes
    pairs: np.ndarray  # (P, 2)
    threshold: np.ndarray  # (P,)
    stat: np.ndarray  # (P,) bool


def _block(a: _Shapes, b: _Shapes, threshold: np.ndarray, stat: bool) -> _Block:
    """Block over the full (Ea, Eb) matrix ``threshold`` (NaN = pair not checked)."""
    ii, jj = np.nonzero(np.isfinite(threshold))
    thr = threshold[ii, jj]
    return _Block(a, b, np.stack([ii, jj], axis=1), thr,
                  np.full(len(thr), stat) & (thr == -PENETRATION_TOL))


# ------------------------------------------------------------------------------ checker


@dataclass(frozen=True)
class _Scope:
    """Where a state (batch of samples) is: a keyframe or a motion."""

    label: str
    is_motion: bool
    seg: np.ndarray | None = None  # (S,) segment index of each sample
    frac: np.ndarray | None = None  # (S,) position in the segment
    motion: int | None = None  # index of the motion checked
    times: np.ndarray | None = None  # (S,) plan time of each sample [s]

    def at(self, s: int) -> str:
        if self.times is not None:
            return f"{self.label} at t = {float(self.times[s]):.3f} s"
        if self.seg is None:
            return self.label
        f = float(self.frac[s])
        if f <= 0.0:
            return f"{self.label} waypoint {self.seg[s]}"
        if f >= 1.0:
            return f"{self.label} waypoint {self.seg[s] + 1}"
        return f"{self.label} segment {self.seg[s]} at {f:.2f}"


class _Run:
    """One check of one plan: accumulates violations and statistics (not shared)."""

    def __init__(self, plan: dict, panda: PandaDescription, step_rad: float):
        self.plan = plan
        self.panda = panda
        self.step = step_rad
        self.arms = {r["name"]: _make_arm(panda, r) for r in plan["scene"]["robots"]}
        self.data = {n: a.model.createData() for n, a in self.arms.items()}
        self.actions = plan["actions"]
        self.frames = [plan["initial"]] + [a["keyframe"] for a in self.actions]
        self.frame_bodies = [[_make_body(b) for b in f["bodies"]] for f in self.frames]
        self.violations: list[str] = []
        self.collided_motions: set[int] = set()
        self.conflicts: set[tuple[int, int]] = set()
        self.fault_times: list[tuple[int, float]] = []
        self.clearance: dict[bool, Clearance | None] = {False: None, True: None}
        self.n_samples = 0
        self.n_calls = 0
        # coal's distance functors per pair of shapes (kept with the shapes: ``id`` keys),
        # one request (signed distances) and one result for every exact call
        self._coal: dict = {}
        self._req = coal.DistanceRequest()
        self._req.enable_signed_distance = True
        self._res = coal.DistanceResult()

    # ------------------------------------------------------------------ helpers
    def fail(self, msg: str) -> None:
        self.violations.append(msg)

    def frame_label(self, f: int) -> str:
        return "initial state" if f == 0 else f"keyframe {f - 1} ({self.actions[f - 1]['name']})"

    @staticmethod
    def owned_by(bodies: Iterable[_Body], names: Iterable[str | None]) -> set[str]:
        """Body names belonging to objects / bodies / tools named in ``names``."""
        names = {n for n in names if n}
        return {b.name for b in bodies if b.owner in names or b.name in names
                or b.name.split("/")[0] in names}

    def contact_partners(self, f: int, who: str) -> set[str]:
        """What ``who`` (robot or object) touches at frame f (none past the last frame)."""
        out = set()
        if f >= len(self.frames):
            return out
        for c in self.frames[f].get("contacts") or []:
            if len(c) == 2 and who in c:
                out.add(c[1] if c[0] == who else c[0])
        return out

    def motions_into(self, f: int) -> list[dict]:
        return [m for m in self.plan["motions"] if m["after_action"] == f - 2]

    def motions_out_of(self, f: int) -> list[dict]:
        return [m for m in self.plan["motions"] if m["after_action"] == f - 1]

    # ------------------------------------------------------------- collisions
    def run_blocks(self, blocks: Sequence[_Block], scope: _Scope) -> list:
        """Broad phase (bounds) + exact coal distances; one violation per failing pair.
        Returns (block index, samples in collision) for every block with a collision."""
        out = []
        for b_i, blk in enumerate(blocks):
            if not len(blk.pairs):
                continue
            cutoff = float(np.max(blk.threshold)) + BROAD_SLACK
            if blk.stat.any():  # the clearance statistic needs bounds up to the best so far
                cur = self.clearance[scope.is_motion]
                cutoff = max(cutoff, cur.distance if cur is not None else np.inf)
            lb = _pair_bounds(blk, None if cutoff == np.inf else cutoff)  # (S, P)
            ss, pp = np.nonzero(lb <= blk.threshold[None, :] + BROAD_SLACK)
            ex = np.array([self.exact(blk, s, p) for s, p in zip(ss, pp, strict=True)])
            bad = ex < blk.threshold[pp] if len(ex) else np.zeros(0, bool)
            if bad.any():
                out.append((b_i, np.unique(ss[bad])))
            for p in np.unique(pp[bad]):
                sel = np.nonzero(bad & (pp == p))[0]
                k = sel[int(np.argmin(ex[sel]))]
                s = int(ss[k])
                i, j = blk.pairs[p]
                more = f" ({len(sel)} samples)" if len(sel) > 1 else ""
                if scope.motion is not None:
                    self.collided_motions.add(scope.motion)
                self.fail(f"{scope.at(s)}: collision {blk.a.labels[i]} vs {blk.b.labels[j]}: "
                          f"signed distance {ex[k] * 1e3:.2f} mm < "
                          f"{blk.threshold[p] * 1e3:.2f} mm{more}")
            if blk.stat.any():
                self.update_clearance(blk, lb, (ss, pp, ex), scope)
        return out

    def exact(self, blk: _Block, s: int, p: int) -> float:
        """The signed coal distance of pair ``p`` at sample ``s`` (one ``ComputeDistance``
        functor per pair of shapes, one request and result per check: coal's own
        ``distance`` builds them at every call, a third of the exact phase's time)."""
        i, j = blk.pairs[p]
        self.n_calls += 1
        ga, gb = blk.a.geoms[i], blk.b.geoms[j]
        key = (id(ga), id(gb))
        fn = self._coal.get(key)
        if fn is None:
            fn = self._coal[key] = (coal.ComputeDistance(ga, gb), ga, gb)
        Ta, Tb = blk.a.pose(s, i), blk.b.pose(s, j)
        self._res.clear()
        return float(fn[0](coal.Transform3s(Ta[:3, :3], Ta[:3, 3]),
                           coal.Transform3s(Tb[:3, :3], Tb[:3, 3]), self._req, self._res))

    def update_clearance(self, blk: _Block, lb: np.ndarray, known: tuple,
                         scope: _Scope) -> None:
        """Exact minimum over the block's stat pairs (branch and bound on the bounds);
        ``known``: (samples, pairs, distances) computed already."""
        cur = self.clearance[scope.is_motion]
        best = cur.distance if cur is not None else np.inf
        where = None
        ks, kp, kd = known
        st = blk.stat[kp] if len(kp) else np.zeros(0, bool)
        if st.any():
            m = np.nonzero(st)[0][int(np.argmin(kd[st]))]
            if kd[m] < best:
                best, where = float(kd[m]), (int(ks[m]), int(kp[m]))
        cand = blk.stat[None, :] & (lb < best)
        if len(ks):
            cand[ks, kp] = False
        ss, pp = np.nonzero(cand)
        for k in np.argsort(lb[ss, pp]):
            s, p = ss[k], pp[k]
            if lb[s, p] >= best:
                break
            d = self.exact(blk, s, p)
            if d < best:
                best, where = d, (s, p)
        if where is not None:
            s, p = where
            i, j = blk.pairs[p]
            self.clearance[scope.is_motion] = Clearance(
                best, f"{blk.a.labels[i]} | {blk.b.labels[j]}", scope.at(int(s)))

    def robot_body_thresholds(self, name: str, bodies: Sequence[_Body],
                              touching: set[str]) -> np.ndarray:
        """(G, B) thresholds of one robot's shapes against bodies: own pedestal skipped for
        link0/link1, hand shapes on ``touching`` bodies may touch."""
        p = self.panda
        thr = np.full((len(p.geoms), len(bodies)), -PENETRATION_TOL)
        for j, b in enumerate(bodies):
            if b.name in touching:
                thr[p.hand, j] = -TOUCH_TOL
            if b.name == self.arms[name].pedestal:
                thr[p.base, j] = np.nan
        return thr

    def self_block(self, shapes: _Shapes) -> _Block:
        pairs = self.panda.self_pairs
        return _Block(shapes, shapes, pairs, np.full(len(pairs), -PENETRATION_TOL),
                      np.zeros(len(pairs), bool))

    def robot_robot_block(self, a: _Shapes, b: _Shapes) -> _Block:
        G = len(self.panda.geoms)
        return _block(a, b, np.full((G, G), -PENETRATION_TOL), True)

    # ---------------------------------------------------------------- keyframes
    def check_frame(self, f: int) -> None:
        fr = self.frames[f]
        label = self.frame_label(f)
        bodies = self.frame_bodies[f]
        shapes, tcp = {}, {}
        for name, arm in self.arms.items():
            q = np.asarray(fr["q"][name], float)
            opening = float(fr["gripper_opening"][name])
            self.check_limits(label, name, q[None], opening)
            T, T_tcp = _forward(self.panda, arm, self.data[name], q[None], opening)
            shapes[name], tcp[name] = _robot_shapes(self.panda, arm, T), T_tcp[0]
        blocks = []
        names = list(self.arms)
        for k, name in enumerate(names):
            touching = self.owned_by(bodies, self.keyframe_touch_objects(f, name))
            thr = self.robot_body_thresholds(name, bodies, touching)
            blocks.append(_block(shapes[name], _body_shapes(bodies), thr, True))
            blocks.append(self.self_block(shapes[name]))
            blocks += [self.robot_robot_block(shapes[name], shapes[o]) for o in names[k + 1:]]
        self.run_blocks(blocks, _Scope(label, False))
        if f > 0:
            self.check_torques(f)
            self.check_contact_geometry(f, tcp, shapes)
            self.check_chains(f, tcp)
            for t in fr.get("terms") or []:
                if not float(t["margin"]) >= -MARGIN_TOL:  # NaN fails too
                    self.fail(f"{label}: term {t['name']} ({t.get('kind')}) margin "
                              f"{float(t['margin']):.3g} < 0")

    def keyframe_touch_objects(self, f: int, name: str) -> set[str]:
        """Objects the hand of ``name`` may touch at frame f: its contacts there, what it
        carries after f, what it carried into f, ``touch`` of the approach into f and of
        the retreat out of f."""
        out = set(self.contact_partners(f, name))
        out.add((self.frames[f].get("carried") or {}).get(name))
        for m in self.motions_into(f):
            if m["robot"] == name:
                out.add(m.get("carried"))
                if m["phase"] == "approach":
                    out.add(m.get("touch"))
        for m in self.motions_out_of(f):
            if m["robot"] == name and m["phase"] == "retreat":
                out.add(m.get("touch"))
        out.discard(None)
        return out

    def check_limits(self, where: str, name: str, Q: np.ndarray, opening: float) -> None:
        p = self.panda
        for w, q in enumerate(Q):
            at = where if len(Q) == 1 else f"{where} waypoint {w}"
            for j in np.nonzero((q < p.q_lower - LIMIT_TOL) | (q > p.q_upper + LIMIT_TOL))[0]:
                self.fail(f"{at}: {name} {ARM_JOINTS[j]} = {q[j]:.4f} rad outside "
                          f"[{p.q_lower[j]:.4f}, {p.q_upper[j]:.4f}]")
        half = opening / 2.0
        if not -LIMIT_TOL <= half <= p.finger_upper + LIMIT_TOL:
            self.fail(f"{where}: {name} gripper_opening {opening:.4f} m: finger joints at "
                      f"{half:.4f} m outside [0, {p.finger_upper}]")

    def check_torques(self, f: int) -> None:
        fr, label = self.frames[f], self.frame_label(f)
        wrenches = fr.get("ee_wrench_W") or {}
        reported = fr.get("joint_torques") or {}
        for name, arm in self.arms.items():
            q = np.asarray(fr["q"][name], float)
            g, J = _gravity_jacobian(self.panda, arm, self.data[name], q,
                                     float(fr["gripper_opening"][name]))
            w = wrenches.get(name)
            tau = g + (J.T @ np.asarray(w, float) if w is not None else 0.0)
            if w is not None:
                if reported.get(name) is None:
                    self.fail(f"{label}: {name} has ee_wrench_W but no joint_torques")
                else:
                    diff = np.abs(tau - np.asarray(reported[name], float))
                    j = int(np.argmax(diff))
                    if diff[j] > TORQUE_TOL:
                        self.fail(f"{label}: {name} joint_torques[{j}] = "
                                  f"{reported[name][j]:.6f} N m, recomputed g + J^T w = "
                                  f"{tau[j]:.6f} N m (|diff| {diff[j]:.2e})")
            self.check_torque_limits(label, name, tau)

    def check_torque_limits(self, where: str, name: str, tau: np.ndarray) -> None:
        eff = self.panda.effort
        for j in np.nonzero(np.abs(tau) > eff + LIMIT_TOL)[0]:
            self.fail(f"{where}: {name} {ARM_JOINTS[j]} torque {tau[j]:.3f} N m exceeds "
                      f"+-{eff[j]:g} N m")

    def check_chains(self, f: int, tcp: dict) -> None:
        """Every joint of the keyframe's forceful chains from its numbers alone
        (:func:`link_terms`): grasp limit surfaces, patch contacts (unilateral, friction,
        centre of pressure), unilateral supports, friction-cone hulls with their load model
        (:func:`cone_hull_utilisation`), rigid pairs (no limit); a hand's grasp frame is its
        TCP (1 mm, 1 degree); and every listed body is in equilibrium: the wrenches on it
        (``a`` exerts ``w`` on ``b``; reactions on ``a``) plus its weight sum to zero (1e-6
        N, N m)."""
        fr, label = self.frames[f], self.frame_label(f)
        chains = fr.get("chains") or []
        bodies = {b["name"]: b for ch in chains for b in ch.get("bodies", [])}
        total = {n: np.zeros(6) for n in bodies}
        for ch in chains:
            for i, ln in enumerate(ch.get("links", [])):
                where = f"{label}: chain {ch.get('name')} link {i} ({ln.get('model')} " \
                        f"{'->'.join(ln.get('between', []))})"
                X = _pose(ln["X_W"])
                R, p = X[:3, :3], X[:3, 3]
                w = np.asarray(ln["w"], float)
                a, b = ln["between"]
                said: list[str] = []
                for t in link_terms(ln):
                    if not t.ok and t.message not in said:
                        said.append(t.message)
                        self.fail(f"{where}: {t.message}")
                if ln.get("model") == "support":
                    self.check_support(where, f, X, a, b)
                if ln.get("model") == "grasp" and a in tcp:
                    T = tcp[a]
                    dp = float(np.linalg.norm(T[:3, 3] - p))
                    ang = _rot_angle(T[:3, :3], R)
                    if dp > RIDE_POS_TOL or ang > RIDE_ROT_TOL:
                        self.fail(f"{where}: grasp frame is {dp * 1e3:.2f} mm / "
                                  f"{math.degrees(ang):.2f} deg off {a}'s TCP")
                f_W = R @ w[:3]
                w_O = np.concatenate([f_W, R @ w[3:] + np.cross(p, f_W)])  # about W's origin
                if b in total:
                    total[b] += w_O
                if a in total:
                    total[a] -= w_O
        for name, body in bodies.items():
            f_g = np.array([0.0, 0.0, -float(body["mass"]) * GRAVITY])
            total[name] += np.concatenate([f_g, np.cross(np.asarray(body["com_W"]), f_g)])
            err = float(np.max(np.abs(total[name])))
            if err > 1e-6:
                self.fail(f"{label}: {name} is not in equilibrium: the chains' wrenches and "
                          f"its weight leave {np.round(total[name], 6).tolist()}")

    def check_support(self, where: str, f: int, X: np.ndarray, a: str, b: str) -> None:
        """A support link (``a`` carries the load of ``b``) names bodies of the keyframe
        and sits where they touch: its origin on the surface of ``a`` and of ``b`` (1 mm),
        its z axis the inward normal of ``b``'s face there (2 degrees)."""
        p = X[:3, 3]
        for who in (a, b):
            named = [bd for bd in self.frame_bodies[f] if who in (bd.name, bd.owner)
                     or bd.name.startswith(who + "/")]
            if not named:
                self.fail(f"{where}: support names {who!r}, which is no body of the keyframe")
                continue
            d, near = min(((abs(float(_point_sd(_inv(bd.X)[:3, :3] @ p + _inv(bd.X)[:3, 3],
                                                 bd.kind, bd.dims))), bd) for bd in named),
                          key=lambda t: t[0])
            if d > CONTACT_TOL:
                self.fail(f"{where}: the support frame is {d * 1e3:.2f} mm from the surface "
                          f"of {who!r} (nearest body {near.name}; a support link names the "
                          f"body that carries the load, its frame on that body's surface)")
            elif who == b:
                inv = _inv(near.X)
                normals = _inward_normals(inv[:3, :3] @ p + inv[:3, 3], near.kind, near.dims,
                                          CONTACT_TOL)
                if normals and min(_line_angle_signed(X[:3, 2], near.X[:3, :3] @ n)
                                   for n in normals) > ANGLE_TOL:
                    self.fail(f"{where}: the support frame's z axis is not the inward normal "
                              f"of {near.name}'s face")

    def check_contact_geometry(self, f: int, tcp: dict, shapes: dict) -> None:
        fr, label = self.frames[f], self.frame_label(f)
        bodies = {b.name: b for b in self.frame_bodies[f]}
        for c in fr.get("contact_geometry") or []:
            name, kind = c.get("robot"), c.get("kind")
            part = bodies.get(c.get("part"))
            if name not in self.arms or part is None:
                self.fail(f"{label}: {kind} contact names unknown robot {name!r} or part "
                          f"{c.get('part')!r}")
                continue
            T = tcp[name]
            inv = _inv(part.X)
            if kind == "grasp":
                half = float(fr["gripper_opening"][name]) / 2.0
                for side, s in (("left", 1.0), ("right", -1.0)):
                    p_W = T[:3, 3] + s * half * T[:3, 1]
                    d = float(_point_sd(inv[:3, :3] @ p_W + inv[:3, 3], part.kind, part.dims))
                    if abs(d) > CONTACT_TOL:
                        self.fail(f"{label}: grasp {name} {side} pad is {d * 1e3:+.2f} mm from "
                                  f"the surface of {part.name} (|d| <= "
                                  f"{CONTACT_TOL * 1e3:g} mm)")
            elif kind in ("patch", "rigid"):
                self.check_patch(label, c, part, shapes[name], bodies)
            else:
                self.fail(f"{label}: unknown contact kind {kind!r}")

    def check_patch(self, label: str, c: dict, part: _Body, robot: _Shapes,
                    bodies: dict) -> None:
        name = c["robot"]
        X = _pose(c["X_W"])
        inv = _inv(part.X)
        p = inv[:3, :3] @ X[:3, 3] + inv[:3, 3]
        d = float(_point_sd(p, part.kind, part.dims))
        if abs(d) > CONTACT_TOL:
            self.fail(f"{label}: patch {name} on {part.name}: centre is {d * 1e3:+.2f} mm "
                      f"from the surface")
        normals = _inward_normals(p, part.kind, part.dims, CONTACT_TOL)
        if normals:
            ang = min(_line_angle_signed(X[:3, 2], part.X[:3, :3] @ n) for n in normals)
            if ang > ANGLE_TOL:
                self.fail(f"{label}: patch {name} on {part.name}: z axis is "
                          f"{math.degrees(ang):.2f} deg off the face's inward normal")
        by = c.get("by", "hand")
        for toucher in (by if isinstance(by, list) else [by]):
            if toucher == "hand":
                idx = np.nonzero(self.panda.hand)[0]
                d = min(_distance(robot.geoms[i], robot.pose(0, i), part.geometry, part.X)
                        for i in idx)
                who = f"{name}'s hand"
            elif toucher in bodies:
                d = _distance(bodies[toucher].geometry, bodies[toucher].X, part.geometry,
                              part.X)
                who = toucher
            else:
                self.fail(f"{label}: {c['kind']} {name} on {part.name}: unknown toucher "
                          f"{toucher!r}")
                continue
            if abs(d) > CONTACT_TOL:
                self.fail(f"{label}: {c['kind']} {name} on {part.name}: {who} is at signed "
                          f"distance {d * 1e3:+.2f} mm (must touch within "
                          f"{CONTACT_TOL * 1e3:g} mm)")

    # ------------------------------------------------------------------ motions
    def check_motions(self) -> None:
        """Every motion's executed trajectory (``traj``) on the plan's clock: the sequence
        of each arm's motions and the bodies between keyframes, the events' participants,
        each arm's kinematics and dynamics, and collisions at every sample (module
        docstring)."""
        motions = self.plan["motions"]
        n = len(self.actions)
        last = -1
        for i, m in enumerate(motions):
            k = m["after_action"]
            if k < last:
                self.fail(f"motion {i}: after_action {k} after a motion with after_action "
                          f"{last} (motions must run in keyframe order)")
            last = max(last, k)
        self.clock = _Clock.build(self.plan, self)
        self.ctx: dict[int, _MotionContext] = {}
        for k in range(-1, n):
            window = [(i, m) for i, m in enumerate(motions) if m["after_action"] == k]
            self.check_window(k, window)
        self.check_events()
        for name in self.arms:
            self.check_arm_timeline(name)
        for i, m in enumerate(motions):
            if i in self.ctx:
                self.check_motion_dynamics(i, m)
                self.check_motion_collisions(i, m)
        self.check_idle_arms()

    def motion_label(self, i: int) -> str:
        m = self.plan["motions"][i]
        return (f"motion {i} ({m['robot']} {m['phase']} after "
                f"{self.frame_label(m['after_action'] + 1)})")

    def check_window(self, k: int, window: list[tuple[int, dict]]) -> None:
        """The motions after keyframe k in list order: each arm's motions chain from its
        keyframe configuration to the next keyframe's, carried bodies ride and the others
        stay (the plan's sequence, independent of when each motion runs)."""
        f0 = k + 1  # frame index of keyframe k (0 = initial state)
        fr = self.frames[f0]
        q = {n: np.asarray(fr["q"][n], float) for n in self.arms}
        opening = {n: float(fr["gripper_opening"][n]) for n in self.arms}
        bodies = {b.name: b for b in self.frame_bodies[f0]}
        carried_here: dict[str, str] = {}  # body name -> motion label that carried it last
        for i, m in window:
            self.check_motion_sequence(i, m, k, q, opening, bodies, carried_here)
        if f0 + 1 >= len(self.frames):
            return
        nxt, label = self.frames[f0 + 1], self.frame_label(f0 + 1)
        for n in self.arms:
            dq = np.max(np.abs(q[n] - np.asarray(nxt["q"][n], float)))
            if dq > START_TOL:
                self.fail(f"{label}: {n} is at {_fmt_q(nxt['q'][n])} but its motions after "
                          f"{self.frame_label(f0)} end at {_fmt_q(q[n])} (|dq| {dq:.2e} rad)")
        after = {b.name: b for b in self.frame_bodies[f0 + 1]}
        action = self.actions[f0]  # the action of keyframe k + 1
        actuated = {str(x) for x in action.get("args") or []} | {str(action.get("fixture"))}
        for name in sorted(set(bodies) ^ set(after)):
            self.fail(f"{label}: body {name} is not in both {self.frame_label(f0)} and here")
        for name in sorted(set(bodies) & set(after)):
            a, b = bodies[name], after[name]
            if name in carried_here:
                dp = float(np.linalg.norm(a.X[:3, 3] - b.X[:3, 3]))
                da = _rot_angle(a.X[:3, :3], b.X[:3, :3])
                if dp > RIDE_POS_TOL or da > RIDE_ROT_TOL:
                    self.fail(f"{label}: carried body {name} is {dp * 1e3:.2f} mm / "
                              f"{math.degrees(da):.2f} deg from where it rides at the end of "
                              f"{carried_here[name]}")
            elif not _occupancy_equal(a, b, STILL_TOL) and (
                    b.owner is not None or name.split("/")[0] not in actuated):
                self.fail(f"{label}: body {name} moved since {self.frame_label(f0)} without "
                          f"being carried")

    def check_motion_sequence(self, i: int, m: dict, k: int, q: dict, opening: dict,
                              bodies: dict, carried_here: dict) -> None:
        """Motion i (after keyframe k) in the plan's sequence: it starts where its arm is
        (q), its trajectory runs from its first waypoint to its last within the joint
        limits, what it carries agrees with the keyframe, approach / retreat lines are
        straight; then the state advances to its end."""
        name, phase = m["robot"], m["phase"]
        label = self.motion_label(i)
        W = np.asarray(m["q"], float)
        Q = np.asarray(m["traj"]["q"], float)
        op = float(m["gripper_opening"])
        dq0 = float(np.max(np.abs(W[0] - q[name])))
        if dq0 > START_TOL:
            self.fail(f"{label}: starts at {_fmt_q(W[0])}, but {name} is at {_fmt_q(q[name])} "
                      f"(|dq| {dq0:.2e} rad)")
        for end, (a, b) in (("first", (Q[0], W[0])), ("last", (Q[-1], W[-1]))):
            d = float(np.max(np.abs(a - b)))
            if d > START_TOL:
                self.fail(f"{label}: traj's {end} sample {_fmt_q(a)} is not its {end} "
                          f"waypoint {_fmt_q(b)} (|dq| {d:.2e} rad)")
        self.check_limits(label, name, W, op)
        lo, hi = self.panda.q_lower - LIMIT_TOL, self.panda.q_upper + LIMIT_TOL
        for j in np.nonzero(((Q < lo) | (Q > hi)).any(axis=0))[0]:  # every sample
            s = int(np.argmax((Q[:, j] < lo[j]) | (Q[:, j] > hi[j])))
            self.fail(f"{label} trajectory sample {s}: {name} {ARM_JOINTS[j]} = "
                      f"{Q[s, j]:.4f} rad outside [{self.panda.q_lower[j]:.4f}, "
                      f"{self.panda.q_upper[j]:.4f}]")
        obj = m.get("carried")
        kf_carried = (self.frames[k + 1].get("carried") or {}).get(name)
        if "carried" in self.frames[k + 1] and kf_carried != obj:
            self.fail(f"{label}: carries {obj!r} but {self.frame_label(k + 1)} says "
                      f"{name} carries {kf_carried!r}")
        mine = sorted(self.owned_by(bodies.values(), [obj])) if obj else []
        if obj and not mine:
            self.fail(f"{label}: carried object {obj!r} has no bodies")
        straight = phase in ("approach", "retreat")
        touch = m.get("touch") if straight else None
        self.ctx[i] = _MotionContext(k, obj, tuple(mine), touch, straight)
        if straight:
            Qs, tt = self.clock.dense(i, Q, self.step)
            _, T_tcp = _forward(self.panda, self.arms[name], self.data[name], Qs, op)
            # the keyframe this segment enters (approach) or leaves (retreat)
            f = k + 2 if phase == "approach" else k + 1
            self.check_straight(label, _Scope(label, True, motion=i, times=tt * self.clock.dt),
                                T_tcp,
                                self.tool_axes(f, name))
        _, T_end = _forward(self.panda, self.arms[name], self.data[name],
                            np.stack([W[0], W[-1]]), op)
        q[name] = W[-1]
        opening[name] = op
        for n in mine:
            bodies[n] = _moved(bodies[n], T_end[1] @ _inv(T_end[0]) @ bodies[n].X)
            carried_here[n] = label

    # ------------------------------------------------------------------ events
    def participants(self, k: int) -> set[str]:
        """Robots that take part in action k and must stand at its keyframe, at rest, when
        it happens: the acting robot, every robot in a contact of keyframe k, and every
        robot carrying something into or out of it."""
        fr = self.frames[k + 1]
        out = {self.actions[k].get("robot")}
        out |= {x for c in fr.get("contacts") or [] for x in c}
        out |= set((fr.get("carried") or {}).keys())
        out |= set((self.frames[k].get("carried") or {}).keys())
        return out & set(self.arms)

    def check_events(self) -> None:
        """Actions happen in order; at action k every participant is at keyframe k's
        configuration, at rest, its motions before keyframe k over and those after it not
        begun; ``execution_time_s`` is the makespan."""
        ck = self.clock
        prev = 0
        for k, step in enumerate(ck.event_step):
            label = self.frame_label(k + 1)
            if step < prev:
                self.fail(f"{label}: t_s {step * ck.dt:.3f} s before the previous action's "
                          f"{prev * ck.dt:.3f} s")
            prev = max(prev, step)
            for r in sorted(self.participants(k)):
                q_kf = np.asarray(self.frames[k + 1]["q"][r], float)
                n = min(step, ck.n_steps)
                dq = float(np.max(np.abs(ck.Q[r][n] - q_kf)))
                v = float(np.max(np.abs(ck.Qd[r][n])))
                if dq > START_TOL or v > 1e-9:
                    self.fail(f"{label} at t = {step * ck.dt:.3f} s: {r} takes part but is at "
                              f"{_fmt_q(ck.Q[r][n])} (|dq| {dq:.2e} rad from the keyframe) "
                              f"moving at {v:.3g} rad/s")
                for i, m in enumerate(self.plan["motions"]):
                    if m["robot"] != r or i not in ck.start:
                        continue
                    a, b = ck.start[i], ck.start[i] + ck.steps[i]
                    if m["after_action"] < k and b > step:
                        self.fail(f"{self.motion_label(i)}: ends at t = {b * ck.dt:.3f} s, "
                                  f"after {label} at {step * ck.dt:.3f} s that {r} takes "
                                  "part in")
                    if m["after_action"] >= k and a < step:
                        self.fail(f"{self.motion_label(i)}: starts at t = {a * ck.dt:.3f} s, "
                                  f"before {label} at {step * ck.dt:.3f} s that {r} takes "
                                  "part in")
        got = self.plan.get("execution_time_s")
        span = ck.n_steps * ck.dt
        if got is None or abs(float(got) - span) > TIME_TOL:
            self.fail(f"plan: execution_time_s {got} != the makespan {span:.6f} s (the last "
                      "motion's or action's end)")

    # ----------------------------------------------------------- kinematics, dynamics
    def check_arm_timeline(self, name: str) -> None:
        """One arm over the whole plan (standing still between its motions): joint speeds
        ``qd`` and finite differences of the samples against the limits -- velocity
        ``|dq|/dt``, acceleration ``|d qd|/dt`` and ``|d^2 q|/dt^2``, jerk ``|d^2 qd|/dt^2``
        and ``|d^3 q|/dt^3`` (each a weighted mean of the true derivative over its
        stencil, so within the limit when the trajectory is) -- and ``qd`` consistent with
        ``q`` (``|dq - dt (qd_k + qd_k+1)/2| <= a_max dt^2 / 4``, the trapezoid rule's
        error bound for an acceleration within a_max)."""
        ck = self.clock
        Q, Qd, dt = ck.Q[name], ck.Qd[name], ck.dt
        if len(Q) < 2:
            return
        v, a, j = self.panda.velocity, np.array(FRANKA_ACC_MAX), np.array(FRANKA_JERK_MAX)
        dQ = np.diff(Q, axis=0)
        checks = [
            ("speed qd", np.abs(Qd), v, "rad/s", 0),
            ("speed |dq|/dt", np.abs(dQ) / dt, v, "rad/s", 0),
            ("acceleration |d qd|/dt", np.abs(np.diff(Qd, axis=0)) / dt, a, "rad/s^2", 0),
            ("acceleration |d^2 q|/dt^2", np.abs(np.diff(Q, 2, axis=0)) / dt ** 2, a,
             "rad/s^2", 1),
            ("jerk |d^2 qd|/dt^2", np.abs(np.diff(Qd, 2, axis=0)) / dt ** 2, j, "rad/s^3", 1),
            ("jerk |d^3 q|/dt^3", np.abs(np.diff(Q, 3, axis=0)) / dt ** 3, j, "rad/s^3", 1),
            ("qd inconsistent with q: |dq - dt (qd + qd')/2|",
             np.abs(dQ - 0.5 * dt * (Qd[1:] + Qd[:-1])), a * dt * dt / 4.0, "rad", 0),
        ]
        for what, x, lim, unit, shift in checks:
            if not len(x):
                continue
            over = x > lim * (1.0 + FD_REL_TOL) + FD_ABS_TOL
            for jt in np.nonzero(over.any(axis=0))[0]:
                s = int(np.argmax(x[:, jt]))
                n = s + shift
                self.fail(f"{name} at t = {n * dt:.3f} s ({ck.where(name, n)}): "
                          f"{ARM_JOINTS[jt]} {what} {x[s, jt]:.4g} {unit} > {lim[jt]:.4g} "
                          f"{unit}")
                i = ck.motion_at(name, n)
                if i is not None:
                    self.fault_times.append((i, n * dt))

    def check_motion_dynamics(self, i: int, m: dict) -> None:
        """Joint torques ``tau = RNEA(q, qd, qdd)`` at every sample of motion i (qdd the
        central difference of the samples' ``qd``, one-sided at the motion's ends), the
        carried payload a point mass at its centre of mass on the hand; and the payload's
        grasp limit surface (DESIGN 3(a))
        with the wrench the hand exerts on it, ``f = m (a_c - g)``, ``tau = (p_c - p_T) x
        f`` about the TCP, ``a_c`` the second difference of the centre of mass positions."""
        ck = self.clock
        name = m["robot"]
        arm = self.arms[name]
        a, b = ck.start[i], ck.start[i] + ck.steps[i]
        Q, Qd = ck.Q[name], ck.Qd[name]
        rng = np.arange(a, b + 1)
        # central differences inside the motion, one-sided at its ends (what it carries is
        # on the hand from its first sample to its last only)
        nxt, prv = np.minimum(rng + 1, b), np.maximum(rng - 1, a)
        Qdd = (Qd[nxt] - Qd[prv]) / np.maximum(nxt - prv, 1)[:, None] / ck.dt
        op = float(m["gripper_opening"])
        pl = m.get("payload")
        model = arm.model
        if pl is not None:
            model = pin.Model(model)
            X_JC = arm.tcp_X_J.copy()
            X_JC[:3, 3] = arm.tcp_X_J[:3, :3] @ np.asarray(pl["com_T"], float) + \
                arm.tcp_X_J[:3, 3]
            model.inertias[arm.tcp_joint] = model.inertias[arm.tcp_joint] + pin.Inertia(
                float(pl["mass"]), X_JC[:3, 3], np.zeros((3, 3)))
        data = model.createData()
        p = self.panda
        S = len(rng)
        qf = np.repeat(_full_q(p, Q[a], op)[None], S, axis=0)
        vf, af = np.zeros((S, model.nv)), np.zeros((S, model.nv))
        qf[:, p.arm_q], vf[:, p.arm_q], af[:, p.arm_q] = Q[rng], Qd[rng], Qdd
        tau = np.array([pin.rnea(model, data, x, v, w) for x, v, w in zip(
            qf, vf, af, strict=True)])[:, p.arm_q]
        eff = p.effort
        s_w, jt = np.unravel_index(np.argmax(np.abs(tau) / eff), tau.shape)
        n, tau = int(rng[s_w]), float(tau[s_w, jt])
        label = self.motion_label(i)
        if abs(tau) > eff[jt] + LIMIT_TOL:
            self.fail(f"{label} at t = {n * ck.dt:.3f} s: {name} {ARM_JOINTS[jt]} torque "
                      f"{tau:.3f} N m exceeds +-{eff[jt]:g} N m (RNEA"
                      + (f", carrying {pl.get('object')})" if pl else ")"))
            self.fault_times.append((i, n * ck.dt))
        if pl is not None:
            self.check_payload(label, i, pl, arm, Q[a:b + 1], op, a, rng)

    def check_payload(self, label: str, i: int, pl: dict, arm: _Arm, Q: np.ndarray,
                      opening: float, first: int, rng: np.ndarray) -> None:
        """The grasp limit surface under the wrench the hand exerts on the payload (a point
        mass ``mass`` at ``com_T`` in the TCP frame): ``f = m (a_c - g)`` with ``a_c`` the
        second difference of the centre of mass positions over the motion's samples ``Q``
        (from step ``first``; at its first and last sample the one-sided stencil of the
        next / previous: every value a weighted mean of the acceleration while it is
        carried)."""
        mass, com = float(pl["mass"]), np.asarray(pl["com_T"], float)
        N, mu = float(pl["grip_N"]), float(pl["mu"])
        r, c = float(pl["pad_radius"]), float(pl["c"])
        axis, R_round = pl.get("round_axis"), pl.get("round_radius")
        if axis not in (None, "x", "z") or (axis is not None and R_round is None) or \
                min(N, mu, r, c) <= 0:
            self.fail(f"{label}: payload parameters invalid ({pl})")
            return
        ck = self.clock
        _, T_tcp = _forward(self.panda, arm, self.data[arm.name], Q, opening)
        P = T_tcp[:, :3, 3] + np.einsum("sij,j->si", T_tcp[:, :3, :3], com)
        A = np.zeros_like(P)
        if len(P) >= 3:
            A[1:-1] = (P[2:] - 2.0 * P[1:-1] + P[:-2]) / ck.dt ** 2
            A[0], A[-1] = A[1], A[-2]
        worst_u, worst_n = -np.inf, 0
        g = np.array([0.0, 0.0, -GRAVITY])
        sel = rng - first
        F = mass * np.einsum("sji,sj->si", T_tcp[sel, :3, :3], A[sel] - g)  # TCP frame
        Wr = np.concatenate([F, np.cross(np.broadcast_to(com, F.shape), F)], axis=1)
        for n, w in zip(rng, Wr, strict=True):
            u = grasp_utilisation(w, grip_N=N, mu=mu, pad_radius=r, c=c, round_axis=axis,
                                  round_radius=None if R_round is None else float(R_round),
                                  pad_gap=opening)
            if u > worst_u:
                worst_u, worst_n = u, int(n)
        if worst_u > 1.0 + SURFACE_TOL:
            self.fail(f"{label} at t = {worst_n * ck.dt:.3f} s: payload {pl.get('object')} "
                      f"grasp limit surface utilisation {worst_u:.4f} > 1 (weight and inertia)")
            self.fault_times.append((i, worst_n * ck.dt))

    # ------------------------------------------------------------------ collisions
    def state_bodies(self, k: int) -> tuple[list[_Body], dict[str, tuple[list[_Body], list]]]:
        """The world in state k (after keyframe k, before k + 1; k = -1: the initial
        state): the bodies standing still, and per robot the bodies it carries with their
        poses in its TCP frame at keyframe k."""
        f = k + 1
        bodies = self.frame_bodies[f]
        carried = (self.frames[f].get("carried") or {}) if k >= 0 else {}
        riding: dict[str, tuple[list[_Body], list]] = {}
        taken: set[str] = set()
        for r, obj in carried.items():
            if r not in self.arms:
                continue
            mine = [b for b in bodies if b.name in self.owned_by(bodies, [obj])]
            q = np.asarray(self.frames[f]["q"][r], float)
            op = float(self.frames[f]["gripper_opening"][r])
            _, T = _forward(self.panda, self.arms[r], self.data[r], q[None], op)
            riding[r] = (mine, [_inv(T[0]) @ b.X for b in mine])
            taken |= {b.name for b in mine}
        return [b for b in bodies if b.name not in taken], riding

    def check_motion_collisions(self, i: int, m: dict) -> None:
        """Motion i's arm (and what it carries) at every sample of its trajectory, and
        between samples every ``step_rad`` (joint space, linear between samples), against
        the world of the state it is in at that time: the bodies standing still, the other
        arms where they are at that time (linear between their samples) and what they
        carry; itself. A sample at an action's time is checked in the states before and
        after it."""
        ck = self.clock
        ctx = self.ctx[i]
        name = m["robot"]
        arm = self.arms[name]
        op = float(m["gripper_opening"])
        Q = np.asarray(m["traj"]["q"], float)
        Qs, tt = ck.dense(i, Q, self.step)
        self.n_samples += len(Qs)
        T_all, Ttcp_all = _forward(self.panda, arm, self.data[name], Qs, op)
        part = {k: name in self.participants(k) for k in range(len(self.actions))}
        for k, idx in ck.states(tt, m["after_action"], part.__getitem__):
            self.check_in_state(i, m, ctx, k, idx, Qs[idx], tt[idx], T_all[idx],
                                Ttcp_all[idx], op)

    def check_in_state(self, i, m, ctx, k, idx, Qs, tt, T, T_tcp, op) -> None:
        ck = self.clock
        name = m["robot"]
        arm = self.arms[name]
        G = len(self.panda.geoms)
        static, riding = self.state_bodies(k)
        moving = _robot_shapes(self.panda, arm, T)
        scope = _Scope(self.motion_label(i) + (f" [state after {self.frame_label(k + 1)}]"
                                                if k != m["after_action"] else ""),
                       True, motion=i, times=tt * ck.dt)
        touch = ctx.touch
        blocks = [
            _block(moving, _body_shapes(static),
                   self.robot_body_thresholds(name, static, self.owned_by(static, [touch])),
                   True),
            self.self_block(moving),
        ]
        partner = [None, None]  # the other robot of each block (None: the static world)
        mine, X_TB = riding.get(name, ([], []))
        carried = None
        if mine:
            T_car = np.einsum("sij,cjk->scik", T_tcp, np.array(X_TB).reshape(-1, 4, 4))
            carried = _body_shapes(mine, T_car, " (carried)")
            thr = np.full((G, len(mine)), -PENETRATION_TOL)
            thr[self.panda.hand] = -TOUCH_TOL
            blocks.append(_block(moving, carried, thr, False))
            obj = (self.frames[k + 1].get("carried") or {}).get(name)
            rests = self.owned_by(static, self.contact_partners(k + 1, obj)
                                  | self.contact_partners(k + 2, obj) | {touch})
            thr = np.full((len(mine), len(static)), -PENETRATION_TOL)
            for j, b in enumerate(static):
                if b.owner == obj:
                    thr[:, j] = np.nan
                elif ctx.straight and (b.owner is None or b.name in rests):
                    thr[:, j] = -TOUCH_TOL
            blocks.append(_block(carried, _body_shapes(static), thr, False))
            partner += [None, None]
        for other, oarm in self.arms.items():
            if other == name:
                continue
            Qo, op_o = ck.q_at(other, tt), ck.opening_at(other, tt)
            if np.ptp(Qo, axis=0).max() == 0.0 and np.ptp(op_o) == 0.0:
                Qo, op_o = Qo[:1], op_o[:1]  # standing still: one configuration
            To, To_tcp = _forward(self.panda, oarm, self.data[other], Qo, op_o)
            oshapes = _robot_shapes(self.panda, oarm, To)
            blocks.append(self.robot_robot_block(moving, oshapes))
            partner.append(other)
            o_mine, o_X = riding.get(other, ([], []))
            if o_mine:
                To_car = np.einsum("sij,cjk->scik", To_tcp, np.array(o_X).reshape(-1, 4, 4))
                ocar = _body_shapes(o_mine, To_car, " (carried)")
                oobj = (self.frames[k + 1].get("carried") or {}).get(other)
                thr = np.full((G, len(o_mine)), -PENETRATION_TOL)
                if oobj in self.contact_partners(k + 1, name) | self.contact_partners(
                        k + 2, name):
                    thr[self.panda.hand] = -TOUCH_TOL
                blocks.append(_block(moving, ocar, thr, False))
                partner.append(other)
                if carried is not None:
                    blocks.append(_block(carried, ocar, np.full(
                        (len(mine), len(o_mine)), -PENETRATION_TOL), False))
                    partner.append(other)
            if carried is not None:
                thr = np.full((G, len(mine)), -PENETRATION_TOL)
                if (self.frames[k + 1].get("carried") or {}).get(name) in \
                        self.contact_partners(k + 1, other):
                    thr[self.panda.hand] = -TOUCH_TOL
                blocks.append(_block(oshapes, carried, thr, False))
                partner.append(other)
        bad = self.run_blocks(blocks, scope)
        for b, samples in bad:
            for s in samples:
                t = float(tt[s]) * ck.dt
                self.fault_times.append((i, t))
                if partner[b] is not None:
                    for j in ck.conflicting(i, partner[b], float(tt[s])):
                        self.conflicts.add((min(i, j), max(i, j)))

    def check_idle_arms(self) -> None:
        """An arm standing still away from its keyframe configuration when an action
        changes the world (a vise closing, a body placed) is checked against the world
        after the action (and what it carries, against the bodies)."""
        ck = self.clock
        for k, step in enumerate(ck.event_step):
            n = min(step, ck.n_steps)
            static, riding = self.state_bodies(k)
            for name, arm in self.arms.items():
                if ck.moving(name, n):
                    continue
                q = ck.Q[name][n]
                q_kf = np.asarray(self.frames[k + 1]["q"][name], float)
                if np.max(np.abs(q - q_kf)) <= START_TOL:
                    continue  # the keyframe's own check
                op = float(ck.opening_at(name, np.array([float(n)]))[0])
                T, T_tcp = _forward(self.panda, arm, self.data[name], q[None], op)
                shapes = _robot_shapes(self.panda, arm, T)
                blocks = [_block(shapes, _body_shapes(static),
                                 self.robot_body_thresholds(name, static, set()), True)]
                mine, X_TB = riding.get(name, ([], []))
                if mine:
                    T_car = np.einsum("sij,cjk->scik", T_tcp, np.array(X_TB).reshape(-1, 4, 4))
                    blocks.append(_block(_body_shapes(mine, T_car, " (carried)"),
                                         _body_shapes(static),
                                         np.full((len(mine), len(static)), -PENETRATION_TOL),
                                         False))
                label = f"{name} standing at t = {n * ck.dt:.3f} s in {self.frame_label(k + 1)}"
                self.run_blocks(blocks, _Scope(label, True))

    def tool_axes(self, f: int, name: str) -> list[np.ndarray]:
        """The axes of the contact frames of ``name``'s tool contacts (patch or rigid
        jaw, ``by`` a tool body) at frame f: a tool may be pressed along its patch normal
        or slid onto a part along its jaw's axes."""
        if not 0 <= f < len(self.frames):
            return []
        out = []
        for c in self.frames[f].get("contact_geometry") or []:
            by = c.get("by")
            if c.get("robot") == name and c.get("kind") in ("patch", "rigid") and \
                    by not in (None, "hand"):
                R = _pose(c["X_W"])[:3, :3]
                out.extend(R[:, j] for j in range(3))
        return out

    def check_straight(self, label: str, scope: _Scope, T_tcp: np.ndarray,
                       tool_axes: Sequence[np.ndarray] = ()) -> None:
        """A straight TCP line of at least 50 mm with a fixed orientation, along the TCP's
        z axis, the world's z axis or an axis of the tool contact it makes or breaks."""
        p0, p1 = T_tcp[0, :3, 3], T_tcp[-1, :3, 3]
        axis = p1 - p0
        length = float(np.linalg.norm(axis))
        if length < LINE_MIN:
            self.fail(f"{label}: TCP line is {length * 1e3:.1f} mm long (>= 50 mm)")
        else:
            a_tcp = _line_angle(axis, T_tcp[0, :3, 2])
            a_world = _line_angle(axis, np.array([0.0, 0.0, 1.0]))
            a_tool = min((_line_angle(axis, a) for a in tool_axes), default=np.pi)
            if min(a_tcp, a_world, a_tool) > ANGLE_TOL:
                self.fail(f"{label}: TCP line is {math.degrees(a_tcp):.2f} deg off the TCP z "
                          f"axis, {math.degrees(a_world):.2f} deg off the world z axis"
                          + (f" and {math.degrees(a_tool):.2f} deg off the tool contact's "
                             "axes" if tool_axes else ""))
        P = T_tcp[:, :3, 3]
        u = np.clip((P - p0) @ axis / max(length ** 2, 1e-300), 0.0, 1.0)
        dev = np.linalg.norm(P - (p0 + u[:, None] * axis), axis=1)
        s = int(np.argmax(dev))
        if dev[s] > LINE_TOL:
            self.fail(f"{scope.at(s)}: TCP is {dev[s] * 1e3:.2f} mm off the straight line "
                      f"(<= {LINE_TOL * 1e3:g} mm)")
            self.line_fault(scope, s)
        R0 = T_tcp[0, :3, :3]
        ang = np.array([_rot_angle(R0, T_tcp[s, :3, :3]) for s in range(len(T_tcp))])
        s = int(np.argmax(ang))
        if ang[s] > ANGLE_TOL:
            self.fail(f"{scope.at(s)}: TCP orientation {math.degrees(ang[s]):.2f} deg off the "
                      f"first waypoint's (<= 2 deg)")
            self.line_fault(scope, s)

    def line_fault(self, scope: _Scope, s: int) -> None:
        if scope.motion is not None and scope.times is not None:
            self.fault_times.append((scope.motion, float(scope.times[s])))


@dataclass(frozen=True)
class _MotionContext:
    """What the plan's sequence says about motion i: its window (after keyframe k), the
    object it carries and that object's bodies, ``touch`` of an approach / retreat."""

    window: int
    carried: str | None
    mine: tuple[str, ...]
    touch: str | None
    straight: bool


class _Clock:
    """The plan's clock: every trajectory sampled at one step ``dt``, motion i running
    from step ``start[i]`` for ``steps[i]`` steps, action k at ``event_step[k]``; each
    arm's joints ``Q[r]``, ``Qd[r]`` (n_steps + 1, 7) and gripper opening at every step (an
    arm stands still between its motions). Sequence violations found while building it
    (an arm's motions overlapping in time, out of list order) go to the run."""

    def __init__(self, dt: float, n_steps: int, event_step: list[int], start: dict,
                 steps: dict, Q: dict, Qd: dict, opening: dict, spans: dict):
        self.dt, self.n_steps, self.event_step = dt, n_steps, event_step
        self.start, self.steps, self.Q, self.Qd, self.opening = start, steps, Q, Qd, opening
        self.spans = spans  # robot -> [(start, end, motion index)] in time order

    @staticmethod
    def build(plan: dict, run: _Run) -> _Clock:
        motions = plan["motions"]
        dt = float(motions[0]["traj"]["dt"]) if motions else 0.01
        start = {i: int(round(float(m["t0_s"]) / dt)) for i, m in enumerate(motions)}
        steps = {i: len(m["traj"]["q"]) - 1 for i, m in enumerate(motions)}
        event_step = [int(round(float(a["t_s"]) / dt)) for a in plan["actions"]]
        n_steps = max([start[i] + steps[i] for i in start] + event_step + [0])
        Q, Qd, opening, spans = {}, {}, {}, {}
        for name in run.arms:
            q0 = np.asarray(plan["initial"]["q"][name], float)
            Qr = np.repeat(q0[None], n_steps + 1, axis=0)
            Qdr = np.zeros_like(Qr)
            opr = np.full(n_steps + 1, float(plan["initial"]["gripper_opening"][name]))
            end_prev, last_i = -1, None
            mine = [(i, m) for i, m in enumerate(motions) if m["robot"] == name]
            spans[name] = []
            for i, m in mine:
                a, b = start[i], start[i] + steps[i]
                if a < end_prev:
                    run.fail(f"{run.motion_label(i)}: starts at t = {a * dt:.3f} s, before "
                             f"{name}'s previous motion ({last_i}) ends at "
                             f"{end_prev * dt:.3f} s")
                qi = np.asarray(m["traj"]["q"], float)
                qdi = np.asarray(m["traj"]["qd"], float)
                if a == end_prev:  # continues without a stop: same joints, same speeds
                    dv = float(np.max(np.abs(Qdr[a] - qdi[0])))
                    if dv > 1e-9:
                        run.fail(f"{run.motion_label(i)}: starts at t = {a * dt:.3f} s with "
                                 f"speeds {_fmt_q(qdi[0])}, motion {last_i} ends with "
                                 f"{_fmt_q(Qdr[a])}")
                Qr[a:b + 1], Qdr[a:b + 1] = qi, qdi
                Qr[b + 1:] = qi[-1]
                Qdr[b + 1:] = 0.0
                spans[name].append((a, b, i))
                end_prev, last_i = max(end_prev, b), i
            # gripper: an action it takes part in sets the keyframe's opening from then
            # on; a motion's opening holds at its samples and after it, until the next
            # action or motion
            ev = [(event_step[k], float(a["keyframe"]["gripper_opening"][name]))
                  for k, a in enumerate(plan["actions"]) if name in run.participants(k)]
            for e, op in ev:
                opr[e:] = op
            for a, b, i in spans[name]:
                op = float(motions[i]["gripper_opening"])
                opr[a:b + 1] = op
                nxt = [e for e, _ in ev if e >= b] + [s for s, _, _ in spans[name] if s > b]
                opr[b + 1:min(nxt + [n_steps + 1])] = op
            Q[name], Qd[name], opening[name] = Qr, Qdr, opr
        return _Clock(dt, n_steps, event_step, start, steps, Q, Qd, opening, spans)

    def dense(self, i: int, Q: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
        """Motion i's samples ``Q`` and, between consecutive ones, points every ``step``
        [rad] (infinity norm, linear in joint space); with their times in steps."""
        Qs, seg, frac = _densify(Q, step)
        return Qs, self.start[i] + seg + frac

    def states(self, tt: np.ndarray, window: int, takes_part
               ) -> list[tuple[int, np.ndarray]]:
        """The samples at times ``tt`` [steps] grouped by the state they are in (k: after
        action k, -1 before the first). A sample at the very time of action k is in the
        states before and after it -- unless the arm takes part in action k
        (``takes_part(k)``): it then stands at its keyframe (checked as such), and the
        sample is in the state on the motion's side of the action (after it for a motion
        of ``window`` >= k, before it otherwise)."""
        ev = np.asarray(self.event_step, float)
        k_of = np.searchsorted(ev, tt + 1e-9, side="right") - 1
        groups = {int(k): set(np.nonzero(k_of == k)[0].tolist()) for k in np.unique(k_of)}
        for k in range(len(ev)):
            at = np.nonzero(np.abs(tt - ev[k]) < 1e-9)[0]
            if not len(at):
                continue
            if takes_part(k):
                for kk in (k, k - 1):
                    groups.get(kk, set()).difference_update(at.tolist())
                groups.setdefault(k if window >= k else k - 1, set()).update(at.tolist())
            else:
                groups.setdefault(k - 1, set()).update(at.tolist())
        return [(k, np.array(sorted(v), int)) for k, v in sorted(groups.items()) if v]

    def q_at(self, robot: str, tt: np.ndarray) -> np.ndarray:
        """Joints of ``robot`` at times ``tt`` [steps] (linear between samples)."""
        Q = self.Q[robot]
        n0 = np.clip(np.floor(tt).astype(int), 0, self.n_steps)
        n1 = np.minimum(n0 + 1, self.n_steps)
        f = np.clip(tt - n0, 0.0, 1.0)[:, None]
        return (1.0 - f) * Q[n0] + f * Q[n1]

    def opening_at(self, robot: str, tt: np.ndarray) -> np.ndarray:
        return self.opening[robot][np.clip(np.rint(tt).astype(int), 0, self.n_steps)]

    def moving(self, robot: str, n: int) -> bool:
        return any(a <= n <= b for a, b, _ in self.spans[robot])

    def motion_at(self, robot: str, n: int) -> int | None:
        return next((i for a, b, i in self.spans[robot] if a <= n <= b), None)

    def where(self, robot: str, n: int) -> str:
        i = self.motion_at(robot, n)
        return "standing" if i is None else f"motion {i}"

    def conflicting(self, i: int, robot: str, t: float) -> list[int]:
        """Motions of ``robot`` whose timing at time t [steps] disagrees with the plan's
        sequence relative to motion i: running at t, done by t though after i in the
        list, or not begun by t though before i."""
        out = []
        for a, b, j in self.spans[robot]:
            if a <= t <= b or (b < t and j > i) or (a > t and j < i):
                out.append(j)
        return out


def _line_angle_signed(u: np.ndarray, v: np.ndarray) -> float:
    """Angle [rad] between two directions (sign matters)."""
    c = float(u @ v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.acos(max(-1.0, min(1.0, c)))


def _fmt_q(q) -> str:
    return "[" + ", ".join(f"{float(v):.3f}" for v in q) + "]"


def _densify(W: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples of the joint-space polyline W (n, 7) at steps <= ``step`` (infinity norm),
    both ends of every segment included; returns samples, segment index, fraction."""
    W = np.asarray(W, float)
    if len(W) < 2:
        return W.copy(), np.zeros(len(W), int), np.zeros(len(W))
    D = np.diff(W, axis=0)
    n = np.maximum(1, np.ceil(np.max(np.abs(D), axis=1) / step - 1e-9).astype(int))
    seg = np.repeat(np.arange(len(D)), n)
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    frac = (np.arange(len(seg)) - np.repeat(start, n) + 1) / np.repeat(n, n)
    Q = W[seg] + frac[:, None] * D[seg]
    return (np.concatenate([W[:1], Q]), np.concatenate([[0], seg]),
            np.concatenate([[0.0], frac]))


# ----------------------------------------------------------------------- validation


def _require(cond: bool, msg: str) -> None:
    if not cond:
        raise PlanFormatError(msg)


def _vec(x, n: int) -> bool:
    return isinstance(x, list) and len(x) == n and all(
        isinstance(v, (int, float)) and math.isfinite(v) for v in x)


def _validate(plan: dict) -> None:
    """Raise PlanFormatError unless ``plan`` is a structurally complete solved plan@3."""
    _require(isinstance(plan, dict), "not a JSON object")
    _require(plan.get("format") != PLAN_FORMAT_V2,
             f"format is {PLAN_FORMAT_V2!r}: its motions are rest-to-rest polylines without "
             f"the executed trajectories this checker verifies; plan it again to get a "
             f"{PLAN_FORMAT!r} plan (docs/plan_format.md)")
    _require(plan.get("format") == PLAN_FORMAT,
             f"format is {plan.get('format')!r}, expected {PLAN_FORMAT!r}")
    _require(plan.get("status") == "solved",
             f"status is {plan.get('status')!r} ({plan.get('reason', '')}), not a solved plan")
    robots = (plan.get("scene") or {}).get("robots")
    _require(isinstance(robots, list) and robots, "scene.robots missing or empty")
    names = []
    for r in robots:
        _require(isinstance(r, dict) and isinstance(r.get("name"), str),
                 "scene.robots[] needs a name")
        _require(r.get("model", "panda") == "panda", f"robot {r['name']!r}: model not panda")
        _require(_vec(r.get("X_W_base"), 7), f"robot {r['name']!r}: X_W_base is not a pose")
        names.append(r["name"])
    _require(len(set(names)) == len(names), "duplicate robot names")
    _require(isinstance(plan.get("actions"), list), "actions missing")
    _require(isinstance(plan.get("motions"), list), "motions missing")
    frames = [("initial", plan.get("initial"))] + [
        (f"actions[{i}].keyframe", a.get("keyframe") if isinstance(a, dict) else None)
        for i, a in enumerate(plan["actions"])]
    for where, fr in frames:
        _require(isinstance(fr, dict), f"{where} missing")
        for key in ("q", "gripper_opening"):
            _require(isinstance(fr.get(key), dict), f"{where}.{key} missing")
        for n in names:
            _require(_vec(fr["q"].get(n), 7), f"{where}.q[{n!r}] is not 7 numbers")
            _require(isinstance(fr["gripper_opening"].get(n), (int, float)),
                     f"{where}.gripper_opening[{n!r}] missing")
        _require(isinstance(fr.get("bodies"), list), f"{where}.bodies missing")
        for b in fr["bodies"]:
            _require(isinstance(b, dict) and isinstance(b.get("name"), str),
                     f"{where}: body without a name")
            _require(b.get("shape") in _DIMS, f"{where}: body {b['name']}: bad shape")
            _require(_vec(b.get("dims"), _DIMS[b["shape"]]), f"{where}: body {b['name']}: dims")
            _require(_vec(b.get("X_W"), 7), f"{where}: body {b['name']}: X_W is not a pose")
        _validate_keyframe_extras(where, fr, names)
    for i, a in enumerate(plan["actions"]):
        _require(isinstance(a.get("name"), str), f"actions[{i}].name missing")
        _require(isinstance(a.get("args") or [], list), f"actions[{i}].args is not a list")
        t = a.get("t_s")
        _require(isinstance(t, (int, float)) and math.isfinite(t) and t >= 0,
                 f"actions[{i}].t_s (the action's time on the plan clock) is {t!r}, not a "
                 "number >= 0")
    _require(isinstance(plan.get("execution_time_s"), (int, float)),
             "execution_time_s missing")
    for i, m in enumerate(plan["motions"]):
        _require(isinstance(m, dict), f"motions[{i}] is not an object")
        _require(m.get("robot") in names, f"motions[{i}].robot {m.get('robot')!r} unknown")
        k = m.get("after_action")
        _require(isinstance(k, int) and -1 <= k < len(plan["actions"]),
                 f"motions[{i}].after_action {k!r} out of range")
        _require(isinstance(m.get("q"), list) and m["q"] and all(_vec(q, 7) for q in m["q"]),
                 f"motions[{i}].q is not a list of 7-vectors")
        _validate_traj(i, m, plan["motions"][0].get("traj"))
        _require(isinstance(m.get("gripper_opening"), (int, float)),
                 f"motions[{i}].gripper_opening missing")
        _require(m.get("phase") in ("transit", "approach", "retreat", "transfer"),
                 f"motions[{i}].phase {m.get('phase')!r} unknown")
        for key in ("carried", "touch"):
            _require(m.get(key) is None or isinstance(m[key], str), f"motions[{i}].{key}")
        pl = m.get("payload")
        if pl is not None:
            _require(isinstance(pl, dict) and _vec(pl.get("com_T"), 3) and all(
                isinstance(pl.get(k), (int, float)) for k in
                ("mass", "grip_N", "mu", "pad_radius", "c")), f"motions[{i}].payload incomplete")


def _validate_traj(i: int, m: dict, first: dict | None) -> None:
    """``motions[i].t0_s`` and ``.traj`` (``dt``, ``q``, ``qd``): one step for the whole
    plan, at most MAX_DT; start and duration on that clock."""
    tr = m.get("traj")
    _require(isinstance(tr, dict), f"motions[{i}].traj (the executed trajectory) missing")
    dt = tr.get("dt")
    _require(isinstance(dt, (int, float)) and 0 < dt <= MAX_DT + 1e-12,
             f"motions[{i}].traj.dt {dt!r} is not a step in (0, {MAX_DT}] s")
    _require(dt == first.get("dt"), f"motions[{i}].traj.dt {dt} differs from motions[0]'s "
             f"{first.get('dt')} (one clock for the whole plan)")
    q, qd = tr.get("q"), tr.get("qd")
    _require(isinstance(q, list) and q and all(_vec(x, 7) for x in q),
             f"motions[{i}].traj.q is not a list of 7-vectors")
    _require(isinstance(qd, list) and len(qd) == len(q) and all(_vec(x, 7) for x in qd),
             f"motions[{i}].traj.qd is not a list of 7-vectors as long as traj.q")
    t0 = m.get("t0_s")
    _require(isinstance(t0, (int, float)) and t0 >= 0 and abs(t0 / dt - round(t0 / dt))
             < 1e-6, f"motions[{i}].t0_s {t0!r} is not a whole number of steps >= 0")
    d = m.get("duration_s")
    _require(isinstance(d, (int, float)) and abs(d - (len(q) - 1) * dt) <= TIME_TOL,
             f"motions[{i}].duration_s {d!r} != (len(traj.q) - 1) * dt = "
             f"{(len(q) - 1) * dt:.6f} s")


def _validate_keyframe_extras(where: str, fr: dict, names: list[str]) -> None:
    """Optional keyframe fields: when present they must be well formed."""
    for c in fr.get("contacts") or []:
        _require(isinstance(c, list) and len(c) == 2 and all(isinstance(x, str) for x in c),
                 f"{where}.contacts: {c!r} is not a pair of names")
    for c in fr.get("contact_geometry") or []:
        _require(isinstance(c, dict) and c.get("kind") in ("grasp", "patch", "rigid")
                 and isinstance(c.get("robot"), str) and isinstance(c.get("part"), str),
                 f"{where}.contact_geometry: {c!r} needs kind grasp|patch|rigid, robot, part")
        _require(c["kind"] == "grasp" or _vec(c.get("X_W"), 7),
                 f"{where}.contact_geometry: {c['kind']} without an X_W pose")
    for key, n in (("ee_wrench_W", 6), ("joint_torques", 7)):
        d = fr.get(key) or {}
        _require(isinstance(d, dict), f"{where}.{key} is not an object")
        for r, v in d.items():
            _require(r in names and (v is None or _vec(v, n)),
                     f"{where}.{key}[{r!r}] is not {n} numbers of a known robot")
    carried = fr.get("carried") or {}
    _require(isinstance(carried, dict) and all(isinstance(v, str) for v in carried.values()),
             f"{where}.carried is not {{robot: object}}")
    for t in fr.get("terms") or []:
        _require(isinstance(t, dict) and isinstance(t.get("margin"), (int, float)),
                 f"{where}.terms: {t!r} has no numeric margin")


# --------------------------------------------------------------------------- entry


def check_plan(plan: dict, *, step_rad: float = 0.02,
               panda: PandaDescription | None = None) -> CheckReport:
    """Verify a solved ``lgp-force/plan@3`` plan (module docstring lists the checks).

    Args:
        plan: the plan JSON as a dict.
        step_rad: maximum joint step [rad] (infinity norm) between collision samples.
        panda: a loaded :class:`PandaDescription` to reuse (loaded from disk if None).

    Raises:
        PlanFormatError: the plan is not a structurally complete, well-typed solved plan@3
            (``lgp_force.model.plan_schema``).
        InputError: ``step_rad`` is not in (0, ``inputs.STEP_RAD_MAX``].
    """
    t0 = time.perf_counter()
    inputs.step_rad(step_rad, "step_rad")
    plan_schema.validate(plan)
    _validate(plan)
    run = _Run(plan, panda or PandaDescription.load(), step_rad)
    for f in range(len(run.frames)):
        run.check_frame(f)
    run.check_motions()
    return CheckReport(tuple(run.violations), run.clearance[False], run.clearance[True],
                       len(run.frames), run.n_samples, run.n_calls, time.perf_counter() - t0,
                       frozenset(run.collided_motions), frozenset(run.conflicts),
                       tuple(sorted(run.fault_times)))


def load_plan(path: str) -> dict:
    """Read a plan JSON file and type-check it (``plan_schema.validate``); PlanFormatError
    naming the path if it cannot be read or a field is mistyped."""
    try:
        with open(path) as fh:
            plan = json.load(fh)
    except (OSError, ValueError) as exc:
        raise PlanFormatError(f"cannot read plan {path!r}: {exc}") from exc
    plan_schema.validate(plan, where=repr(path))
    return plan
