"""Cutting domain: every physical number in one place, with the hand calculations behind them.

Values follow the seed paper's code where it gave them (pads-knife 0.6, pads-vegetable 0.8,
vise-vegetable 0.8, knife-vegetable 0.5; grip 40 N per pad, pad radius 0.02 m; a soft cut
pressing 3 N and slicing 0.5 N with 0.1 N down); the rest are ours, chosen so the hand
calculations below hold. Every one is overridable by key (``lgp-force params cutting``).

Layout (W: table top z = 0, x away from the robots; the Pandas of the other domains at
(0, +-0.30) on their pedestals). A hand gripping the knife from the side (pads on the
handle's top and bottom) stands on end: the Panda hand reaches 0.125 m below its TCP, so
what is cut from the side is raised:

* the **knife** stands on its edge in a holder 0.12 m high (a block under the blade only,
  so the fingers reach around the overhanging handle): heel at (0.33, 0.40), tip along
  -y_W with one arm; at (0.64, -0.22), tip along +x_W (beyond the board and the holding
  hand) with two;
* the **vegetable** (a box) lies on the table (``vise``) or on the cutting board
  (``board*``) at a seeded random pose: centre x in [0.40, 0.48], y in [-0.05, 0.01], yaw
  pi/2 +- 0.3 (table) or x in [0.457, 0.463], y in [-0.09, -0.01], yaw pi/2 +- 0.05
  (board); its length along world y, its grasp end (x_O >= 0.055) toward +y;
* the **vise** at (0.48, 0.25) on a 0.04 x 0.09 m column (bed 0.10 m up), jaws closing
  along world y, with the **blocker** (a wooden block) standing between its open jaws; a
  free spot of the table (``tray``, at (0.27, -0.25)) to put it down;
* the **cutting board** on its stand (0.08 x 0.34 m, top 0.12 m up, at (0.46, -0.05)) is
  fixed to the table: only the vegetable's friction on it matters (the board-table pair
  is not a parameter). Narrow across, so a side-gripping hand passes beside it.

Frames. Knife K: origin at the heel of the edge (where blade and handle meet, on the edge
line), x toward the tip, z toward the spine; the blade (0.14 x 0.002 x 0.045 m) spans x in
[0, 0.14], the handle (0.11 x 0.018 x 0.022 m) x in [-0.11, 0], its axis 0.035 m above
the edge (level with the spine). The edge frame J (``ToolSpec.X_OJ``) sits on the edge
0.06 m from the heel, z_J down (into the vegetable), x_J = x_K; the slice draws the knife
back toward the handle by 0.05-0.07 m, so the edge point in the cut ends 0.11-0.13 m from
the heel. Vegetable O: origin at the centre of its bottom face, x along its length; the
cut frame ``top`` on its top face has x_F = -y_O (the edge's direction across the
vegetable, tip away from the robots), z_F up; the cut slides along x_O by u in [-0.07,
0.03] (the part that may be cut; the grasp end stays whole).

Hand calculations (``tests/test_cutting.py`` re-derives them through the CLI; N, m):

* knife grasps, pads mu = 0.6 on the handle, N = 40 N per pad, r = 0.02, c = 0.6: force
  limit 2 mu N = 48 N; pivot limit about the pad normal 2 mu N c r = 0.576 N m;
* top grasp (pads on the handle's sides, from above): a press F at the edge frame, at
  the lever 0.06 - h from the grasp (h in [-0.09, -0.03] along the handle: lever 0.09 to
  0.15 m), is a pivot torque tau_y = F lever about the pad normal, less the knife's weight
  (0.47 N at x = 0.031: 0.029 N m at h = -0.03). Largest press: 0.09 F - 0.029 = 0.576
  -> F = 6.7 N (the force term (F / 48)^2 takes 1 %: 6.66 N): the banana's 3 N holds
  (band 3 - 6.7 N), the cucumber's 12 N needs 1.05 N m > 0.576 N m: infeasible whatever
  the grasp's offset (the relaxation's certified bound, the grasp offset's product with
  the press lifted to its McCormick envelope, is 6.87 N);
* side grasp (pads on the handle's top and bottom, from the side): the press is along the
  pad normal (the fingers' geometry) and its lever tilts the knife about the approach
  axis (DESIGN 3(a) revised, issue 25): the pads' pressure holds 2 N r = 2 x 40 x 0.02 =
  1.6 N m, their friction couple across the 0.022 m handle up to mu N w = 0.6 x 40 x
  0.022 = 0.53 N m more: 2.13 N m, which the 12 N press holds at every lever up to
  0.177 m (the handle's offsets give 0.09-0.15 m) and the 20 N bound up to 0.106 m (the
  plans grasp near the blade: a verified band of 12-20 N); the slice's 3 N along the
  handle meets the force limit (48 N);
* board friction (vegetable on the board, mu = 0.4): the press is vertical (the board
  carries it); the slice's along-edge force must be carried by friction, at most
  mu (m g + F_down): cucumber 0.4 (2.94 + 1.5) = 1.78 N < 3 N -> infeasible (and the
  slice's tipping moment 0.045 x 3 = 0.135 N m exceeds (W/2) N = 0.0225 x 4.44 = 0.10 N m);
  banana 0.4 (1.47 + 0.1) = 0.63 N >= 0.5 N (tipping 0.035 x 0.5 = 0.018 <= 0.02 x 1.57 =
  0.031 N m); off the centre the slice also twists it (u x 0.5 N m), which the corners'
  friction (simply supported beam load model) holds only near the centre: the planner
  chooses u;
* table friction (mu = 0.25, laminate): banana 0.25 x 1.57 = 0.39 N < 0.5 N, cucumber
  0.25 x 4.44 = 1.1 N < 3 N: on the table neither cut holds, so ``vise`` uses the vise;
* the vise (jaw force 60 N, mu = 0.8 on the vegetable) and a second arm's grasp (pads 0.8,
  40 N) take the slice along their closing direction by geometry; the support carries the
  press.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lgp_force.model import robot, workcell
from lgp_force.model.geometry import Shape
from lgp_force.model.params import Param, ParamTable, friction_param
from lgp_force.model.scene import Footprint, Movable, Part, Scene, SurfaceRegion, Vise
from lgp_force.model.tasks import (
    ContactModel,
    ForcefulTask,
    GraspKind,
    GraspSpec,
    GripperSpec,
    MechanismJoint,
    TaskMechanism,
    ToolSpec,
    WrenchStage,
)

POS = (1e-6, 10.0)

#: the vegetables: (length, width, height) [m] of the box, hard or soft
VEGETABLES = {"cucumber": (0.20, 0.045, 0.045), "banana": (0.18, 0.04, 0.035)}
BLADE = (0.14, 0.002, 0.045)  # length, thickness, height [m]
HANDLE = (0.11, 0.018, 0.022)  # length, thickness, height [m]
HANDLE_Z = 0.035  # the handle's axis above the edge (level with the spine) [m]
EDGE_X = 0.06  # the edge frame (where the blade presses) from the heel [m]
#: the slice draws the blade back toward the handle by 0.05 m (the checker's least
#: straight line) to 0.07 m: the edge point in the cut moves to 0.11-0.13 m (tip: 0.14)
STROKE = (-0.07, -0.05)
CUT_RANGE = (-0.07, 0.03)  # the cut's position along the vegetable x_O [m]
CUT_DEPTH = 0.003  # [m] how far the press sinks the blade into the cut (its mechanism)
GRIP_Z = 0.027  # a hand grasping a vegetable: TCP height above its base [m]
BLOCKER = (0.05, 0.04, 0.08)  # length (along x_O = world y in the vise), width, height [m]
#: the cutting board on its stand (top 0.12 m: a hand gripping the knife from the side
#: reaches 0.125 m below its TCP), narrow across (x) so that hand passes beside it
BOARD_XY, BOARD_SIZE, BOARD_T = (0.46, -0.05), (0.08, 0.34), 0.12
#: the knife's heel on the holder and its yaw per setting (one arm: the tip along -y_W,
#: near the left arm; two arms: along +x_W, beyond the board and the holding hand, within
#: both arms' reach); the holder's height [m]
HOLDERS = {"vise": ((0.33, 0.40), -np.pi / 2), "board": ((0.33, 0.40), -np.pi / 2),
           "board-two-arm": ((0.64, -0.22), 0.0)}
HOLDER_H = 0.12
TRAY_XY, TRAY_SIZE = (0.27, -0.25), (0.12, 0.12)  # a free spot of the table (the blocker's)
VISE_XY, VISE_BED = (0.48, 0.25), 0.10  # the vise on a 0.04 x 0.09 m column, bed 0.10 m up
JAW = (0.04, 0.02, 0.02)  # jaw box [m]; its bottom 3 mm above the bed
ROBOT_BASES = workcell.ROBOT_BASES  # the shared work cell (``lgp_force.model.workcell``)

#: seeded start poses of the vegetable: on the table (vise setting) or on the board
RANDOM_POSE_RANGES = {
    "table": {"pose.vegetable.x": (0.40, 0.48), "pose.vegetable.y": (-0.05, 0.01),
              "pose.vegetable.yaw": (np.pi / 2 - 0.3, np.pi / 2 + 0.3)},
    "board": {"pose.vegetable.x": (0.457, 0.463), "pose.vegetable.y": (-0.09, -0.01),
              "pose.vegetable.yaw": (np.pi / 2 - 0.05, np.pi / 2 + 0.05)},
}


def default_params() -> ParamTable:
    """The cutting domain's parameters with units (``KEY VALUE UNIT``)."""
    return ParamTable([
        Param("mass.knife", 0.048, "kg", 1e-3, 5.0, "kitchen knife (blade 0.14 m)"),
        Param("mass.cucumber", 0.30, "kg", 1e-3, 5.0, "cucumber (0.20 x 0.045 x 0.045 m)"),
        Param("mass.banana", 0.15, "kg", 1e-3, 5.0, "peeled banana (0.18 x 0.04 x 0.035 m)"),
        Param("mass.blocker", 0.20, "kg", 1e-3, 5.0, "wooden block standing in the vise"),
        Param("task.press.cucumber", 12.0, "N", 0.0, 200.0, "least press that cuts a cucumber"),
        Param("task.press_max.cucumber", 20.0, "N", 0.0, 200.0, "press bound (controller)"),
        Param("task.slice.cucumber", 3.0, "N", 0.0, 100.0, "slice: force along the edge"),
        Param("task.slice_down.cucumber", 1.5, "N", 0.0, 100.0, "slice: its downward part"),
        Param("task.press.banana", 3.0, "N", 0.0, 200.0, "least press that cuts a banana"),
        Param("task.press_max.banana", 8.0, "N", 0.0, 200.0, "press bound (controller)"),
        Param("task.slice.banana", 0.5, "N", 0.0, 100.0, "slice: force along the edge"),
        Param("task.slice_down.banana", 0.1, "N", 0.0, 100.0, "slice: its downward part"),
        *robot.hand_params(grip_max=40.0, pad_radius=0.02,
                           grip_max_doc="grip force per pad (the paper's code)"),
        Param("radius.edge", 0.003, "m", *POS, "the blade's edge on the skin, as a patch"),
        Param("vise.force", 60.0, "N", 0.0, 5000.0, "vise jaw clamping force"),
        Param("vise.open_width", 0.08, "m", 0.01, 0.3,
              "open jaws' gap: the 0.045 m cucumber plus 1.75 cm per side"),
        friction_param("pad", "knife", "normal(0.6,0.1)",
                       "finger pads on the knife's handle (oily: uncertain)"),
        friction_param("pad", "vegetable", 0.8, "finger pads on a vegetable"),
        friction_param("pad", "wood", 0.6, "finger pads on the wooden blocker"),
        friction_param("vise_jaw", "vegetable", 0.8, "vise jaws on a vegetable"),
        friction_param("knife", "vegetable", 0.5, "the blade's edge on the skin"),
        friction_param("vegetable", "board", 0.4, "a vegetable on the wooden board"),
        friction_param("vegetable", "table", 0.25, "a vegetable on the laminate table"),
        Param("pose.vegetable.x", 0.45, "m", 0.2, 0.9, "vegetable centre x (random per seed)"),
        Param("pose.vegetable.y", -0.06, "m", -0.6, 0.6, "vegetable centre y"),
        Param("pose.vegetable.yaw", np.pi / 2, "rad", -np.pi, np.pi, "vegetable yaw"),
    ])


def _tr(x, y, z, yaw=0.0) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, z], dtype=float))


def knife_object(P: ParamTable, at: str) -> Movable:
    """The knife K standing on its edge in the holder (module docstring). Centre of mass:
    blade 0.033 kg at x = 0.07, handle 0.015 kg at x = -0.055 -> x = 0.031, z = 0.02."""
    L, t, H = BLADE
    parts = (
        Part("knife/blade", Shape("box", BLADE), _tr(L / 2, 0, H / 2), "knife"),
        Part("knife/handle", Shape("box", HANDLE), _tr(-HANDLE[0] / 2, 0, HANDLE_Z), "knife"),
    )
    frames = {"base": pin.SE3.Identity(), "handle": _tr(0, 0, HANDLE_Z),
              "edge": _tr(EDGE_X, 0, 0)}
    return Movable("knife", parts, P["mass.knife"], (0.031, 0.0, 0.025), "knife",
                   Footprint("rect", (L, t)), frames,
                   _tr(*HOLDERS[at][0], HOLDER_H, HOLDERS[at][1]), "holder")


def vegetable_object(P: ParamTable, kind: str, support: str, top_z: float) -> Movable:
    """A vegetable box on ``support`` (O at its bottom centre, x along it)."""
    L, W, H = VEGETABLES[kind]
    parts = (Part(f"{kind}/body", Shape("box", (L, W, H)), _tr(0, 0, H / 2), "vegetable"),)
    frames = {"base": pin.SE3.Identity(), "grip": _tr(0, 0, GRIP_Z),
              "top": _tr(0, 0, H, -np.pi / 2)}
    X = _tr(P["pose.vegetable.x"], P["pose.vegetable.y"], top_z, P["pose.vegetable.yaw"])
    return Movable(kind, parts, P[f"mass.{kind}"], (0.0, 0.0, H / 2), "vegetable",
                   Footprint("rect", (L, W)), frames, X, support)


def blocker_object(P: ParamTable) -> Movable:
    """The wooden blocker between the open jaws, its x_O along world y (the pads close
    along world x, away from the jaws)."""
    L, W, H = BLOCKER
    parts = (Part("blocker/body", Shape("box", BLOCKER), _tr(0, 0, H / 2), "wood"),)
    frames = {"base": pin.SE3.Identity(), "grip": _tr(0, 0, H - 0.02)}  # palm above the top
    return Movable("blocker", parts, P["mass.blocker"], (0.0, 0.0, H / 2), "wood",
                   Footprint("rect", (L, W)), frames, _tr(*VISE_XY, VISE_BED, np.pi / 2), "vise",
                   rests_also=("vise_bed",))


def vise_fixture(P: ParamTable, kind: str) -> Vise:
    """The vise: jaws closing along world y on the vegetable's width; G_v: y = closing
    (world y), z = approach (world x), x = -world z, at the jaws' centre height."""
    W = VEGETABLES[kind][1]
    z_jaw = VISE_BED + 0.003 + JAW[2] / 2

    def jaws(half_gap):
        return tuple(Part(f"vise/jaw_{side}", Shape("box", JAW),
                          _tr(VISE_XY[0], VISE_XY[1] + s * (half_gap + JAW[1] / 2), z_jaw),
                          "vise_jaw") for side, s in (("a", 1.0), ("b", -1.0)))

    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    bed = SurfaceRegion("vise_bed", "table", VISE_XY, (0.004, 0.004), VISE_BED, VISE_BED)
    return Vise("vise", pin.SE3(R, np.array([*VISE_XY, z_jaw])), P["vise.force"], "vise_jaw",
                jaws(W / 2), jaws(P["vise.open_width"] / 2), bed)


def build_scene(P: ParamTable, *, kind: str, robots: tuple[str, ...], vise: bool,
                board: bool, holder: str) -> Scene:
    """The scene of a setting (``holder``: the key of ``HOLDERS``)."""
    table = workcell.table()
    (hx, hy), yaw = HOLDERS[holder]
    d = (np.cos(yaw), np.sin(yaw))  # under the blade only
    size = (0.03 + 0.10 * abs(d[0]), 0.03 + 0.10 * abs(d[1]))
    surfaces = [table, SurfaceRegion("holder", "holder", (hx + 0.075 * d[0], hy + 0.075 * d[1]),
                                     size, HOLDER_H, HOLDER_H)]
    if vise:  # a marked spot of the (laminate) table, clear of the vise and the knife
        surfaces.append(SurfaceRegion("tray", "table", TRAY_XY, TRAY_SIZE, 0.001, 0.001))
    if board:
        surfaces.append(SurfaceRegion("board", "board", BOARD_XY, BOARD_SIZE, BOARD_T,
                                      BOARD_T))
    veg = vegetable_object(P, kind, "board" if board else "table", BOARD_T if board else 0.0)
    movables = [veg, knife_object(P, holder)]
    vises, statics = (), ()
    if vise:
        vises = (vise_fixture(P, kind),)
        movables.append(blocker_object(P))
        statics = (Part("vise_bed", Shape("box", (0.04, 0.09, VISE_BED)),
                        _tr(*VISE_XY, VISE_BED / 2), "steel"),)
    return Scene(workcell.robot_specs(robots), table, tuple(surfaces), vises, tuple(movables),
                 P, static_parts=workcell.pedestals(robots) + statics)


def gripper(P: ParamTable) -> GripperSpec:
    """The Panda hand (``lgp_force.model.robot.gripper``)."""
    return robot.gripper(P)


def knife_grasps(P: ParamTable) -> dict[str, GraspSpec]:
    """The knife's two grasps on its handle, each with its offset h along the handle in
    [-0.09, -0.03] m (the pads, radius 0.02, on the handle; the fingers 0.03 m or more from
    the blade): ``top`` (BAR: from above, pads on the handle's sides, opening = its 0.018
    m thickness) and ``side`` (BAR_SIDE: from the side, pads on its top and bottom,
    opening = its 0.022 m height)."""
    h = (-0.09, -0.03)
    return {
        "top": GraspSpec("knife", "handle", GraspKind.BAR, h, HANDLE[1] / 2, "knife",
                         "knife/handle"),
        "side": GraspSpec("knife", "handle", GraspKind.BAR_SIDE, h, HANDLE[2] / 2, "knife",
                          "knife/handle"),
    }


def grasps(P: ParamTable, kind: str) -> dict[str, GraspSpec]:
    """How each object is grasped to carry or hold it (the knife: its side grasp unless a
    pick names one, ``knife_grasps``)."""
    L, W, _ = VEGETABLES[kind]
    return {
        # across its width from above at the grasp end (pads inside its length)
        kind: GraspSpec(kind, "grip", GraspKind.BAR, (0.055, L / 2 - 0.02), W / 2,
                        "vegetable", f"{kind}/body"),
        "blocker": GraspSpec("blocker", "grip", GraspKind.BAR, (-0.005, 0.005),
                             BLOCKER[1] / 2, "wood", "blocker/body"),
        "knife": knife_grasps(P)["side"],
    }


def tool(P: ParamTable) -> ToolSpec:
    """The knife: its edge frame J (z_J down into the vegetable, x_J along the edge toward
    the tip) pressed onto the cut along z_J; the blade is what touches."""
    X_OJ = pin.SE3(np.diag([1.0, -1.0, -1.0]), np.array([EDGE_X, 0.0, 0.0]))
    return ToolSpec("knife", knife_grasps(P)["side"], X_OJ, ContactModel.PATCH,
                    P["radius.edge"], "knife", ("knife/blade",), (0.0, 0.0, 1.0))


def cut_tasks(P: ParamTable, kind: str) -> dict[str, ForcefulTask]:
    """The cut's two forceful actions, applied TO the vegetable at the cut frame F (x_F
    along the edge, z_F up, at u in ``CUT_RANGE`` along the vegetable):

    * ``press``: ``w_F = F (0, 0, -1, 0, 0, 0)``, F in [task.press.<kind>,
      task.press_max.<kind>] (a variable whose band the plan reports), through the edge
      on the skin (a patch, knife-vegetable friction); the blade stays in the cut;
    * ``slice``: the blade drawn back by |s|, s in ``STROKE``, along its edge from where
      it pressed (toward the handle), dragging the vegetable along -x_F:
      ``w_F = (-F_s, 0, -F_d, 0, 0, 0)`` (task.slice / task.slice_down); the blade in the
      cut transmits it (a rigid pair: the slice force is the cut's resistance, not
      friction).
    """
    L, W, H = VEGETABLES[kind]
    lo, hi = P[f"task.press.{kind}"], P[f"task.press_max.{kind}"]
    press = WrenchStage("press", (0.0,) * 6, basis=((0.0, 0.0, -1.0, 0.0, 0.0, 0.0),),
                        params=("press",), bounds=((lo, hi),), units=("N",), band="press")
    slice_ = WrenchStage("slice", (-P[f"task.slice.{kind}"], 0.0,
                                   -P[f"task.slice_down.{kind}"], 0.0, 0.0, 0.0))
    offset = (0.0, 1.0, 0.0)  # u along x_O = y_F
    common = dict(obj=kind, frame="top", face_radius=W / 2, face_material="vegetable",
                  grasp=None, face_part=f"{kind}/body", offset_range=CUT_RANGE,
                  offset_axis=offset, aligned=True)
    # the cut yields to a press of at least task.press (the blade sinks CUT_DEPTH into it)
    # and then to the slice's force along the edge, drawn across the vegetable's width W
    # (the least stroke, 0.05 m, exceeds it)
    sink = TaskMechanism(MechanismJoint.SLIDE, (0.0, 0.0, -1.0), CUT_DEPTH, lo)
    draw = TaskMechanism(MechanismJoint.SLIDE, (-1.0, 0.0, 0.0), W,
                         P[f"task.slice.{kind}"], driven_by="motion")
    return {
        "press": ForcefulTask(stage=press, what="press force", required_unit="N",
                              tool_contact=ContactModel.PATCH, retreat=False, mechanism=sink,
                              **common),
        "slice": ForcefulTask(stage=slice_, what="slice force", required_unit="N",
                              tool_contact=ContactModel.RIGID, follows="press", stroke=STROKE,
                              mechanism=draw, **common),
    }
