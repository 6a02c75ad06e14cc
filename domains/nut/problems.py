"""Named settings of the nut domain.

* ``fixturing``: the beam at a seeded random pose on the table; two arms, the three
  weights and the spanner. Tighten the nut (``task.torque``) with the fingers or the
  spanner; fixture the beam with the second arm, a weight put on it, or its friction.

``without`` removes scene elements: ``second_arm`` (the right arm), ``weights``,
``spanner``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace
from types import MappingProxyType

import numpy as np

from domains.common.clutter import ProblemError, distractor_boxes
from domains.common.settings import checked_arguments
from domains.nut import scene as nscene
from domains.nut.actions import nut_domain, nut_symbolic_problem
from lgp_force.params import ParameterError
from lgp_force.problem import DomainData, Problem

SETTINGS = ("fixturing",)
REMOVABLE = ("second_arm", "weights", "spanner")
CLUTTER_STREAM = 7

__all__ = ["REMOVABLE", "SETTINGS", "ProblemError", "problem"]


def problem(setting: str = "fixturing", *, without: Iterable[str] = (),
            overrides: Mapping[str, float | str] | None = None, seed: int = 0,
            distractors: int = 0) -> Problem:
    """Build a nut problem.

    >>> from domains.nut import problem
    >>> p = problem("fixturing", without=("second_arm",), seed=3)
    >>> [r.name for r in p.scene.robots], p.data.tool.name
    (['left'], 'spanner')
    """
    without = checked_arguments(setting, without, seed, distractors, settings=SETTINGS,
                                removable=REMOVABLE)
    overrides = dict(overrides or {})
    P0 = nscene.default_params()
    for key in overrides:
        P0.param(key)  # unknown keys fail here, naming the key
    rng = np.random.default_rng(seed)
    pose = {k: rng.uniform(*r) for k, r in nscene.RANDOM_POSE_RANGES.items()}
    params = P0.with_overrides({**pose, **overrides})
    if params["grip.min"] > params["grip.max"]:
        raise ParameterError(f"grip.min={params['grip.min']} N exceeds "
                             f"grip.max={params['grip.max']} N")
    robots = ("left",) if "second_arm" in without else ("left", "right")
    weights = () if "weights" in without else tuple(nscene.WEIGHTS)
    spanner = "spanner" not in without
    scene = nscene.build_scene(params, robots=robots, weights=weights, spanner=spanner)
    if distractors:
        from domains.common.clutter import Disc

        keep = tuple(Disc(tuple(m.X_W_init.translation[:2]), 0.26 if m.name == "beam" else None)
                     for m in scene.movables)
        boxes = distractor_boxes(distractors, seed=[seed, CLUTTER_STREAM], table=scene.table,
                                 keep_clear=keep)
        scene = replace(scene, static_parts=scene.static_parts + boxes)
    sym = nut_symbolic_problem(
        arms=robots, weights=weights, tools=("spanner",) if spanner else (),
        surfaces=tuple(s.name for s in scene.surfaces) + tuple(r.name for r in scene.regions),
    )
    data = DomainData(
        gripper=nscene.gripper(params), patches=MappingProxyType({}),
        task=nscene.tighten_task(params), grasps=MappingProxyType(nscene.grasps(params)),
        tool=nscene.tool(params) if spanner else None,
    )
    return Problem("nut", setting, scene, nut_domain(), sym, data, without,
                   MappingProxyType(overrides), seed)
