"""Named settings of the cutting domain.

* ``vise`` (one arm; the paper's scene): the vegetable on the table at a seeded random
  pose, the blocker standing in the open vise, the knife in its holder. The table's
  friction holds no slice, so the plan moves the blocker out, puts the vegetable in the
  vise, closes it, picks the knife and cuts.
* ``board`` (one arm): the vegetable on the cutting board, no vise: only the board's
  friction can fixture it.
* ``board-two-arm``: as ``board`` with the second arm, which may hold the vegetable.

The vegetable: ``--set vegetable=cucumber`` (hard: a large press) or ``banana`` (soft);
the default is the cucumber, except in ``board`` (the banana: the soft cut friction
holds). ``distractors=N`` adds N 4 x 4 x 6 cm boxes on free table area.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace
from types import MappingProxyType

from domains.cutting import scene as cscene
from domains.cutting.actions import cutting_domain, cutting_symbolic_problem
from lgp_force.errors import ParameterError, ProblemError
from lgp_force.model.clutter import Disc, Rect
from lgp_force.model.problem import CLUTTER_STREAM, DomainData, Problem, ProblemArgs

NAME = "cutting"
SETTINGS = ("vise", "board", "board-two-arm")
#: ``side_grasp``: the knife is picked with the top grasp only (the robust benchmark's
#: "top grasps": where along the handle a robust plan holds the knife)
REMOVABLE: tuple[str, ...] = ("side_grasp",)
#: skeleton length the settings need (vise: pick_from_vise ; place ; pick ; place_in_vise
#: ; close_vise ; pick_knife ; press ; slice)
MAX_DEPTH = 8
DEFAULT_VEGETABLE = {"vise": "cucumber", "board": "banana", "board-two-arm": "cucumber"}

__all__ = ["CLUTTER_STREAM", "MAX_DEPTH", "NAME", "REMOVABLE", "SETTINGS", "ProblemError",
           "problem"]


def problem(setting: str = "vise", *, without: Iterable[str] = (),
            overrides: Mapping[str, float | str] | None = None, seed: int = 0,
            distractors: int = 0) -> Problem:
    """Build a cutting problem (``overrides["vegetable"]``: cucumber | banana).

    >>> from domains.cutting import problem
    >>> p = problem("board", seed=3)
    >>> [r.name for r in p.scene.robots], p.data.task.obj
    (['left'], 'banana')
    """
    args = ProblemArgs.checked(NAME, setting, without=without, overrides=overrides, seed=seed,
                               distractors=distractors, settings=SETTINGS, removable=REMOVABLE,
                               hint=" (board or board-two-arm for one or two arms)")
    setting, without = args.setting, args.without
    overrides = dict(args.overrides)
    kind = str(overrides.pop("vegetable", DEFAULT_VEGETABLE[setting]))
    if kind not in cscene.VEGETABLES:
        raise ProblemError(f"vegetable={kind!r}; choose one of {', '.join(cscene.VEGETABLES)}")
    args = replace(args, overrides=MappingProxyType(overrides))
    P0 = cscene.default_params()
    args.check_keys(P0)
    board = setting != "vise"
    ranges = cscene.RANDOM_POSE_RANGES["board" if board else "table"]
    params = args.parameters(P0, args.draw_pose(args.rng(), ranges))
    for lo, hi in (("grip.min", "grip.max"),
                   (f"task.press.{kind}", f"task.press_max.{kind}")):
        if params[lo] > params[hi]:
            raise ParameterError(f"{lo}={params[lo]} N exceeds {hi}={params[hi]} N")
    if not board and params["vise.open_width"] < cscene.VEGETABLES[kind][1]:
        raise ParameterError(f"vise.open_width={params['vise.open_width']} m is narrower "
                             f"than the {kind} ({cscene.VEGETABLES[kind][1]} m)")
    robots = ("left", "right") if setting == "board-two-arm" else ("left",)
    scene = cscene.build_scene(params, kind=kind, robots=robots, vise=not board, board=board,
                               holder=setting)
    scene = args.clutter(scene, (
        *(Disc(tuple(m.X_W_init.translation[:2]), 0.26 if m.name == kind else None)
          for m in scene.movables),
        Rect(cscene.BOARD_XY, cscene.BOARD_SIZE), Rect(cscene.VISE_XY, (0.16, 0.16))))
    surface = "board" if board else "table"
    sym = cutting_symbolic_problem(arms=robots, vegetable=kind, vegetable_on=surface,
                                   surfaces=(surface,) if board else ("tray", "table"),
                                   vises=() if board else ("vise",),
                                   blocker=None if board else "blocker",
                                   grasps=("top",) if "side_grasp" in without else
                                   ("top", "side"))
    tasks = cscene.cut_tasks(params, kind)
    data = DomainData(
        gripper=cscene.gripper(params), patches=MappingProxyType({}), task=tasks["press"],
        grasps=MappingProxyType(cscene.grasps(params, kind)), tool=cscene.tool(params),
        tasks=MappingProxyType(tasks),
        grasp_options=MappingProxyType({"knife": MappingProxyType(cscene.knife_grasps(params))}),
    )
    return args.problem(scene, cutting_domain(), sym, data,
                        overrides={**overrides, "vegetable": kind})
