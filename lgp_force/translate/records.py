"""What the translator keeps while it walks a skeleton (``KeyframeTranslator.build``).

``Walk``: one build's state -- the workspace, the seed stream, every arm's configuration
and gripper opening, every object's state (``ObjState``: its symbolic pose, who carries or
holds it, what it rests on), the vises closed, the numeric poses the seeds are drawn from.
``Step``: one keyframe of it -- its action, index, term prefix and ``ActionRecord``, and
the contacts its modes declare (``KeyframeContacts``). The builders of the mode families
(``grasp``, ``place``, ``fixture``, ``forceful``, ``approach``) take the translator and one
``Step``. Also the small term builders they share (``grip_var``, ``patch_on_face``,
``load_joint``) and the records a plan is read back from (``ActionRecord``, ``AuxPose``,
``ContactGeometry``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.model.tasks import GraspKind, GraspSpec
from lgp_force.nlp.solver import NLPWorkspace
from lgp_force.physics import chain
from lgp_force.physics.chain import Body, ChainRecord, FixtureState
from lgp_force.physics.frames import Pose, compose, const


@dataclass
class ObjState:
    pose: Pose
    carried_by: str | None = None
    X_TO: Pose | None = None
    held_by: str | None = None
    rests_on: frozenset = frozenset()  # world bodies it stands on while not carried
    on: str = ""  # what it rests on: a surface, a place on a movable, or a vise
    in_vise: str | None = None  # the closed vise clamping it

    on_object: str | None = None  # the movable it was put down on
    picked_q: object = None  # the carrier's q at the pick (the object has not moved yet)
    grasp: GraspSpec | None = None  # the grasp it is carried with (None: DomainData.grasps)
    #: its last forceful action's (task frame F, contact frame, exerting arm's q), for an
    #: action that continues it (``ForcefulTask.follows``)
    last_task: tuple | None = None

    def copy(self) -> ObjState:
        return ObjState(self.pose, self.carried_by, self.X_TO, self.held_by, self.rests_on,
                        self.on, self.in_vise, self.on_object, self.picked_q, self.grasp,
                        self.last_task)


@dataclass(frozen=True)
class ContactGeometry:
    """A hand (or tool) contact at a keyframe, for the plan JSON's ``contact_geometry``:
    ``kind`` "grasp" (pads on ``part``) or "patch" (patch frame ``X_W``, z into ``part``,
    pressed by the hand or the tool part ``by``)."""

    kind: str  # "grasp" | "patch" | "rigid" (a tool's jaw: X_W on the face, ``by`` its parts)
    robot: str
    obj: str
    part: str
    by: object  # None | "hand" | a tool part | (rigid) a list of tool parts
    X_W: Pose | None


@dataclass(frozen=True)
class AuxPose:
    """An approach (``role`` "pre") or retreat ("post") configuration of one arm at one
    keyframe: the motion between it and the keyframe is a straight TCP line."""

    robot: str
    role: str
    q: ca.SX
    opening: float
    touch: str | None  # object the hand shapes may touch on that segment
    carried: str | None  # object riding on the hand on that segment
    axis_W: object = None  # the approach direction of its line (SX or DM, unit, world)


@dataclass(frozen=True)
class AuxSpec:
    robot: str
    role: str
    axis_W: object  # approach direction (unit, world): the TCP moves along +axis to contact
    opening: float
    touch: str | None
    carried: str | None
    X_TO: Pose | None = None
    touching: tuple = ()


@dataclass
class KeyframeContacts:
    """What a keyframe's modes declare about contacts (collects the clearance rules)."""

    contacts: set = field(default_factory=set)
    exempt: set = field(default_factory=set)
    exempt_parts: set = field(default_factory=set)
    touching: set = field(default_factory=set)
    aux: list = field(default_factory=list)
    released: list = field(default_factory=list)


@dataclass
class ActionRecord:
    """What the translator decided for one action (read back when extracting a plan)."""

    index: int
    action: object
    robot: str | None
    contact: str | None = None
    fixture: str | None = None
    forces: dict[str, ca.SX] = field(default_factory=dict)
    task_wrench_W: ca.SX | None = None
    task_point_W: Pose | None = None
    band: tuple[str, str] | None = None  # (stage parameter, unit) whose band is reported
    ee_wrench_W: dict[str, ca.SX] = field(default_factory=dict)
    torques: dict[str, ca.SX] = field(default_factory=dict)
    contacts: list[tuple[str, str]] = field(default_factory=list)
    seeds: dict[str, list[pin.SE3]] = field(default_factory=dict)  # IK targets per robot
    #: how ``seeds`` were drawn, in build order: (robot, step), ``step(rng, num_pose,
    #: num_X_TO) -> targets`` (numeric; it may update the numeric poses, as a pick or a
    #: place does), so ``KeyframeTranslator.reseed`` draws new targets without a new build
    seeders: list[tuple[str, Callable]] = field(default_factory=list)
    q: dict[str, ca.SX] = field(default_factory=dict)  # every robot's q at this keyframe
    poses: dict[str, Pose] = field(default_factory=dict)  # every object's pose at it
    carried: dict[str, str] = field(default_factory=dict)  # object -> robot after it
    opening: dict[str, float] = field(default_factory=dict)  # gripper opening [m]
    aux: list[AuxPose] = field(default_factory=list)  # approach / retreat poses
    geometry: list[ContactGeometry] = field(default_factory=list)
    band_var: str | None = None  # the variable whose feasible band the plan reports
    chain: ChainRecord = field(default_factory=ChainRecord)  # the forceful chains' joints
    closed_vises: frozenset = frozenset()


@dataclass
class Walk:
    """One build's state along the skeleton (``KeyframeTranslator.build``): the workspace
    it writes into, the seed stream, ``approach`` (phase 2: with approach / retreat poses),
    every arm's configuration ``q_cur`` (SX) and gripper opening [m], every object's
    ``ObjState``, the vises closed, the hands that let go in phase 1 and still touch what
    they released (``lingering``: robot -> (object, part)), the numeric poses the IK seeds
    start from (``num_pose``, ``num_X_TO``: ``KeyframeTranslator.reseed`` replays them) and
    the records so far."""

    ws: NLPWorkspace
    rng: object
    approach: bool
    q_cur: dict
    opening: dict
    objects: dict
    closed: set = field(default_factory=set)
    lingering: dict = field(default_factory=dict)
    num_pose: dict = field(default_factory=dict)
    num_X_TO: dict = field(default_factory=dict)
    records: list = field(default_factory=list)


@dataclass
class Step:
    """One keyframe of a ``Walk``: its action, index ``k``, record and the contacts its
    modes declare; the builders of the mode families take it (with the translator)."""

    walk: Walk
    k: int
    action: object
    rec: ActionRecord
    kf: KeyframeContacts
    q_before: dict  # every arm's configuration before this keyframe

    @property
    def ws(self) -> NLPWorkspace:
        return self.walk.ws

    @property
    def name(self) -> str:
        """The prefix of this keyframe's terms, ``k<i>/<schema>``."""
        return f"k{self.k}/{self.action.schema_name}"

    @property
    def robot(self) -> str | None:
        return self.action.robot

    def seed(self, robot: str, step: Callable, rng=None) -> None:
        """``rec.seeds[robot]`` by ``step(rng, num_pose, num_X_TO) -> targets`` (kept in
        ``rec.seeders`` for ``KeyframeTranslator.reseed``); ``rng`` default the walk's."""
        w = self.walk
        self.rec.seeders.append((robot, step))
        self.rec.seeds[robot] = step(w.rng if rng is None else rng, w.num_pose, w.num_X_TO)


def fixture_state(objects: dict, oname: str) -> FixtureState:
    """The fixture of ``oname`` from the objects' states (``chain.FixtureState``)."""
    st = objects[oname]
    loads = tuple(sorted(o for o, s in objects.items()
                         if s.on_object == oname and s.carried_by is None))
    return FixtureState(st.on, st.held_by, st.in_vise, loads)


def load_joint(problem, objects: dict, body: str, host: str, name: str):
    """A body resting on ``host`` presses on it with its weight: a ``support`` link from
    the body at its base centre, z into the host (down)."""
    st = objects[body]
    m = problem.scene.movable(body)
    X_down = compose(st.pose, const(pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0),
                                            np.zeros(3))))
    joint = chain.Joint(chain.SupportModel(), (body, host), X_down, f"{name}/{body}_load",
                        f"the {body}")
    return Body(body, m.mass, st.pose[0] + st.pose[1] @ ca.DM(m.com_O)), joint


def grip_var(ws: NLPWorkspace, gr, robot: str, k: int) -> ca.SX:
    """The grip force per pad [N] of ``robot``'s hand at keyframe k (scaled, role grip)."""
    return ws.var(f"grip_{robot}_k{k}", 1, gr.grip_min, gr.grip_max, 0.6 * gr.grip_max,
                  scale=gr.grip_max, role="grip")


def patch_on_face(ws: NLPWorkspace, k: int, label: str, X_WP: Pose, X_WF: Pose) -> None:
    """A patch frame P pressed on face F (z_F out of the face): centres coincide, z_P =
    -z_F (the patch normal points into the face; 0.9 keeps the branch)."""
    ws.eq(f"{label}_on_face", X_WP[0] - X_WF[0], k)
    zP, zF = X_WP[1][:, 2], X_WF[1][:, 2]
    ws.eq(f"{label}_normal", ca.vertcat(ca.dot(zP, X_WF[1][:, 0]), ca.dot(zP, X_WF[1][:, 1])),
          k)
    ws.ineq(f"{label}_normal_sign", -ca.dot(zP, zF) - 0.9, k)


def h_seed(spec: GraspSpec) -> float:
    """Seed of the grasp height: the middle for TOP grasps; for SIDE grasps three quarters
    up, where the fingers and the palm clear what the object stands on or in (vise jaws)."""
    lo, hi = spec.h_range
    return lo + (0.75 if spec.kind is GraspKind.SIDE else 0.5) * (hi - lo)


def grasp_contact(robot: str, oname: str, spec: GraspSpec) -> ContactGeometry:
    return ContactGeometry("grasp", robot, oname, spec.part, None, None)


def turned_across(R: np.ndarray, y_G: np.ndarray) -> np.ndarray:
    """``R`` turned about z_W by the least angle that puts its x axis across ``y_G`` (x .
    y_G = 0): the seed orientation of a rectangular base placed between vise jaws."""
    d = np.cross([0.0, 0.0, 1.0], y_G)
    d /= max(float(np.linalg.norm(d)), 1e-12)
    x = R[:, 0]
    if float(x @ d) < 0.0:
        d = -d
    ang = float(np.arctan2(np.cross(x, d)[2], x @ d))
    return pin.rpy.rpyToMatrix(0.0, 0.0, ang) @ R
