"""Plan playback with meshcat: a live replay, and one self-contained HTML file per plan.

Users look at a plan before they trust it. This module turns a plan (a ``Plan`` object,
anything with ``.to_json()``, or the plan dict itself: ``lgp-force/plan@3``, see
``docs/plan_format.md``; ``@2`` and ``@1`` files still play) into a meshcat scene and one
meshcat ``Animation`` that plays the whole plan:

* both Panda arms with their visual meshes from example-robot-data (``.dae`` files, the
  links' poses by Pinocchio forward kinematics of the full URDF at every animation sample),
  the fingers at ``gripper_opening / 2`` each (``panda_finger_joint1/2``): the keyframe's
  opening, then the next motion's; a gripper opens or closes during the keyframe's pause;
* every scene body (table, mats, vise jaws, bottle parts, cap, tools...) as a primitive
  (box, cylinder, sphere, capsule) coloured by its material (:func:`material_color`);
* carried objects moving with the hand: a motion's ``carried`` object (all bodies whose
  ``object`` it is) rides rigidly on the moving hand (``X_WB = X_WE(q) * X_EB``, ``X_EB``
  at the motion's first waypoint); the other bodies stay at the last keyframe's poses, and
  bodies that are at other poses in the next keyframe without being carried (the vise
  jaws closing) move there during its pause. plan@1 (no ``carried``): a body is carried by
  an arm when the arm picked it (``pick*`` action naming the body, until a
  ``place*``/``release*``), or when its pose relative to the arm's hand is the same at both
  ends of the motion while its world pose changes; other bodies that move are
  interpolated along the motion;
* a pause on each keyframe; at every forceful keyframe (a task wrench, or a hand exerting
  a force) arrows for the task wrench's force (thin, tail at the task frame) and for each
  hand's exerted force (thick, head at the ee frame), ``ARROW_M_PER_N`` long per newton,
  coloured by the margin of the limiting term (:func:`margin_color`: green at margin >= 0.5,
  yellow at 0.25, red at 0 = at the limit). The task arrow takes the smallest margin among
  the keyframe's force terms naming the acting robot or the action index (``k1/...``); a
  hand's arrow takes its own chain's terms (naming that robot; for the acting robot also
  the keyframe's terms that name no other robot). Force terms: inequalities, without the
  equalities, the clearances (``distance``) and the grasp-geometry inequalities
  (``.../grasp_axis_sign``, ``.../grasp_approach``);
* at a twisting keyframe (action name containing ``twist``), the twist is played during the
  pause, by the replay only (the plan's bodies are at their solved poses): the cap (a body
  named ``...cap``/``nut``/``lid`` near the task frame) and the acting hand (its last joint,
  when that axis is the twist axis) turn by ``TWIST_ANGLE`` in the direction of the task
  torque; the turn is kept afterwards (the cap has a marker stripe so the turn is visible),
  and the arm's wrist unwinds along its next motion.

Timing: plan@3 (motions with their executed trajectories ``traj``) plays the plan's own
clock in real time -- every arm on its trajectory, the arms moving together where the
plan runs them at once -- stopped only for each keyframe's pause at its action's time
``t_s`` (:meth:`_Builder._build_traj`). A plan@2 motion with waypoint times ``t`` plays in
real time: each waypoint at its time, linear in joint space between waypoints (the
polyline it executed); the motions after a keyframe play one after another. Untimed
motions (plan@1) run together at ``JOINT_SPEED`` rad/s (largest joint) with eased start
and stop; between two keyframes without a motion an arm moves on a straight line in joint
space (the same timing).
Keyframes pause ``PAUSE_S`` (forceful: ``FORCEFUL_PAUSE_S``, plus ``TWIST_S`` for a twist).
All times are divided by ``speed``.

Two outputs, the same scene:

* :func:`write_html` writes ONE self-contained HTML file, built without any server: the
  meshcat commands (``SetObject``, ``SetTransform``, ``SetProperty``, ``SetAnimation``) are
  lowered and msgpack-packed exactly as meshcat sends them and embedded, with meshcat's
  bundled ``main.min.js``, in the page that meshcat's ``static_html()`` generates. Two
  size savings over ``static_html()``: commands over 32 kB (the meshes) are gzip-compressed
  (the page inflates them with the browser's ``DecompressionStream``), and a mesh used again
  (the second arm, the second finger) is a clone of the loaded one instead of a second copy.
  The page runs the commands in order, then autoplays the animation in a loop; an overlay
  lists the strategy and the current step (``?overlay=0`` in the URL hides it).
* :func:`replay` draws into a live meshcat viewer (starting a server when none is given,
  printing its URL) and plays the animation there. A server it started is always ended
  before it returns (meshcat 0.3.2's ``Visualizer.close()`` is broken: :func:`close_viewer`
  ends ``vis.window.server_proc`` itself).

meshcat is imported here only, lazily, inside the functions that need it.
"""

from __future__ import annotations

import base64
import functools
import gzip
import html
import json
import math
import os
import pathlib
import re
import subprocess
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from lgp_force.errors import PlanFormatError
from lgp_force.model.plan import PLAN_FORMAT  # the plan JSON format the planner writes
from lgp_force.model.robot import MAX_OPENING_M

__all__ = [
    "PLAN_FORMAT",
    "PLAN_FORMATS",
    "close_viewer",
    "load_plan_json",
    "margin_color",
    "material_color",
    "plan_html",
    "replay",
    "write_html",
]


#: The plan formats this module reads: plan@3 (executed trajectories on one clock),
#: plan@2 (motions timed, carried objects and gripper openings given) and plan@1 (motions
#: untimed: played at ``JOINT_SPEED``, carried bodies inferred, grippers fully open).
PLAN_V1 = "lgp-force/plan@1"
PLAN_V2 = "lgp-force/plan@2"
PLAN_FORMATS = tuple(dict.fromkeys((PLAN_FORMAT, PLAN_V2, PLAN_V1)))

# --- timing [s] and kinematic speeds ---------------------------------------------------
#: Joint speed of the fastest joint along an untimed (plan@1) motion [rad/s].
JOINT_SPEED = 0.8
#: Largest joint step between two animation samples [rad] (denser than most motions).
MAX_JOINT_STEP = 0.05
#: Shortest motion segment [s] (plan@1).
MIN_SEGMENT_S = 0.6
#: Pause on a keyframe without forces [s].
PAUSE_S = 0.8
#: Pause on a forceful keyframe (arrows shown) [s].
FORCEFUL_PAUSE_S = 2.0
#: Duration of a gripper or vise jaw change at the start (and end) of a keyframe pause [s].
GRIP_S = 0.3
#: Duration of the visual twist at a twisting keyframe [s], and its angle [rad].
TWIST_S = 1.2
TWIST_ANGLE = math.pi / 2
#: Hold at the start and at the end of the animation [s].
START_HOLD_S = 0.6
END_HOLD_S = 1.5
#: meshcat animation frame rate (key times are stored in frames).
FPS = 30

# --- drawing ---------------------------------------------------------------------------
#: Arrow length per newton [m/N] (1 cm = 1 N), clamped to [ARROW_MIN_M, ARROW_MAX_M].
ARROW_M_PER_N = 0.01
ARROW_MIN_M = 0.04
ARROW_MAX_M = 0.45
#: Colour of an arrow whose keyframe reports no term.
NO_TERM_COLOR = 0x4DA6FF
#: Arm colours (links, hand and fingers).
ARM_COLOR = 0xE6E6E6
HAND_COLOR = 0xB3B3B3
#: Commands larger than this [bytes] are gzip-compressed in the HTML file.
_COMPRESS_ABOVE = 32 * 1024
#: The full URDF's finger joints (each at ``gripper_opening / 2``).
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
_TWISTABLE = re.compile(r"(^|[/:_.\-])(cap|nut|lid)($|[/:_.\-])", re.IGNORECASE)

Pose7 = list  # [x, y, z, qx, qy, qz, qw]


# =====================================================================================
# Plan input
# =====================================================================================


def load_plan_json(path: str | os.PathLike) -> dict:
    """Read a saved plan (``lgp-force/plan@2`` or ``@1`` JSON) and return it as a dict.

    Raises ``PlanFormatError`` (a ``ValueError``, the input contract's ``InputError``) with
    a readable message when the file cannot be read or is not such a plan.
    """
    p = pathlib.Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise PlanFormatError(f"{p}: not a JSON file ({exc})") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFormatError(f"cannot read plan {str(p)!r}: {exc}") from exc
    return _check_plan(data, str(p))


def _check_plan(data: Any, where: str = "plan") -> dict:
    if not isinstance(data, dict):
        raise PlanFormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format", PLAN_FORMAT)
    if fmt not in PLAN_FORMATS:
        raise PlanFormatError(f"{where}: format {fmt!r} is not one of "
                              f"{', '.join(repr(f) for f in PLAN_FORMATS)}")
    # every field typed, and a solved plan's parts there (PlanFormatError, a ValueError)
    from lgp_force.model import plan_schema

    plan_schema.validate(data, where=where)
    missing = [k for k in ("scene", "actions") if k not in data]
    if missing and data.get("status") not in (None, "solved"):
        reason = f": {data['reason']}" if data.get("reason") else ""
        raise PlanFormatError(f"{where}: the plan is {data['status']}{reason}; there is "
                              "nothing to replay")
    if missing:
        raise PlanFormatError(f"{where}: not an {fmt} plan (missing {', '.join(missing)})")
    robots = data["scene"].get("robots") if isinstance(data["scene"], dict) else None
    if not robots:
        raise PlanFormatError(f"{where}: scene.robots is empty")
    return data


def _as_plan_dict(plan: Any) -> dict:
    """The plan dict of a ``Plan`` (``.to_json()``), a dict, or a path to a JSON file."""
    if isinstance(plan, dict):
        return _check_plan(plan)
    if isinstance(plan, (str, os.PathLike)):
        return load_plan_json(plan)
    to_json = getattr(plan, "to_json", None)
    if callable(to_json):
        data = to_json()
        if isinstance(data, str):
            data = json.loads(data)
        return _check_plan(data)
    raise TypeError(f"expected a plan (an object with .to_json() or a dict), got {plan!r}")


def _se3(pose: Pose7) -> pin.SE3:
    return pin.XYZQUATToSE3(np.asarray(pose, dtype=float))


def _close(A: pin.SE3, B: pin.SE3, tol_p: float = 2e-3, tol_r: float = 2e-2) -> bool:
    d = A.actInv(B)
    return (np.linalg.norm(d.translation) < tol_p
            and np.linalg.norm(pin.log3(d.rotation)) < tol_r)


# =====================================================================================
# Colours
# =====================================================================================

#: Material -> (RGB colour, opacity). Lookup is exact first, then by keyword.
MATERIAL_COLORS: dict[str, tuple[int, float]] = {
    "wood": (0xB5835A, 1.0),
    "table": (0xB5835A, 1.0),
    "rubber_blue": (0x2F6FDC, 1.0),
    "blue_mat": (0x2F6FDC, 1.0),
    "rubber_red": (0xC8302C, 1.0),
    "red_mat": (0xC8302C, 1.0),
    "glass": (0x9FD8C8, 0.45),
    "bottle": (0x9FD8C8, 0.45),
    "steel": (0x8A9099, 1.0),
    "vise_jaw": (0x8A9099, 1.0),
    "plastic": (0xF39C33, 1.0),
    "cap": (0xF39C33, 1.0),
    "rubber": (0x333333, 1.0),
    "rubber_tip": (0x333333, 1.0),
}
_KEYWORD_COLORS: list[tuple[str, tuple[int, float]]] = [
    ("blue", (0x2F6FDC, 1.0)),
    ("red", (0xC8302C, 1.0)),
    ("green", (0x3C9B4A, 1.0)),
    ("yellow", (0xE8C547, 1.0)),
    ("rubber", (0x333333, 1.0)),
    ("wood", (0xB5835A, 1.0)),
    ("table", (0xB5835A, 1.0)),
    ("glass", (0x9FD8C8, 0.45)),
    ("bottle", (0x9FD8C8, 0.45)),
    ("steel", (0x8A9099, 1.0)),
    ("metal", (0x8A9099, 1.0)),
    ("alu", (0xB8BEC6, 1.0)),
    ("iron", (0x6E7379, 1.0)),
    ("vise", (0x8A9099, 1.0)),
    ("jaw", (0x8A9099, 1.0)),
    ("plastic", (0xF39C33, 1.0)),
    ("cap", (0xF39C33, 1.0)),
    ("nut", (0xD4A017, 1.0)),
    ("beam", (0xC9A06B, 1.0)),
    ("rack", (0x7D5A3C, 1.0)),
    ("spanner", (0x3D5A80, 1.0)),
    ("weight", (0x4B4F55, 1.0)),
    ("pusher", (0x7A5CC4, 1.0)),
    ("tool", (0x7A5CC4, 1.0)),
    ("vegetable", (0x6DB33F, 1.0)),
    ("knife", (0xC9CED4, 1.0)),
]
_PALETTE = [0x8E6CC4, 0x2BA59B, 0xD9804A, 0x5C8FD6, 0xC45C8E, 0x9BA53A]


def material_color(material: str | None) -> tuple[int, float]:
    """(0xRRGGBB, opacity) for a material name: exact table entry, keyword, or a stable hash."""
    name = (material or "").lower()
    if name in MATERIAL_COLORS:
        return MATERIAL_COLORS[name]
    for word, col in _KEYWORD_COLORS:
        if word in name:
            return col
    import zlib

    return _PALETTE[zlib.crc32(name.encode()) % len(_PALETTE)], 1.0


def margin_color(margin: float | None) -> int:
    """Arrow colour for a normalised margin: red (0, at the limit), yellow (0.25), green (0.5+)."""
    if margin is None or not math.isfinite(margin):
        return NO_TERM_COLOR
    red, yellow, green = (np.array(c, dtype=float) for c in
                          ((225, 45, 40), (240, 200, 40), (45, 185, 70)))
    s = float(np.clip(margin / 0.5, 0.0, 1.0))
    if s < 0.5:
        c = red + (yellow - red) * (s / 0.5)
    else:
        c = yellow + (green - yellow) * ((s - 0.5) / 0.5)
    r, g, b = (int(round(v)) for v in c)
    return (r << 16) | (g << 8) | b


def _token_re(token: str) -> re.Pattern:
    return re.compile(rf"(?<![A-Za-z0-9]){re.escape(token)}(?![A-Za-z0-9])")


#: Term kinds that are not limits of a force model (equalities; clearances in metres).
_NON_LIMIT_KINDS = {"eq", "equality", "distance", "collision", "cost"}
#: Inequalities on grasp/placement geometry, not on forces (e.g. ``k1/push_twist/grasp_axis_sign``).
_GEOMETRY_TERM = re.compile(r"axis|approach|position|region|inside|collision|clearance")


def _force_terms(terms: list[dict]) -> list[dict]:
    """The keyframe's terms that bound a force model (friction, grasp, torque limits...)."""
    return [t for t in terms
            if t.get("margin") is not None
            and str(t.get("kind", "")).lower() not in _NON_LIMIT_KINDS
            and not _GEOMETRY_TERM.search(str(t.get("name", "")).rsplit("/", 1)[-1])]


def _min_margin(terms: list[dict], keep) -> float | None:
    vals = [float(t["margin"]) for t in _force_terms(terms) if keep(str(t.get("name", "")))]
    return min(vals) if vals else None


def _keyframe_margin(terms: list[dict], index: int, robot: str | None) -> float | None:
    """Smallest margin among terms naming the acting robot or the action index (``k3``)."""
    k = _token_re(f"k{index}")
    r = _token_re(robot) if robot else None
    m = _min_margin(terms, lambda n: bool(k.search(n) or (r and r.search(n))))
    return m if m is not None else _min_margin(terms, lambda n: True)


def _hand_margin(terms: list[dict], index: int, robot: str, acting: str | None,
                 robots: list[str]) -> float | None:
    """Margin for a hand's arrow: terms of that robot's own chain.

    The acting robot: terms naming it, or the keyframe (``k3``) but no other robot; another
    robot (e.g. the fixturing arm): terms naming it. Falls back to :func:`_keyframe_margin`.
    """
    r = _token_re(robot)
    if robot == acting:
        k = _token_re(f"k{index}")
        others = [_token_re(o) for o in robots if o != robot]
        m = _min_margin(terms, lambda n: bool(r.search(n) or (
            k.search(n) and not any(o.search(n) for o in others))))
    else:
        m = _min_margin(terms, lambda n: bool(r.search(n)))
    return m if m is not None else _keyframe_margin(terms, index, acting)


# =====================================================================================
# Robots
# =====================================================================================


@functools.lru_cache(maxsize=4)
def _panda_template(model_name: str):
    """One Panda loaded at the identity base (``load_panda``), shared by all arms of a plan.

    ``load_panda`` folds the base pose into the model, so FK of an arm at ``X_W_base`` is
    ``X_W_base * FK_identity(q)``: loading once serves every arm.
    """
    if model_name != "panda":
        raise ValueError(f"robot model {model_name!r} is not supported (only 'panda')")
    from lgp_force.model.robot import load_panda

    return load_panda("panda", pin.SE3.Identity())


@functools.lru_cache(maxsize=1)
def _panda_visuals():
    """The full Panda URDF (the arm and ``panda_finger_joint1/2``) and its visual meshes.

    The arm models of ``load_panda`` lock the fingers; the replay moves them, so the meshes
    are placed by this model, with each finger joint at ``gripper_opening / 2`` (about 1 s,
    mostly mesh parsing; loaded once for every arm).
    """
    from lgp_force.model.robot import example_robot_data_share, panda_urdf_path

    urdf = panda_urdf_path(True)
    full = pin.buildModelFromUrdf(urdf)
    visual = pin.buildGeomFromUrdf(full, urdf, pin.VISUAL,
                                   package_dirs=[example_robot_data_share()])
    fingers = [full.joints[full.getJointId(j)].idx_q for j in FINGER_JOINTS]
    return full, visual, fingers


@dataclass
class _Arm:
    name: str
    X_W_base: pin.SE3
    ee_frame: str
    rob: Any  # lgp_force.model.robot.RobotModel at the identity base (7 joints, fingers locked)
    data: Any = field(init=False)
    ee_id: int = field(init=False)
    full: Any = field(init=False)  # the full URDF model (fingers free), for the meshes
    visual: Any = field(init=False)
    full_data: Any = field(init=False)
    visual_data: Any = field(init=False)
    arm_q: list[int] = field(init=False)  # the arm's joints in the full configuration
    finger_q: list[int] = field(init=False)

    def __post_init__(self) -> None:
        self.data = self.rob.model.createData()
        self.ee_id = self.rob.frame_id(self.ee_frame)
        self.full, self.visual, self.finger_q = _panda_visuals()
        self.full_data = self.full.createData()
        self.visual_data = pin.GeometryData(self.visual)
        model = self.rob.model
        self.arm_q = [self.full.joints[self.full.getJointId(model.names[j])].idx_q
                      for j in range(1, model.njoints)]

    @property
    def geoms(self) -> list:
        return list(self.visual.geometryObjects)

    def ee(self, q: np.ndarray) -> pin.SE3:
        pin.framesForwardKinematics(self.rob.model, self.data, q)
        return self.X_W_base * self.data.oMf[self.ee_id]

    def links(self, q: np.ndarray, opening: float = MAX_OPENING_M) -> list[pin.SE3]:
        """World poses of the visual geometries at ``q``, fingers ``opening`` [m] apart."""
        q_full = pin.neutral(self.full)
        q_full[self.arm_q] = q
        q_full[self.finger_q] = float(np.clip(opening, 0.0, MAX_OPENING_M)) / 2.0
        pin.forwardKinematics(self.full, self.full_data, q_full)
        pin.updateGeometryPlacements(self.full, self.full_data, self.visual, self.visual_data)
        return [self.X_W_base * M for M in self.visual_data.oMg]

    def clamp(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.rob.q_lower, self.rob.q_upper)


def _arms(plan: dict) -> dict[str, _Arm]:
    arms = {}
    for r in plan["scene"]["robots"]:
        rob = _panda_template(str(r.get("model", "panda")))
        arms[r["name"]] = _Arm(r["name"], _se3(r["X_W_base"]),
                               r.get("ee_frame") or rob.ee_frame, rob)
    return arms


# =====================================================================================
# Timeline: sampled states of the whole plan
# =====================================================================================


@dataclass
class _State:
    """The plan's state (no visual offset): joints, body poses, gripper openings."""

    q: dict[str, np.ndarray]
    X: dict[str, pin.SE3]
    opening: dict[str, float]


@dataclass
class _Arrow:
    key: str  # path segment, e.g. "k1"
    kind: str  # "task" or "hand:<robot>"
    tail: np.ndarray
    force: np.ndarray
    color: int


@dataclass
class _Timeline:
    t: list[float] = field(default_factory=list)
    q: dict[str, list[np.ndarray]] = field(default_factory=dict)
    X: dict[str, list[pin.SE3]] = field(default_factory=dict)
    opening: dict[str, list[float]] = field(default_factory=dict)
    arrows: list[_Arrow] = field(default_factory=list)
    shown: dict[str, tuple[float, float]] = field(default_factory=dict)  # arrow key -> [t0, t1)
    steps: list[tuple[float, float, int, str]] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return self.t[-1] if self.t else 0.0

    def emit(self, t: float, q: dict[str, np.ndarray], X: dict[str, pin.SE3],
             opening: dict[str, float]) -> None:
        new = not (self.t and abs(t - self.t[-1]) < 1e-9)  # same instant: the later state wins
        if new:
            self.t.append(t)
        for series, values in ((self.q, q), (self.X, X), (self.opening, opening)):
            for k, v in series.items():
                if new:
                    v.append(values[k])
                else:
                    v[-1] = values[k]

    def last(self) -> tuple[dict, dict, dict]:
        return ({r: v[-1] for r, v in self.q.items()}, {b: v[-1] for b, v in self.X.items()},
                {r: v[-1] for r, v in self.opening.items()})


def _action_label(i: int, a: dict) -> str:
    args = ", ".join(str(x) for x in a.get("args") or [])
    return f"k{i}: {a.get('name', '?')}({args})"


def _is_forceful(a: dict) -> bool:
    kf = a.get("keyframe") or {}
    if kf.get("task_wrench_W") is not None:
        return True
    for w in (kf.get("ee_wrench_W") or {}).values():
        if w is not None and np.linalg.norm(np.asarray(w[:3], dtype=float)) > 1e-3:
            return True
    return False


def _bodies_named(args: list, names: list[str]) -> set[str]:
    """Bodies an action's arguments name: ``bottle`` names ``bottle`` and ``bottle/cap``."""
    out = set()
    for a in args or []:
        a = str(a)
        out.update(n for n in names if n == a or n.startswith(a + "/"))
    return out


def _along(W: np.ndarray, s: float) -> np.ndarray:
    """Point at fraction ``s`` of the (largest-joint) arc length of waypoints ``W``."""
    if len(W) == 1:
        return W[0]
    seg = np.abs(np.diff(W, axis=0)).max(axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 1e-12:
        return W[-1]
    x = s * cum[-1]
    j = int(np.clip(np.searchsorted(cum, x, side="right") - 1, 0, len(W) - 2))
    u = 0.0 if seg[j] <= 1e-12 else (x - cum[j]) / seg[j]
    return (1 - u) * W[j] + u * W[j + 1]


def _at_time(W: np.ndarray, T: np.ndarray, tau: float) -> np.ndarray:
    """The polyline ``W`` at time ``tau``: linear in joint space between waypoint times ``T``."""
    j = int(np.clip(np.searchsorted(T, tau, side="right") - 1, 0, len(W) - 2))
    dt = T[j + 1] - T[j]
    u = 1.0 if dt <= 1e-12 else float(np.clip((tau - T[j]) / dt, 0.0, 1.0))
    return (1 - u) * W[j] + u * W[j + 1]


def _interp_pose(A: pin.SE3, B: pin.SE3, s: float) -> pin.SE3:
    return A * pin.exp6(s * pin.log6(A.actInv(B)))


def _ease(u: float) -> float:
    """Smooth start and stop on [0, 1] (clamped outside)."""
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


# -- timing ---------------------------------------------------------------------------


@dataclass
class _Sample:
    """One animation sample of a segment."""

    tau: float  # seconds from the segment's start (``speed`` applied)
    s: float  # progress through the segment in [0, 1] (a wrist twist unwinds with it)
    q: dict[str, np.ndarray]  # the moving robots' joints
    opening: dict[str, float] = field(default_factory=dict)  # openings that change


class _Clock:
    """When things happen: keyframe pauses, plan@1 eased segments, real-time motions.

    Every duration is divided by ``speed``.
    """

    def __init__(self, speed: float):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = float(speed)

    def __call__(self, seconds: float) -> float:
        """Animation time of ``seconds`` of plan (or nominal viewer) time."""
        return seconds / self.speed

    @property
    def grip(self) -> float:
        """Duration of a gripper (and vise jaw) change during a keyframe pause."""
        return self(GRIP_S)

    def pause(self, forceful: bool, twist: bool) -> tuple[float, float]:
        """(duration of a keyframe's pause, start of the twist in it)."""
        hold = self(FORCEFUL_PAUSE_S if forceful else PAUSE_S)
        return hold + (self(TWIST_S) if twist else 0.0), 0.4 * hold

    def eased(self, paths: dict[str, np.ndarray],
              openings: dict[str, tuple[float, float]] | None = None) -> list[_Sample]:
        """plan@1 timing: every path at once along its arc length, the fastest joint at
        ``JOINT_SPEED`` (at least ``MIN_SEGMENT_S``), with eased start and stop."""
        length = {r: float(np.abs(np.diff(W, axis=0)).max(axis=1).sum()) if len(W) > 1 else 0.0
                  for r, W in paths.items()}
        L = max(length.values(), default=0.0)
        n = max([len(W) for W in paths.values()] + [math.ceil(L / MAX_JOINT_STEP) + 1, 2])
        n = int(min(n, 400))
        duration = self(max(MIN_SEGMENT_S, L / JOINT_SPEED))
        ramp = min(self.grip, duration)
        out = []
        for j in range(1, n):
            u = j / (n - 1)
            s = _ease(u)
            o = {r: a + (b - a) * min(1.0, u * duration / ramp)
                 for r, (a, b) in (openings or {}).items()}
            out.append(_Sample(u * duration, s, {r: _along(W, s) for r, W in paths.items()}, o))
        return out

    def real_time(self, robot: str, W: np.ndarray, T: np.ndarray,
                  opening: tuple[float, float]) -> list[_Sample]:
        """A motion at its own times: a key at every waypoint ``W[j]`` at ``T[j]``, linear in
        joint space (and time) between them, subdivided so that no joint moves more than
        ``MAX_JOINT_STEP`` between keys (meshcat interpolates the links' poses, not the
        joints). A gripper change ramps over the motion's first ``GRIP_S``."""
        T = np.asarray(T, dtype=float) / self.speed
        times = set(T.tolist())
        for j in range(len(W) - 1):
            k = math.ceil(float(np.abs(W[j + 1] - W[j]).max()) / MAX_JOINT_STEP)
            times.update(T[j] + (T[j + 1] - T[j]) * u / k for u in range(1, k))
        o0, o1 = opening
        ramp = min(self.grip, float(T[-1]))
        if abs(o1 - o0) > 1e-9 and ramp > 0:
            times.add(ramp)
        end = float(T[-1])
        out = []
        for tau in sorted(times):
            o = o1 if ramp <= 0 else o0 + (o1 - o0) * min(1.0, tau / ramp)
            out.append(_Sample(tau, 1.0 if end <= 0 else tau / end,
                               {robot: _at_time(W, T, tau)}, {robot: o}))
        return out


def _waypoint_times(m: dict, n: int) -> np.ndarray | None:
    """A motion's ``t`` (one time per waypoint, non-decreasing), else None (plan@1)."""
    t = m.get("t")
    if t is None or len(t) != n or n < 2:
        return None
    T = np.asarray(t, dtype=float)
    return T if np.all(np.diff(T) >= -1e-9) and np.all(np.isfinite(T)) else None


# -- bodies ---------------------------------------------------------------------------


class _Bodies:
    """The plan's bodies: shapes, owning objects, what each hand holds, visual offsets.

    ``X_off[b]`` is the replay's own offset of body ``b`` (displayed pose ``X * X_off``):
    the twist's turn, kept afterwards.
    """

    def __init__(self, plan: dict, robots: list[str]):
        self.shapes: dict[str, dict] = {}
        sources = [plan.get("initial") or {}] + [a.get("keyframe") or {}
                                                  for a in plan.get("actions") or []]
        for src in sources:  # every body, at its first known pose
            for b in src.get("bodies") or []:
                self.shapes.setdefault(b["name"], b)
        self.names = list(self.shapes)
        self.owner = {b: d.get("object") for b, d in self.shapes.items() if "object" in d}
        self.held: dict[str, set[str]] = {r: set() for r in robots}
        self.X_off = {b: pin.SE3.Identity() for b in self.names}

    def of(self, obj: str | None) -> set[str]:
        """The bodies of object ``obj`` (plan@2: their ``object``; else by name prefix)."""
        if not obj:
            return set()
        owned = {b for b, o in self.owner.items() if o == obj}
        return owned or _bodies_named([obj], self.names)

    def shown(self, b: str, X: pin.SE3) -> pin.SE3:
        return X * self.X_off[b]

    def after_keyframe(self, act: dict) -> None:
        """Update what each hand holds after action ``act``: its keyframe's ``carried``
        (plan@2), else inferred from the action (``pick*`` ... ``place*``/``release*``)."""
        kf = act.get("keyframe") or {}
        if isinstance(kf.get("carried"), dict):
            self.held = {r: self.of(kf["carried"].get(r)) for r in self.held}
            return
        robot = act.get("robot")
        if robot not in self.held:
            return
        name = str(act.get("name", "")).lower()
        named = _bodies_named(act.get("args") or [], self.names)
        if name.startswith("pick"):
            self.held[robot] |= named
        elif name.startswith(("place", "release", "drop", "put", "stow")):
            self.held[robot] -= named or set(self.held[robot])


# -- arrows ---------------------------------------------------------------------------


def _arrow_length(f: np.ndarray) -> float:
    return float(np.clip(ARROW_M_PER_N * np.linalg.norm(f), ARROW_MIN_M, ARROW_MAX_M))


def _keyframe_arrows(i: int, act: dict, arms: dict[str, _Arm],
                     q: dict[str, np.ndarray]) -> list[_Arrow]:
    """Arrows of keyframe ``i``: the task force (tail at the task frame) and each hand's
    exerted force (head at its TCP), coloured by the limiting margin."""
    kf = act.get("keyframe") or {}
    terms = list(kf.get("terms") or [])
    acting = act.get("robot")
    key = f"k{i}"
    out = []
    w = kf.get("task_wrench_W")
    frame = kf.get("task_frame_W")
    if w is not None and frame is not None:
        f = np.asarray(w[:3], dtype=float)
        if np.linalg.norm(f) > 1e-3:
            m = _keyframe_margin(terms, i, acting)
            out.append(_Arrow(key, "task", _se3(frame).translation, f, margin_color(m)))
    for r, wr in (kf.get("ee_wrench_W") or {}).items():
        if wr is None or r not in arms:
            continue
        f = np.asarray(wr[:3], dtype=float)
        if np.linalg.norm(f) <= 1e-3:
            continue
        m = _hand_margin(terms, i, r, acting, list(arms))
        p = arms[r].ee(q[r]).translation
        L = _arrow_length(f)
        out.append(_Arrow(key, f"hand:{r}", p - L * f / np.linalg.norm(f), f, margin_color(m)))
    return out


# -- the whole plan -------------------------------------------------------------------


class _Builder:
    """Samples the plan into a :class:`_Timeline` (plan -> states over time).

    plan@2 (motions with ``t``): the motions after keyframe k play one after another at
    their own times, carrying their ``carried`` object; the other bodies stay at keyframe
    k's poses and move to keyframe k + 1's (the vise jaws) during its pause. plan@1: the
    motions after keyframe k play together with eased timing, carried bodies inferred,
    moving bodies interpolated along the way.
    """

    def __init__(self, plan: dict, arms: dict[str, _Arm], speed: float):
        self.clock = _Clock(speed)
        self.plan, self.arms, self.speed = plan, arms, self.clock.speed
        self.v2 = plan.get("format", PLAN_FORMAT) != PLAN_V1
        #: plan@3: every motion carries its executed trajectory on the plan's clock
        self.v3 = bool(plan.get("motions")) and all(
            isinstance(m.get("traj"), dict) and "t0_s" in m for m in plan["motions"])
        self.actions = list(plan.get("actions") or [])
        self.motions = defaultdict(list)
        for m in plan.get("motions") or []:
            self.motions[int(m["after_action"])].append(m)
        self.bodies = _Bodies(plan, list(arms))
        self.shapes = self.bodies.shapes
        self.initial = self._initial_state()
        self.tl = _Timeline(q={r: [] for r in arms}, X={b: [] for b in self.shapes},
                            opening={r: [] for r in arms})
        self.q_off = {r: np.zeros(a.rob.nq) for r, a in arms.items()}  # the wrists' twist

    # -- states ------------------------------------------------------------------------
    def _initial_state(self) -> _State:
        init = self.plan.get("initial") or {}
        q: dict[str, np.ndarray] = {}
        for r, arm in self.arms.items():
            if r in (init.get("q") or {}):
                q[r] = np.asarray(init["q"][r], dtype=float)
                continue
            first = [m for m in self.motions.get(-1, []) if m["robot"] == r]
            if first:
                q[r] = np.asarray(first[0]["q"][0], dtype=float)
                continue
            kq = [a["keyframe"]["q"][r] for a in self.actions if r in a["keyframe"].get("q", {})]
            q[r] = np.asarray(kq[0], dtype=float) if kq else arm.rob.q_home.copy()
        X = {n: _se3(b["X_W"]) for n, b in self.shapes.items()}
        X.update({b["name"]: _se3(b["X_W"]) for b in init.get("bodies") or []})
        opening = {r: MAX_OPENING_M for r in self.arms}
        opening.update({r: float(o) for r, o in (init.get("gripper_opening") or {}).items()
                        if r in self.arms and o is not None})
        return _State(q, X, opening)

    def _next_state(self, kf: dict, prev: _State) -> _State:
        q = dict(prev.q)
        q.update({r: np.asarray(v, dtype=float) for r, v in (kf.get("q") or {}).items()})
        X = dict(prev.X)
        X.update({b["name"]: _se3(b["X_W"]) for b in kf.get("bodies") or []})
        opening = dict(prev.opening)
        opening.update({r: float(o) for r, o in (kf.get("gripper_opening") or {}).items()
                        if r in self.arms and o is not None})
        return _State(q, X, opening)

    def _shown_q(self, r: str, q: np.ndarray) -> np.ndarray:
        return self.arms[r].clamp(q + self.q_off[r])

    def _emit(self, t: float, st: _State, shown: dict[str, pin.SE3] | None = None) -> None:
        """Emit a plan state as displayed: wrist twists and body offsets applied (``shown``:
        displayed poses of carried bodies)."""
        q = {r: self._shown_q(r, st.q[r]) for r in self.arms}
        X = {b: (shown[b] if shown and b in shown else self.bodies.shown(b, st.X[b]))
             for b in self.tl.X}
        self.tl.emit(t, q, X, st.opening)

    # -- arms moving -------------------------------------------------------------------
    def _sweep(self, t0: float, cur: _State, samples: list[_Sample], carried: dict[str, str],
               moved: dict[str, tuple[pin.SE3, pin.SE3]] | None = None) -> tuple[float, _State]:
        """Emit ``samples`` from state ``cur`` at ``t0``; returns (end time, end state).

        ``carried`` bodies (body -> robot) ride rigidly on their robot's hand as it is at
        the start; ``moved`` bodies are interpolated; the rest stay. A wrist twist of a
        moving arm unwinds along the segment.
        """
        if not samples:
            return t0, cur
        movers = {r for smp in samples for r in smp.q}
        q_off0 = {r: self.q_off[r].copy() for r in movers}
        E_plan = {r: self.arms[r].ee(cur.q[r]) for r in set(carried.values())}
        E_shown = {r: self.arms[r].ee(self._shown_q(r, cur.q[r])) for r in E_plan}
        X0 = {b: E_plan[r].actInv(cur.X[b]) for b, r in carried.items()}  # X_EB of the plan
        S0 = {b: E_shown[r].actInv(self.bodies.shown(b, cur.X[b])) for b, r in carried.items()}
        opening = dict(cur.opening)
        st, shown = cur, {}
        for smp in samples:
            q = dict(cur.q)
            q.update(smp.q)
            opening.update(smp.opening)
            for r in movers:
                self.q_off[r] = q_off0[r] * (1.0 - smp.s)
            X = dict(cur.X)
            for b, (Xa, Xb) in (moved or {}).items():
                X[b] = _interp_pose(Xa, Xb, smp.s)
            shown = {}
            for b, r in carried.items():
                X[b] = self.arms[r].ee(q[r]) * X0[b]
                shown[b] = self.arms[r].ee(self._shown_q(r, q[r])) * S0[b]
            st = _State(q, X, dict(opening))
            self._emit(t0 + smp.tau, st, shown)
        for r in movers:
            self.q_off[r][:] = 0.0
        for b in carried:  # keep the displayed pose (e.g. a held tool turned by the twist)
            self.bodies.X_off[b] = st.X[b].actInv(shown[b])
        return t0 + samples[-1].tau, st

    def _segment(self, t0: float, prev: _State, nxt: _State,
                 motions: list[dict]) -> tuple[float, _State]:
        """plan@1: the transition prev -> nxt, the motions (else joint-space lines) all at
        once with eased timing, carried bodies inferred, other moving bodies interpolated."""
        paths: dict[str, np.ndarray] = {}
        for m in motions:
            if m["robot"] in self.arms and m.get("q"):
                paths[m["robot"]] = np.asarray(m["q"], dtype=float)
        for r in self.arms:
            if r not in paths and np.max(np.abs(nxt.q[r] - prev.q[r])) > 1e-9:
                paths[r] = np.stack([prev.q[r], nxt.q[r]])
        moving = [r for r, W in paths.items() if len(W) > 1 and np.ptp(W, axis=0).max() > 1e-9]
        carried, moved = self._inferred_carriers(prev, nxt, moving)
        return self._sweep(t0, prev, self.clock.eased(paths), carried, moved)

    def _inferred_carriers(self, prev: _State, nxt: _State, moving: list[str]):
        """plan@1: bodies carried by a moving arm (body -> robot): the ones it holds, or
        whose pose in its hand is the same at both ends while their world pose changes;
        other bodies that move (body -> (start, end) poses)."""
        carried: dict[str, str] = {}
        moved: dict[str, tuple[pin.SE3, pin.SE3]] = {}
        for b in self.tl.X:
            Xa, Xb = prev.X[b], nxt.X[b]
            holder = next((r for r in moving if b in self.bodies.held[r]), None)
            if holder is None and not _close(Xa, Xb):
                for r in moving:
                    Ea, Eb = self.arms[r].ee(prev.q[r]), self.arms[r].ee(nxt.q[r])
                    if _close(Ea.actInv(Xa), Eb.actInv(Xb)):
                        holder = r
                        break
            if holder is not None:
                carried[b] = holder
            elif not _close(Xa, Xb, 1e-6, 1e-6):
                moved[b] = (Xa, Xb)
        return carried, moved

    def _motion(self, t0: float, cur: _State, m: dict) -> tuple[float, _State]:
        """plan@2: one motion, at its waypoint times (eased when it has none), carrying its
        ``carried`` object from its first waypoint."""
        r = m["robot"]
        W = np.asarray(m["q"], dtype=float)
        cur = _State({**cur.q, r: W[0]}, cur.X, cur.opening)  # it starts at its first waypoint
        o0 = cur.opening[r]
        o1 = o0 if m.get("gripper_opening") is None else float(m["gripper_opening"])
        T = _waypoint_times(m, len(W))
        if T is not None:
            samples = self.clock.real_time(r, W, T, (o0, o1))
        else:
            samples = self.clock.eased({r: W}, {r: (o0, o1)})
        bodies = self.bodies.of(m["carried"]) if "carried" in m else self.bodies.held[r]
        return self._sweep(t0, cur, samples, {b: r for b in bodies})

    def _moves(self, t: float, after: int, st: _State, target: _State | None, step: int,
               label: str) -> tuple[float, _State]:
        """The motions after keyframe ``after`` (then, to ``target``'s joints, lines for
        the arms not there yet); returns (end time, state on arrival). Their steps in the
        overlay: ``label`` (and the motion's robot and phase), strategy item ``step``."""
        motions = [m for m in self.motions.get(after, [])
                   if m.get("robot") in self.arms and m.get("q")]
        if not self.v2:
            if target is None:  # after the last keyframe: go to the motions' ends
                if not motions:
                    return t, st
                q = dict(st.q)
                q.update({m["robot"]: np.asarray(m["q"][-1], dtype=float) for m in motions})
                target = _State(q, st.X, st.opening)
            t0 = t
            t, st = self._segment(t, st, target, motions)
            self.tl.steps.append((t0, t, step, label))
            return t, st
        for m in motions:
            t0 = t
            t, st = self._motion(t, st, m)
            phase = f" ({m['robot']} {m['phase']})" if m.get("phase") else ""
            self.tl.steps.append((t0, t, step, label + phase))
        if target is not None:
            rest = {r: np.stack([st.q[r], target.q[r]]) for r in self.arms
                    if np.max(np.abs(target.q[r] - st.q[r])) > 1e-9}
            if rest:  # no motion brings this arm to the keyframe: a joint-space line
                carried = {b: r for r in rest for b in self.bodies.held[r]}
                t0 = t
                t, st = self._sweep(t, st, self.clock.eased(rest), carried)
                self.tl.steps.append((t0, t, step, label))
        return t, st

    # -- keyframes ---------------------------------------------------------------------
    def _opening_after(self, i: int, kf: _State) -> dict[str, float]:
        """Each gripper's opening for the motions after keyframe ``i`` (its first one)."""
        out = dict(kf.opening)
        for r in self.arms:
            m = next((m for m in self.motions.get(i, []) if m.get("robot") == r), None)
            if m is not None and m.get("gripper_opening") is not None:
                out[r] = float(m["gripper_opening"])
        return out

    def _pause(self, t: float, i: int, act: dict, arrive: _State,
               kf: _State) -> tuple[float, _State]:
        """The pause on keyframe ``i``; returns (its end, the state after it).

        In it: the grippers go from their arrival opening to the keyframe's and the bodies
        that moved without a hand (the vise jaws) to their keyframe poses (first
        ``GRIP_S``); a twist turns the cap and the hand; the grippers go to the next
        motions' opening (last ``GRIP_S``); force arrows are shown throughout.
        """
        forceful = _is_forceful(act)
        twist = None
        if forceful and "twist" in str(act.get("name", "")).lower():
            twist = self._twist_setup(act, kf)
        duration, twist_at = self.clock.pause(forceful, twist is not None)
        t_end, grip, t_twist = t + duration, self.clock.grip, t + twist_at
        robot, alpha, turn, held = twist or (None, 0.0, {}, set())
        moved = {b: (arrive.X[b], kf.X[b]) for b in self.tl.X
                 if b not in held and not _close(arrive.X[b], kf.X[b], 1e-6, 1e-6)}
        o_in, o_kf, o_out = arrive.opening, kf.opening, self._opening_after(i, kf)
        times = {t, t_end}
        if moved or any(abs(o_in[r] - o_kf[r]) > 1e-9 for r in self.arms):
            times.update(t + grip * j / 8 for j in range(1, 9))
        if any(abs(o_out[r] - o_kf[r]) > 1e-9 for r in self.arms):
            times.update(t_end - grip + grip * j / 8 for j in range(0, 9))
        if twist:
            times.update(t_twist + self.clock(TWIST_S) * j / 16 for j in range(0, 17))
        q_off0 = self.q_off[robot].copy() if robot else None
        X_off0 = {b: self.bodies.X_off[b] for b in turn}
        hand = act.get("robot")
        E0 = self.arms[hand].ee(self._shown_q(hand, kf.q[hand])) if held else None
        S0 = {b: E0.actInv(self.bodies.shown(b, kf.X[b])) for b in held}
        st, shown = kf, {}
        for tau in sorted(times):
            s_grip = _ease((tau - t) / grip)
            s_rel = _ease((tau - (t_end - grip)) / grip)
            s_turn = _ease((tau - t_twist) / self.clock(TWIST_S)) if twist else 0.0
            opening = {r: o_in[r] + (o_kf[r] - o_in[r]) * s_grip + (o_out[r] - o_kf[r]) * s_rel
                       for r in self.arms}
            X = dict(kf.X)
            for b, (Xa, Xb) in moved.items():
                X[b] = _interp_pose(Xa, Xb, s_grip)
            if robot:
                self.q_off[robot] = q_off0.copy()
                self.q_off[robot][-1] += alpha * s_turn
            for b, w in turn.items():
                self.bodies.X_off[b] = X_off0[b] * pin.SE3(pin.exp3(w * s_turn), np.zeros(3))
            shown = {b: self.arms[hand].ee(self._shown_q(hand, kf.q[hand])) * S0[b]
                     for b in held}
            st = _State(kf.q, X, opening)
            self._emit(tau, st, shown)
        for b in held:  # a held tool stays turned with the hand
            self.bodies.X_off[b] = kf.X[b].actInv(shown[b])
        if forceful:
            self.tl.arrows.extend(_keyframe_arrows(i, act, self.arms, kf.q))
            self.tl.shown[f"k{i}"] = (t, t_end)
        return t_end, _State(kf.q, kf.X, dict(st.opening))

    def _twist_setup(self, act: dict, st: _State):
        """(robot or None, wrist angle, {body: local rotation vector}, held bodies) of the
        twist at a keyframe: the cap-like body near the task frame turns by
        ``TWIST_ANGLE`` about the task frame's z axis, in the direction of the task torque;
        the acting hand turns with it when its last joint's axis is that axis (and what
        it holds with it)."""
        kf = act.get("keyframe") or {}
        robot = act.get("robot")
        frame = kf.get("task_frame_W")
        wrench = kf.get("task_wrench_W")
        names = [b for b in self.tl.X if _TWISTABLE.search(b)]
        if frame is not None:
            F = _se3(frame)
        elif names:
            F = st.X[names[0]]
        else:
            return None
        axis, centre = F.rotation[:, 2], F.translation
        sign = 1.0
        if wrench is not None:
            tau = float(np.dot(np.asarray(wrench[3:6], dtype=float), axis))
            sign = -1.0 if tau < 0 else 1.0
        theta = sign * TWIST_ANGLE
        alpha = 0.0
        held: set[str] = set()
        if robot in self.arms:
            arm = self.arms[robot]
            q = st.q[robot] + self.q_off[robot]
            E0 = arm.ee(q)
            dq = np.zeros_like(q)
            dq[-1] = 1e-4
            w = pin.log3(arm.ee(q + dq).rotation @ E0.rotation.T) / 1e-4  # last joint, world
            off_axis = np.linalg.norm(np.cross(E0.translation - centre, axis))
            if abs(float(np.dot(w, axis))) > 0.9 and off_axis < 0.03:
                alpha = theta * float(np.sign(np.dot(w, axis)))
                lo, hi = arm.rob.q_lower[-1], arm.rob.q_upper[-1]
                alpha_c = float(np.clip(q[-1] + alpha, lo, hi) - q[-1])
                if abs(alpha_c) < 0.25 * abs(alpha):  # at the limit: turn the other way
                    alpha = float(np.clip(q[-1] - alpha, lo, hi) - q[-1])
                    theta = -theta * abs(alpha) / TWIST_ANGLE
                else:
                    theta = theta * abs(alpha_c) / abs(alpha)
                    alpha = alpha_c
                held = set(self.bodies.held[robot])  # a held tool turns with the hand
        bodies = {}
        for b in names:
            if b in held:
                continue
            Xb = self.bodies.shown(b, st.X[b])
            if np.linalg.norm(np.cross(Xb.translation - centre, axis)) < 0.05 and \
                    np.linalg.norm(Xb.translation - centre) < 0.1:
                bodies[b] = (Xb.rotation.T @ axis) * theta
        if not bodies and abs(alpha) < 1e-9:
            return None
        return (robot if abs(alpha) > 1e-9 else None), alpha, bodies, held

    # -- plan@3: the executed trajectories on the plan's clock ---------------------------
    def _traj_q(self, r: str, pt: float, prev: np.ndarray) -> np.ndarray:
        """Arm ``r``'s joints at plan time ``pt`` [s]: its motion running then (linear
        between its samples), else where its last motion left it (``prev``)."""
        for m in self._by_robot.get(r, []):
            tr, t0 = m["traj"], float(m["t0_s"])
            Q = self._traj_arrays[id(m)]
            t1 = t0 + (len(Q) - 1) * float(tr["dt"])
            if t0 - 1e-9 <= pt <= t1 + 1e-9:
                return _at_time(Q, t0 + np.arange(len(Q)) * float(tr["dt"]), pt)
            if t1 < pt:
                prev = Q[-1]
        return prev

    def _traj_opening(self, r: str, pt: float, current: float) -> float:
        """The gripper opening of the motion of ``r`` running at plan time ``pt`` (ramping
        from ``current`` over its first ``GRIP_S``), else ``current``."""
        for m in self._by_robot.get(r, []):
            t0, d = float(m["t0_s"]), float(m.get("duration_s") or 0.0)
            if t0 - 1e-9 <= pt <= t0 + d + 1e-9 and m.get("gripper_opening") is not None:
                o1 = float(m["gripper_opening"])
                ramp = min(GRIP_S, d) if d > 0 else 0.0
                u = 1.0 if ramp <= 0 else min(1.0, (pt - t0) / ramp)
                start = self._opening_before.get(id(m), current)
                return start + (o1 - start) * u
        return current

    def _participants(self, act: dict) -> set[str]:
        kf = act.get("keyframe") or {}
        out = {act.get("robot")} | {x for c in kf.get("contacts") or [] for x in c}
        return (out | set((kf.get("carried") or {}).keys())) & set(self.arms)

    def _build_traj(self) -> _Timeline:
        """plan@3: the plan's clock in real time (divided by ``speed``), every arm on its
        executed trajectory (``motions[].traj``), the arms moving together where they do;
        the clock stops for each keyframe's pause (grippers, vise jaws, arrows, twist),
        at the action's time ``t_s``. Keys every ``2 dt`` of plan time (<= 0.05 rad per key
        at the Panda's top speed)."""
        tl = self.tl
        st = self.initial
        self._emit(0.0, st)
        t = self.clock(START_HOLD_S)
        self._emit(t, st)
        tl.steps.append((0.0, t, -1, "initial state"))
        motions = [m for m in self.plan.get("motions") or [] if m.get("robot") in self.arms]
        self._by_robot = defaultdict(list)
        for m in sorted(motions, key=lambda m: float(m["t0_s"])):
            self._by_robot[m["robot"]].append(m)
        self._traj_arrays = {id(m): np.asarray(m["traj"]["q"], dtype=float) for m in motions}
        self._opening_before = {}
        dt = float(motions[0]["traj"]["dt"]) if motions else 0.01
        events = [float(a.get("t_s", 0.0)) for a in self.actions]
        end = max([float(self.plan.get("execution_time_s") or 0.0)] + events)
        plan_t = 0.0
        for k in range(len(self.actions) + 1):
            seg_end = events[k] if k < len(self.actions) else end
            if seg_end > plan_t + 1e-9:
                n = max(1, int(math.ceil((seg_end - plan_t) / (2 * dt) - 1e-9)))
                for m in motions:  # the opening each motion starts from
                    if plan_t - 1e-9 <= float(m["t0_s"]) < seg_end:
                        self._opening_before.setdefault(id(m), st.opening[m["robot"]])
                carried = {b: r for r, bodies in self.bodies.held.items() for b in bodies}
                samples, q_prev, o_prev = [], dict(st.q), dict(st.opening)
                for j in range(1, n + 1):
                    pt = plan_t + (seg_end - plan_t) * j / n
                    q = {r: self._traj_q(r, pt, q_prev[r]) for r in self.arms}
                    o = {r: self._traj_opening(r, pt, o_prev[r]) for r in self.arms}
                    samples.append(_Sample(self.clock(pt - plan_t), j / n, q, o))
                    q_prev, o_prev = q, o
                label = (_action_label(k, self.actions[k]) if k < len(self.actions)
                         else "final motions")
                t0 = t
                t, st = self._sweep(t, st, samples, carried)
                tl.steps.append((t0, t, k if k < len(self.actions) else k - 1,
                                 ("moving to " if k < len(self.actions) else "") + label))
            plan_t = max(plan_t, seg_end)
            if k == len(self.actions):
                break
            act = self.actions[k]
            kfd = act.get("keyframe") or {}
            nxt = self._next_state(kfd, st)
            part = self._participants(act)
            kf_state = _State(dict(st.q), nxt.X, {r: (nxt.opening[r] if r in part else
                                                        st.opening[r]) for r in self.arms})
            t0 = t
            t, st = self._pause(t, k, act, st, kf_state)
            tl.steps.append((t0, t, k, _action_label(k, act)))
            self.bodies.after_keyframe(act)
        t0 = t
        q, X, opening = tl.last()
        tl.emit(t + self.clock(END_HOLD_S), q, X, opening)
        tl.steps.append((t0, tl.duration, len(self.actions) - 1 if self.actions else -1,
                         "end of plan"))
        return tl

    # -- whole plan --------------------------------------------------------------------
    def build(self) -> _Timeline:
        if self.v3:
            return self._build_traj()
        tl = self.tl
        st = self.initial
        self._emit(0.0, st)
        t = self.clock(START_HOLD_S)
        self._emit(t, st)
        tl.steps.append((0.0, t, -1, "initial state"))
        for i, act in enumerate(self.actions):
            label = _action_label(i, act)
            kfd = act.get("keyframe") or {}
            target = self._next_state(kfd, st)
            t, st = self._moves(t, i - 1, st, target, i, "moving to " + label)
            t0 = t
            t, st = self._pause(t, i, act, st, self._next_state(kfd, st))
            tl.steps.append((t0, t, i, label))
            self.bodies.after_keyframe(act)
        if self.actions:  # motions after the last keyframe (e.g. a retreat)
            last = len(self.actions) - 1
            t, st = self._moves(t, last, st, None, last, "final motion")
        t0 = t
        q, X, opening = tl.last()
        tl.emit(t + self.clock(END_HOLD_S), q, X, opening)
        tl.steps.append((t0, tl.duration, len(self.actions) - 1 if self.actions else -1,
                         "end of plan"))
        return tl


# =====================================================================================
# Scene: meshcat commands (lowered dicts) + one Animation
# =====================================================================================


@dataclass
class _Mesh:
    """A ``set_object`` of a mesh file, resolved by the backend (full, or clone in HTML)."""

    path: str
    file: str
    color: int


@dataclass
class _Scene:
    items: list  # lowered command dicts and _Mesh entries, in order
    animation: Any  # meshcat.animation.Animation
    duration: float
    steps: list[tuple[float, float, int, str]]
    info: dict


def _seg(name: str) -> str:
    """A body or robot name as one meshcat path segment (``bottle/cap`` -> ``bottle:cap``)."""
    return str(name).replace("/", ":")


def _mat4(X: pin.SE3) -> np.ndarray:
    return np.asarray(X.homogeneous, dtype=float)


def _rot_y_to(d: np.ndarray) -> np.ndarray:
    """A rotation taking the y axis (meshcat's cylinder axis) to unit vector ``d``."""
    y = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(y, a)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    return np.column_stack([x, y, z])


def _build_scene(plan: dict, speed: float, loop: bool) -> _Scene:
    """The meshcat commands and the animation of one plan (see `_SceneWriter`)."""
    return _SceneWriter(plan, speed).scene(loop)


class _SceneWriter:
    """Lowered meshcat commands for one plan's timeline, one method per kind of node.

    Paths live under ``/meshcat/lgp_force``: ``robots/<arm>/<geom>`` (animated link
    meshes), ``bodies/<body>/<primitive>`` (animated when the body moves),
    ``forces/<key>/<kind>`` (an arrow group shown during its keyframe's pause).
    """

    def __init__(self, plan: dict, speed: float,
                 timeline: Callable[[_Builder], _Timeline] | None = None) -> None:
        import meshcat.geometry as mg
        from meshcat.commands import SetObject, SetProperty, SetTransform
        from meshcat.path import Path

        self.mg, self.SetObject, self.SetProperty, self.SetTransform, self.Path = (
            mg, SetObject, SetProperty, SetTransform, Path)
        self.plan = plan
        self.arms = _arms(plan)
        self.builder = _Builder(plan, self.arms, speed)
        #: the plan's own timeline, or one made from the builder's bodies elsewhere (a
        #: simulated trial's recorded states)
        self.tl = self.builder.build() if timeline is None else timeline(self.builder)
        self.items: list = []
        self.anim_nodes: dict = {}  # path -> one 4x4 per timeline sample

    def P(self, *segs: str):
        return self.Path(("meshcat", "lgp_force") + tuple(segs))

    def put(self, geom, material, path, X: np.ndarray | None = None) -> None:
        self.items.append(self.SetObject(geom, material, path).lower())
        if X is not None:
            self.items.append(self.SetTransform(X, path).lower())

    def scene(self, loop: bool) -> _Scene:
        self.add_arms()
        for b, desc in self.builder.shapes.items():
            self.add_body(b, desc)
        for a in self.tl.arrows:
            self.add_arrow(a)
        for key in self.tl.shown:
            self.items.append(self.SetProperty("visible", False, self.P("forces", key)).lower())
        self.add_camera()
        tl, plan = self.tl, self.plan
        info = {
            "title": "lgp-force plan: {} / {} (seed {})".format(
                plan.get("domain", "?"), plan.get("setting", "?"), plan.get("seed", "?")),
            "status": str(plan.get("status", "")),
            "reason": str(plan.get("reason") or ""),
            "strategy": [str(s) for s in plan.get("strategy") or
                         [_action_label(i, a)[len(f"k{i}: "):] for i, a in
                          enumerate(plan.get("actions") or [])]],
            "duration": tl.duration,
            "loop": bool(loop),
        }
        return _Scene(self.items, self.animation(), tl.duration, tl.steps, info)

    def add_arms(self) -> None:
        """One node per visual geometry of each arm, animated."""
        tl = self.tl
        for r, arm in self.arms.items():
            names = [g.name for g in arm.geoms]
            per_frame = [arm.links(q, o) for q, o in zip(tl.q[r], tl.opening[r], strict=True)]
            for k, g in enumerate(arm.geoms):
                path = self.P("robots", _seg(r), _seg(names[k]))
                col = HAND_COLOR if ("hand" in g.name or "finger" in g.name) else ARM_COLOR
                self.items.append(_Mesh(path.lower(), g.meshPath, col))
                self.items.append(self.SetTransform(_mat4(per_frame[0][k]), path).lower())
                self.anim_nodes[path] = [_mat4(f[k]) for f in per_frame]

    def add_body(self, b: str, desc: dict) -> None:
        """A node per body (animated when it moves), its primitives as children."""
        mg = self.mg
        node = self.P("bodies", _seg(b))
        color, opacity = material_color(desc.get("material"))
        mat = mg.MeshPhongMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)
        dims = [float(v) for v in desc.get("dims") or []]
        shape = str(desc.get("shape", "")).lower()
        Rx = np.eye(4)
        Rx[:3, :3] = pin.rpy.rpyToMatrix(math.pi / 2, 0.0, 0.0)  # y (meshcat) -> z (plan)
        if shape == "box":
            self.put(mg.Box(dims[:3]), mat, node.append("box"))
        elif shape == "sphere":
            self.put(mg.Sphere(dims[0]), mat, node.append("sphere"))
        elif shape == "cylinder":
            self.put(mg.Cylinder(dims[1], dims[0]), mat, node.append("cylinder"), Rx)
            if _TWISTABLE.search(b):  # a stripe across the top shows the turn
                stripe = mg.Box([1.6 * dims[0], 0.25 * dims[0], 0.002])
                top = np.eye(4)
                top[2, 3] = dims[1] / 2 + 0.001
                self.put(stripe, mg.MeshPhongMaterial(color=0x222222), node.append("marker"), top)
        elif shape == "capsule":
            rad, length = dims[0], dims[1]
            self.put(mg.Cylinder(length, rad), mat, node.append("cylinder"), Rx)
            for end, z in (("end_a", length / 2), ("end_b", -length / 2)):
                T = np.eye(4)
                T[2, 3] = z
                self.put(mg.Sphere(rad), mat, node.append(end), T)
        else:
            raise ValueError(f"body {b!r}: unknown shape {shape!r} (box, cylinder, sphere, "
                             "capsule)")
        frames = [_mat4(X) for X in self.tl.X[b]]
        self.items.append(self.SetTransform(frames[0], node).lower())
        if np.abs(np.asarray(frames) - frames[0]).max() > 1e-9:
            self.anim_nodes[node] = frames

    def add_arrow(self, a) -> None:
        """One force arrow (shaft and head along +y, turned onto the force at its tail)."""
        mg, items = self.mg, self.items
        grp = self.P("forces", a.key, _seg(a.kind))
        L = _arrow_length(a.force)
        task = a.kind == "task"
        r = 0.0045 if task else 0.008
        head = min(0.4 * L, 0.05 if task else 0.06)
        mat = dict(color=a.color, opacity=0.92 if task else 0.97, transparent=True,
                   depthTest=False, side=0)
        shaft = np.eye(4)
        shaft[1, 3] = (L - head) / 2
        items.append(_with_render_order(
            self.SetObject(mg.Cylinder(L - head, r), mg.MeshLambertMaterial(**mat),
                           grp.append("shaft")).lower()))
        items.append(self.SetTransform(shaft, grp.append("shaft")).lower())
        tip = np.eye(4)
        tip[1, 3] = L - head / 2
        items.append(_with_render_order(
            self.SetObject(mg.Cylinder(head, radiusTop=0.0, radiusBottom=2.6 * r),
                           mg.MeshLambertMaterial(**mat), grp.append("head")).lower()))
        items.append(self.SetTransform(tip, grp.append("head")).lower())
        T = np.eye(4)
        T[:3, :3] = _rot_y_to(a.force)
        T[:3, 3] = a.tail
        items.append(self.SetTransform(T, grp).lower())

    def add_camera(self) -> None:
        """Camera on the workspace, no grid or axes (the table is the ground)."""
        Path, SetProperty = self.Path, self.SetProperty
        target, eye = _camera(self.arms, self.builder)
        cam = np.eye(4)
        cam[:3, 3] = target
        self.items.append(self.SetTransform(cam, Path(("Cameras", "default"))).lower())
        d = eye - target  # the camera node's frame is rotated: local (a, b, c) = world (a, -c, b)
        self.items.append(SetProperty("position", [float(d[0]), float(d[2]), float(-d[1])],
                                      Path(("Cameras", "default", "rotated", "<object>"))).lower())
        self.items.append(SetProperty("visible", False, Path(("Grid",))).lower())
        self.items.append(SetProperty("visible", False, Path(("Axes",))).lower())

    def animation(self):
        """Every animated node keyed at every kept sample, all clips ending at T."""
        from meshcat.animation import Animation, AnimationClip

        anim = Animation(default_framerate=FPS)
        frames = [t * FPS for t in self.tl.t]
        for path, mats in self.anim_nodes.items():
            clip = AnimationClip(fps=FPS)
            for j in _keep_keys(mats):
                M = mats[j]
                clip.set_property(frames[j], "position", "vector3", [float(v) for v in M[:3, 3]])
                quat = pin.Quaternion(M[:3, :3]).coeffs()  # x, y, z, w (three.js order)
                clip.set_property(frames[j], "quaternion", "quaternion", [float(v) for v in quat])
            anim.clips[path] = clip
        T = frames[-1] if frames else 0.0
        for key, (t0, t1) in self.tl.shown.items():
            clip = AnimationClip(fps=FPS)
            for f, v in ((0.0, False), (t0 * FPS, True), (t1 * FPS, False), (T, False)):
                clip.set_property(f, "visible", "boolean", v)
            anim.clips[self.P("forces", key)] = clip
        return anim


def _with_render_order(cmd: dict, order: int = 10) -> dict:
    cmd["object"]["object"]["renderOrder"] = order  # drawn after the scene (arrows on top)
    return cmd


def _keep_keys(mats: list[np.ndarray]) -> list[int]:
    """Indices of keys to keep: drop a key equal to both neighbours (constant stretches)."""
    n = len(mats)
    if n <= 2:
        return list(range(n))
    A = np.asarray(mats).reshape(n, -1)
    same = np.all(np.abs(np.diff(A, axis=0)) <= 1e-9, axis=1)  # key j == key j+1
    inner = ~(same[:-1] & same[1:])
    return [0, *(np.nonzero(inner)[0] + 1).tolist(), n - 1]


def _camera(arms: dict[str, _Arm], builder: _Builder) -> tuple[np.ndarray, np.ndarray]:
    """Orbit target (the workspace centre) and camera position, in front of the arms."""
    pts = [a.X_W_base.translation for a in arms.values()]
    for b, desc in builder.shapes.items():
        dims = desc.get("dims") or [0.0]
        if max(dims) < 0.5:  # skip the table and other large supports
            pts.append(builder.initial.X[b].translation)
    P = np.array(pts)
    lo, hi = P.min(axis=0), P.max(axis=0)
    target = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.22])
    span = max(hi[0] - lo[0], hi[1] - lo[1], 0.6)
    eye = target + span * np.array([1.25, -0.70, 0.85])
    return target, eye


# =====================================================================================
# HTML (no server)
# =====================================================================================


@functools.lru_cache(maxsize=32)
def _mesh_blob(file: str, color: int, path: str) -> bytes:
    """msgpack of meshcat's ``set_object`` for a ``.dae`` mesh (cached per path)."""
    import meshcat.geometry as mg
    import umsgpack
    from meshcat.commands import SetObject
    from meshcat.path import Path

    geom = mg.DaeMeshGeometry.from_file(file)
    p = Path(tuple(s for s in path.split("/") if s))
    return umsgpack.packb(SetObject(geom, mg.MeshPhongMaterial(color=color), p).lower())


@functools.lru_cache(maxsize=32)
def _gzip(data: bytes) -> bytes:
    return gzip.compress(data, compresslevel=1, mtime=0)


def _html_commands(scene: _Scene) -> list[dict]:
    """The scene as the page's command list: msgpack (gzip when large) or clones."""
    import umsgpack
    from meshcat.commands import SetAnimation

    out: list[dict] = []
    first: dict[tuple[str, int], str] = {}

    def add(data: bytes) -> None:
        if len(data) > _COMPRESS_ABOVE:
            out.append({"gzip": True, "data": base64.b64encode(_gzip(data)).decode("ascii")})
        else:
            out.append({"data": base64.b64encode(data).decode("ascii")})

    for it in scene.items:
        if isinstance(it, _Mesh):
            key = (it.file, it.color)
            if key in first:
                out.append({"clone": [first[key], it.path]})
            else:
                first[key] = it.path
                add(_mesh_blob(it.file, it.color, it.path))
        else:
            add(umsgpack.packb(it))
    anim = SetAnimation(scene.animation, play=True,
                        repetitions=math.inf if scene.info["loop"] else 1).lower()
    add(umsgpack.packb(anim, force_float_precision="single"))
    return out


_LOADER_JS = r"""
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("lgp-force-commands").textContent);
  var params = new URLSearchParams(window.location.search);
  var info = document.getElementById("lgp-force-info");
  if (params.get("overlay") === "0") { info.style.display = "none"; }
  function split(p) { return p.split("/").filter(function (s) { return s.length > 0; }); }
  async function bytes(entry) {
    var res = await fetch("data:application/octet-binary;base64," + entry.data);
    var buf = await res.arrayBuffer();
    if (!entry.gzip) { return new Uint8Array(buf); }
    var stream = new Blob([buf]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  }
  async function run() {
    for (var i = 0; i < data.commands.length; i++) {
      var entry = data.commands[i];
      if (entry.clone) {
        var src = viewer.scene_tree.find(split(entry.clone[0]).concat(["<object>"])).object;
        viewer.set_object(split(entry.clone[1]), src.clone());
      } else {
        viewer.handle_command_bytearray(await bytes(entry));
      }
    }
    viewer.set_dirty();
    document.body.setAttribute("data-lgp-force", "loaded");
  }
  var stepEl = document.getElementById("lgp-force-step");
  var items = document.querySelectorAll("#lgp-force-strategy li");
  run().catch(function (e) {
    console.error(e);
    stepEl.textContent = "could not load the scene: " + e;
    document.body.setAttribute("data-lgp-force", "error");
  });
  function tick() {
    var acts = viewer.animator.actions;
    if (acts.length > 0) {
      var t = acts[0].time, cur = null;
      for (var k = 0; k < data.steps.length; k++) {
        var s = data.steps[k];
        if (t >= s[0] && t <= s[1]) { cur = s; break; }
      }
      if (cur) {
        stepEl.textContent = t.toFixed(1) + " s  " + cur[3];
        items.forEach(function (li, j) { li.className = j === cur[2] ? "active" : ""; });
      }
    }
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);
})();
"""

_STYLE = """
body {margin: 0; }
#meshcat-pane {
    width: 100vw;
    height: 100vh;
    overflow: hidden;
}
#lgp-force-info {
    position: absolute; left: 10px; bottom: 10px; max-width: 440px;
    padding: 8px 12px; border-radius: 6px; background: rgba(255, 255, 255, 0.82);
    font: 13px/1.35 sans-serif; color: #222; pointer-events: none;
}
#lgp-force-info .title {font-weight: bold; }
#lgp-force-info ol {margin: 4px 0 4px 18px; padding: 0; }
#lgp-force-info li.active {font-weight: bold; color: #0b5cad; }
#lgp-force-step {font-family: monospace; min-height: 1.3em; }
#lgp-force-info .legend {font-size: 11px; color: #444; margin-top: 3px; }
#lgp-force-info .sw {display: inline-block; width: 10px; height: 10px; margin: 0 2px 0 6px; }
"""


def _overlay_html(scene: _Scene) -> str:
    info = scene.info
    e = html.escape
    lis = "".join(f"<li>{e(s)}</li>" for s in info["strategy"])
    reason = f"<div>{e(info['reason'])}</div>" if info["reason"] else ""
    sw = "".join(f'<span class="sw" style="background:#{margin_color(m):06x}"></span>{lab}'
                 for m, lab in ((0.5, "margin &ge; 0.5"), (0.25, "0.25"), (0.0, "0 (at limit)")))
    n_per_cm = 0.01 / ARROW_M_PER_N
    return (
        '<div id="lgp-force-info">'
        f'<div class="title">{e(info["title"])} &middot; {e(info["status"])}</div>{reason}'
        f'<ol id="lgp-force-strategy">{lis}</ol><div id="lgp-force-step"></div>'
        f'<div class="legend">force arrows (during keyframe pauses): thick = a hand\'s force, '
        f'thin = task force; 1 cm = {n_per_cm:g} N; colour = limiting term: {sw}</div></div>'
    )


def _mainminjs() -> str:
    import meshcat

    path = os.path.join(meshcat.viewer_assets_path(), "dist", "main.min.js")
    with open(path, encoding="utf-8") as f:
        return f.read()


def plan_html(plan: Any, *, speed: float = 1.0, loop: bool = True) -> str:
    """The self-contained HTML page that plays ``plan`` (see :func:`write_html`)."""
    from lgp_force import inputs

    inputs.positive_finite(speed, "speed")
    data = _as_plan_dict(plan)
    scene = _build_scene(data, speed, loop)
    payload = {"commands": _html_commands(scene),
               "steps": [[round(a, 4), round(b, 4), i, s] for a, b, i, s in scene.steps],
               "duration": scene.duration}
    return _page_html(scene.info["title"], _overlay_html(scene), payload)


def _page_html(title: str, overlay: str, payload: dict) -> str:
    """One self-contained page: meshcat's bundled viewer, the ``overlay`` (HTML), and
    ``payload`` (the lowered commands, the steps and the duration) played by the loader."""
    blob = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    return f"""<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>{html.escape(title)}</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
            {_mainminjs()}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
        </script>
        {overlay}
        <script type="application/json" id="lgp-force-commands">{blob}</script>
        <script>{_LOADER_JS}</script>
        <style>{_STYLE}</style>
        <script id="embedded-json"></script>
    </body>
</html>
"""


def write_html(plan: Any, path: str | os.PathLike, *, speed: float = 1.0,
               loop: bool = True) -> pathlib.Path:
    """Write ONE self-contained HTML file that plays ``plan`` offline; returns its path.

    ``plan``: a ``Plan`` (anything with ``.to_json()``) or the plan dict (plan@2 or @1).
    The page (meshcat's viewer and the plan's commands, built without a server) loads no
    script or file from the network and autoplays the animation (in a loop when ``loop``)
    at ``speed`` times the nominal pace.
    """
    out = pathlib.Path(path)
    text = plan_html(plan, speed=speed, loop=loop)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out


# =====================================================================================
# Live viewer
# =====================================================================================


def close_viewer(viewer: Any) -> None:
    """End the meshcat server process a ``meshcat.Visualizer`` started (and its socket).

    meshcat 0.3.2's ``Visualizer.close()`` is broken (``ViewerWindow`` has no ``close``).
    A viewer connected to someone else's server (``zmq_url=...``) only loses its socket.
    """
    window = getattr(viewer, "window", None)
    if window is None:
        return
    sock = getattr(window, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is not None:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


def _send(window: Any, cmd: dict) -> None:
    """Send one lowered command the way ``meshcat.visualizer.ViewerWindow.send`` does."""
    import umsgpack

    window.zmq_socket.send_multipart([cmd["type"].encode("utf-8"), cmd["path"].encode("utf-8"),
                                      umsgpack.packb(cmd)])
    window.zmq_socket.recv()


def _draw_live(viewer: Any, scene: _Scene, loop: bool) -> None:
    import meshcat.geometry as mg
    from meshcat.commands import Delete, SetAnimation, SetObject
    from meshcat.path import Path

    window = viewer.window
    _send(window, Delete(Path(("meshcat", "lgp_force"))).lower())
    for it in scene.items:
        if isinstance(it, _Mesh):
            p = Path(tuple(s for s in it.path.split("/") if s))
            cmd = SetObject(mg.DaeMeshGeometry.from_file(it.file),
                            mg.MeshPhongMaterial(color=it.color), p).lower()
            _send(window, cmd)
        else:
            _send(window, it)
    _send(window, SetAnimation(scene.animation, play=True,
                               repetitions=math.inf if loop else 1).lower())


def _wait_for_browser(window: Any, timeout: float | None) -> bool:
    """True once a browser is connected to the server (False after ``timeout`` seconds)."""
    import zmq

    window.zmq_socket.send(b"wait")
    poller = zmq.Poller()
    poller.register(window.zmq_socket, zmq.POLLIN)
    t_end = None if timeout is None else time.monotonic() + timeout
    while True:
        step = 200 if t_end is None else max(0, min(200, int(1000 * (t_end - time.monotonic()))))
        if poller.poll(step):
            window.zmq_socket.recv()
            return True
        if t_end is not None and time.monotonic() >= t_end:
            return False


def replay(plan: Any, *, viewer: Any = None, speed: float = 1.0, open_browser: bool = False,
           connect_timeout: float | None = None, keep_alive: bool = False,
           loop: bool = True) -> float:
    """Animate ``plan`` in a live meshcat viewer; returns the animation's duration [s].

    With ``viewer`` (a ``meshcat.Visualizer``): draws the plan there (replacing an earlier
    one, under ``/meshcat/lgp_force``), starts the animation (in a loop when ``loop``) and
    returns at once; the caller owns that viewer's server (end it with :func:`close_viewer`).

    Without: starts a meshcat server, prints its URL (``open_browser`` also opens it in the
    default browser), draws the plan, waits for a browser to connect (at most
    ``connect_timeout`` seconds; ``None``: until Ctrl-C), serves it while the animation
    plays through once (and on until Ctrl-C when ``keep_alive``), then ends the server,
    whatever happens. The browser plays the animation itself, so the open page keeps the
    scene, its loop and meshcat's animation controls after the server has stopped.
    ``speed`` scales the pace (2.0 = twice as fast).
    """
    from lgp_force import inputs

    inputs.positive_finite(speed, "speed")
    data = _as_plan_dict(plan)
    scene = _build_scene(data, speed, loop)
    if viewer is not None:
        _draw_live(viewer, scene, loop)
        print(f"lgp-force: plan drawn in the meshcat viewer at {viewer.url()} "
              f"({scene.duration:.1f} s)")
        return scene.duration
    import meshcat

    vis = meshcat.Visualizer()  # starts the server; meshcat prints the URL
    try:
        _draw_live(vis, scene, loop)
        url = vis.url()
        print(f"lgp-force: open {url} to watch the plan ({scene.duration:.1f} s); "
              "Ctrl-C stops", flush=True)
        if open_browser:
            import webbrowser

            webbrowser.open(url, new=2)
        try:
            if _wait_for_browser(vis.window, connect_timeout):
                time.sleep(scene.duration + 3.0)
                if keep_alive:
                    while True:
                        time.sleep(1.0)
            else:
                print(f"lgp-force: no browser connected within {connect_timeout} s")
        except KeyboardInterrupt:
            pass
    finally:
        close_viewer(vis)
    return scene.duration
