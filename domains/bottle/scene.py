"""Childproof-bottle domain: every physical number in one place (DESIGN section 8).

Values are ours (the paper's numbers were lost) and chosen so the documented hand
calculations hold; every one is overridable by key (``lgp-force params bottle``).

Layout (W: table top z = 0, x away from the robots): two Pandas at (0, +-0.30, 0) facing
+x ("left" at +y); the table region spans x in [0.2, 0.9], y in [-0.6, 0.6]; the bottle
starts at a seeded random pose in x in [0.42, 0.58], y in [-0.06, 0.06]; blue mat at
(0.40, 0.25), red mat at (0.40, -0.22); the vise at (0.62, 0.24) (jaws close along y);
the pusher tool stands upright in a rack at (0.30, 0.0); each arm stands on a 0.24 m square
steel pedestal, top at z = 0.

Hand calculations (the margins the tests re-derive with the full model):
* table torsion capacity at the largest push: c r mu (F + m g) =
  0.6 * 0.04 * 0.15 * (40 + 2.94) = 0.155 N m < 0.25 N m  -> table fixturing infeasible;
* blue mat (0.5): F >= 0.25 / (0.6*0.04*0.5) - 2.94 = 17.9 N; red mat (0.9): F >= 8.6 N
  (the task's 10 N minimum governs);
* palm (mu 0.8, r 0.02): F >= 0.25 / (0.6*0.02*0.8) = 26.0 N; fingertips (1.0, r 0.012):
  F >= 34.7 N (band 34.7-40 N); tool tip (0.9, r 0.02): F >= 23.1 N;
* grasp on the cap (pads 0.6, R 0.02): N >= 0.25 / (2*0.6*0.02) = 10.4 N per pad.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lgp_force.model import robot, workcell
from lgp_force.model.geometry import Shape
from lgp_force.model.params import FRICTION_RANGE, Param, ParameterError, ParamTable, friction_param
from lgp_force.model.robot import PALM_DEPTH
from lgp_force.model.scene import Footprint, Movable, Part, Scene, SurfaceRegion, Vise
from lgp_force.model.tasks import (
    ContactModel,
    ForcefulTask,
    GraspKind,
    GraspSpec,
    GripperSpec,
    HandPatch,
    MechanismJoint,
    TaskMechanism,
    ToolSpec,
    WrenchStage,
)

POS = (1e-6, 10.0)  # generic positive length range [m]


def default_params() -> ParamTable:
    """The bottle domain's parameters with units (``KEY VALUE UNIT``)."""
    return ParamTable([
        Param("mass.bottle", 0.3, "kg", 1e-3, 20.0, "bottle with contents"),
        Param("mass.pusher", 0.15, "kg", 1e-3, 5.0, "pusher tool"),
        Param("radius.bottle_base", 0.04, "m", *POS, "base (foot) radius: the support patch"),
        Param("radius.bottle_body", 0.035, "m", *POS, "body radius where a hand or vise grips"),
        Param("radius.cap", 0.02, "m", *POS, "cap radius"),
        Param("height.bottle_body", 0.17, "m", *POS, "height of the body (base to cap)"),
        Param("height.cap", 0.03, "m", *POS, "cap height"),
        Param("task.push_min", 10.0, "N", 0.0, 500.0, "push-twist: least downward push"),
        Param("task.push_max", 40.0, "N", 0.0, 500.0, "controller's commanded-force limit"),
        Param("task.twist", 0.25, "N m", 0.0, 50.0, "push-twist: torque about the cap axis"),
        *robot.hand_params(grip_max=70.0, pad_radius=0.008, palm_radius=0.03,
                           fingertips_radius=0.012),
        Param("radius.pusher_tip", 0.02, "m", *POS, "pusher rubber tip radius"),
        Param("radius.pusher_rod", 0.012, "m", *POS, "pusher rod radius (grasped)"),
        Param("vise.force", 150.0, "N", 0.0, 5000.0, "vise jaw clamping force"),
        Param("vise.open_width", 0.11, "m", 0.01, 0.3,
              "open jaws' gap: the 0.08 m foot plus 1.5 cm clearance per side"),
        friction_param("bottle", "table", 0.15, "bottle base on the wooden table"),
        friction_param("bottle", "blue_mat", 0.5, "bottle base on the blue rubber mat"),
        friction_param("bottle", "red_mat", 0.9, "bottle base on the red rubber mat"),
        friction_param("pad", "cap", 0.6, "finger pads on the cap"),
        friction_param("pad", "bottle", 0.6, "finger pads on the bottle body"),
        friction_param("pad", "pusher", 0.6, "finger pads on the pusher rod"),
        friction_param("palm", "cap", 0.8, "palm on the cap top"),
        friction_param("fingertip", "cap", 1.0, "fingertips on the cap top"),
        friction_param("rubber_tip", "cap", 0.9, "pusher rubber tip on the cap top"),
        friction_param("vise_jaw", "bottle", 0.5, "vise jaws on the bottle body"),
        Param("friction_spread.bottle.table", 0.03, "-", *FRICTION_RANGE, "std of mu"),
        Param("friction_spread.bottle.blue_mat", 0.08, "-", *FRICTION_RANGE, "std of mu"),
        Param("friction_spread.bottle.red_mat", 0.1, "-", *FRICTION_RANGE, "std of mu"),
        Param("pose.bottle.x", 0.5, "m", 0.2, 0.9, "bottle start x (random per seed if unset)"),
        Param("pose.bottle.y", 0.0, "m", -0.6, 0.6, "bottle start y"),
        Param("pose.bottle.yaw", 0.0, "rad", -np.pi, np.pi, "bottle start yaw"),
    ])


#: keys whose value the problem draws at random per seed unless overridden
RANDOM_POSE_RANGES = {
    "pose.bottle.x": (0.42, 0.58),
    "pose.bottle.y": (-0.06, 0.06),
    "pose.bottle.yaw": (-np.pi, np.pi),
}

ROBOT_BASES = workcell.ROBOT_BASES  # the shared work cell (``lgp_force.model.workcell``)
MATS = {"blue_mat": (0.40, 0.25), "red_mat": (0.40, -0.22)}
MAT_SIZE = (0.14, 0.14)
MAT_THICKNESS = 0.005
VISE_XY = (0.62, 0.30)
PUSHER_XY = (0.30, 0.0)
PUSHER_ROD = 0.14  # [m] length of the pusher's rod above its 0.01 m tip
CAP_TURN = 30.0  # [deg] the cap's turn that opens it (the task's mechanism)


def _tr(x, y, z, yaw=0.0) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, z], dtype=float))


def bottle_object(P: ParamTable, X_W: pin.SE3, support: str) -> Movable:
    """The bottle: a foot (base radius), a body, a cap. O at the base centre, z up."""
    rb, rB, rc = P["radius.bottle_base"], P["radius.bottle_body"], P["radius.cap"]
    hB, hc = P["height.bottle_body"], P["height.cap"]
    foot = 0.01
    parts = (
        Part("bottle/foot", Shape("cylinder", (rb, foot)), _tr(0, 0, foot / 2), "bottle"),
        Part("bottle/body", Shape("cylinder", (rB, hB - foot)), _tr(0, 0, foot + (hB - foot) / 2),
             "bottle"),
        Part("bottle/cap", Shape("cylinder", (rc, hc)), _tr(0, 0, hB + hc / 2), "cap"),
    )
    frames = {
        "base": pin.SE3.Identity(),
        "body": _tr(0, 0, 0.0),
        "cap": _tr(0, 0, hB + hc / 2),
        "cap_top": _tr(0, 0, hB + hc),
    }
    com = (0.0, 0.0, 0.45 * hB)
    return Movable("bottle", parts, P["mass.bottle"], com, "bottle", Footprint("disc", (rb,)),
                   frames, X_W, support)


def pusher_object(P: ParamTable) -> Movable:
    """Pusher tool standing upright in its rack: rubber tip disc at the bottom, a rod."""
    rt, rr = P["radius.pusher_tip"], P["radius.pusher_rod"]
    tip, rod = 0.01, PUSHER_ROD
    parts = (
        Part("pusher/tip", Shape("cylinder", (rt, tip)), _tr(0, 0, tip / 2), "rubber_tip"),
        Part("pusher/rod", Shape("cylinder", (rr, rod)), _tr(0, 0, tip + rod / 2), "pusher"),
    )
    frames = {"base": pin.SE3.Identity(), "rod": _tr(0, 0, tip)}
    return Movable("pusher", parts, P["mass.pusher"], (0.0, 0.0, tip + rod / 2), "rubber_tip",
                   Footprint("disc", (rt,)), frames, _tr(*PUSHER_XY, 0.0), "table")


def build_scene(P: ParamTable, *, robots: tuple[str, ...], mats: tuple[str, ...],
                vise: bool, pusher: bool) -> Scene:
    table = workcell.table()
    surfaces = [table]
    for m in mats:
        surfaces.append(SurfaceRegion(m, m, MATS[m], MAT_SIZE, MAT_THICKNESS, MAT_THICKNESS))
    vises = []
    if vise:
        rB = P["radius.bottle_body"]
        jaw = (0.05, 0.02, 0.06)  # jaw box [m]
        z_jaw = 0.015 + jaw[2] / 2
        def jaws(half_gap):
            return tuple(
                Part(f"vise/jaw_{side}", Shape("box", jaw),
                     _tr(VISE_XY[0], VISE_XY[1] + s * (half_gap + jaw[1] / 2), z_jaw),
                     "vise_jaw")
                for side, s in (("a", 1.0), ("b", -1.0)))
        half_open = P["vise.open_width"] / 2
        if half_open < P["radius.bottle_base"]:
            raise ParameterError(
                f"vise.open_width={P['vise.open_width']} m is narrower than the bottle's "
                f"foot ({2 * P['radius.bottle_base']} m)")
        # G_v: y = closing direction (world y), z = approach (world x) => x = -world z
        R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
        X_WG = pin.SE3(R, np.array([*VISE_XY, z_jaw]))
        bed = SurfaceRegion("vise", "table", VISE_XY, (0.004, 0.004), 0.0, 0.001)
        vises.append(Vise("vise", X_WG, P["vise.force"], "vise_jaw", jaws(rB), jaws(half_open),
                          bed))
    X_bottle = _tr(P["pose.bottle.x"], P["pose.bottle.y"], 0.0, P["pose.bottle.yaw"])
    movables = [bottle_object(P, X_bottle, "table")]
    if pusher:
        movables.append(pusher_object(P))
    # each arm stands on a steel pedestal whose top is level with the table top
    return Scene(workcell.robot_specs(robots), table, tuple(surfaces), tuple(vises),
                 tuple(movables), P, static_parts=workcell.pedestals(robots))


def gripper(P: ParamTable) -> GripperSpec:
    """The Panda hand (``lgp_force.model.robot.gripper``)."""
    return robot.gripper(P)


def hand_patches(P: ParamTable) -> dict[str, HandPatch]:
    """Palm (hand face between the open fingers) and the closed fingertips, in the TCP
    frame (``lgp_force.model.robot.hand_patches``: the palm 0.0234 m behind the TCP, the
    fingertips 0.015 m ahead of it)."""
    return robot.hand_patches(P, ("palm", "fingertips"))


def push_twist_task(P: ParamTable) -> ForcefulTask:
    """Push down on the cap and twist it open: applied TO the bottle at the cap top F (z
    out of the face), ``w_F = (0, 0, 0, 0, 0, tau) + F (0, 0, -1, 0, 0, 0)``: the twist
    ``tau`` (counter-clockwise seen from above: opening) plus a push ``F`` in
    [task.push_min, task.push_max] (the controller's commanded-force limit), a decision
    variable whose feasible band the plan reports."""
    # TCP height h above the cap's centre: the pads (radius 0.008) stay on the cap (h <=
    # height.cap / 2 - 0.008 = 0.007) and the closed fingertips (spheres of 0.015 at the
    # TCP's height, right above the body's rim) stay 2 mm above the body (h >= 0.002)
    cap_grasp = GraspSpec("bottle", "cap", GraspKind.TOP,
                          (0.002, P["height.cap"] / 2 - P["radius.pad"]), P["radius.cap"], "cap",
                          "bottle/cap")
    stage = WrenchStage("push_twist", (0.0, 0.0, 0.0, 0.0, 0.0, P["task.twist"]),
                        basis=((0.0, 0.0, -1.0, 0.0, 0.0, 0.0),), params=("push",),
                        bounds=((P["task.push_min"], P["task.push_max"]),), units=("N",),
                        band="push")
    # the cap turns open (about +z_F) against the twist, only while pushed down with at
    # least the least push (the childproof lugs); 30 degrees opens it
    cap = TaskMechanism(MechanismJoint.HINGE, (0.0, 0.0, 1.0), float(np.radians(CAP_TURN)),
                        P["task.twist"], "bottle/cap",
                        gate=(P["task.push_min"], (0.0, 0.0, -1.0)))
    return ForcefulTask("bottle", "cap_top", stage, P["radius.cap"], "cap", cap_grasp,
                        "bottle/cap", "twist", "N m", mechanism=cap)


def grasps(P: ParamTable) -> dict[str, GraspSpec]:
    """How each movable is grasped to carry or hold it."""
    hB = P["height.bottle_body"]
    return {
        # the body (radius 0.035) is wider than the palm clearance (PALM_DEPTH = 0.0234):
        # its axis lies 0.035 + 0.001 - 0.0234 = 0.0126 m beyond the TCP, the pads close on
        # the chord there (opening 2 sqrt(0.035^2 - 0.0126^2) = 0.065 m)
        "bottle": GraspSpec("bottle", "body", GraspKind.SIDE, (0.06, hB - 0.03),
                            P["radius.bottle_body"], "bottle", "bottle/body",
                            max(0.0, P["radius.bottle_body"] + 0.001 - PALM_DEPTH)),
        # TOP on the rod (0.14 m long above the tip): the palm (PALM_DEPTH behind the TCP)
        # stays above the rod's end (h >= 0.14 - 0.0234 + 0.001 = 0.118), the pads on it
        "pusher": GraspSpec("pusher", "rod", GraspKind.TOP,
                            (PUSHER_ROD - PALM_DEPTH + 0.001, PUSHER_ROD - P["radius.pad"]),
                            P["radius.pusher_rod"], "pusher", "pusher/rod"),
    }


def tool(P: ParamTable) -> ToolSpec:
    """The pusher: its rubber tip (a patch, z_J down out of the tip) pressed along its axis."""
    return ToolSpec("pusher", grasps(P)["pusher"], pin.SE3(np.diag([1.0, -1.0, -1.0]),
                    np.zeros(3)), ContactModel.PATCH, P["radius.pusher_tip"], "rubber_tip",
                    ("pusher/tip",), (0.0, 0.0, 1.0))
