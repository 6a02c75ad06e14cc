"""Which motions run at once: the plan's execution on one clock, both arms together.

A plan lists its motions in a sequence (``planners.assembly.motion_specs``): after keyframe k the
retreats of the contacts it broke, the idle arms stepping aside, the acting arm's transit
and approach, then action k + 1. Each motion was planned (``motion.paths``, the sampling
planner) with the other arms standing where that sequence leaves them. Executed one after
another the arms take turns; this module lets the arms move together wherever the
sequence does not need the order, and times every motion (``motion.trajectory``).

**Dependencies.** The items of the sequence are the motions and the actions (events,
instantaneous: a keyframe). An item waits for an earlier item of the sequence when they
*interact*:

* two motions of the same arm;
* a motion and an action the motion's arm takes part in -- the acting arm, every arm in a
  contact of the keyframe, every arm carrying something into or out of it (these stand at
  the keyframe, at rest, when it happens);
* a motion and an action or another motion that share an object: what the motion carries
  or touches (approach / retreat) against the action's arguments and the bodies the
  action moves, or the other motion's carried / touched object;
* two actions (they keep their order).

Every item starts as soon as everything it waits for has ended (as soon as possible on
a clock of ``dt`` steps; an action takes no time). Motions of different arms that do not
interact run concurrently -- the second arm's transit while the first approaches the
bottle; an arm stepping aside while the other picks.

**Checked, then repaired.** Nothing above proves that two arms moving together stay apart,
or that a motion running before an action it does not take part in misses what that action
moves: the independent checker (``lgp_force.check``) verifies the executed plan at every
sample on the common clock, and :func:`repair` turns its findings into changes:

1. two motions of different arms in collision while their timing differs from the
   sequence (``CheckReport.conflicts``): the later one in the sequence waits for the other;
2. a motion in collision or off its straight line while it runs out of its sequential
   context (with another arm moving, or outside the interval between its keyframes):
   it becomes a *barrier* (it waits for every earlier item; every later one waits for it),
   so it runs in exactly the world it was planned in;
3. a motion failing in its sequential context: its trajectory leaves the checked polyline
   where it should not -- the corners shaping the failing samples hug the polyline one
   level more (``trajectory.HUG_EPS``, at the last level a stop), and it is timed again;
4. a failing motion whose corners are all stops (or that has none: a straight line)
   follows its polyline: its waypoints are at fault, and the planner's own repair (more
   segments, another motion NLP) takes over (:attr:`RepairOutcome.replan`).

Each round only adds order or hugging, so the rounds end: at worst in the sequential
execution of the polylines, which is what the motion planners verified. Units: seconds,
radians.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from lgp_force.motion.trajectory import (
    STOP_LEVEL,
    ArmDynamics,
    ArmLimits,
    MotionTrajectory,
    PayloadModel,
    TimingError,
    TimingOptions,
    time_motion,
)


@dataclass(frozen=True)
class Repairs:
    """What checks of a plan asked for so far (module docstring): per motion the hug level
    of each waypoint, extra orderings ``(i, j)`` (motion j starts after motion i ends),
    barrier motions, and ``sequential`` to run everything in the plan's sequence."""

    hug: tuple = ()  # ((motion, (level per waypoint)), ...)
    edges: frozenset = frozenset()
    barriers: frozenset = frozenset()
    sequential: bool = False

    def hug_of(self, i: int, n: int, base: int = 0) -> np.ndarray:
        """Hug levels of motion i's n waypoints: what repairs set, else ``base``."""
        for j, h in self.hug:
            if j == i:
                return np.array(h, int)
        return np.full(n, base, int)

    def with_hug(self, i: int, h: np.ndarray) -> Repairs:
        rest = tuple((j, x) for j, x in self.hug if j != i)
        return replace(self, hug=tuple(sorted(rest + ((i, tuple(int(v) for v in h)),))))


@dataclass(frozen=True)
class RepairOutcome:
    """:func:`repair`'s answer: the new repairs, whether they changed anything, and the
    motions whose waypoints (not their timing) are at fault."""

    repairs: Repairs
    changed: bool
    replan: frozenset = frozenset()


@dataclass(frozen=True)
class Execution:
    """The timed plan: motions with their trajectories (plan JSON), each action's time,
    the makespan; and the trajectories and start steps behind them."""

    motions: list
    event_times: tuple
    makespan: float
    trajectories: tuple
    start: tuple  # start step of each motion
    event_step: tuple
    dt: float
    seconds: float = 0.0
    stats: dict = field(default_factory=dict)

    def apply(self, data: dict) -> dict:
        """``data`` (a plan's JSON body) with these motions, ``actions[].t_s`` and
        ``execution_time_s``."""
        out = dict(data)
        out["motions"] = self.motions
        out["actions"] = [{**a, "t_s": float(t)} for a, t in zip(data["actions"],
                                                               self.event_times, strict=True)]
        out["execution_time_s"] = float(self.makespan)
        return out


# ----------------------------------------------------------------------- dependencies


def participants(data: dict, k: int) -> set[str]:
    """Robots taking part in action k (module docstring): they stand at its keyframe, at
    rest, when it happens."""
    kf = data["actions"][k]["keyframe"]
    prev = data["actions"][k - 1]["keyframe"] if k > 0 else {}
    out = {data["actions"][k].get("robot")}
    out |= {x for c in kf.get("contacts") or [] for x in c}
    out |= set((kf.get("carried") or {}).keys())
    out |= set((prev.get("carried") or {}).keys())
    robots = {r["name"] for r in data["scene"]["robots"]}
    return out & robots


def _owner(body: dict) -> str:
    return body.get("object") or body["name"].split("/")[0]


def action_objects(data: dict, k: int) -> set[str]:
    """Objects action k involves: its arguments and every object (or fixture) a body of
    which is elsewhere at keyframe k than at the state before it."""
    a = data["actions"][k]
    out = {str(x) for x in a.get("args") or []} | {str(a.get("fixture"))}
    before = data["initial"] if k == 0 else data["actions"][k - 1]["keyframe"]
    poses = {b["name"]: np.asarray(b["X_W"], float) for b in before["bodies"]}
    for b in a["keyframe"]["bodies"]:
        X = poses.get(b["name"])
        if X is None or np.max(np.abs(X - np.asarray(b["X_W"], float))) > 1e-9:
            out.add(_owner(b))
    out.discard("None")
    return out


def base_hug(m: dict) -> int:
    """The hug level a motion's waypoints start at: 0 (sharp corners cut,
    ``trajectory.CORNER_CUT``) on an empty hand's transit, 1 (every waypoint a control
    point) while carrying -- a carrying motion's corners are where its planner lifted what
    it carries over something (a bottle over the vise's jaw) -- and on lines."""
    return 0 if m.get("phase") == "transit" and not m.get("carried") else 1


def motion_objects(m: dict) -> set[str]:
    return {x for x in (m.get("carried"), m.get("touch")) if x}


def sequence(data: dict, motions: list) -> list[tuple[str, int]]:
    """The plan's items in order: ("m", i) motions, ("e", k) actions."""
    items: list[tuple[str, int]] = []
    n = len(data["actions"])
    for w in range(-1, n):
        items += [("m", i) for i, m in enumerate(motions) if m["after_action"] == w]
        if w + 1 < n:
            items.append(("e", w + 1))
    return items


def dependencies(data: dict, motions: list, repairs: Repairs) -> dict:
    """For every item, the earlier items it waits for (module docstring)."""
    items = sequence(data, motions)
    part = {k: participants(data, k) for k in range(len(data["actions"]))}
    objs = {k: action_objects(data, k) for k in range(len(data["actions"]))}
    mobj = [motion_objects(m) for m in motions]

    def interact(x, y) -> bool:
        (tx, ix), (ty, iy) = x, y
        if repairs.sequential:
            return True
        if tx == "e" and ty == "e":
            return True
        if tx == "m" and ty == "m":
            if ix in repairs.barriers or iy in repairs.barriers:
                return True
            if (ix, iy) in repairs.edges or (iy, ix) in repairs.edges:
                return True
            return motions[ix]["robot"] == motions[iy]["robot"] or bool(mobj[ix] & mobj[iy])
        i, k = (ix, iy) if tx == "m" else (iy, ix)
        if i in repairs.barriers:
            return True
        return motions[i]["robot"] in part[k] or bool(mobj[i] & objs[k])

    return {y: [x for x in items[:p] if interact(x, y)] for p, y in enumerate(items)}


# --------------------------------------------------------------------------- timing


def _trajectory(data, motions, i, robots, opts, repairs, cache) -> MotionTrajectory:
    m = motions[i]
    W = np.asarray(m["q"], float)
    hug = repairs.hug_of(i, len(W), base_hug(m))
    key = (i, W.tobytes(), hug.tobytes(), opts)
    if cache is not None and key in cache:
        return cache[key]
    rm = robots[m["robot"]]
    pl = PayloadModel.from_json(m["payload"]) if m.get("payload") else None
    dyn_key = ("dyn", m["robot"], None if pl is None else pl)
    dyn = cache.get(dyn_key) if cache is not None else None
    if dyn is None:
        dyn = ArmDynamics.build(rm, pl)
        if cache is not None:
            cache[dyn_key] = dyn
    try:
        tr = time_motion(W, limits=ArmLimits.of(rm), dyn=dyn, opts=opts, hug=hug)
    except TimingError as exc:
        err = TimingError(f"motion {i} ({m['robot']} {m['phase']} after action "
                          f"{m['after_action']}): {exc}")
        err.motion = i
        raise err from exc
    if cache is not None:
        cache[key] = tr
    return tr


def execute(data: dict, motions: list, robots: dict, *, options: TimingOptions | None = None,
            repairs: Repairs = Repairs(), cache: dict | None = None) -> Execution:
    """Time every motion (``trajectory.time_motion``) and schedule them (module
    docstring). ``data``: the plan's JSON body (scene, initial, actions with keyframes);
    ``motions``: its motions (waypoints ``q``, robot, after_action, phase, carried, touch,
    payload); ``robots``: ``RobotModel`` by name; ``cache``: a dict kept between repair
    rounds (trajectories of unchanged motions are reused).

    Raises ``trajectory.TimingError`` when a motion has no feasible time law."""
    import time

    t0 = time.perf_counter()
    opts = options or TimingOptions()
    trs = [_trajectory(data, motions, i, robots, opts, repairs, cache)
           for i in range(len(motions))]
    deps = dependencies(data, motions, repairs)
    end: dict = {}
    start_step: dict = {}
    for item in sequence(data, motions):
        s = max((end[x] for x in deps[item]), default=0)
        start_step[item] = s
        dur = len(trs[item[1]].q) - 1 if item[0] == "m" else 0
        end[item] = s + dur
    dt = opts.dt
    out = []
    for i, (m, tr) in enumerate(zip(motions, trs, strict=True)):
        mj = {k: v for k, v in m.items() if k != "t"}
        mj["t0_s"] = start_step[("m", i)] * dt
        mj["duration_s"] = (len(tr.q) - 1) * dt
        mj["traj"] = {"dt": dt, "q": tr.q.tolist(), "qd": tr.qd.tolist()}
        out.append(mj)
    n = len(data["actions"])
    ev = tuple(start_step[("e", k)] for k in range(n))
    makespan = max(list(end.values()) + [0]) * dt
    stats = {"stops": sum(t.stops for t in trs) + len(trs),
             "peak_speed": max([t.peaks.v for t in trs] + [0.0]),
             "stretches": sum(t.stretches for t in trs)}
    return Execution(out, tuple(k * dt for k in ev), makespan, tuple(trs),
                     tuple(start_step[("m", i)] for i in range(len(motions))), ev, dt,
                     time.perf_counter() - t0, stats)


# --------------------------------------------------------------------------- repairs


def _in_sequence(ex: Execution, motions: list, i: int) -> bool:
    """Whether motion i ran in its sequential context: no other arm moving meanwhile,
    and within the interval between its keyframes."""
    a = ex.start[i]
    b = a + len(ex.trajectories[i].q) - 1
    for j, m in enumerate(motions):
        if j == i or m["robot"] == motions[i]["robot"]:
            continue
        aj = ex.start[j]
        bj = aj + len(ex.trajectories[j].q) - 1
        if aj < b and a < bj:
            return False
    k = motions[i]["after_action"]
    if k >= 0 and a < ex.event_step[k]:
        return False
    return not (k + 1 < len(ex.event_step) and b > ex.event_step[k + 1])


def repair(ex: Execution, motions: list, report, repairs: Repairs) -> RepairOutcome:
    """Turn a failed check of the executed plan into repairs (module docstring)."""
    new = repairs
    changed = False
    replan: set[int] = set()
    conflicted: set[int] = set()
    for i, j in sorted(report.conflicts):
        conflicted |= {i, j}
        if (i, j) not in new.edges:
            new = replace(new, edges=new.edges | {(i, j)})
            changed = True
    faults: dict[int, list[float]] = {}
    for i, t in report.fault_times:
        faults.setdefault(int(i), []).append(float(t))
    for i in sorted(set(faults) | set(report.failed_motions)):
        if i in conflicted:
            continue
        if not new.sequential and i not in new.barriers and not _in_sequence(ex, motions, i):
            new = replace(new, barriers=new.barriers | {i})
            changed = True
            continue
        tr = ex.trajectories[i]
        hug = np.maximum(new.hug_of(i, len(motions[i]["q"]), base_hug(motions[i])),
                         np.array(tr.hug, int))
        corners: set[int] = set()
        for t in faults.get(i, []):
            corners |= set(tr.corners_at(t - ex.start[i] * ex.dt))
        raise_ = [c for c in sorted(corners) if hug[c] < STOP_LEVEL]
        if not raise_:
            replan.add(i)
            continue
        hug = hug.copy()
        hug[raise_] += 1
        new = new.with_hug(i, hug)
        changed = True
    return RepairOutcome(new, changed, frozenset(replan))


def robots_of(data: dict, load) -> dict:
    """``RobotModel`` of every robot of a plan JSON body (``load(name, X_W_base)``)."""
    return {r["name"]: load(r["name"], pin.XYZQUATToSE3(np.asarray(r["X_W_base"], float)))
            for r in data["scene"]["robots"]}


# --------------------------------------------------------------------- timed and checked


#: rounds of timing repairs (each one check of the whole plan) before giving up
TIMING_ROUNDS = 4


@dataclass(frozen=True)
class CheckedExecution:
    """:func:`execute_and_check`'s result: the executed plan body that passed the check
    (``data``, None when none did), its execution, the last check report, the motions
    whose waypoints are at fault (``replan``), the rounds and the seconds spent timing
    (``timing_s``) and checking (``check_s``)."""

    data: dict | None
    execution: Execution | None
    report: object
    replan: frozenset
    rounds: int
    timing_s: float
    check_s: float
    timed_out: bool = False  # the deadline came before a check passed

    @property
    def ok(self) -> bool:
        return self.data is not None


def execute_and_check(data: dict, motions: list, robots: dict, *, check, plan_format: str,
                      options: TimingOptions | None = None, cache: dict | None = None,
                      rounds: int = TIMING_ROUNDS,
                      deadline: float = float("inf")) -> CheckedExecution:
    """Time and schedule the motions (:func:`execute`), check the executed plan with
    ``check`` (``lgp_force.check.check_plan``), and repair timing and order until it passes
    (:func:`repair`), at most ``rounds`` checks, no repair round begun after ``deadline``
    (``time.perf_counter()``). ``data``: the plan's JSON body.

    Raises ``trajectory.TimingError`` when a motion has no feasible time law."""
    import time

    repairs = Repairs()
    cache = {} if cache is None else cache
    t_timing = t_check = 0.0
    report, out = None, None
    for r in range(rounds):
        if r > 0 and time.perf_counter() > deadline:
            return CheckedExecution(None, None, report, frozenset(), r, t_timing, t_check,
                                    timed_out=True)
        ex = execute(data, motions, robots, options=options, repairs=repairs, cache=cache)
        t_timing += ex.seconds
        body = ex.apply(data)
        t0 = time.perf_counter()
        report = check({"format": plan_format, "status": "solved", **body})
        t_check += time.perf_counter() - t0
        if report.ok:
            return CheckedExecution(body, ex, report, frozenset(), r + 1, t_timing, t_check)
        out = repair(ex, motions, report, repairs)
        if out.replan or not out.changed:
            break
        repairs = out.repairs
    replan = out.replan if out is not None else frozenset()
    return CheckedExecution(None, None, report, replan, r + 1, t_timing, t_check)
