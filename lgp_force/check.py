"""Independent checker of solved plans (``lgp-force/plan@2``, contract: ``docs/plan_format.md``).

``check_plan(plan)`` re-verifies, from first principles, every promise a solved plan makes:

1. joint limits (URDF) at every keyframe and waypoint, finger joints at ``opening / 2``;
2. keyframe joint torques ``tau = g(q) + J(q)^T w`` (recomputed) and their limits;
3. collisions at every keyframe and densely along every motion (the URDF's own collision
   cylinders and spheres, the SRDF's self-collision pairs, every body, every other robot,
   carried objects riding on the hand), with the exemptions of the contract;
4. approach / retreat motions are straight TCP lines with the orientation held;
5. contact geometry (grasp pads and patch contacts lie on the part's surface);
6. carried objects ride rigidly and nothing else moves between keyframes (a world-fixed
   body only when the next action names its owner, e.g. ``close_vise(vise, ...)`` moving
   ``vise/jaw_*``; a shape turned about its own symmetry axis, e.g. a twisted cap, has not
   moved);
7. timing (velocity limits and rest-to-rest trapezoid minimum times);
8. payload along carrying motions (joint torques and the grasp limit surface, DESIGN 3(a));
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
  other arms, itself) and its carried object against everything; pairs of things standing
  still are exactly those of an already checked state.

A contact element (``contacts``, ``touch``, ``carried``) names the bodies whose ``object``
equals it, whose name equals it, or whose name starts with it and a ``/``.

Frames and units: W is the world (z up, table top at z = 0); a robot's URDF root sits at
``scene.robots[i].X_W_base``; the TCP is the URDF frame ``panda_hand_tcp``. Metres, radians,
seconds, newtons, newton metres, kilograms. Poses in the JSON are ``[x, y, z, qx, qy, qz,
qw]``; internally they are 4x4 homogeneous matrices.

Command line: ``lgp-force check PLAN.json [--step RAD] [--quiet] [--mc [N]] [--seed S]``
(exit 0 clean, 1 on any violation, 2 if the file is not a readable solved plan@2);
``--mc`` adds :mod:`lgp_force.montecarlo`'s estimate of the probability that the chains hold
under the plan's friction distributions (N samples, default 10^4).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from lgp_force.robot import example_robot_data_share, panda_urdf_path

PLAN_FORMAT = "lgp-force/plan@2"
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

_HUGE = 1e9


class PlanFormatError(ValueError):
    """The input is not a readable solved ``lgp-force/plan@2`` plan (message says why)."""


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
             opening: float) -> tuple[np.ndarray, np.ndarray]:
    """World poses of every collision geometry (S, G, 4, 4) and of the TCP (S, 4, 4)."""
    nj = arm.model.njoints
    oMi = np.empty((len(Q), nj, 4, 4))
    qf = _full_q(panda, Q[0], opening)
    for s, q in enumerate(Q):
        qf[panda.arm_q] = q
        pin.forwardKinematics(arm.model, data, qf)
        for j in range(nj):
            oMi[s, j] = data.oMi[j].homogeneous
    W = arm.X_W_base @ oMi
    return W[:, panda.geom_joint] @ panda.geom_X_J, W[:, arm.tcp_joint] @ arm.tcp_X_J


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
    fail = out["failures"]
    m = int(generators) if float(generators) == int(generators) else -1
    L, W, mu = float(length), float(width), float(mu)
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
    if bad:
        fail["params"] = "cone hull: " + "; ".join(bad)
        return out
    fz, tau_x, tau_y = float(w[2]), float(w[3]), float(w[4])
    tol = 1e-6 * (1.0 + abs(fz))

    # 1. no corner pulls
    i = int(np.argmin(N))
    out["normal_min"] = float(N[i])
    if N[i] < -tol:
        fail["normal"] = (f"cone hull: corner {i} pulls (N_{i} = {N[i]:.6g} N < 0; corner "
                          f"normal forces {_fmt_v(N)} N)")
    # 2. the corner forces carry the normal force
    out["sum_error"] = float(N.sum()) - fz
    if abs(out["sum_error"]) > tol:
        fail["sum"] = (f"cone hull: corner normal forces {_fmt_v(N)} N sum to "
                       f"{N.sum():.6g} N, the wrench's f_z is {fz:.6g} N")
    # 3. the load model reproduces them from the wrench alone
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
    # 4. no tipping about the long edges
    cap = 0.5 * W * fz
    out["tip"] = abs(tau_x) / cap if cap > 0 else (0.0 if abs(tau_x) <= 1e-12 else math.inf)
    if out["tip"] > 1.0 + SURFACE_TOL:
        fail["tip"] = (f"cone hull: tips about a long edge: |tau_x| = {abs(tau_x):.6g} N m > "
                       f"(W/2) f_z = {cap:.6g} N m (utilisation {out['tip']:.4f})")
    # 5. the in-plane wrench lies in the friction-cone hull
    target = np.array([w[0], w[1], w[5]])
    if not np.any(target):
        out["scale"], out["hull"] = math.inf, 0.0
    else:
        s, why = _hull_scale(P, np.clip(N, 0.0, None), mu, m, target)
        out["scale"] = s
        if why:
            fail["hull"] = f"cone hull: the LP failed ({why})"
        else:
            out["hull"] = 1.0 / s if s > 0 else math.inf
            if s < 1.0 - 1e-6:
                fail["hull"] = (f"cone hull: (f_x, f_y, tau_z) = {_fmt_v(target)} N, N m is "
                                f"outside the friction-cone hull (mu {mu:g}, {m} generators, "
                                f"corner forces {_fmt_v(N)} N): utilisation "
                                f"{out['hull']:.4f} (scale {s:.4f} < 1)")
    return out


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
    """Named collision shapes with world poses ``T`` (S or 1, E, 4, 4); ``bodies`` is set
    when the shapes are plan bodies (closed-form point distances for the broad phase)."""

    labels: tuple[str, ...]
    geoms: tuple
    T: np.ndarray
    radius: np.ndarray
    bodies: tuple[_Body, ...] | None = None


def _robot_shapes(panda: PandaDescription, arm: _Arm, T: np.ndarray) -> _Shapes:
    return _Shapes(tuple(f"{arm.name}/{n}" for n in panda.geom_names), panda.geoms, T,
                   panda.geom_radius)


def _body_shapes(bodies: Sequence[_Body], T: np.ndarray | None = None,
                 suffix: str = "") -> _Shapes:
    if T is None:
        T = np.array([b.X for b in bodies]).reshape(1, len(bodies), 4, 4)
    return _Shapes(tuple(b.name + suffix for b in bodies), tuple(b.geometry for b in bodies), T,
                   np.array([b.radius for b in bodies]), tuple(bodies))


def _lower_bounds(a: _Shapes, b: _Shapes) -> np.ndarray:
    """Conservative lower bounds (S, Ea, Eb) of the signed distances between a's and b's
    shapes: a's bounding spheres against b's exact shapes (bodies) or bounding spheres."""
    ca = a.T[..., :3, 3]  # (Sa, Ea, 3)
    if b.bodies is None:
        diff = ca[:, :, None, :] - b.T[:, None, :, :3, 3]
        d = np.sqrt(np.einsum("sabk,sabk->sab", diff, diff))
        return d - a.radius[None, :, None] - b.radius[None, None, :]
    cols = []
    for j, body in enumerate(b.bodies):
        R, t = b.T[:, j, :3, :3], b.T[:, j, :3, 3]  # (Sb, 3, 3), (Sb, 3)
        p = np.einsum("sji,saj->sai", R, ca - t[:, None, :])
        cols.append(_point_sd(p, body.kind, body.dims) - a.radius[None, :])
    return np.stack(cols, axis=-1)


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

    def at(self, s: int) -> str:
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
        self.clearance: dict[bool, Clearance | None] = {False: None, True: None}
        self.n_samples = 0
        self.n_calls = 0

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
    def run_blocks(self, blocks: Sequence[_Block], scope: _Scope) -> None:
        """Broad phase (bounds) + exact coal distances; one violation per failing pair."""
        for blk in blocks:
            if not len(blk.pairs):
                continue
            lb = _lower_bounds(blk.a, blk.b)[:, blk.pairs[:, 0], blk.pairs[:, 1]]  # (S, P)
            near = lb <= blk.threshold[None, :] + BROAD_SLACK
            exact = np.full(lb.shape, np.nan)
            for s, p in zip(*np.nonzero(near), strict=True):
                exact[s, p] = self.exact(blk, s, p)
            bad = np.nan_to_num(exact, nan=_HUGE) < blk.threshold[None, :]
            for p in np.nonzero(bad.any(axis=0))[0]:
                s = int(np.nanargmin(np.where(bad[:, p], exact[:, p], np.nan)))
                i, j = blk.pairs[p]
                n = int(bad[:, p].sum())
                more = f" ({n} samples)" if n > 1 else ""
                if scope.motion is not None:
                    self.collided_motions.add(scope.motion)
                self.fail(f"{scope.at(s)}: collision {blk.a.labels[i]} vs {blk.b.labels[j]}: "
                          f"signed distance {exact[s, p] * 1e3:.2f} mm < "
                          f"{blk.threshold[p] * 1e3:.2f} mm{more}")
            if blk.stat.any():
                self.update_clearance(blk, lb, exact, scope)

    def exact(self, blk: _Block, s: int, p: int) -> float:
        i, j = blk.pairs[p]
        Ta = blk.a.T[s if blk.a.T.shape[0] > 1 else 0, i]
        Tb = blk.b.T[s if blk.b.T.shape[0] > 1 else 0, j]
        self.n_calls += 1
        return _distance(blk.a.geoms[i], Ta, blk.b.geoms[j], Tb)

    def update_clearance(self, blk: _Block, lb: np.ndarray, exact: np.ndarray,
                         scope: _Scope) -> None:
        """Exact minimum over the block's stat pairs (branch and bound on the bounds)."""
        cur = self.clearance[scope.is_motion]
        best = cur.distance if cur is not None else np.inf
        where = None
        known = np.where(blk.stat[None, :], exact, np.nan)
        if np.isfinite(known).any():
            s, p = np.unravel_index(np.nanargmin(known), known.shape)
            if known[s, p] < best:
                best, where = float(known[s, p]), (s, p)
        ss, pp = np.nonzero(blk.stat[None, :] & np.isnan(exact) & (lb < best))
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
                d = min(_distance(robot.geoms[i], robot.T[0, i], part.geometry, part.X)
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
        motions = self.plan["motions"]
        n = len(self.actions)
        last = -1
        for i, m in enumerate(motions):
            k = m["after_action"]
            if k < last:
                self.fail(f"motion {i}: after_action {k} after a motion with after_action "
                          f"{last} (motions must run in keyframe order)")
            last = max(last, k)
        for k in range(-1, n):
            window = [(i, m) for i, m in enumerate(motions) if m["after_action"] == k]
            self.check_window(k, window)

    def check_window(self, k: int, window: list[tuple[int, dict]]) -> None:
        f0 = k + 1  # frame index of keyframe k (0 = initial state)
        fr = self.frames[f0]
        q = {n: np.asarray(fr["q"][n], float) for n in self.arms}
        opening = {n: float(fr["gripper_opening"][n]) for n in self.arms}
        bodies = {b.name: b for b in self.frame_bodies[f0]}
        carried_here: dict[str, str] = {}  # body name -> motion label that carried it last
        for i, m in window:
            self.check_motion(i, m, k, q, opening, bodies, carried_here)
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

    def check_motion(self, i: int, m: dict, k: int, q: dict, opening: dict, bodies: dict,
                     carried_here: dict) -> None:
        """Check motion i (window after keyframe k) against the current state (q, opening,
        bodies), then advance that state to the motion's end."""
        name, phase = m["robot"], m["phase"]
        label = f"motion {i} ({name} {phase} after {self.frame_label(k + 1)})"
        arm = self.arms[name]
        W = np.asarray(m["q"], float)
        op = float(m["gripper_opening"])
        dq0 = float(np.max(np.abs(W[0] - q[name])))
        if dq0 > START_TOL:
            self.fail(f"{label}: starts at {_fmt_q(W[0])}, but {name} is at {_fmt_q(q[name])} "
                      f"(|dq| {dq0:.2e} rad)")
        self.check_limits(label, name, W, op)
        self.check_timing(label, m, W)
        Q, seg, frac = _densify(W, self.step)
        self.n_samples += len(Q)
        scope = _Scope(label, True, seg, frac, i)
        T, T_tcp = _forward(self.panda, arm, self.data[name], Q, op)
        moving = _robot_shapes(self.panda, arm, T)

        obj = m.get("carried")
        kf_carried = (self.frames[k + 1].get("carried") or {}).get(name)
        if "carried" in self.frames[k + 1] and kf_carried != obj:
            self.fail(f"{label}: carries {obj!r} but {self.frame_label(k + 1)} says "
                      f"{name} carries {kf_carried!r}")
        mine = sorted(self.owned_by(bodies.values(), [obj])) if obj else []
        if obj and not mine:
            self.fail(f"{label}: carried object {obj!r} has no bodies")
        static = [b for n, b in bodies.items() if n not in mine]
        X_TB = [_inv(T_tcp[0]) @ bodies[n].X for n in mine]
        T_car = np.einsum("sij,cjk->scik", T_tcp, np.array(X_TB).reshape(-1, 4, 4))
        carried = _body_shapes([bodies[n] for n in mine], T_car, " (carried)")

        straight = phase in ("approach", "retreat")
        touch = m.get("touch") if straight else None
        blocks = [
            _block(moving, _body_shapes(static),
                   self.robot_body_thresholds(name, static, self.owned_by(static, [touch])),
                   True),
            self.self_block(moving),
        ]
        G = len(self.panda.geoms)
        if mine:
            thr = np.full((G, len(mine)), -PENETRATION_TOL)
            thr[self.panda.hand] = -TOUCH_TOL
            blocks.append(_block(moving, carried, thr, False))
            rests = self.owned_by(static, self.contact_partners(k + 1, obj)
                                  | self.contact_partners(k + 2, obj) | {touch})
            thr = np.full((len(mine), len(static)), -PENETRATION_TOL)
            for j, b in enumerate(static):
                if b.owner == obj:
                    thr[:, j] = np.nan
                elif straight and (b.owner is None or b.name in rests):
                    thr[:, j] = -TOUCH_TOL
            blocks.append(_block(carried, _body_shapes(static), thr, False))
        for other, oarm in self.arms.items():
            if other == name:
                continue
            To, _ = _forward(self.panda, oarm, self.data[other], q[other][None], opening[other])
            oshapes = _robot_shapes(self.panda, oarm, To)
            blocks.append(self.robot_robot_block(moving, oshapes))
            if mine:
                thr = np.full((G, len(mine)), -PENETRATION_TOL)
                if obj in self.contact_partners(k + 1, other):
                    thr[self.panda.hand] = -TOUCH_TOL
                blocks.append(_block(oshapes, carried, thr, False))
        self.run_blocks(blocks, scope)

        if straight:
            # the keyframe this segment enters (approach) or leaves (retreat)
            f = k + 2 if phase == "approach" else k + 1
            self.check_straight(label, scope, T_tcp, self.tool_axes(f, name))
        if m.get("payload") is not None:
            self.check_payload(label, scope, m, arm, Q, T_tcp, op)

        q[name] = W[-1]
        opening[name] = op
        for c, n in enumerate(mine):
            bodies[n] = _moved(bodies[n], T_car[-1, c])
            carried_here[n] = label

    def check_timing(self, label: str, m: dict, W: np.ndarray) -> None:
        t = np.asarray(m["t"], float)
        if len(t) != len(W):
            self.fail(f"{label}: {len(t)} times for {len(W)} waypoints")
            return
        if abs(t[0]) > TIME_TOL:
            self.fail(f"{label}: t[0] = {t[0]:.6f} s, must be 0")
        if m.get("duration_s") is None or abs(float(m["duration_s"]) - t[-1]) > TIME_TOL:
            self.fail(f"{label}: duration_s {m.get('duration_s')} != t[-1] = {t[-1]:.6f} s")
        v = self.panda.velocity
        for s in range(len(W) - 1):
            dt, dq = t[s + 1] - t[s], W[s + 1] - W[s]
            if dt <= 0:
                self.fail(f"{label}: t not strictly increasing at waypoint {s + 1} "
                          f"({t[s]:.6f} -> {t[s + 1]:.6f} s)")
                continue
            for j in np.nonzero(np.abs(dq) > v * (dt + TIME_TOL))[0]:
                self.fail(f"{label} segment {s}: {ARM_JOINTS[j]} speed {abs(dq[j]) / dt:.3f} "
                          f"rad/s > {v[j]:g} rad/s")
            T_min = trapezoid_min_time(dq, v, FRANKA_ACC_MAX)
            if dt < T_min - TIME_TOL:
                self.fail(f"{label} segment {s}: dt {dt:.4f} s < rest-to-rest trapezoid "
                          f"minimum {T_min:.4f} s")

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
        R0 = T_tcp[0, :3, :3]
        ang = np.array([_rot_angle(R0, T_tcp[s, :3, :3]) for s in range(len(T_tcp))])
        s = int(np.argmax(ang))
        if ang[s] > ANGLE_TOL:
            self.fail(f"{scope.at(s)}: TCP orientation {math.degrees(ang[s]):.2f} deg off the "
                      f"first waypoint's (<= 2 deg)")

    def check_payload(self, label: str, scope: _Scope, m: dict, arm: _Arm, Q: np.ndarray,
                      T_tcp: np.ndarray, opening: float) -> None:
        pl = m["payload"]
        mass, com = float(pl["mass"]), np.asarray(pl["com_T"], float)
        N, mu = float(pl["grip_N"]), float(pl["mu"])
        r, c = float(pl["pad_radius"]), float(pl["c"])
        axis, R_round = pl.get("round_axis"), pl.get("round_radius")
        if axis not in (None, "x", "z") or (axis is not None and R_round is None) or \
                min(N, mu, r, c) <= 0:
            self.fail(f"{label}: payload parameters invalid ({pl})")
            return
        f = np.array([0.0, 0.0, mass * GRAVITY])
        worst_u, worst_s = -np.inf, 0
        worst_tau = (-1.0, 0, 0, 0.0)  # (|tau| / limit, sample, joint, tau)
        for s, q in enumerate(Q):
            R = T_tcp[s, :3, :3]
            tau_W = np.cross(R @ com, f)
            g, J = _gravity_jacobian(self.panda, arm, self.data[arm.name], q, opening)
            tau = g + J.T @ np.r_[f, tau_W]
            ratio = np.abs(tau) / self.panda.effort
            j = int(np.argmax(ratio))
            if ratio[j] > worst_tau[0]:
                worst_tau = (float(ratio[j]), s, j, float(tau[j]))
            u = grasp_utilisation(np.r_[R.T @ f, R.T @ tau_W], grip_N=N, mu=mu, pad_radius=r,
                                  c=c, round_axis=axis,
                                  round_radius=None if R_round is None else float(R_round),
                                  pad_gap=opening)
            if u > worst_u:
                worst_u, worst_s = u, s
        if worst_u > 1.0 + SURFACE_TOL:
            self.fail(f"{scope.at(worst_s)}: payload {pl.get('object')} grasp limit surface "
                      f"utilisation {worst_u:.4f} > 1")
        ratio, s, j = worst_tau[:3]
        if ratio > 1.0 and abs(worst_tau[3]) > self.panda.effort[j] + LIMIT_TOL:
            self.fail(f"{scope.at(s)}: carrying {pl.get('object')}: {arm.name} {ARM_JOINTS[j]} "
                      f"torque {worst_tau[3]:.3f} N m exceeds +-{self.panda.effort[j]:g} N m")

    def check_execution_time(self) -> None:
        total = sum(float(m.get("duration_s") or 0.0) for m in self.plan["motions"])
        got = self.plan.get("execution_time_s")
        if got is None or abs(float(got) - total) > TIME_TOL * max(1, len(self.plan["motions"])):
            self.fail(f"plan: execution_time_s {got} != sum of motion durations {total:.6f} s")


def _line_angle_signed(u: np.ndarray, v: np.ndarray) -> float:
    """Angle [rad] between two directions (sign matters)."""
    c = float(u @ v) / (np.linalg.norm(u) * np.linalg.norm(v))
    return math.acos(max(-1.0, min(1.0, c)))


def _fmt_q(q) -> str:
    return "[" + ", ".join(f"{float(v):.3f}" for v in q) + "]"


def _densify(W: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples of the joint-space polyline W (n, 7) at steps <= ``step`` (infinity norm),
    both ends of every segment included; returns samples, segment index, fraction."""
    Q, seg, frac = [W[0]], [0], [0.0]
    for s in range(len(W) - 1):
        d = W[s + 1] - W[s]
        n = max(1, math.ceil(float(np.max(np.abs(d))) / step - 1e-9))
        u = np.arange(1, n + 1) / n
        Q.extend(W[s] + u[:, None] * d)
        seg.extend([s] * n)
        frac.extend(u)
    return np.array(Q), np.array(seg), np.array(frac)


# ----------------------------------------------------------------------- validation


def _require(cond: bool, msg: str) -> None:
    if not cond:
        raise PlanFormatError(msg)


def _vec(x, n: int) -> bool:
    return isinstance(x, list) and len(x) == n and all(
        isinstance(v, (int, float)) and math.isfinite(v) for v in x)


def _validate(plan: dict) -> None:
    """Raise PlanFormatError unless ``plan`` is a structurally complete solved plan@2."""
    _require(isinstance(plan, dict), "not a JSON object")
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
    for i, m in enumerate(plan["motions"]):
        _require(isinstance(m, dict), f"motions[{i}] is not an object")
        _require(m.get("robot") in names, f"motions[{i}].robot {m.get('robot')!r} unknown")
        k = m.get("after_action")
        _require(isinstance(k, int) and -1 <= k < len(plan["actions"]),
                 f"motions[{i}].after_action {k!r} out of range")
        _require(isinstance(m.get("q"), list) and m["q"] and all(_vec(q, 7) for q in m["q"]),
                 f"motions[{i}].q is not a list of 7-vectors")
        _require(isinstance(m.get("t"), list) and all(
            isinstance(v, (int, float)) for v in m["t"]) and m["t"], f"motions[{i}].t missing")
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
    """Verify a solved ``lgp-force/plan@2`` plan (module docstring lists the checks).

    Args:
        plan: the plan JSON as a dict.
        step_rad: maximum joint step [rad] (infinity norm) between collision samples.
        panda: a loaded :class:`PandaDescription` to reuse (loaded from disk if None).

    Raises:
        PlanFormatError: the plan is not a structurally complete solved plan@2.
    """
    t0 = time.perf_counter()
    if not step_rad > 0:
        raise ValueError(f"step_rad must be > 0, got {step_rad}")
    _validate(plan)
    run = _Run(plan, panda or PandaDescription.load(), step_rad)
    for f in range(len(run.frames)):
        run.check_frame(f)
    run.check_motions()
    run.check_execution_time()
    return CheckReport(tuple(run.violations), run.clearance[False], run.clearance[True],
                       len(run.frames), run.n_samples, run.n_calls, time.perf_counter() - t0,
                       frozenset(run.collided_motions))


def load_plan(path: str) -> dict:
    """Read a plan JSON file; PlanFormatError naming the path if it cannot be read."""
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:
        raise PlanFormatError(f"cannot read plan {path!r}: {exc}") from exc


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan", help="plan JSON (lgp-force/plan@2, status solved)")
    p.add_argument("--step", type=float, default=0.02, metavar="RAD",
                   help="max joint step between collision samples [rad] (default 0.02)")
    p.add_argument("--quiet", action="store_true", help="print the summary line only")
    p.add_argument("--mc", type=int, nargs="?", const=10_000, default=None, metavar="N",
                   help="also estimate, with N friction samples (10000 if N is left out) "
                        "from the plan's friction map, the probability that every chain "
                        "holds (lgp_force.montecarlo)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the Monte-Carlo samples (default 0)")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``check`` subcommand (``fn=run``) on an argparse subparsers object."""
    p = subparsers.add_parser("check", help="independently verify a solved plan JSON")
    _add_arguments(p)
    p.set_defaults(fn=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``check`` for parsed arguments: 0 clean, 1 violations, 2 unreadable input
    (with ``--mc``: a plan without a usable friction map too). The Monte-Carlo estimate is
    printed after the summary; it does not change the exit code."""
    mc, n_mc, seed = None, getattr(args, "mc", None), getattr(args, "seed", 0)
    for ok, msg in ((args.step > 0, f"--step must be > 0, got {args.step}"),
                    (n_mc is None or n_mc >= 1, f"--mc must be >= 1 samples, got {n_mc}"),
                    (seed >= 0, f"--seed must be >= 0, got {seed}")):
        if not ok:
            print(f"lgp-force check: error: {msg}", file=sys.stderr)
            return 2
    try:
        plan = load_plan(args.plan)
        if n_mc is not None:
            from lgp_force.montecarlo import monte_carlo

            mc = monte_carlo(plan, n=n_mc, seed=seed)
    except PlanFormatError as exc:
        print(f"lgp-force check: error: {exc}", file=sys.stderr)
        return 2
    try:
        report = check_plan(plan, step_rad=args.step)
    except PlanFormatError as exc:
        print(f"lgp-force check: error: {args.plan!r} is not a solved {PLAN_FORMAT} plan: {exc}",
              file=sys.stderr)
        return 2
    if not args.quiet:
        for v in report.violations:
            print(v)
    print(report.summary())
    if mc is not None:
        print(mc.summary())
    return 0 if report.ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """``lgp-force check PLAN.json [--step RAD] [--quiet] [--mc [N]] [--seed S]``."""
    ap = argparse.ArgumentParser(prog="lgp-force check", description=__doc__.split("\n\n")[0])
    _add_arguments(ap)
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
