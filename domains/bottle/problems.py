"""Named settings of the bottle domain (DESIGN section 8).

* ``fixturing``: the bottle at a seeded random pose on the table; push-twist with a grasp
  on the cap (the only contact offered); fixtures: a second arm, a mat (after relocating),
  the vise, or table friction.
* ``push-twist``: the bottle on the red mat (seeded pose on the mat); contacts grasp,
  fingertips, palm and the pusher tool.
* ``robust``: the fixturing scene with one arm and no vise, and uncertain friction of the
  bottle's base (``ROBUST_FRICTION``): the table just rough enough for the table strategy
  nominally. At the largest push (40 N) the base needs mu >= 0.25 / (0.6 * 0.04 * (40 +
  2.94)) = 0.2426 on any surface, so P(success) is P(mu >= 0.2426): table normal(0.26,
  0.03) -> Phi(0.58) = 0.72; blue mat normal(0.32, 0.05) -> Phi(1.55) = 0.94; red mat
  normal(0.9, 0.1) -> 1.0. With ``--min-success`` 0.5, 0.9, 0.99 the plan moves table ->
  blue mat -> red mat.

``without`` removes scene elements: ``second_arm`` (the right arm), ``mats``, ``vise``,
``tool``. ``distractors=N`` adds N 4 x 4 x 6 cm boxes at seeded random spots of the free
table area (``lgp_force.model.clutter``): 18 cm from the bottle's (and pusher's) start, off
the mats, the vise and the tool rack, from their own random stream so the bottle's pose
for a seed does not depend on N.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace
from types import MappingProxyType

import numpy as np

from domains.bottle import scene as bscene
from domains.bottle.actions import bottle_domain, bottle_symbolic_problem
from lgp_force.errors import ParameterError, ProblemError
from lgp_force.model.clutter import Disc, Rect
from lgp_force.model.problem import CLUTTER_STREAM, DomainData, Problem, ProblemArgs

NAME = "bottle"
SETTINGS = ("fixturing", "push-twist", "robust")
#: the robust setting's friction distributions (overridable by ``overrides``)
ROBUST_FRICTION = {"friction.bottle.table": "normal(0.26,0.03)",
                   "friction.bottle.blue_mat": "normal(0.32,0.05)",
                   "friction.bottle.red_mat": "normal(0.9,0.1)"}
REMOVABLE = ("second_arm", "mats", "vise", "tool")
#: skeleton length each setting's strategies need: the vise (pick ; place_in_vise ;
#: close_vise ; push_twist), a mat (pick ; place ; push_twist), the pusher (pick ;
#: push_twist_tool)
MAX_DEPTH = MappingProxyType({"fixturing": 4, "push-twist": 2, "robust": 3})
#: least bottle body height: the side grasp's h range (0.06, height - 0.03) must be non-empty
MIN_BODY_HEIGHT = 0.09
_RACK_SIZE = (0.08, 0.08)  # the tool rack's footprint [m] (the rack itself is not modelled)
_VISE_MARGIN = 0.03  # kept free around the vise jaws [m]

__all__ = ["CLUTTER_STREAM", "MAX_DEPTH", "NAME", "REMOVABLE", "SETTINGS", "ProblemError",
           "problem"]


def problem(setting: str = "fixturing", *, without: Iterable[str] = (),
            overrides: Mapping[str, float | str] | None = None, seed: int = 0,
            distractors: int = 0) -> Problem:
    """Build a bottle problem (``distractors``: number of clutter boxes on the table).

    >>> from domains.bottle import problem
    >>> p = problem("fixturing", without=("second_arm",), seed=3)
    >>> [r.name for r in p.scene.robots]
    ['left']
    """
    args = ProblemArgs.checked(NAME, setting, without=without, overrides=overrides, seed=seed,
                               distractors=distractors, settings=SETTINGS, removable=REMOVABLE)
    if args.setting == "robust":
        args = replace(args, without=tuple(dict.fromkeys((*args.without, "second_arm", "vise"))),
                       overrides=MappingProxyType({**ROBUST_FRICTION, **args.overrides}))
    setting, without = args.setting, args.without
    P0 = bscene.default_params()
    args.check_keys(P0)
    rng = args.rng()
    pose = args.draw_pose(rng, bscene.RANDOM_POSE_RANGES)
    mats = () if "mats" in without else tuple(bscene.MATS)
    if setting == "push-twist":
        if "red_mat" not in mats:
            raise ProblemError("the push-twist setting needs the red mat (remove 'mats' only "
                               "in the fixturing setting)")
        cx, cy = bscene.MATS["red_mat"]
        pose["pose.bottle.x"] = cx + rng.uniform(-0.02, 0.02)
        pose["pose.bottle.y"] = cy + rng.uniform(-0.02, 0.02)
    params = args.parameters(P0, pose)
    robots = ("left",) if "second_arm" in without else ("left", "right")
    vise = "vise" not in without
    _check_consistent(params, vise=vise)
    pusher = setting == "push-twist" and "tool" not in without
    bottle_on = "red_mat" if setting == "push-twist" else "table"
    scene = bscene.build_scene(params, robots=robots, mats=mats, vise=vise, pusher=pusher)
    scene = _rest_bottle(scene, bottle_on)
    scene = args.clutter(scene, _keep_clear(scene, params))
    sym = bottle_symbolic_problem(
        arms=robots, surfaces=tuple(s.name for s in scene.surfaces),
        vises=("vise",) if vise else (), tools=("pusher",) if pusher else (),
        bottle_on=bottle_on,
    )
    if setting in ("fixturing", "robust"):
        sym = _only_contacts(sym, ("grasp",))
    data = DomainData(
        gripper=bscene.gripper(params), patches=MappingProxyType(bscene.hand_patches(params)),
        task=bscene.push_twist_task(params), grasps=MappingProxyType(bscene.grasps(params)),
        tool=bscene.tool(params) if pusher else None,
    )
    return args.problem(scene, bottle_domain(), sym, data)


def _check_consistent(params, *, vise: bool) -> None:
    """Checks across parameters (each is in its own range); the message names both keys."""
    for lo, hi in (("task.push_min", "task.push_max"), ("grip.min", "grip.max")):
        if params[lo] > params[hi]:
            raise ParameterError(f"{lo}={params[lo]} N exceeds {hi}={params[hi]} N")
    if params["height.bottle_body"] < MIN_BODY_HEIGHT:
        raise ParameterError(f"height.bottle_body={params['height.bottle_body']} m is below "
                             f"{MIN_BODY_HEIGHT} m (the side grasp needs the room)")
    if vise and "vise.open_width" in params and (
            params["vise.open_width"] < 2 * params["radius.bottle_base"]):
        raise ParameterError(
            f"radius.bottle_base={params['radius.bottle_base']} m: the bottle's foot is wider "
            f"than the open vise (vise.open_width={params['vise.open_width']} m)")


def _keep_clear(scene, params):
    """What distractors stay off: the start of every movable (the bottle, the pusher when
    present; 18 cm), the mats, the vise (jaws + 3 cm) and the tool rack.

    The mats', vise's and rack's footprints are kept free whether or not ``without``
    removed them, so a seed's clutter does not change with ``without`` (fixturing).
    """
    jaws = (0.05 + 2 * _VISE_MARGIN, 2 * (_vise_half_gap(params) + 0.02) + 2 * _VISE_MARGIN)
    return (*(Disc(tuple(m.X_W_init.translation[:2])) for m in scene.movables),
            *(Rect(xy, bscene.MAT_SIZE) for xy in bscene.MATS.values()),
            Rect(bscene.VISE_XY, jaws), Rect(bscene.PUSHER_XY, _RACK_SIZE))


def _vise_half_gap(params) -> float:
    """Half the jaws' widest gap: closed on the body, or open (when the scene has it)."""
    half = params["radius.bottle_body"]
    if "vise.open_width" in params:
        half = max(half, params["vise.open_width"] / 2)
    return half


def _rest_bottle(scene, surface: str):
    """Put the bottle's base on ``surface``'s top face (mats are 5 mm thick)."""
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
    from domains.common.actions import ObjType

    objects = dict(sym.objects)
    objects[ObjType.CONTACT] = tuple(c for c in objects[ObjType.CONTACT] if c in contacts)
    return replace(sym, objects=objects)
