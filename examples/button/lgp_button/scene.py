"""The button domain's physical data: every number with its unit and the hand calculation.

Layout (the shared work cell, ``lgp_force.model.workcell``: table top z = 0, x away from the two
Pandas at (0, +-0.30)): a box B (0.14 x 0.06 x 0.12 m, 0.5 kg) stands on the table at a
seeded random pose (centre x in [0.50, 0.54], y in [-0.03, 0.03], yaw in [-0.15, 0.15]
rad). Box frame O: origin at the centre of its bottom face, x along its length, z up. Its
end face toward the robots (x_O = -0.07) carries a membrane button centred 0.015 m below
the top; the task frame ``button`` sits on it: z_F = -x_O (out of the face), x_F = -y_O
(horizontal, in the face), y_F = z_O.

The task, applied TO the box at F (N, N m): ``press`` -- ``w_F = F (0, 0, -1, 0, 0, 0)``, F
in [task.press_min, task.press_max] = [10, 25] N, the band the plan reports; ``slide`` (a
slide switch) adds a fixed sideways ``task.slide`` = 3 N along x_F: ``w_F = (3, 0, -F, 0, 0,
0)``. The closed fingertips press as one patch (radius 0.012 m, rubber on the membrane:
mu 0.8).

Hand calculations (``tests/test_button_domain.py`` checks the planner against them):

* friction alone cannot hold the box: the table (mu 0.4) resists at most mu m g = 0.4 x 0.5
  x 9.81 = 1.962 N in the table's plane, and the press is horizontal: at least 10 N is
  needed, 5 times more. With the slide's 3 N the table cannot even hold the sideways force
  with no press at all: friction allows 1.962 N, and the force, 0.105 m up, would tip the
  box over its long edge beyond (W / 2) m g / 0.105 = 0.03 x 4.905 / 0.105 = 1.40 N (the
  conic solver, with the twist the off-centre force adds: 0.765 N);
* a second arm holds it: a grasp across the box's width from above (pads mu 0.6 on its
  painted sides, up to 70 N each) resists 2 mu N = 84 N along the box (the press: N >=
  25 / 1.2 = 20.8 N at the largest press); the slide's 3 N is along the pad normal (the
  fingers' geometry takes it); the grasp's TCP is at the button's height, so the press
  puts no pivot torque on the pads;
* the fingertips hold the slide's 3 N by friction: mu F >= 0.8 x 10 = 8 N > 3 N at the
  least press; the press's centre of pressure is the patch's centre.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lgp_force.model import robot, workcell
from lgp_force.model.geometry import Shape
from lgp_force.model.params import Param, ParamTable, friction_param
from lgp_force.model.scene import Footprint, Movable, Part, Scene
from lgp_force.model.tasks import ForcefulTask, GraspKind, GraspSpec, WrenchStage

#: the box: length (x_O), width (y_O), height (z_O) [m]
BOX = (0.14, 0.06, 0.12)
#: the button's centre and the holding grasp's TCP below the box's top [m]: the pads
#: (radius 0.008) on the sides need >= 0.009, the palm (``PALM_DEPTH`` behind the TCP) above
#: the top needs <= 0.0224
BUTTON_BELOW_TOP = 0.015
#: where along the box (x_O, from its centre) the holding grasp's TCP may be [m]: its half
#: away from the button, so the two hands keep apart
HOLD_RANGE = (0.0, 0.045)
#: the membrane button's radius [m] (a 4 cm button in the end face)
BUTTON_RADIUS = 0.02

#: keys whose value the problem draws at random per seed unless overridden
RANDOM_POSE_RANGES = {
    "pose.box.x": (0.50, 0.54),
    "pose.box.y": (-0.03, 0.03),
    "pose.box.yaw": (-0.15, 0.15),
}


def default_params() -> ParamTable:
    """The button domain's parameters with units (``lgp-force params button``)."""
    return ParamTable([
        Param("mass.box", 0.5, "kg", 1e-3, 20.0, "the box with the button"),
        Param("task.press_min", 10.0, "N", 0.0, 200.0, "least press that works the button"),
        Param("task.press_max", 25.0, "N", 0.0, 200.0, "press bound (controller)"),
        Param("task.slide", 3.0, "N", 0.0, 100.0, "slide setting: sideways force in the face"),
        *robot.hand_params(grip_max=70.0, pad_radius=0.008, fingertips_radius=0.012),
        friction_param("fingertip", "button", 0.8, "the fingertips on the rubber membrane"),
        friction_param("pad", "box", 0.6, "finger pads on the box's painted sides"),
        friction_param("box", "table", 0.4, "the box's base on the wooden table"),
        Param("pose.box.x", 0.52, "m", 0.2, 0.9, "box centre x (random per seed if unset)"),
        Param("pose.box.y", 0.0, "m", -0.6, 0.6, "box centre y"),
        Param("pose.box.yaw", 0.0, "rad", -np.pi, np.pi, "box yaw"),
    ])


def _at(x: float, y: float, z: float, R=None) -> pin.SE3:
    return pin.SE3(np.eye(3) if R is None else R, np.array([x, y, z], dtype=float))


#: the button frame's axes in O: x_F = -y_O, y_F = z_O, z_F = -x_O (out of the end face)
R_OF = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])


def box_object(P: ParamTable) -> Movable:
    """The box on the table (module docstring for its frames)."""
    L, W, H = BOX
    parts = (Part("box/body", Shape("box", BOX), _at(0, 0, H / 2), "box"),)
    frames = {"base": pin.SE3.Identity(),
              "button": _at(-L / 2, 0.0, H - BUTTON_BELOW_TOP, R_OF),
              "grip": _at(0.0, 0.0, H - BUTTON_BELOW_TOP)}
    X = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, P["pose.box.yaw"]),
                np.array([P["pose.box.x"], P["pose.box.y"], 0.0]))
    return Movable("box", parts, P["mass.box"], (0.0, 0.0, H / 2), "box",
                   Footprint("rect", (L, W)), frames, X, "table")


def build_scene(P: ParamTable, *, robots: tuple[str, ...]) -> Scene:
    """The work cell's table and arms, and the box."""
    return Scene(workcell.robot_specs(robots), workcell.table(), (workcell.table(),), (),
                 (box_object(P),), P, static_parts=workcell.pedestals(robots))


def box_grasp() -> GraspSpec:
    """A second arm holds the box from above across its width (BAR: pads on its sides,
    x_T = +-x_O), the TCP at the button's height, offset h along the box in
    ``HOLD_RANGE``; ``round_radius`` is the half width (the opening closes on it). The TCP
    ``BUTTON_BELOW_TOP`` below the top keeps the palm (``PALM_DEPTH`` behind it) above."""
    return GraspSpec("box", "grip", GraspKind.BAR, HOLD_RANGE, BOX[1] / 2, "box", "box/body")


def press_task(P: ParamTable, *, slide: bool) -> ForcefulTask:
    """Press the button: applied TO the box at ``button`` (module docstring); with
    ``slide`` the fixed 3 N sideways force along x_F too (its size the required part)."""
    press = ((0.0, 0.0, -1.0, 0.0, 0.0, 0.0),)
    bounds = ((P["task.press_min"], P["task.press_max"]),)
    w0 = (P["task.slide"], 0.0, 0.0, 0.0, 0.0, 0.0) if slide else (0.0,) * 6
    stage = WrenchStage("slide" if slide else "press", w0, basis=press, params=("press",),
                        bounds=bounds, units=("N",), band="press")
    return ForcefulTask("box", "button", stage, BUTTON_RADIUS, "button", None, "box/body",
                        "sideways force" if slide else "press force", "N")
