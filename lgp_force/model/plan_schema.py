"""The types of the plan JSON (``docs/plan_format.md``), checked before a plan is used.

A plan read from a file is untrusted input: the checker (``lgp_force.check.plan_check``), the
Monte-Carlo estimate and the replay (``lgp_force.output.viz``) would otherwise meet a string where
they expect a number deep inside their arithmetic and end in a traceback. :func:`validate`
walks the plan once against the schema below and raises ``PlanFormatError`` (an
``InputError``) with one line naming the first field whose type is wrong, by its path
(``actions[1].keyframe.chains[0].links[2].w[2] is 'x', expected a finite number``).

Every field the format documents is typed where it is present; fields it does not know
are left alone (a newer writer may add some). With ``solved=True`` (the default: what the
checker and the replay need) the plan must also be a solved plan with its parts: a status
``solved`` (plan@1 files have none), ``scene.robots``, ``initial`` and every keyframe with
``q`` (7 numbers) for every robot and a ``bodies`` list, and ``motions`` each with
waypoints ``q`` of a robot of the scene (the checker requires more of a plan@3, e.g. every
motion's executed trajectory ``traj``: ``check.plan_check._validate``).

Numbers are finite reals (``bool`` is not a number), integers are whole numbers, poses are
7 numbers ``[x, y, z, qx, qy, qz, qw]`` [m], wrenches 6 ``(f [N], tau [N m])``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator
from dataclasses import dataclass, field

from lgp_force.errors import PlanFormatError

# ----------------------------------------------------------------------- the types


@dataclass(frozen=True)
class _T:
    """A JSON type: ``kind`` one of num | int | str | bool | null | any | list | obj | map |
    either; ``items`` the element type (list, map), ``n`` a list's length, ``keys`` an
    object's fields, ``options`` the alternatives (either), ``values`` allowed strings."""

    kind: str
    what: str
    items: _T | None = None
    n: int | None = None
    keys: dict = field(default_factory=dict)
    options: tuple = ()
    values: tuple = ()


NUM = _T("num", "a finite number")
INT = _T("int", "an integer")
STR = _T("str", "a string")
BOOL = _T("bool", "true or false")
NULL = _T("null", "null")
ANY = _T("any", "anything")


def _list(items: _T, n: int | None = None) -> _T:
    size = f" of {n}" if n else ""
    return _T("list", f"a list{size} ({items.what} each)", items=items, n=n)


def _opt(t: _T) -> _T:
    return _T("either", f"{t.what} or null", options=(t, NULL))


def _either(*ts: _T) -> _T:
    return _T("either", " or ".join(t.what for t in ts), options=ts)


def _enum(*values: str) -> _T:
    return _T("str", f"one of {', '.join(map(repr, values))}", values=values)


def _obj(what: str, **keys: _T) -> _T:
    return _T("obj", what, keys=keys)


def _map(items: _T) -> _T:
    return _T("map", f"an object ({items.what} each)", items=items)


VEC3, VEC6, VEC7 = _T("list", "3 numbers", NUM, 3), _T("list", "6 numbers", NUM, 6), \
    _T("list", "7 numbers", NUM, 7)
POSE = _T("list", "a pose (7 numbers)", NUM, 7)
PAIR = _T("list", "a pair of names", STR, 2)
STRS = _T("list", "a list of strings", STR)
NUMS = _T("list", "a list of numbers", NUM)

BODY = _obj("a body", name=STR, object=_opt(STR),
            shape=_enum("box", "cylinder", "sphere", "capsule"), dims=NUMS, X_W=POSE,
            material=_opt(STR))
CONTACT_GEOMETRY = _obj("a contact", kind=_enum("grasp", "patch", "rigid"), robot=STR,
                        object=STR, part=STR, by=_either(STR, STRS), X_W=POSE)
LINK_PARAMS = _obj("link params", mu=NUM, N=NUM, r=NUM, c=NUM, R=_opt(NUM),
                   round_axis=_opt(STR), pair=PAIR, corners=_list(_T("list", "2 numbers",
                                                                    NUM, 2)),
                   normal_forces=NUMS, generators=INT, load_model=STR, length=NUM, width=NUM)
LINK = _obj("a chain link", model=STR, between=PAIR, X_W=POSE, w=VEC6, params=LINK_PARAMS)
CHAIN = _obj("a chain", name=STR, links=_list(LINK),
             bodies=_list(_obj("a chain body", name=STR, mass=NUM, com_W=VEC3)))
TERM = _obj("a term", name=STR, kind=STR, margin=NUM)
FRAME = _obj("a keyframe", q=_map(VEC7), gripper_opening=_map(NUM), bodies=_list(BODY),
             contacts=_list(PAIR), contact_geometry=_list(CONTACT_GEOMETRY),
             chains=_list(CHAIN), carried=_map(STR), task_wrench_W=_opt(VEC6),
             task_frame_W=_opt(POSE), ee_wrench_W=_map(_opt(VEC6)),
             joint_torques=_map(_opt(VEC7)), terms=_list(TERM))
BAND = _obj("a band", param=STR, unit=STR, verified=_opt(_T("list", "2 numbers", NUM, 2)),
            statics=_opt(_T("list", "2 numbers", NUM, 2)))
ACTION = _obj("an action", name=STR, args=STRS, robot=_opt(STR), contact=_opt(STR),
              fixture=_opt(STR), forces=_map(NUM), band=_opt(BAND), keyframe=FRAME,
              t_s=NUM)
PAYLOAD = _obj("a payload", object=STR, mass=NUM, com_T=VEC3, grip_N=NUM, mu=NUM,
               pad_radius=NUM, c=NUM, round_axis=_opt(STR), round_radius=_opt(NUM))
TRAJ = _obj("a trajectory", dt=NUM, q=_list(VEC7), qd=_list(VEC7))
MOTION = _obj("a motion", robot=STR, after_action=INT,
              phase=_enum("transit", "approach", "retreat", "transfer"), q=_list(VEC7),
              t=NUMS, t0_s=NUM, traj=TRAJ, duration_s=NUM, gripper_opening=NUM,
              carried=_opt(STR), touch=_opt(STR), payload=_opt(PAYLOAD))
DIST = _obj("a friction distribution", dist=_enum("fixed", "uniform", "normal"), params=NUMS)
CLEARANCE = _opt(_obj("a clearance", distance_m=NUM, pair=STR, where=STR))
PLAN = _obj(
    "a plan", format=STR, status=_enum("solved", "infeasible", "timeout"), reason=STR,
    domain=STR, setting=STR, seed=INT, strategy=STRS,
    scene=_obj("a scene", robots=_list(_obj("a robot", name=STR, model=STR, X_W_base=POSE,
                                            ee_frame=STR, pedestal=_opt(STR)))),
    initial=FRAME, actions=_list(ACTION), motions=_list(MOTION), execution_time_s=NUM,
    friction=_map(DIST),
    robust=_opt(_obj("a robust summary", mode=STR, min_success=_opt(NUM),
                     pairs=_list(_obj("a friction need", pair=STR, dist=DIST, needed_mu=NUM,
                                      p=NUM)), p_success=NUM)),
    check=_obj("a check summary", ok=BOOL, samples=INT, seconds=NUM,
               keyframe_clearance=CLEARANCE, motion_clearance=CLEARANCE),
    tried=_list(_obj("a tried skeleton", strategy=STRS,
                     status=_enum("solved", "infeasible", "timeout", "dominated"),
                     reason=STR)),
    timing=_map(ANY),  # the planner's own statistics (numbers, names, counts)
)


# ------------------------------------------------------------------------ checking


def _path(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "the plan"


def _got(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else f"{type(v).__name__} {text[:37]}..."


def _matches(t: _T, v) -> bool:
    """Whether ``v`` has type ``t`` at its top level (lists' and objects' insides aside)."""
    k = t.kind
    if k == "any":
        return True
    if k == "num":
        return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
    if k == "int":
        return isinstance(v, int) and not isinstance(v, bool)
    if k == "str":
        return isinstance(v, str) and (not t.values or v in t.values)
    if k == "bool":
        return isinstance(v, bool)
    if k == "null":
        return v is None
    if k == "list":  # a plan in memory (``Plan.to_json()``) may hold tuples or arrays
        seq = isinstance(v, (list, tuple)) or (type(v).__name__ == "ndarray" and v.ndim >= 1)
        return seq and (t.n is None or len(v) == t.n)
    if k in ("obj", "map"):
        return isinstance(v, dict)
    return any(_matches(o, v) for o in t.options)


def _finite_number(x) -> bool:
    return (type(x) is float or type(x) is int) and math.isfinite(x)


def _numbers_fast(t: _T, v) -> bool:
    """Whether the list ``v`` of type ``t`` (numbers, or lists of ``t.items.n`` numbers:
    waypoints and trajectory samples, thousands of them) holds, by a flat pass over plain
    ``float`` / ``int`` values; False (the element-wise walk decides, and names the field)
    when it does not or when its items are anything else (arrays, other types)."""
    item = t.items
    if item.kind == "num":
        return all(_finite_number(x) for x in v)
    if item.kind == "list" and item.items is not None and item.items.kind == "num":
        n = item.n
        return all(type(row) is list and (n is None or len(row) == n) and
                   all(_finite_number(x) for x in row) for row in v)
    return False


def _check(t: _T, v, path: tuple) -> None:
    if t.kind == "either":
        fits = [o for o in t.options if _matches(o, v)]
        if not fits:
            raise PlanFormatError(f"{_path(path)} is {_got(v)}, expected {t.what}")
        _check(fits[0], v, path)
        return
    if not _matches(t, v):
        raise PlanFormatError(f"{_path(path)} is {_got(v)}, expected {t.what}")
    if t.kind == "list":
        if _numbers_fast(t, v):  # a long list of numbers or of number lists that holds
            return
        for i, x in enumerate(v):
            _check(t.items, x, (*path, i))
    elif t.kind == "map":
        for key, x in v.items():
            _check(t.items, x, (*path, key))
    elif t.kind == "obj":
        for key, kt in t.keys.items():
            if key in v:
                _check(kt, v[key], (*path, key))


def _require(cond: bool, msg: str) -> None:
    if not cond:
        raise PlanFormatError(msg)


def _solved_parts(plan: dict) -> None:
    """The parts a solved plan must have (beyond their types)."""
    status = plan.get("status")
    if status not in (None, "solved"):
        reason = f": {plan['reason']}" if plan.get("reason") else ""
        raise PlanFormatError(f"the plan's status is {status}{reason}; there is nothing to "
                              "check or replay (not a solved plan)")
    robots = (plan.get("scene") or {}).get("robots")
    _require(isinstance(robots, list) and bool(robots), "scene.robots is missing or empty")
    names = [r.get("name") for r in robots]
    _require(all(isinstance(n, str) for n in names) and len(set(names)) == len(names),
             "scene.robots need distinct names")
    _require(isinstance(plan.get("actions"), list), "actions is missing")
    frames = [("initial", plan.get("initial"))] + [
        (f"actions[{i}].keyframe", a.get("keyframe")) for i, a in enumerate(plan["actions"])]
    for where, fr in frames:
        _require(isinstance(fr, dict), f"{where} is missing")
        _require(isinstance(fr.get("q"), dict), f"{where}.q is missing")
        for n in names:
            _require(n in fr["q"], f"{where}.q has no configuration of robot {n!r}")
        _require(isinstance(fr.get("bodies"), list), f"{where}.bodies is missing")
        for b in fr["bodies"]:
            _require("name" in b and "shape" in b and "dims" in b and "X_W" in b,
                     f"{where}.bodies: a body without name, shape, dims or X_W")
    for i, a in enumerate(plan["actions"]):
        _require("name" in a, f"actions[{i}].name is missing")
    motions = plan.get("motions", [])
    _require(isinstance(motions, list), "motions is not a list")
    for i, m in enumerate(motions):
        _require(m.get("robot") in names, f"motions[{i}].robot {m.get('robot')!r} is not a "
                                          "robot of the scene")
        _require(isinstance(m.get("q"), list) and bool(m["q"]),
                 f"motions[{i}].q has no waypoints")


def validate(plan, *, where: str = "", solved: bool = True) -> dict:
    """Type-check ``plan`` (a dict read from a plan JSON) against the plan format; with
    ``solved``, also require the parts of a solved plan (module docstring). Returns the
    plan; ``PlanFormatError`` naming ``where`` (e.g. the file) and the field otherwise."""
    try:
        if not isinstance(plan, dict):
            raise PlanFormatError(f"the plan is {_got(plan)}, expected a JSON object")
        _check(PLAN, plan, ())
        if solved:
            _solved_parts(plan)
    except PlanFormatError as exc:
        if where:
            raise PlanFormatError(f"{where}: {exc}") from None
        raise
    return plan


def typed_leaves(plan: dict) -> Iterator[tuple[tuple, _T]]:
    """Every leaf value's path in ``plan`` whose type the schema declares (not ``any``),
    with that type: what a corrupted value there must make ``validate`` reject."""
    def walk(t: _T, v, path):
        if t.kind == "either":
            fits = [o for o in t.options if _matches(o, v)]
            if fits and fits[0].kind in ("list", "obj", "map"):
                yield from walk(fits[0], v, path)
            elif fits:
                yield path, t
            return
        if t.kind == "list" and isinstance(v, list):
            for i, x in enumerate(v):
                yield from walk(t.items, x, (*path, i))
        elif t.kind == "map" and isinstance(v, dict):
            for k, x in v.items():
                yield from walk(t.items, x, (*path, k))
        elif t.kind == "obj" and isinstance(v, dict):
            for k, kt in t.keys.items():
                if k in v:
                    yield from walk(kt, v[k], (*path, k))
        elif t.kind not in ("any", "list", "obj", "map"):
            yield path, t

    yield from walk(PLAN, plan, ())


def accepts(t: _T, v) -> bool:
    """Whether a leaf of type ``t`` may hold ``v`` (a corruption the schema cannot see
    when it does)."""
    return _matches(t, v)


__all__ = ["accepts", "typed_leaves", "validate"]
