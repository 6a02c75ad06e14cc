"""Domain-declared contact and task data the translator turns into constraints.

A domain declares, as data, how its objects can be grasped and touched and which wrench
a forceful action applies; ``lgp_force.translate.translator`` is the only place that knows how this
becomes constraints (DESIGN section 1).

Frames: T is the hand's TCP frame (``panda_hand_tcp``: z = approach, y = finger closing
direction), so a two-pad grasp frame G coincides with T (DESIGN 3(a)). O is an object's
frame. A patch-contact frame C has z pointing INTO the touched object (DESIGN 3(b)).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pinocchio as pin


class GraspKind(StrEnum):
    TOP = "top"  # approach along -z of the object frame, TCP on the object axis
    SIDE = "side"  # approach horizontal toward the object axis, fingers across it
    BAR = "bar"  # approach along -z_F onto a flat bar lying along x_F, pads on its sides
    #: approach along +-y_F (across a flat bar lying along x_F), pads on its top and bottom
    BAR_SIDE = "bar_side"


@dataclass(frozen=True)
class GraspSpec:
    """A family of grasps on a round part of an object.

    TOP: ``p_T = X_OF * (0, 0, h)``, ``z_T = -z_F``; the yaw about z_F is free.
    SIDE: ``p_T = X_OF * (0, 0, h) - depth z_T`` (the axis ``depth`` beyond the TCP, so a
    part wider than the hand's palm clearance does not reach into the palm),
    ``x_T = +-z_F``; the angle about z_F is free. ``h`` in ``h_range`` [m]. The part is
    round about the grasp's a axis (TOP: a = z, SIDE: a = x) with radius ``round_radius``
    [m] (DESIGN 3(a)).
    BAR: ``p_T = X_OF * (h, 0, 0)`` (``h``: the offset along the bar), ``z_T = -z_F``,
    ``x_T = +-x_F``: the pads close across the bar (``round_radius`` = its half width); a
    bar is not round, so no twist term (``round_axis`` None).
    BAR_SIDE: ``p_T = X_OF * (h, 0, 0)``, ``z_T = +-y_F`` (from either side of the bar),
    ``x_T = +-x_F``: the pads on the bar's top and bottom faces (``y_T = +-z_F``;
    ``round_radius`` = its half height). A torque about the bar's width axis y_F is then
    about the approach axis z_T: the fingers resist it by their geometry (DESIGN 3(a)).
    """

    obj: str
    frame: str
    kind: GraspKind
    h_range: tuple[float, float]
    round_radius: float
    material: str  # material of the grasped surface (friction with the pads)
    part: str = ""  # the body the pads touch (e.g. "bottle/cap")
    depth: float = 0.0  # SIDE: the axis lies this far beyond the TCP along z_T [m]

    @property
    def width(self) -> float:
        """Gripper opening [m] that closes the pads on the part: the chord of the part's
        circle at the TCP, ``2 sqrt(R^2 - depth^2)`` (its diameter when depth = 0)."""
        return 2.0 * float(np.sqrt(self.round_radius ** 2 - self.depth ** 2))

    @property
    def along_x(self) -> bool:
        """The offset h runs along x_F (a bar) rather than z_F (a round part's axis)."""
        return self.kind in (GraspKind.BAR, GraspKind.BAR_SIDE)

    @property
    def round_axis(self) -> str | None:
        """Axis of the grasp frame about which the part is round (DESIGN 3(a))."""
        return {GraspKind.TOP: "z", GraspKind.SIDE: "x"}.get(self.kind)

    def nominal_X_FT(self) -> pin.SE3:
        """The TCP in the grasp frame F at the middle of ``h_range`` (one member of the
        family: the statics relaxation's nominal grasp; the free angle at zero)."""
        h = 0.5 * (self.h_range[0] + self.h_range[1])
        if self.kind is GraspKind.SIDE:  # x_T = -z_F, z_T horizontal (= x_F)
            R = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
            return pin.SE3(R, np.array([-self.depth, 0.0, h]))
        if self.kind is GraspKind.BAR_SIDE:  # x_T = x_F, y_T = -z_F, z_T = y_F
            R = np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
            return pin.SE3(R, np.array([h, 0.0, 0.0]))
        down = pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0)
        p = np.array([h, 0.0, 0.0]) if self.kind is GraspKind.BAR else np.array([0.0, 0.0, h])
        return pin.SE3(down, p)


@dataclass(frozen=True)
class HandPatch:
    """A patch of the hand pressed on a face (palm, fingertips): pose ``X_TH`` in T, with
    the fingers at ``opening`` [m] while it presses.

    The patch normal (into the touched object) is z_H = z_T.
    """

    name: str
    X_TH: pin.SE3
    radius: float
    material: str
    opening: float


class ContactModel(StrEnum):
    """How a tool's contact with the task part holds (``docs/chain.md``)."""

    PATCH = "patch"  # a pressed patch (DESIGN 3(b)): unilateral, friction, centre of pressure
    RIGID = "rigid"  # a kinematic pair (a spanner's jaw on a hex): transmits any wrench


@dataclass(frozen=True)
class ToolSpec:
    """A hand-held tool: grasped with ``grasp``; its contact frame J at ``X_OJ`` in the
    tool's frame (z_J into the target, like a patch frame), of kind ``contact``.

    ``approach_J``: the unit direction (in J) along which the tool moves to make the
    contact -- (0, 0, 1) for a pusher pressed along its axis, (-1, 0, 0) for a spanner slid
    onto a nut along its handle. ``contact_parts``: the tool's bodies that touch the
    target; ``radius`` / ``material``: the patch's (PATCH) or the jaw's (RIGID).
    """

    name: str
    grasp: GraspSpec
    X_OJ: pin.SE3
    contact: ContactModel
    radius: float
    material: str
    contact_parts: tuple[str, ...] = ()
    approach_J: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class WrenchStage:
    """The wrench a forceful action applies TO the object, in the axes of the task frame
    F and about its origin (force first, N and N m):

        w_F = w0 + sum_i F_i b_i,     F_i in bounds[i]

    ``params`` names the F_i (decision variables; e.g. the bottle's push); ``band``: the
    parameter whose feasible range a plan reports (None: no band). ``units`` per F_i.
    """

    name: str
    w0: tuple[float, ...]
    basis: tuple[tuple[float, ...], ...] = ()
    params: tuple[str, ...] = ()
    bounds: tuple[tuple[float, float], ...] = ()
    units: tuple[str, ...] = ()
    band: str | None = None

    def __post_init__(self) -> None:
        n = len(self.basis)
        if len(self.w0) != 6 or any(len(b) != 6 for b in self.basis) or \
                len(self.params) != n or len(self.bounds) != n or len(self.units) != n:
            raise ValueError(f"stage {self.name!r}: w0 and each basis wrench have 6 entries, "
                             "one name, bound and unit per basis wrench")
        for p, (lo, hi) in zip(self.params, self.bounds, strict=True):
            if not lo <= hi:
                raise ValueError(f"stage {self.name!r}: {p} bounds ({lo}, {hi}) are empty")
        if self.band is not None and self.band not in self.params:
            raise ValueError(f"stage {self.name!r}: band {self.band!r} is not a parameter")

    @property
    def force_max(self) -> float:
        """Largest force the stage's parameters can add [N]: sum_i max|F_i| |b_i force|."""
        return float(sum(max(abs(lo), abs(hi)) * float(np.linalg.norm(b[0:3]))
                         for b, (lo, hi) in zip(self.basis, self.bounds, strict=True)))

    @property
    def required(self) -> float:
        """Size of the fixed part (|w0|): what the relaxation's scale multiplies."""
        return float(np.linalg.norm(self.w0))


class MechanismJoint(StrEnum):
    """How a task's part yields (``TaskMechanism``)."""

    HINGE = "hinge"  # turns about the axis (a cap, a nut)
    SLIDE = "slide"  # moves along it (a blade's cut)


@dataclass(frozen=True)
class TaskMechanism:
    """The task as a mechanism, for executing a plan in a physics simulation
    (``lgp_force.sim``; the planner does not use it): the part ``part`` (a body of the
    task's object; None: a cut, a sliver of the object under the tool's contact that the
    simulation makes) moves relative to the object by a ``joint`` along / about
    ``axis_F`` (unit, in the task frame F), and the task is done when it has moved
    ``travel`` [rad | m] in that direction. It moves only against ``resist`` [N m | N]
    (a Coulomb resistance: the generalised force along the axis must exceed it -- the
    stage's torque or least force) and, with ``gate`` = (force [N], unit axis in F), only
    while pushed along that axis with at least that force (a childproof cap's push).
    ``driven_by``: "keyframe" -- the effector moves it at its keyframe; "motion" -- the
    plan's motion into the keyframe moves it (a continued contact, the blade drawn
    through the cut), the part being the one of the task it ``follows``."""

    joint: MechanismJoint
    axis_F: tuple[float, float, float]
    travel: float
    resist: float
    part: str | None = None
    gate: tuple[float, tuple[float, float, float]] | None = None
    driven_by: str = "keyframe"

    def to_json(self, follows: str | None = None) -> dict:
        return {"joint": self.joint.value, "axis_F": list(self.axis_F), "travel": self.travel,
                "resist": self.resist, "part": self.part,
                "gate": None if self.gate is None else {"force": self.gate[0],
                                                        "axis_F": list(self.gate[1])},
                "driven_by": self.driven_by, "follows": follows}


@dataclass(frozen=True)
class ForcefulTask:
    """A forceful action's task: ``stage`` applied to ``obj`` at its frame ``frame`` (z out
    of the worked face), reached by the ``grasp`` contact (a grasp on the worked part),
    hand patches or a tool on the face (``face_radius`` [m], ``face_material``,
    ``face_part``: the body touched). ``what`` describes the fixed part of the stage for
    messages (e.g. "twist"), with its size ``required`` in ``required_unit``, given
    explicitly: "N" when the fixed part is a force, "N m" when it is a torque (checked; a
    fixed part that mixes a force and a torque has no one unit and is refused -- give one
    of them as a stage parameter). A stage without a fixed part (a band alone) takes any
    unit; its messages use the band's."""

    obj: str
    frame: str
    stage: WrenchStage
    face_radius: float
    face_material: str
    grasp: GraspSpec | None
    face_part: str
    what: str
    required_unit: str
    #: the task frame slides along ``offset_axis`` (unit, in its own axes) by a decision
    #: variable u in this range [m] (where along the part the task acts, e.g. a cut's
    #: position); None: fixed
    offset_range: tuple[float, float] | None = None
    offset_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    #: the tool's contact frame keeps x_J along x_F (no free angle about the face normal;
    #: e.g. a blade's edge across a vegetable). False: only the normals are aligned
    aligned: bool = False
    #: the tool's contact model for this task (None: ``ToolSpec.contact``)
    tool_contact: ContactModel | None = None
    #: the schema of the forceful action this one continues (same tool, object and task
    #: frame): the tool, never released, is moved from its pose there by s along that
    #: contact frame's x axis, s in ``stroke`` [m] (a blade drawn along its edge); the
    #: contact frame stays where it was on the face. None: a new contact
    follows: str | None = None
    stroke: tuple[float, float] | None = None
    #: False: the effector stays in contact for the action that follows this one (no
    #: retreat pose after it)
    retreat: bool = True
    #: the task as a mechanism (what a simulation of the plan executes); None: none
    mechanism: TaskMechanism | None = None

    def __post_init__(self) -> None:
        w0 = np.asarray(self.stage.w0, float)
        force, torque = bool(np.any(w0[:3] != 0.0)), bool(np.any(w0[3:] != 0.0))
        expected = {(True, False): "N", (False, True): "N m"}.get((force, torque))
        if force and torque:
            raise ValueError(f"task on {self.obj!r}: the fixed part of stage "
                             f"{self.stage.name!r} mixes a force and a torque (its size has no "
                             "unit); make one of them a stage parameter")
        if expected is not None and self.required_unit != expected:
            raise ValueError(f"task on {self.obj!r}: the fixed part of stage "
                             f"{self.stage.name!r} is a {'force' if force else 'torque'}, so "
                             f"required_unit must be {expected!r}, not {self.required_unit!r}")
        if not isinstance(self.required_unit, str) or not self.required_unit:
            raise ValueError(f"task on {self.obj!r}: required_unit must be a unit")


@dataclass(frozen=True)
class GripperSpec:
    """Parallel-jaw hand data: pads' friction material, pad radius, grip force range [N]."""

    pad_material: str
    pad_radius: float
    grip_min: float
    grip_max: float
    c_disc: float = 0.6
