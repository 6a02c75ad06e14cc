"""Domain-declared contact and task data the translator turns into constraints.

A domain declares, as data, how its objects can be grasped and touched and which wrench
a forceful action applies; ``lgp_force.translate`` is the only place that knows how this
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


@dataclass(frozen=True)
class GraspSpec:
    """A family of grasps on a round part of an object.

    TOP: ``p_T = X_OF * (0, 0, h)``, ``z_T = -z_F``; the yaw about z_F is free.
    SIDE: ``p_T = X_OF * (0, 0, h) - depth z_T`` (the axis ``depth`` beyond the TCP, so a
    part wider than the hand's palm clearance does not reach into the palm),
    ``x_T = +-z_F``; the angle about z_F is free. ``h`` in ``h_range`` [m]. The part is
    round about the grasp's a axis (TOP: a = z, SIDE: a = x) with radius ``round_radius``
    [m] (DESIGN 3(a)).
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


@dataclass(frozen=True)
class ToolSpec:
    """A hand-held pusher: grasped with ``grasp``; its tip patch at ``X_OTip`` (z into target)."""

    name: str
    grasp: GraspSpec
    X_OTip: pin.SE3
    tip_radius: float
    tip_material: str
    tip_part: str = ""  # the tool's body that touches the target


@dataclass(frozen=True)
class PushTwistTask:
    """Push along -z of a round face frame F and twist about +z_F (the task wrench).

    Applied to the object at F (cap top): ``w_F = (0, 0, -F_push, 0, 0, tau_twist)`` in the
    axes of the face's patch frame C (z_C = -z_F into the object), i.e. ``f_C = (0, 0, F)``,
    ``tau_C = (0, 0, -tau)``. ``F_push`` in ``[push_min, push_max]`` is a decision variable;
    push_max is the controller's commanded-force limit.
    """

    obj: str
    frame: str  # face frame on the object, z out of the face (cap top)
    push_min: float
    push_max: float
    twist: float
    face_radius: float
    face_material: str
    grasp: GraspSpec  # the grasp used by the 'grasp' contact
    face_part: str = ""  # the body whose face is pushed (e.g. "bottle/cap")


@dataclass(frozen=True)
class GripperSpec:
    """Parallel-jaw hand data: pads' friction material, pad radius, grip force range [N]."""

    pad_material: str
    pad_radius: float
    grip_min: float
    grip_max: float
    c_disc: float = 0.6
