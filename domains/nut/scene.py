"""Nut domain: every physical number in one place, with the hand calculations behind them.

Layout (W: table top z = 0, x away from the robots; the bottle domain's two Pandas on
their pedestals at (0, +-0.30)): a wooden beam (0.40 x 0.07 x 0.04 m) lies across the
table in front of the arms, its pose random per seed (centre x in [0.47, 0.53], y in
[-0.03, 0.03], yaw pi/2 +- 0.2: its length along world y, +x_B toward the left arm). A
bolt stands in its middle with the nut on it, the nut's centre 0.03 m above the beam (so
the fingers, which reach 0.015 m below the TCP, clear the beam). Three steel weights
stand on the table; the spanner lies on a rack (two wooden blocks, 0.04 m high, under
its head and its handle's end) so the fingers reach under the handle.

Beam frame B: origin at the centre of its bottom face, x along it, z up. Its footprint
on the table is the 0.40 x 0.07 rectangle: the friction-cone hull at its 4 corners (8
generators) with the simply supported beam load model (``chain.ConeHullModel``). The
weights go on ``beam_top`` (the beam's top face, centre x_B in [0.05, 0.10]: clear of
the nut and on the beam; clear of the spanner on the nut from x_B = 0.061 on,
``lgp_force.physics.placement``); a second arm holds it across its width at x_B in
[-0.185, -0.08].

Hand calculations (``tests/test_nut.py`` re-derives them through the CLI):

* the task: tighten the nut, a torque tau = 1.2 N m about the bolt (``task.torque``; a
  loose nut: ``--set task.torque=0.5``); a pure couple, so the fixture must resist a
  couple whatever the bolt's position;
* the fingers on the nut (pads mu 0.5 on steel, hex inscribed radius R = 0.012 m, grip
  up to 70 N per pad): twist limit 2 mu N R = 2 * 0.5 * 70 * 0.012 = 0.84 N m < 1.2 ->
  a tight nut needs the spanner (a loose one, 0.5 N m, needs N >= 41.7 N);
* the spanner's jaw on the hex is rigid; the hand's grasp across its flat handle (pads
  r = 0.008 m, mu 0.6, on the 0.02 m wide handle) meets the couple about its approach
  axis as a tilt (DESIGN 3(a) revised, issue 25): the pads' pressure holds at most
  2 N r = 2 x 70 x 0.008 = 1.12 N m < 1.2 N m at the hand's largest grip, so the pads'
  friction couple across the handle (at most mu N w = 0.6 x 70 x 0.02 = 0.84 N m) must
  carry the rest: N (2 r + mu w) = N x 0.028 m >= 1.2 N m needs N >= 42.9 N per pad (less
  the friction the spanner's 0.2 kg takes); the twist loads the arm (joint 7: 12 N m);
  the spanner grasp caps what any fixture can be asked for at 2 N r + (w / 2)
  sqrt((2 mu N)^2 - (m g)^2) = 1.12 + 0.01 sqrt(84^2 - 1.96^2) = 1.96 N m;
* the beam's own friction (mu 0.3 on the table, 0.7 kg: 6.87 N): a couple on the beam
  is resisted by opposite friction forces at its two ends, at most mu min(R_0, R_L) each
  over the lever L = 0.40 m (plus a little from the corners' 0.07 m width): 0.3 * 3.43 *
  0.40 = 0.41 N m < 1.2 -> friction alone cannot hold the twist;
* a weight m at x_B = 0.06 (the place nearest the centre) makes the end reactions R_0 =
  3.43 + 9.81 m * 0.35, R_L = 3.43 + 9.81 m * 0.65 (N); the smaller one governs: 2.6 kg
  -> 0.3 * 0.40 * 12.36 = 1.48 N m; 3.5 kg -> 1.85; 4.4 kg -> 2.22 N m, each > 1.2: every
  weight holds nominally; 0.5 kg -> 0.62 N m < 1.2 (``--set mass.weight_light=0.5``).
  (Conic-solver values, which add the width's share: 1.63 N m for the light weight; the
  medium and heavy weights' actions are capped by the spanner's grasp at 1.96 N m.)
* carrying a weight (TOP grasp at its top, pads on steel mu 0.42, the hand's full 70 N):
  2 mu N = 58.8 N >= 43.2 N for the 4.4 kg weight; its centre of mass 0.073 m below the
  grasp makes a horizontal acceleration a a torsion 4.4 a 0.073 about the pad normal,
  held up to 2 mu N c r = 0.28 N m: a <= 0.9 m/s^2, so the carry's timing holds the
  grasp's limits along the path (``lgp_force/motion/trajectory.py``: TOPP-RA rows at 0.8
  of the grasp's capacity).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lgp_force.model import robot, workcell
from lgp_force.model.geometry import Shape
from lgp_force.model.params import Param, ParamTable, friction_param
from lgp_force.model.robot import PALM_DEPTH
from lgp_force.model.scene import (
    Footprint,
    Movable,
    ObjectRegion,
    Part,
    Scene,
    SurfaceRegion,
)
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

#: the weights, lightest first (the search's tie order), with their nominal masses [kg]
WEIGHTS = {"weight_light": 2.6, "weight_medium": 3.5, "weight_heavy": 4.4}
#: steel cylinders of radius 0.035 m; heights from the nominal masses at 7850 kg/m^3
WEIGHT_RADIUS = 0.035
WEIGHT_HEIGHTS = {w: m / (7850.0 * np.pi * WEIGHT_RADIUS ** 2) for w, m in WEIGHTS.items()}
WEIGHT_XY = {"weight_light": (0.64, 0.30), "weight_medium": (0.55, 0.43),
             "weight_heavy": (0.40, 0.42)}

BEAM = (0.40, 0.07, 0.04)  # length, width, height [m]
BOLT_RADIUS, NUT_HEIGHT, NUT_ABOVE = 0.006, 0.02, 0.03  # [m]; NUT_ABOVE: nut centre over the beam
SPANNER_T = 0.008  # spanner thickness [m]
RACK_XY = (0.22, -0.06)  # the spanner's jaw centre on the rack
RACK_HEIGHT = 0.04
NUT_TURN = 30.0  # [deg] the nut's turn that tightens it (the task's mechanism)

ROBOT_BASES = workcell.ROBOT_BASES  # the shared work cell (``lgp_force.model.workcell``)

RANDOM_POSE_RANGES = {
    "pose.beam.x": (0.47, 0.53),
    "pose.beam.y": (-0.03, 0.03),
    "pose.beam.yaw": (np.pi / 2 - 0.2, np.pi / 2 + 0.2),
}


def default_params() -> ParamTable:
    """The nut domain's parameters with units (``KEY VALUE UNIT``)."""
    return ParamTable([
        Param("mass.beam", 0.7, "kg", 1e-3, 50.0, "wooden beam with its bolt and nut"),
        *(Param(f"mass.{w}", m, "kg", 1e-3, 20.0, "steel weight (radius 0.035 m)")
          for w, m in WEIGHTS.items()),
        Param("mass.spanner", 0.2, "kg", 1e-3, 5.0, "open-end spanner"),
        Param("task.torque", 1.2, "N m", 0.0, 50.0, "tightening torque about the bolt"),
        Param("radius.nut", 0.012, "m", *POS, "hex nut: inscribed radius (across flats / 2)"),
        *robot.hand_params(grip_max=70.0, pad_radius=0.008),
        friction_param("beam", "table", "normal(0.3,0.05)", "wooden beam on the wooden table"),
        friction_param("pad", "nut", 0.5, "finger pads on the steel nut"),
        friction_param("pad", "steel", "normal(0.42,0.05)",
                       "finger pads on a (painted) steel weight"),
        friction_param("pad", "spanner", 0.6, "finger pads on the spanner's handle"),
        friction_param("pad", "beam", 0.6, "finger pads on the beam"),
        friction_param("steel", "beam", 0.4, "a weight standing on the beam"),
        friction_param("steel", "table", 0.3, "a weight standing on the table"),
        friction_param("spanner", "rack", 0.4, "the spanner lying on its rack"),
        Param("pose.beam.x", 0.5, "m", 0.2, 0.9, "beam centre x (random per seed if unset)"),
        Param("pose.beam.y", 0.0, "m", -0.6, 0.6, "beam centre y"),
        Param("pose.beam.yaw", np.pi / 2, "rad", -np.pi, np.pi, "beam yaw"),
    ])


def _tr(x, y, z, yaw=0.0) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, z], dtype=float))


def beam_object(P: ParamTable) -> Movable:
    """The beam B (origin at its bottom centre, x along it), the bolt and the nut."""
    L, W, H = BEAM
    R = P["radius.nut"]
    z_nut = H + NUT_ABOVE
    parts = (
        Part("beam/body", Shape("box", (L, W, H)), _tr(0, 0, H / 2), "beam"),
        # the bolt ends 3 mm above the nut: nothing for a spanner slid onto the nut to hit
        Part("beam/bolt", Shape("cylinder", (BOLT_RADIUS, NUT_ABOVE + NUT_HEIGHT / 2 + 0.003)),
             _tr(0, 0, H + (NUT_ABOVE + NUT_HEIGHT / 2 + 0.003) / 2), "steel"),
        Part("beam/nut", Shape("cylinder", (R, NUT_HEIGHT)), _tr(0, 0, z_nut), "nut"),
    )
    frames = {"base": pin.SE3.Identity(), "top": _tr(0, 0, H), "grip": _tr(0, 0, 0.028),
              "nut": _tr(0, 0, z_nut), "nut_top": _tr(0, 0, z_nut + NUT_HEIGHT / 2)}
    X = _tr(P["pose.beam.x"], P["pose.beam.y"], 0.0, P["pose.beam.yaw"])
    return Movable("beam", parts, P["mass.beam"], (0.0, 0.0, H / 2), "beam",
                   Footprint("rect", (L, W)), frames, X, "table")


def weight_object(P: ParamTable, name: str) -> Movable:
    """A steel cylinder standing on the table: O at its base centre."""
    h = WEIGHT_HEIGHTS[name]
    parts = (Part(f"{name}/body", Shape("cylinder", (WEIGHT_RADIUS, h)), _tr(0, 0, h / 2),
                  "steel"),)
    frames = {"base": pin.SE3.Identity(), "top": _tr(0, 0, h)}
    return Movable(name, parts, P[f"mass.{name}"], (0.0, 0.0, h / 2), "steel",
                   Footprint("disc", (WEIGHT_RADIUS,)), frames, _tr(*WEIGHT_XY[name], 0.0),
                   "table")


def spanner_object(P: ParamTable) -> Movable:
    """Open-end spanner lying flat: O at the jaw centre on its bottom face, x along the
    handle. Two prongs flank the nut (inner faces at +-radius.nut), a head joins them to
    the 0.16 m handle (0.02 m wide)."""
    R, t = P["radius.nut"], SPANNER_T
    parts = (
        Part("spanner/jaw_a", Shape("box", (0.03, 0.008, t)), _tr(-0.003, R + 0.004, t / 2),
             "spanner"),
        Part("spanner/jaw_b", Shape("box", (0.03, 0.008, t)), _tr(-0.003, -R - 0.004, t / 2),
             "spanner"),
        Part("spanner/head", Shape("box", (0.012, 2 * R + 0.016, t)),
             _tr(R + 0.007, 0, t / 2), "spanner"),
        Part("spanner/handle", Shape("box", (0.16, 0.02, t)), _tr(R + 0.093, 0, t / 2),
             "spanner"),
    )
    frames = {"base": pin.SE3.Identity(), "handle": _tr(0, 0, t / 2)}
    return Movable("spanner", parts, P["mass.spanner"], (0.09, 0.0, t / 2), "spanner",
                   Footprint("rect", (0.2, 0.04)), frames, _tr(*RACK_XY, RACK_HEIGHT), "rack",
                   rests_also=("rack_rest",))


def build_scene(P: ParamTable, *, robots: tuple[str, ...], weights: tuple[str, ...],
                spanner: bool) -> Scene:
    table = workcell.table()
    surfaces = [table]
    statics = []
    if spanner:
        # a block under the head (the spanner's support) and one under the handle's end
        surfaces.append(SurfaceRegion("rack", "rack", RACK_XY, (0.05, 0.05), RACK_HEIGHT,
                                      RACK_HEIGHT))
        statics.append(Part("rack_rest", Shape("box", (0.03, 0.05, RACK_HEIGHT)),
                            _tr(RACK_XY[0] + 0.17, RACK_XY[1], RACK_HEIGHT / 2), "rack"))
    movables = [beam_object(P), *(weight_object(P, w) for w in weights)]
    if spanner:
        movables.append(spanner_object(P))
    regions = (ObjectRegion("beam_top", "beam", "top", (0.05, -0.002), (0.10, 0.002),
                            "beam"),) if weights else ()
    return Scene(workcell.robot_specs(robots), table, tuple(surfaces), (), tuple(movables), P,
                 static_parts=workcell.pedestals(robots) + tuple(statics), regions=regions)


def gripper(P: ParamTable) -> GripperSpec:
    """The Panda hand (``lgp_force.model.robot.gripper``)."""
    return robot.gripper(P)


def tighten_task(P: ParamTable) -> ForcefulTask:
    """Tighten the nut: applied TO the beam at the nut's top face F (z up, along the
    bolt), the couple ``w_F = (0, 0, 0, 0, 0, -tau)`` (clockwise seen from above: a
    right-hand thread tightens). No free parameter, so no band."""
    R = P["radius.nut"]
    # the pads (radius 0.008) on the 0.02 m nut: the TCP within +-0.002 of its centre
    nut_grasp = GraspSpec("beam", "nut", GraspKind.TOP, (-0.002, 0.002), R, "nut", "beam/nut")
    stage = WrenchStage("tighten", (0.0, 0.0, 0.0, 0.0, 0.0, -P["task.torque"]))
    # the nut turns on the bolt (about -z_F: tightening) against the torque; 30 degrees
    nut_turn = TaskMechanism(MechanismJoint.HINGE, (0.0, 0.0, -1.0),
                             float(np.radians(NUT_TURN)), P["task.torque"], "beam/nut")
    return ForcefulTask("beam", "nut_top", stage, R, "nut", nut_grasp, "beam/nut",
                        "tightening torque", "N m", mechanism=nut_turn)


def grasps(P: ParamTable) -> dict[str, GraspSpec]:
    """How each object is grasped to carry or hold it."""
    out = {
        # across the beam's width (0.07 m), TCP 0.028 m up: the pads on its sides, the
        # fingertips (0.015 below the TCP) 0.013 m above the table
        "beam": GraspSpec("beam", "grip", GraspKind.BAR, (0.125, 0.185), BEAM[1] / 2, "beam",
                          "beam/body"),
        # across the flat handle, TCP in its mid-plane
        "spanner": GraspSpec("spanner", "handle", GraspKind.BAR, (0.07, 0.165), 0.01,
                             "spanner", "spanner/handle"),
    }
    for w in WEIGHTS:
        # from above near the top: pads (0.008) on the side, the palm (PALM_DEPTH behind
        # the TCP) above the top face
        out[w] = GraspSpec(w, "top", GraspKind.TOP, (-PALM_DEPTH + 0.001, -0.009),
                           WEIGHT_RADIUS, "steel", f"{w}/body")
    return out


def tool(P: ParamTable) -> ToolSpec:
    """The spanner: its jaw frame J on the nut's top face (z_J down into the nut) when the
    spanner's mid-plane is at the nut's centre; slid onto the nut along -x (jaw first)."""
    X_OJ = pin.SE3(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, SPANNER_T / 2 +
                                                          NUT_HEIGHT / 2]))
    return ToolSpec("spanner", grasps(P)["spanner"], X_OJ, ContactModel.RIGID,
                    P["radius.nut"], "spanner", ("spanner/jaw_a", "spanner/jaw_b"),
                    (-1.0, 0.0, 0.0))
