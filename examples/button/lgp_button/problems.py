"""The button domain's settings.

* ``press``: the box at a seeded random pose; two arms. Press the button with the
  fingertips (10-25 N), the box fixtured by the second arm's grasp or its table friction.
* ``slide``: the same with a slide switch: a fixed 3 N sideways force in the face as well.

``without`` removes ``second_arm`` (the right arm). ``distractors=N`` adds N clutter boxes
on the free table, 20 cm from the box.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType

from lgp_button import scene
from lgp_button.actions import button_domain, button_symbolic_problem
from lgp_force.errors import ParameterError
from lgp_force.model import robot
from lgp_force.model.clutter import Disc
from lgp_force.model.problem import DomainData, Problem, ProblemArgs

NAME = "button"
SETTINGS = ("press", "slide")
REMOVABLE = ("second_arm",)
#: skeleton length the settings' strategies need: hold ; press
MAX_DEPTH = 2


def problem(setting: str = "press", *, without: Iterable[str] = (),
            overrides: Mapping[str, float | str] | None = None, seed: int = 0,
            distractors: int = 0) -> Problem:
    """Build a button problem.

    >>> from lgp_button import problem
    >>> p = problem("slide", without="second_arm", seed=1)
    >>> [r.name for r in p.scene.robots], p.data.task.stage.w0[0]
    (['left'], 3.0)
    """
    args = ProblemArgs.checked(NAME, setting, without=without, overrides=overrides, seed=seed,
                               distractors=distractors, settings=SETTINGS, removable=REMOVABLE)
    defaults = scene.default_params()
    params = args.parameters(defaults, args.draw_pose(args.rng(), scene.RANDOM_POSE_RANGES))
    if params["task.press_min"] > params["task.press_max"]:
        raise ParameterError(f"task.press_min={params['task.press_min']} N exceeds "
                             f"task.press_max={params['task.press_max']} N")
    robots = ("left",) if "second_arm" in args.without else ("left", "right")
    sc = scene.build_scene(params, robots=robots)
    sc = args.clutter(sc, (Disc(tuple(sc.movable("box").X_W_init.translation[:2]), 0.20),))
    data = DomainData(
        gripper=robot.gripper(params),
        patches=MappingProxyType(robot.hand_patches(params, ("fingertips",))),
        task=scene.press_task(params, slide=args.setting == "slide"),
        grasps=MappingProxyType({"box": scene.box_grasp()}), tool=None)
    return args.problem(sc, button_domain(), button_symbolic_problem(arms=robots), data)
