"""Franka Panda arms from example-robot-data, loaded with Pinocchio (DESIGN section 2).

Each arm is its own 7-joint Pinocchio model: the two finger joints are locked
(``pin.buildReducedModel``; the gripper opening is a grasp parameter, not a joint) and
the arm's base pose ``X_W_base`` is folded into the placement of joint 1 and of the
frames attached to the universe, so ``pin.framesForwardKinematics`` returns poses in the
world frame W directly.

Collision geometry comes from ``panda_collision.urdf`` (cylinders capped by spheres of
the same radius). Each cylinder with its two end spheres is merged into one coal
``Capsule`` (sphere-swept segment): capsule distances are smooth where cylinder caps
(parallel flat faces) are not (DESIGN section 5).

Units: metres, radians, kilograms, newton metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

#: Frame whose origin is the tool centre point between the finger pads (z = approach).
EE_FRAME = "panda_hand_tcp"
#: Maximum opening of the Panda hand between the pads [m] (two fingers x 0.04 m).
MAX_OPENING_M = 0.08
#: The hand frame the fingers slide on (finger capsules are mounted on it, see
#: ``RobotModel.capsule_mount``).
HAND_FRAME = "panda_hand"
#: Links whose shapes may touch what the hand grasps or pushes (not panda_link7).
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
#: Depth [m] of the hand's collision face (the ``panda_hand`` cylinder of radius 0.05 at
#: z = 0.03, i.e. its face at z = 0.08) behind the TCP (z = 0.1034): a part grasped between
#: the pads must stay this close to the TCP along the approach axis.
PALM_DEPTH = 0.1034 - 0.08
#: Links bolted to (or standing on) the arm's pedestal.
BASE_LINKS = ("panda_link0", "panda_link1")
#: Joint acceleration limits [rad/s^2] (Franka Emika Panda datasheet, "Robot and interface
#: specifications": qdd_max = 15, 7.5, 10, 12.5, 15, 20, 20); the URDF carries none.
PANDA_ACCEL_LIMITS = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)


def example_robot_data_share() -> str:
    """Folder holding ``example-robot-data/robots/...`` (the installed cmeel prefix's ``share``)."""
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:
        raise FileNotFoundError(
            "example-robot-data is not installed: `pip install example-robot-data`"
        ) from exc
    share = str(dist.locate_file("cmeel.prefix/share"))
    if not os.path.isdir(os.path.join(share, "example-robot-data")):
        raise FileNotFoundError(f"example-robot-data files not found under {share}")
    return share


def panda_urdf_path(collision: bool = True) -> str:
    name = "panda_collision.urdf" if collision else "panda.urdf"
    return os.path.join(
        example_robot_data_share(), "example-robot-data", "robots", "panda_description", "urdf",
        name,
    )


@dataclass(frozen=True)
class CollisionCapsule:
    """A capsule (or sphere when ``half_length == 0``) rigidly attached to a robot frame.

    ``X_FC`` is the capsule's pose in its parent frame F; the capsule axis is C's z axis.
    """

    name: str
    frame: str
    radius: float
    half_length: float
    X_FC: pin.SE3

    def coal_geometry(self) -> coal.CollisionGeometry:
        if self.half_length <= 0.0:
            return coal.Sphere(self.radius)
        return coal.Capsule(self.radius, 2.0 * self.half_length)


@dataclass(frozen=True)
class RobotModel:
    """Immutable description of one Panda arm placed at ``X_W_base`` (Model side of Model/Data).

    Attributes:
        name: robot name used in plans (``"left"``, ``"right"``).
        model: 7-DoF Pinocchio model with the base pose folded in (world-frame FK).
        visual_model: Pinocchio visual GeometryModel (meshes), loaded on first use (slow:
            ~1 s of mesh loading; only playback needs it).
        capsules: merged collision capsules (``CollisionCapsule``), names prefixed by ``name/``.
        tau_max: joint torque limits [N m] from the URDF ``effort`` attributes.
        q_lower / q_upper: joint position limits [rad].
        ee_frame: the end-effector (TCP) frame name.
    """

    name: str
    X_W_base: pin.SE3
    model: pin.Model
    capsules: tuple[CollisionCapsule, ...]
    tau_max: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    disabled_pairs: frozenset = frozenset()  # SRDF link pairs that never/always touch
    v_max: np.ndarray = field(default_factory=lambda: np.zeros(7))  # [rad/s] URDF velocity
    a_max: np.ndarray = field(default_factory=lambda: np.array(PANDA_ACCEL_LIMITS))
    #: finger frame -> (X_HF at opening 0, travel of F in the hand frame per metre of opening)
    finger_travel: dict = field(default_factory=dict, repr=False, compare=False)
    ee_frame: str = EE_FRAME
    q_home: np.ndarray = field(
        default_factory=lambda: np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    )

    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def visual_model(self) -> pin.GeometryModel:
        if "visual" not in self._cache:
            full = pin.buildModelFromUrdf(panda_urdf_path(True))
            visual = pin.buildGeomFromUrdf(full, panda_urdf_path(True), pin.VISUAL,
                                           package_dirs=[example_robot_data_share()])
            q_full = _locked_q(full, self._cache["finger_opening"])
            _, visual_r = pin.buildReducedModel(full, visual, _lock_ids(full), q_full)
            for gid in range(visual_r.ngeoms):
                g = visual_r.geometryObjects[gid]
                if g.parentJoint == 0:
                    g.placement = self.X_W_base * g.placement
                    visual_r.geometryObjects[gid] = g
            self._cache["visual"] = visual_r
        return self._cache["visual"]

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def scratch_data(self) -> pin.Data:
        """One Pinocchio Data of ``model`` for numeric evaluations that overwrite all they
        read (numeric IK): created once (~30 us), not per call."""
        if "scratch_data" not in self._cache:
            self._cache["scratch_data"] = self.model.createData()
        return self._cache["scratch_data"]

    def capsule_mount(self, c: CollisionCapsule, opening: float) -> tuple[str, pin.SE3]:
        """``(frame F, X_FC)`` of capsule ``c`` with the fingers at ``opening`` [m] between
        the pads: finger capsules ride on the hand frame, displaced along the finger joints'
        axes by ``opening / 2`` each (the prismatic finger joints of the URDF); every other
        capsule stays on its own link frame."""
        if c.frame not in self.finger_travel:
            return c.frame, c.X_FC
        X0, travel = self.finger_travel[c.frame]
        X_HF = pin.SE3(X0.rotation, X0.translation + travel * float(opening))
        return HAND_FRAME, X_HF * c.X_FC

    def frame_id(self, frame: str) -> int:
        if not self.model.existFrame(frame):
            raise KeyError(f"robot {self.name!r} has no frame {frame!r}")
        return self.model.getFrameId(frame)

    def geometry_model(self) -> pin.GeometryModel:
        """A Pinocchio GeometryModel holding the merged capsules (used for checks)."""
        gm = pin.GeometryModel()
        for c in self.capsules:
            fid = self.frame_id(c.frame)
            frame = self.model.frames[fid]
            X_JC = frame.placement * c.X_FC
            gm.addGeometryObject(
                pin.GeometryObject(c.name, frame.parentJoint, fid, X_JC, c.coal_geometry())
            )
        return gm


def _merge_capsules(robot_name: str, model: pin.Model, geom: pin.GeometryModel):
    """Merge each cylinder with the two same-radius spheres at its axis ends into a capsule."""
    by_frame: dict[str, list[pin.GeometryObject]] = {}
    for g in geom.geometryObjects:
        by_frame.setdefault(model.frames[g.parentFrame].name, []).append(g)
    capsules: list[CollisionCapsule] = []
    for frame_name, objs in by_frame.items():
        frame = model.frames[model.getFrameId(frame_name)]
        # placements relative to the frame (GeometryObject.placement is relative to the joint)
        rel = [(o, frame.placement.actInv(o.placement)) for o in objs]
        used: set[int] = set()
        for i, (o, X_FO) in enumerate(rel):
            if not isinstance(o.geometry, coal.Cylinder):
                continue
            r, h = o.geometry.radius, o.geometry.halfLength
            axis = X_FO.rotation[:, 2]
            ends = [X_FO.translation + s * h * axis for s in (1.0, -1.0)]
            caps = []
            for j, (s, X_FS) in enumerate(rel):
                if j in used or not isinstance(s.geometry, coal.Sphere):
                    continue
                if abs(s.geometry.radius - r) > 1e-6:
                    continue
                if min(np.linalg.norm(X_FS.translation - e) for e in ends) < 1e-3:
                    caps.append(j)
            used.add(i)
            used.update(caps)
            capsules.append(
                CollisionCapsule(
                    f"{robot_name}/{frame_name}_{len(capsules)}", frame_name, r,
                    h, X_FO,
                )
            )
        for j, (s, X_FS) in enumerate(rel):
            if j not in used and isinstance(s.geometry, coal.Sphere):
                capsules.append(
                    CollisionCapsule(
                        f"{robot_name}/{frame_name}_{len(capsules)}", frame_name,
                        s.geometry.radius, 0.0, X_FS,
                    )
                )
    return tuple(capsules)


def load_panda(name: str, X_W_base: pin.SE3 | None = None, *,
               finger_opening: float = MAX_OPENING_M) -> RobotModel:
    """Load one Panda arm (fingers locked at ``finger_opening`` [m]) at base pose ``X_W_base``.

    >>> arm = load_panda("left", pin.SE3(np.eye(3), np.array([0.0, 0.3, 0.0])))
    >>> arm.nq
    7
    """
    if not 0.0 <= finger_opening <= MAX_OPENING_M:
        raise ValueError(f"finger_opening={finger_opening} m outside [0, {MAX_OPENING_M}] m")
    X_W_base = pin.SE3.Identity() if X_W_base is None else X_W_base
    share = example_robot_data_share()
    full = pin.buildModelFromUrdf(panda_urdf_path(True))
    geom = pin.buildGeomFromUrdf(full, panda_urdf_path(True), pin.COLLISION, package_dirs=[share])
    q_full = _locked_q(full, finger_opening)
    model, geom_r = pin.buildReducedModel(full, geom, _lock_ids(full), q_full)
    # Fold the base pose into everything attached to the universe joint.
    for jid in range(1, model.njoints):
        if model.parents[jid] == 0:
            model.jointPlacements[jid] = X_W_base * model.jointPlacements[jid]
    for fid in range(model.nframes):
        frame = model.frames[fid]
        if frame.parentJoint == 0 and frame.name != "universe":
            frame.placement = X_W_base * frame.placement
            model.frames[fid] = frame
    for gid in range(geom_r.ngeoms):
        g = geom_r.geometryObjects[gid]
        if g.parentJoint == 0:
            g.placement = X_W_base * g.placement
            geom_r.geometryObjects[gid] = g
    model.name = name
    capsules = _merge_capsules(name, model, geom_r)
    finger_travel = _finger_travel(full)
    return RobotModel(
        name=name,
        X_W_base=X_W_base,
        model=model,
        capsules=capsules,
        tau_max=np.array(model.effortLimit, dtype=float).copy(),
        q_lower=np.array(model.lowerPositionLimit, dtype=float).copy(),
        q_upper=np.array(model.upperPositionLimit, dtype=float).copy(),
        disabled_pairs=_srdf_disabled_pairs(),
        v_max=np.array(model.velocityLimit, dtype=float).copy(),
        finger_travel=finger_travel,
        _cache={"finger_opening": finger_opening},
    )


def _finger_travel(full: pin.Model) -> dict:
    """Finger frame -> (pose in the hand frame at opening 0, its displacement in the hand
    frame per metre of opening), from the full URDF model at openings 0 and 0.08 m."""
    data = full.createData()
    poses = []
    for opening in (0.0, MAX_OPENING_M):
        pin.framesForwardKinematics(full, data, _locked_q(full, opening))
        X_WH = data.oMf[full.getFrameId(HAND_FRAME)]
        poses.append({f: X_WH.actInv(data.oMf[full.getFrameId(f)])
                      for f in ("panda_leftfinger", "panda_rightfinger")})
    return {f: (poses[0][f], (poses[1][f].translation - poses[0][f].translation) / MAX_OPENING_M)
            for f in poses[0]}


def _srdf_disabled_pairs() -> frozenset:
    """Link pairs of ``panda.srdf``'s ``disable_collisions`` (adjacent, never or always in
    contact); self-collision is checked between every other pair of links."""
    import xml.etree.ElementTree as ET

    path = os.path.join(example_robot_data_share(), "example-robot-data", "robots",
                        "panda_description", "srdf", "panda.srdf")
    root = ET.parse(path).getroot()
    return frozenset(frozenset((e.get("link1"), e.get("link2")))
                     for e in root.iter("disable_collisions"))


def self_collision_link_pairs(robot: RobotModel, skip: tuple[str, ...] = ()) -> list:
    """Pairs of capsules (a, b) of one arm to keep apart: different links, not disabled
    by the SRDF, neither on a link in ``skip``."""
    caps = [c for c in robot.capsules if c.frame not in skip]
    out = []
    for i, a in enumerate(caps):
        for b in caps[i + 1:]:
            if a.frame != b.frame and frozenset((a.frame, b.frame)) not in robot.disabled_pairs:
                out.append((a, b))
    return out


def _lock_ids(full: pin.Model) -> list[int]:
    return [full.getJointId("panda_finger_joint1"), full.getJointId("panda_finger_joint2")]


def _locked_q(full: pin.Model, finger_opening: float) -> np.ndarray:
    q_full = pin.neutral(full)
    for jn in ("panda_finger_joint1", "panda_finger_joint2"):
        q_full[full.joints[full.getJointId(jn)].idx_q] = finger_opening / 2.0
    return q_full


# ------------------------------------------------------------------ the hand's contacts
# The Panda hand's contact data, shared by every domain (a domain's ParamTable carries the
# numbers under these keys, so they stay overridable per domain and problem).

#: friction materials of the hand's contacts: ``friction.<material>.<face material>``
PAD_MATERIAL = "pad"
PALM_MATERIAL = "palm"
FINGERTIP_MATERIAL = "fingertip"
#: the keys ``gripper`` and the patches read (N, m)
HAND_KEYS = {"grip_min": "grip.min", "grip_max": "grip.max", "pad": "radius.pad",
             "palm": "radius.palm", "fingertips": "radius.fingertips"}


def hand_params(*, grip_min: float = 2.0, grip_max: float = 70.0, pad_radius: float = 0.008,
                palm_radius: float | None = None, fingertips_radius: float | None = None,
                grip_max_doc: str = "Panda hand: largest grip force per pad") -> list:
    """The hand's parameters for a domain's ``ParamTable`` (``params.Param``): least and
    largest grip force per pad [N] (the Panda hand: 70 N), the effective pad contact
    radius [m], and -- when given -- the palm's and the closed fingertips' patch radii [m]."""
    from lgp_force.model.params import Param

    pos = (1e-6, 10.0)
    out = [Param("grip.min", grip_min, "N", 0.0, 500.0, "least grip force per pad"),
           Param("grip.max", grip_max, "N", 0.0, 500.0, grip_max_doc),
           Param("radius.pad", pad_radius, "m", *pos, "effective finger-pad contact radius")]
    if palm_radius is not None:
        out.append(Param("radius.palm", palm_radius, "m", *pos, "palm patch radius"))
    if fingertips_radius is not None:
        out.append(Param("radius.fingertips", fingertips_radius, "m", *pos,
                         "fingertips pressed together, one patch"))
    return out


def gripper(P):
    """The parallel-jaw hand (``tasks.GripperSpec``): pads of ``PAD_MATERIAL`` with radius
    ``radius.pad`` [m], grip per pad in [``grip.min``, ``grip.max``] [N]."""
    from lgp_force.model.tasks import GripperSpec

    return GripperSpec(PAD_MATERIAL, P[HAND_KEYS["pad"]], P[HAND_KEYS["grip_min"]],
                       P[HAND_KEYS["grip_max"]])


#: the palm patch behind the TCP [m]: ``PALM_DEPTH`` to 0.1 mm
PALM_FACE = 0.0234


def palm_patch(radius: float):
    """The palm: the hand's face between the open fingers, as a patch of ``radius`` [m]
    (``tasks.HandPatch`` in the TCP frame T, normal z_T).

    From ``panda_collision.urdf``: the hand's cylinder (radius 0.05) lies at z = 0.03 in
    ``panda_hand``, so its face toward the fingers is at z = 0.08, i.e. ``PALM_DEPTH`` =
    0.0234 m behind the TCP (z = 0.1034). It pushes with the fingers fully open
    (``MAX_OPENING_M``), so they straddle a face of up to 0.08 m diameter."""
    from lgp_force.model.tasks import HandPatch

    return HandPatch("palm", pin.SE3(np.eye(3), np.array([0.0, 0.0, -PALM_FACE])),
                     radius, PALM_MATERIAL, MAX_OPENING_M)


#: the closed fingertips' patch ahead of the TCP [m]: the finger cylinders end in spheres of
#: radius 0.015 centred at the TCP's height, so closed fingers touch a face 0.015 m ahead
FINGERTIP_AHEAD = 0.015


def fingertips_patch(radius: float):
    """The fingertips pressed together (opening 0) as one patch of ``radius`` [m],
    ``FINGERTIP_AHEAD`` ahead of the TCP (``tasks.HandPatch`` in T, normal z_T)."""
    from lgp_force.model.tasks import HandPatch

    return HandPatch("fingertips", pin.SE3(np.eye(3), np.array([0.0, 0.0, FINGERTIP_AHEAD])),
                     radius, FINGERTIP_MATERIAL, 0.0)


def hand_patches(P, names: tuple[str, ...] = ("palm", "fingertips")) -> dict:
    """The hand patches ``names`` (palm, fingertips) with their radii from ``P``
    (``radius.palm``, ``radius.fingertips``): contact name -> ``HandPatch``."""
    makers = {"palm": palm_patch, "fingertips": fingertips_patch}
    unknown = [n for n in names if n not in makers]
    if unknown:
        raise ValueError(f"unknown hand patch {unknown[0]!r}; the Panda hand has "
                         f"{', '.join(makers)}")
    return {n: makers[n](P[HAND_KEYS[n]]) for n in names}
