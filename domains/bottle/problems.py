"""Named settings of the bottle domain (DESIGN section 8).

* ``fixturing``: the bottle at a seeded random pose on the table; push-twist with a grasp
  on the cap (the only contact offered); fixtures: a second arm, a mat (after relocating),
  the vise, or table friction.
* ``push-twist``: the bottle on the red mat (seeded pose on the mat); contacts grasp,
  fingertips, palm and the pusher tool.

``without`` removes scene elements: ``second_arm`` (the right arm), ``mats``, ``vise``,
``tool``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType

import numpy as np

from domains.bottle import scene as bscene
from domains.bottle.actions import bottle_domain, bottle_symbolic_problem
from lgp_force.params import ParameterError
from lgp_force.problem import DomainData, Problem

SETTINGS = ("fixturing", "push-twist")
REMOVABLE = ("second_arm", "mats", "vise", "tool")


class ProblemError(ValueError):
    """Bad problem description (unknown setting, removable element...)."""


def problem(setting: str = "fixturing", *, without: Iterable[str] = (),
            overrides: Mapping[str, float | str] | None = None, seed: int = 0) -> Problem:
    """Build a bottle problem.

    >>> from domains.bottle import problem
    >>> p = problem("fixturing", without=("second_arm",), seed=3)
    >>> [r.name for r in p.scene.robots]
    ['left']
    """
    if setting not in SETTINGS:
        raise ProblemError(f"unknown setting {setting!r}; choose one of {', '.join(SETTINGS)}")
    without = tuple(dict.fromkeys(w.strip() for w in without if w.strip()))
    for w in without:
        if w not in REMOVABLE:
            raise ProblemError(f"unknown element to remove {w!r}; choose from "
                               f"{', '.join(REMOVABLE)}")
    overrides = dict(overrides or {})
    P0 = bscene.default_params()
    for key in overrides:
        P0.param(key)  # unknown keys fail here, naming the key
    rng = np.random.default_rng(seed)
    pose = {k: rng.uniform(*r) for k, r in bscene.RANDOM_POSE_RANGES.items()}
    mats = () if "mats" in without else tuple(bscene.MATS)
    if setting == "push-twist":
        if "red_mat" not in mats:
            raise ProblemError("the push-twist setting needs the red mat (remove 'mats' only "
                               "in the fixturing setting)")
        cx, cy = bscene.MATS["red_mat"]
        pose["pose.bottle.x"] = cx + rng.uniform(-0.02, 0.02)
        pose["pose.bottle.y"] = cy + rng.uniform(-0.02, 0.02)
    params = P0.with_overrides({**pose, **overrides})
    if params["task.push_min"] > params["task.push_max"]:
        raise ParameterError(
            f"task.push_min={params['task.push_min']} N exceeds task.push_max="
            f"{params['task.push_max']} N")
    if params["grip.min"] > params["grip.max"]:
        raise ParameterError(f"grip.min={params['grip.min']} N exceeds grip.max="
                             f"{params['grip.max']} N")
    robots = ("left",) if "second_arm" in without else ("left", "right")
    vise = "vise" not in without
    pusher = setting == "push-twist" and "tool" not in without
    bottle_on = "red_mat" if setting == "push-twist" else "table"
    scene = bscene.build_scene(params, robots=robots, mats=mats, vise=vise, pusher=pusher)
    scene = _rest_bottle(scene, bottle_on)
    sym = bottle_symbolic_problem(
        arms=robots, surfaces=tuple(s.name for s in scene.surfaces),
        vises=("vise",) if vise else (), tools=("pusher",) if pusher else (),
        bottle_on=bottle_on,
    )
    if setting == "fixturing":
        sym = _only_contacts(sym, ("grasp",))
    data = DomainData(
        gripper=bscene.gripper(params), patches=MappingProxyType(bscene.hand_patches(params)),
        task=bscene.push_twist_task(params), grasps=MappingProxyType(bscene.grasps(params)),
        tool=bscene.tool(params) if pusher else None,
    )
    return Problem("bottle", setting, scene, bottle_domain(), sym, data, without,
                   MappingProxyType(overrides), seed)


def _rest_bottle(scene, surface: str):
    """Put the bottle's base on ``surface``'s top face (mats are 5 mm thick)."""
    from dataclasses import replace

    import pinocchio as pin

    top = scene.surface(surface).top_z
    objs = []
    for m in scene.movables:
        if m.name == "bottle":
            X = m.X_W_init
            m = replace(m, X_W_init=pin.SE3(X.rotation, np.array([*X.translation[:2], top])),
                        support=surface)
        objs.append(m)
    return replace(scene, movables=tuple(objs))


def _only_contacts(sym, contacts):
    from dataclasses import replace

    from domains.common.actions import ObjType

    objects = dict(sym.objects)
    objects[ObjType.CONTACT] = tuple(c for c in objects[ObjType.CONTACT] if c in contacts)
    return replace(sym, objects=objects)
