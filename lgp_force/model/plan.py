"""Plan results and the ``lgp-force/plan@3`` JSON format (``docs/plan_format.md``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from enum import Enum, StrEnum

import numpy as np
import pinocchio as pin

PLAN_FORMAT = "lgp-force/plan@3"
#: substrings of the wrench-stability terms the summary lists (tightest first)
PHYSICAL_TERMS = ("ellipsoid", "tilt", "friction", "cop", "torque", "unilateral", "corner",
                  "tipping")


class Status(StrEnum):
    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    TIMEOUT = "timeout"
    #: a strategy of the most robust search whose success probability bound does not
    #: exceed the best plan's (``Tried`` only; never a plan's status)
    DOMINATED = "dominated"


@dataclass(frozen=True)
class Tried:
    strategy: tuple[str, ...]
    status: Status
    reason: str


@dataclass(frozen=True)
class Plan:
    """A plan (or a typed failure). ``data`` holds the JSON-ready body of a solved plan.

    Work the planner leaves for later (``pending``: callables of the plan that complete
    its body and timing in place, e.g. the verification of the forceful actions'
    feasible bands, which no other part of a plan depends on) runs once, when ``data``
    (or ``to_json``, ``dump``, ``summary``) is first read: a solve does not pay for what
    nobody reads. ``get`` reads a top-level entry without it."""

    status: Status
    reason: str
    domain: str
    setting: str
    seed: int
    strategy: tuple[str, ...] = ()
    body: dict = field(default_factory=dict)
    tried: tuple[Tried, ...] = ()
    timing: dict = field(default_factory=dict)
    pending: list = field(default_factory=list, repr=False, compare=False)

    @property
    def data(self) -> dict:
        """The plan's JSON-ready body, its pending work done."""
        while self.pending:
            self.pending.pop(0)(self)
        return self.body

    def get(self, key: str, default=None):
        """A top-level entry of the body (e.g. ``robust``) without its pending work."""
        return self.body.get(key, default)

    @property
    def solved(self) -> bool:
        return self.status is Status.SOLVED

    def to_json(self) -> dict:
        return {
            "format": PLAN_FORMAT,
            "status": self.status.value,
            "reason": self.reason,
            "domain": self.domain,
            "setting": self.setting,
            "seed": self.seed,
            "strategy": list(self.strategy),
            **self.data,
            "timing": self.timing,
            "tried": [{"strategy": list(t.strategy), "status": t.status.value,
                       "reason": t.reason} for t in self.tried],
        }

    def dump(self, path: str) -> None:
        with open(path, "w") as f:
            json.dump(self.to_json(), f, indent=1, default=json_default)

    def summary(self) -> str:
        """Human-readable report (the CLI's default output): the status and reason; for a
        solved plan its actions (``_action_lines``); the motions, the success probability,
        the independent check, the skeletons tried and the timing (one helper each)."""
        lines = [f"status: {self.status.value}"]
        if self.reason:
            lines.append(f"reason: {self.reason}")
        data = self.data
        if self.solved:
            lines.append("strategy:")
            for i, a in enumerate(data.get("actions", [])):
                lines += _action_lines(i, a)
        lines += _motion_lines(data)
        lines += _robust_lines(data.get("robust"))
        lines += _check_lines(data.get("check"))
        if self.tried:
            lines.append(f"skeletons tried: {len(self.tried)}")
            for t in self.tried:
                lines.append(f"  [{t.status.value}] {' ; '.join(t.strategy)}"
                             + (f" -- {t.reason}" if t.reason else ""))
        if self.timing:
            lines.append(_timing_line(self.timing))
        return "\n".join(lines)


def _action_lines(i: int, a: dict) -> list[str]:
    """Action ``i`` of a plan's JSON: its name and arguments with its contact, fixture and
    band (``_band_notes``), then its three tightest wrench-stability margins
    (``PHYSICAL_TERMS``, normalised) and its smallest clearance beyond the collision
    margin [mm]."""
    extra = []
    if a.get("contact"):
        extra.append(f"contact={a['contact']}")
    if a.get("fixture"):
        extra.append(f"fixture={a['fixture']}")
    extra += _band_notes(a)
    lines = [f"  {i + 1}. {a['name']}({', '.join(a['args'])})"
             + (f"  [{'; '.join(extra)}]" if extra else "")]
    terms = a["keyframe"]["terms"]
    phys = sorted((t for t in terms if t["kind"] == "ineq" and
                   any(w in t["name"] for w in PHYSICAL_TERMS)),
                  key=lambda t: t["margin"])[:3]
    for t in phys:
        lines.append(f"       margin {_fmt(t['margin'])}  {t['name']}")
    dist = [t for t in terms if t["kind"] == "distance"]
    if dist:
        t = min(dist, key=lambda t: t["margin"])
        lines.append(f"       clearance {_fmt(t['margin'] * 1000, 1)} mm beyond "
                     f"the margin  {t['name'].split('/', 2)[-1]}")
    return lines


def _band_notes(a: dict) -> list[str]:
    """A forceful action's band: the band parameter's value at the keyframe, and its
    verified feasible range (or, unverified, the statics relaxation's band), in the
    band's unit."""
    f = a.get("forces", {})
    band = a.get("band")
    out = []
    if band and band["param"] in f:
        out.append(f"{band['param']}={f[band['param']]:.1f} {band['unit']}")
    if band and band.get("verified"):
        lo, hi = band["verified"]
        out.append(f"feasible {band['param']} {lo:.1f}-{hi:.1f} {band['unit']}")
    elif band and band.get("statics"):
        lo, hi = band["statics"]
        out.append(f"statics band {lo:.1f}-{hi:.1f} {band['unit']} "
                   "(ends not verified)")
    return out


def _motion_lines(data: dict) -> list[str]:
    """The motions per phase, their waypoints and the execution time [s]."""
    motions = data.get("motions") or []
    if not motions:
        return []
    phases: dict[str, int] = {}
    for m in motions:
        phases[m.get("phase", "?")] = phases.get(m.get("phase", "?"), 0) + 1
    return [f"motions: {len(motions)} ({', '.join(f'{n} {p}' for p, n in phases.items())}),"
            f" {sum(len(m['q']) for m in motions)} waypoints, execution "
            f"{data.get('execution_time_s', 0.0):.1f} s"]


def _robust_lines(rob: dict | None) -> list[str]:
    """A robust plan's success probability (required or maximised) and, per friction
    pair, its distribution, the friction the plan needs and ``P(mu >= needed)``."""
    if not rob:
        return []
    goal = (f" (required >= {rob['min_success']:g})" if rob.get("min_success")
            else " (maximised)")
    lines = [f"success probability: {rob['p_success']:.4f}{goal}"]
    for q in rob["pairs"]:
        d = q["dist"]
        lines.append(f"  friction {q['pair']} ~ {d['dist']}("
                     f"{', '.join(f'{v:g}' for v in d['params'])}): needs "
                     f"{q['needed_mu']:.3f}, P = {q['p']:.4f}")
    return lines


def _check_lines(chk: dict | None) -> list[str]:
    """The independent check's verdict, its motion samples and the closest pair along
    the motions [mm]."""
    if not chk:
        return []
    mc = chk.get("motion_clearance")
    return [f"independent check: {'passed' if chk['ok'] else 'FAILED'} "
            f"({chk['samples']} motion samples"
            + (f"; closest {mc['distance_m'] * 1000:.1f} mm: {mc['pair']}"
               if mc else "") + ")"]


def _timing_line(tm: dict) -> str:
    """Where the time went [s]: the sampling planner's parts and counts, or the LGP
    planner's search, NLP build and solve."""
    if tm.get("planner") == "sampling":
        parts = ", ".join(f"{k[:-2]} {v:.2f}" for k, v in tm.items()
                          if k.endswith("_s") and k not in ("total_s", "search_s") and v)
        return (f"time: {tm.get('total_s', 0):.2f} s, sampling planner ({parts}; "
                f"{tm.get('samples', 0)} keyframe samples, {tm.get('binds', 0)} "
                f"binding attempts)")
    return (f"time: {tm.get('total_s', 0):.2f} s (search {tm.get('search_s', 0):.2f}, "
            f"NLP build {tm.get('nlp_build_s', 0):.2f}, solve {tm.get('nlp_solve_s', 0):.2f};"
            f" {tm.get('nlps_solved', 0)} NLPs)")


def _fmt(v: float, digits: int = 3) -> str:
    """Signed number without a misleading '-0.000' for solver-tolerance negatives."""
    if abs(v) < 0.5 * 10 ** -digits:
        v = 0.0
    return f"{v:+.{digits}f}"


def execution_json(problem) -> dict:
    """What executing the plan in a physics simulation needs beyond the bodies' shapes and
    poses (``lgp_force.sim``; docs/plan_format.md, ``scene``): every movable's mass [kg],
    centre of mass and parts in its frame O, base material and footprint; every vise's
    jaws and clamping force [N]; the hands' pads (radius [m], material, grip bounds
    [N])."""
    scene, gr = problem.scene, problem.data.gripper
    objects = [{"name": m.name, "mass": float(m.mass), "com_O": [float(v) for v in m.com_O],
                "material": m.base_material,
                "footprint": {"kind": m.footprint.kind,
                              "dims": [float(v) for v in m.footprint.dims]},
                "parts": {p.name: pose7(p.X_OP) for p in m.parts}} for m in scene.movables]
    vises = [{"name": v.name, "force": float(v.jaw_force), "material": v.jaw_material,
              "jaws": [p.name for p in v.closed_parts]} for v in scene.vises]
    return {"objects": objects, "vises": vises,
            "gripper": {"pad_radius": float(gr.pad_radius), "pad_material": gr.pad_material,
                        "grip_min": float(gr.grip_min), "grip_max": float(gr.grip_max)}}


def mechanism_json(task) -> dict | None:
    """A forceful action's task as a mechanism (``tasks.TaskMechanism``), or None."""
    if task.mechanism is None:
        return None
    return task.mechanism.to_json(follows=task.follows)


def pose7(X: pin.SE3) -> list[float]:
    """``[x, y, z, qx, qy, qz, qw]`` (Pinocchio's SE3ToXYZQUAT)."""
    return [float(v) for v in pin.SE3ToXYZQUAT(X)]


def json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.floating | np.integer):
        return o.item()
    if isinstance(o, Enum):
        return o.value
    raise TypeError(f"not JSON serialisable: {type(o)}")
