"""A plan's execution as a timeline of phases, from the plan JSON alone.

Motions run in list order, each after its keyframe's events (``docs/plan_format.md``):

* a hand closes on the part of a grasp that appears at a keyframe (``contact_geometry``),
  at the finger speed ``FINGER_SPEED``, then grips with the plan's force;
* a vise closes (or opens) when its jaws' poses change at a keyframe;
* a forceful action (``task`` set) ramps the planned hand wrench in, drives its mechanism
  (the effector's Cartesian set point turned / moved by the task's travel), holds (the
  mechanism is judged and, done, freed), ramps the wrench out and drives the set point
  back to the keyframe pose, the part going back with it (``ForcefulTiming``);
* before a robot's motion whose opening is wider than its grasp, it opens its hand.

A motion is followed as its ``traj`` samples (``dt``, ``q``, ``qd``) when the plan has them,
else as the polyline of its waypoints at the plan's per-segment times ``t``, each segment
rest to rest with the time-optimal trapezoid of its binding joint (URDF velocity limits,
the Franka datasheet's accelerations: what ``motions[].t`` was timed with).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from lgp_force.model.robot import PANDA_ACCEL_LIMITS, panda_urdf_path


def segment_profile(dq: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, T: float):
    """``s(tau), ds/dtau`` on [0, T] of the rest-to-rest traversal of a straight segment
    ``dq`` in time T: the trapezoid (or triangle) of its binding joint -- the joint whose
    own minimum time (``lgp_force.motion.timing.segment_time``) is the segment's -- scaled
    to T (the executed profile of a timed polyline, plan@2's motions: every joint follows
    it, each within its own limits)."""
    d = np.abs(np.asarray(dq, float))
    v = np.asarray(v_max, float)
    a = np.asarray(a_max, float)
    if T <= 0.0 or not np.any(d > 0):
        return lambda tau: (1.0, 0.0)
    tri = d <= v * v / a
    Tj = np.where(tri, 2.0 * np.sqrt(d / a), d / v + v / a)
    j = int(np.argmax(Tj))
    ta = T * (0.5 if tri[j] else (v[j] / a[j]) / Tj[j])  # the accelerating share of T
    peak = 1.0 / (T - ta)  # ds/dtau while coasting: the trapezoid's area is 1

    def profile(tau: float) -> tuple[float, float]:
        tau = min(max(tau, 0.0), T)
        if tau < ta:
            return 0.5 * peak * tau ** 2 / ta, peak * tau / ta
        if tau > T - ta:
            r = T - tau
            return 1.0 - 0.5 * peak * r ** 2 / ta, peak * r / ta
        return 0.5 * peak * ta + peak * (tau - ta), peak

    return profile


#: each finger's closing / opening speed [m/s] (the Franka Hand's largest, 0.05 m/s)
FINGER_SPEED = 0.05
#: time to build the grip once the pads touch [s]
GRIP_SETTLE_S = 0.3
#: a vise's jaws' speed [m/s] and the time to build its force [s]
VISE_SPEED = 0.05
VISE_SETTLE_S = 0.3
#: the end of the plan: everything at rest [s]
SETTLE_S = 0.5


@dataclass(frozen=True)
class ForcefulTiming:
    """A forceful action's phases [s]: the planned wrench ramped in, the mechanism driven
    (hinge: its travel in ``hinge_s``; slide: ``slide_s``; the set point leads by
    ``overdrive`` of the travel, which the effector's compliance lags), held, the wrench
    ramped out, the set point driven back as long."""

    ramp_s: float = 0.3
    hinge_s: float = 2.0
    slide_s: float = 0.5
    hold_s: float = 0.3
    overdrive: float = 0.15


@dataclass
class Phase:
    """One phase of the timeline [t0, t1) s: ``kind`` motion | grasp | release | vise |
    forceful | return | settle; ``robot``; ``data`` what the phase needs."""

    kind: str
    t0: float
    t1: float
    robot: str | None = None
    index: int = -1  # motion index, or action index (grasp, vise, forceful)
    data: dict = field(default_factory=dict)


class JointPath:
    """q(t), qd(t) of one motion (module docstring), t from the motion's start [s]."""

    def __init__(self, motion: dict, v_max: np.ndarray, a_max: np.ndarray):
        traj = motion.get("traj")
        if traj:
            self.samples = (float(traj["dt"]), np.asarray(traj["q"], float),
                            np.asarray(traj["qd"], float))
            self.duration = self.samples[0] * (len(self.samples[1]) - 1)
            return
        self.samples = None
        self.Q = np.asarray(motion["q"], float)
        self.t = np.asarray(motion["t"], float)
        self.duration = float(self.t[-1])
        self.profiles = [segment_profile(b - a, v_max, a_max, float(t1 - t0))
                         for a, b, t0, t1 in zip(self.Q[:-1], self.Q[1:], self.t[:-1],
                                                 self.t[1:], strict=True)]

    def at(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        if self.samples is not None:
            dt, q, qd = self.samples
            x = min(max(tau / dt, 0.0), len(q) - 1.0)
            i = min(int(x), len(q) - 2)
            f = x - i
            return (1 - f) * q[i] + f * q[i + 1], (1 - f) * qd[i] + f * qd[i + 1]
        if tau <= 0.0 or len(self.Q) == 1:
            return self.Q[0].copy(), np.zeros(self.Q.shape[1])
        if tau >= self.duration:
            return self.Q[-1].copy(), np.zeros(self.Q.shape[1])
        i = min(int(np.searchsorted(self.t, tau, side="right")) - 1, len(self.Q) - 2)
        s, sd = self.profiles[i](tau - self.t[i])
        dq = self.Q[i + 1] - self.Q[i]
        return self.Q[i] + s * dq, sd * dq


def smooth(x: float) -> float:
    """A rest-to-rest blend 0 -> 1 on [0, 1] (smoothstep)."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def joint_limits() -> tuple[np.ndarray, np.ndarray]:
    """URDF joint velocity limits and the Franka datasheet's accelerations [rad/s, rad/s^2]."""
    model = pin.buildModelFromUrdf(panda_urdf_path())
    return np.array(model.velocityLimit[:7], float), np.array(PANDA_ACCEL_LIMITS, float)


def _grasps_at(kf: dict) -> dict[str, tuple[str, str]]:
    """robot -> (object, part) of the grasps at a keyframe."""
    return {c["robot"]: (c["object"], c["part"]) for c in kf.get("contact_geometry") or []
            if c["kind"] == "grasp"}


def _grip_after(plan: dict, robot: str, k: int) -> float | None:
    """The grip force [N] the plan gives ``robot`` at keyframe k or later (its forces or a
    payload of a later motion of it), the first found."""
    for i in range(max(k, 0), len(plan["actions"])):
        f = plan["actions"][i].get("forces") or {}
        if f"grip_{robot}" in f:
            return float(f[f"grip_{robot}"])
        for m in plan["motions"]:
            if m["after_action"] == i and m["robot"] == robot and m.get("payload"):
                return float(m["payload"]["grip_N"])
    return None


def _duration(motion: dict) -> float:
    """A motion's duration [s]: its timed samples' when it has them (``traj``), else its
    ``duration_s`` (= ``t[-1]``, which the checker verifies)."""
    traj = motion.get("traj")
    if traj:
        return float(traj["dt"]) * (len(traj["q"]) - 1)
    return float(motion["duration_s"])


def timeline(plan: dict, timing: ForcefulTiming = ForcefulTiming()) -> list[Phase]:
    """The plan's phases in order (module docstring)."""
    phases: list[Phase] = []
    t = 0.0
    opening = dict(plan["initial"]["gripper_opening"])
    closed: dict[str, dict] = {}  # robot -> {object, part, width, grip}
    jaws_prev = {b["name"]: b["X_W"] for b in plan["initial"]["bodies"]}
    vises = plan["scene"].get("vises", [])

    def add(kind, dur, **kw):
        nonlocal t
        phases.append(Phase(kind, t, t + dur, **kw))
        t += dur

    def motions_after(k):
        return [(i, m) for i, m in enumerate(plan["motions"]) if m["after_action"] == k]

    K = len(plan["actions"])
    for k in range(-1, K):
        if k >= 0:
            a = plan["actions"][k]
            kf = a["keyframe"]
            bodies = {b["name"]: b["X_W"] for b in kf["bodies"]}
            for v in vises:  # the vise's jaws moved at this keyframe: it closes / opens
                moved_jaws = [j for j in v["jaws"] if j in bodies and
                              np.linalg.norm(np.subtract(bodies[j][:3], jaws_prev[j][:3])) > 1e-6]
                if moved_jaws:
                    travel = max(np.linalg.norm(np.subtract(bodies[j][:3], jaws_prev[j][:3]))
                                 for j in moved_jaws)
                    close = _gap(bodies, v["jaws"]) < _gap(jaws_prev, v["jaws"]) - 1e-6
                    add("vise", travel / VISE_SPEED + VISE_SETTLE_S, index=k,
                        data={"vise": v["name"], "close": close})
                    jaws_prev.update({j: bodies[j] for j in v["jaws"]})
            for r, (obj, part) in _grasps_at(kf).items():
                if r in closed and closed[r]["part"] == part:
                    g = (a.get("forces") or {}).get(f"grip_{r}")
                    if g is not None:
                        closed[r]["grip"] = float(g)
                    continue
                width = float(kf["gripper_opening"][r])
                grip = _grip_after(plan, r, k)
                if grip is None:
                    grip = float(plan["scene"].get("gripper", {}).get("grip_max", 70.0))
                travel = max(opening.get(r, width) - width, 0.0) / 2.0
                closed[r] = {"object": obj, "part": part, "width": width, "grip": grip}
                add("grasp", travel / FINGER_SPEED + GRIP_SETTLE_S, robot=r, index=k,
                    data=dict(closed[r]))
                opening[r] = width
            if a.get("task") is not None and kf.get("task_wrench_W") is not None:
                task = a["task"]
                drive = 0.0
                if task.get("driven_by", "keyframe") == "keyframe" and task["travel"] > 0:
                    drive = timing.hinge_s if task["joint"] == "hinge" else timing.slide_s
                # ramp in, drive, hold (the mechanism judged), ramp out, drive back
                add("forceful", 2 * timing.ramp_s + 2 * drive + timing.hold_s,
                    robot=a["robot"], index=k,
                    data={"ramp": timing.ramp_s, "drive": drive, "hold": timing.hold_s,
                          "overdrive": timing.overdrive,
                          "grips": {r: c["grip"] for r, c in closed.items()}})
        for i, m in motions_after(k):
            r = m["robot"]
            if r in closed and float(m["gripper_opening"]) > closed[r]["width"] + 0.005:
                add("release", max(float(m["gripper_opening"]) - closed[r]["width"], 0.0) /
                    2.0 / FINGER_SPEED + 0.1, robot=r, index=i,
                    data={**closed.pop(r), "width": float(m["gripper_opening"])})
            if m.get("payload") and r in closed:
                closed[r]["grip"] = float(m["payload"]["grip_N"])
            add("motion", _duration(m), robot=r, index=i,
                data={"grips": {rr: c["grip"] for rr, c in closed.items()}})
            opening[r] = float(m["gripper_opening"])
    add("settle", SETTLE_S)
    return phases


def _gap(bodies: dict, jaws: list[str]) -> float:
    p = [np.asarray(bodies[j][:3], float) for j in jaws]
    return float(np.linalg.norm(p[0] - p[1])) if len(p) == 2 else 0.0


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` [rad] about the unit ``axis``."""
    return pin.AngleAxis(angle, np.asarray(axis, float) / np.linalg.norm(axis)).matrix()


__all__ = ["ForcefulTiming", "JointPath", "Phase", "joint_limits", "rotation_about", "smooth",
           "timeline"]
