"""Named settings of the nut domain.

* ``fixturing``: the beam at a seeded random pose on the table; two arms, the three
  weights and the spanner. Tighten the nut (``task.torque``) with the fingers or the
  spanner; fixture the beam with the second arm, a weight put on it, or its friction.

``without`` removes scene elements: ``second_arm`` (the right arm), ``weights``,
``spanner``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType

from domains.nut import scene as nscene
from domains.nut.actions import nut_domain, nut_symbolic_problem
from lgp_force.errors import ParameterError, ProblemError
from lgp_force.model.clutter import Disc
from lgp_force.model.problem import CLUTTER_STREAM, DomainData, Problem, ProblemArgs

NAME = "nut"
SETTINGS = ("fixturing",)
REMOVABLE = ("second_arm", "weights", "spanner")
#: skeleton length the setting's strategies need (one arm: pick(weight) ; place(weight,
#: beam_top) ; pick(spanner) ; twist_nut_tool)
MAX_DEPTH = 4

__all__ = ["CLUTTER_STREAM", "MAX_DEPTH", "NAME", "REMOVABLE", "SETTINGS", "ProblemError",
           "problem"]


def problem(setting: str = "fixturing", *, without: Iterable[str] = (),
            overrides: Mapping[str, float | str] | None = None, seed: int = 0,
            distractors: int = 0) -> Problem:
    """Build a nut problem.

    >>> from domains.nut import problem
    >>> p = problem("fixturing", without=("second_arm",), seed=3)
    >>> [r.name for r in p.scene.robots], p.data.tool.name
    (['left'], 'spanner')
    """
    args = ProblemArgs.checked(NAME, setting, without=without, overrides=overrides, seed=seed,
                               distractors=distractors, settings=SETTINGS, removable=REMOVABLE)
    without = args.without
    P0 = nscene.default_params()
    args.check_keys(P0)
    pose = args.draw_pose(args.rng(), nscene.RANDOM_POSE_RANGES)
    params = args.parameters(P0, pose)
    if params["grip.min"] > params["grip.max"]:
        raise ParameterError(f"grip.min={params['grip.min']} N exceeds "
                             f"grip.max={params['grip.max']} N")
    robots = ("left",) if "second_arm" in without else ("left", "right")
    weights = () if "weights" in without else tuple(nscene.WEIGHTS)
    spanner = "spanner" not in without
    scene = nscene.build_scene(params, robots=robots, weights=weights, spanner=spanner)
    scene = args.clutter(scene, tuple(
        Disc(tuple(m.X_W_init.translation[:2]), 0.26 if m.name == "beam" else None)
        for m in scene.movables))
    sym = nut_symbolic_problem(
        arms=robots, weights=weights, tools=("spanner",) if spanner else (),
        surfaces=tuple(s.name for s in scene.surfaces) + tuple(r.name for r in scene.regions),
    )
    data = DomainData(
        gripper=nscene.gripper(params), patches=MappingProxyType({}),
        task=nscene.tighten_task(params), grasps=MappingProxyType(nscene.grasps(params)),
        tool=nscene.tool(params) if spanner else None,
    )
    return args.problem(scene, nut_domain(), sym, data)
