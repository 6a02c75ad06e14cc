"""From solved keyframes to a plan: the recorded values of a solution, the motions
between keyframes (``motion_specs``), their solve, timing and the independent check with
repair (``motions_checked``), and the plan JSON's body (``extract_plan_data``). Shared by
both planners."""

from __future__ import annotations

import functools
import time
from dataclasses import replace

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.model.params import friction_table_json
from lgp_force.model.plan import PLAN_FORMAT, execution_json, mechanism_json, pose7
from lgp_force.model.robot import MAX_OPENING_M
from lgp_force.motion.paths import (
    MOTION_OPTIONS,
    TIME_LIMIT_REASON,
    MotionSpec,
    Payload,
    solve_motions,
)
from lgp_force.motion.timing import polyline_times
from lgp_force.planners.chance import needed_friction
from lgp_force.planners.stage import Context, KeyframeSolution, say
from lgp_force.translate.translator import PAYLOAD_SLACK
from skeletons import ModeKind


def record_values(kf: KeyframeSolution) -> list[dict]:
    """Numeric values of every recorded expression (q, poses, wrenches, torques, forces) of
    every keyframe, from ONE CasADi Function, built once per workspace (a template's
    records share their expressions with every reseeded copy)."""
    ws = kf.nlp.ws
    key = ("plan_values", len(kf.records))
    if ws.cache.get("plan_values_key") != key:
        ws.cache.update(plan_values_key=key, plan_values=_plan_values_function(kf))
    fn, names, sizes = ws.cache["plan_values"]
    flat = np.array(fn(kf.x, kf.p)).ravel()
    out = [dict(q={}, poses={}, ee={}, tau={}, forces={}, task_w=None, task_X=None, aux={},
                geom={}, link={}, link_param={}, body_com={}) for _ in kf.records]
    i0 = 0
    raw: dict = {}
    for key, n in zip(names, sizes, strict=True):
        raw[key] = flat[i0:i0 + n]
        i0 += n
    return _values_by_keyframe(raw, out)


def _plan_values_function(kf: KeyframeSolution):
    """``(x, p) -> every recorded expression`` of ``kf``'s records, their keys and sizes."""
    names, exprs = [], []

    def reg(key, e):
        names.append(key)
        exprs.append(ca.vec(ca.SX(e)))

    for i, rec in enumerate(kf.records):
        for r, q in rec.q.items():
            reg((i, "q", r), q)
        for o, (pp, R) in rec.poses.items():
            reg((i, "pose_p", o), pp)
            reg((i, "pose_R", o), R)
        for r, w in rec.ee_wrench_W.items():
            reg((i, "ee", r), w)
        for r, t in rec.torques.items():
            reg((i, "tau", r), t)
        for f, v in rec.forces.items():
            reg((i, "force", f), v)
        for aux in rec.aux:
            reg((i, "aux", (aux.robot, aux.role)), aux.q)
        for j, g in enumerate(rec.geometry):
            if g.X_W is not None:
                reg((i, "geom_p", j), g.X_W[0])
                reg((i, "geom_R", j), g.X_W[1])
        for j, link in enumerate(rec.chain.links):
            reg((i, "link_p", j), link.X_W[0])
            reg((i, "link_R", j), link.X_W[1])
            reg((i, "link_w", j), link.w)
            for pname, v in link.params.items():
                if isinstance(v, ca.SX):
                    reg((i, "link_param", (j, pname)), v)
        for j, body in enumerate(rec.chain.bodies):
            reg((i, "body_com", j), body.com_W)
        if rec.task_wrench_W is not None:
            reg((i, "task_w", None), rec.task_wrench_W)
            reg((i, "task_p", None), rec.task_point_W[0])
            reg((i, "task_R", None), rec.task_point_W[1])
    X = ca.vertcat(*kf.nlp.ws.x)
    P = ca.vertcat(*kf.nlp.ws.p) if kf.nlp.ws.p else ca.SX(0, 1)
    fn = ca.Function("plan_values", [X, P], [ca.vertcat(*exprs)])
    return fn, names, [e.numel() for e in exprs]


def _values_by_keyframe(raw: dict, out: list[dict]) -> list[dict]:
    """The flat values ``raw`` ((keyframe, kind, name) -> numbers) sorted into ``out``."""
    for (i, kind, name), v in raw.items():
        o = out[i]
        if kind == "q":
            o["q"][name] = v
        elif kind == "pose_p":
            o["poses"][name] = pin.SE3(raw[(i, "pose_R", name)].reshape(3, 3, order="F"), v)
        elif kind == "ee":
            o["ee"][name] = v
        elif kind == "tau":
            o["tau"][name] = v
        elif kind == "force":
            o["forces"][name] = float(v[0])
        elif kind == "aux":
            o["aux"][name] = v
        elif kind == "geom_p":
            o["geom"][name] = pin.SE3(raw[(i, "geom_R", name)].reshape(3, 3, order="F"), v)
        elif kind == "link_p":
            o["link"][name] = (pin.SE3(raw[(i, "link_R", name)].reshape(3, 3, order="F"), v),
                               raw[(i, "link_w", name)])
        elif kind == "link_param":
            o["link_param"][name] = float(v[0]) if v.size == 1 else v.tolist()
        elif kind == "body_com":
            o["body_com"][name] = v
        elif kind == "task_w":
            o["task_w"] = v
            o["task_X"] = pin.SE3(raw[(i, "task_R", None)].reshape(3, 3, order="F"),
                                  raw[(i, "task_p", None)])
    return out


def _bodies_json(problem, poses: dict[str, pin.SE3], closed_vises=frozenset()):
    """Every body at its solved pose: world bodies (vise jaws in their state), objects."""
    scene = problem.scene
    out = []
    for part in scene.world_parts(closed_vises):
        out.append(_body(part.name, None, part.shape, part.X_OP, part.material))
    for m in scene.movables:
        X = poses[m.name]
        for part in m.parts:
            out.append(_body(part.name, m.name, part.shape, X * part.X_OP, part.material))
    return out


def _body(name, owner, shape, X, material):
    return {"name": name, "object": owner, "shape": shape.kind.value, "dims": list(shape.dims),
            "X_W": pose7(X), "material": material}


def _geometry_json(rec, v) -> list[dict]:
    out = []
    for j, g in enumerate(rec.geometry):
        d = {"kind": g.kind, "robot": g.robot, "object": g.obj, "part": g.part}
        if g.kind in ("patch", "rigid"):
            d.update(by=g.by, X_W=pose7(v["geom"][j]))
        out.append(d)
    return out


def _chains_json(rec, v) -> list[dict]:
    """``keyframe.chains``: every joint of the forceful chains with its frame, the wrench
    a exerts on b (in that frame's axes, about its origin) and the model's numbers, and the
    bodies (mass, centre of mass) whose balance the chains close (docs/plan_format.md)."""
    chains: dict[str, dict] = {}
    for j, link in enumerate(rec.chain.links):
        X, w = v["link"][j]
        params = {n: (v["link_param"][(j, n)] if isinstance(p, ca.SX) else p)
                  for n, p in link.params.items()}
        chains.setdefault(link.chain, {"name": link.chain, "links": []})["links"].append({
            "model": link.model, "between": list(link.between), "X_W": pose7(X),
            "w": [float(c) for c in w], "params": params})
    bodies = [{"name": b.name, "mass": b.mass, "com_W": v["body_com"][j].tolist()}
              for j, b in enumerate(rec.chain.bodies)]
    out = list(chains.values())
    for c in out:
        c["bodies"] = bodies
    return out


def extract_plan_data(ctx: Context, skeleton, kf: KeyframeSolution, motions, band: dict,
                      full_band: dict, values):
    problem = ctx.problem
    by_kf: dict[int, list] = {}
    for t, m in kf.margins:
        by_kf.setdefault(t.keyframe, []).append({
            "name": t.name, "kind": t.kind.value, "margin": float(np.min(m))})
    actions = []
    for rec, a in zip(kf.records, skeleton, strict=True):
        v = values[rec.index]
        kfj = {
            "q": {r: v["q"][r].tolist() for r in ctx.robots},
            "gripper_opening": dict(rec.opening),
            "bodies": _bodies_json(problem, v["poses"], rec.closed_vises),
            "contacts": [list(c) for c in rec.contacts],
            "contact_geometry": _geometry_json(rec, v),
            "chains": _chains_json(rec, v),
            "carried": {r: o for o, r in rec.carried.items()},
            "task_wrench_W": None if v["task_w"] is None else v["task_w"].tolist(),
            "task_frame_W": None if v["task_X"] is None else pose7(v["task_X"]),
            "ee_wrench_W": {r: w.tolist() for r, w in v["ee"].items()},
            "joint_torques": {r: t.tolist() for r, t in v["tau"].items()},
            "terms": by_kf.get(rec.index, []),
        }
        entry = {"name": a.schema_name, "args": list(a.args), "robot": a.robot,
                 "contact": rec.contact, "fixture": rec.fixture, "forces": v["forces"],
                 "keyframe": kfj}
        if rec.band is not None:
            entry["band"] = {"param": rec.band[0], "unit": rec.band[1],
                             "verified": full_band.get(rec.index),
                             "statics": band.get(rec.index)}
        if rec.task_wrench_W is not None:  # the task as a mechanism (lgp_force.sim)
            entry["task"] = mechanism_json(problem.data.task_for(a.schema_name))
        actions.append(entry)
    scene = problem.scene
    initial = {
        "q": {r: m.q_home.tolist() for r, m in ctx.robots.items()},
        "gripper_opening": {r: MAX_OPENING_M for r in ctx.robots},
        "bodies": _bodies_json(problem, {m.name: m.X_W_init for m in scene.movables}),
    }
    return {
        "scene": {"robots": [{"name": r.name, "model": "panda", "X_W_base": pose7(r.X_W_base),
                              "ee_frame": ctx.robots[r.name].ee_frame, "pedestal": r.pedestal}
                             for r in scene.robots], **execution_json(problem)},
        "initial": initial,
        "actions": actions,
        "motions": motions,
        "execution_time_s": float(sum(m["duration_s"] for m in motions)),
        "friction": friction_table_json(scene.params),
    }


def _payload(ctx, robot: str, obj: str, X_TO: pin.SE3, grip: float, needed: dict
             ) -> Payload:
    """The carried object's load on the hand; the pads' friction is the keyframes' (the
    nominal value, or the friction a robust plan needs)."""
    P = ctx.problem
    m = P.scene.movable(obj)
    spec = P.data.grasps[obj]
    gr = P.data.gripper
    params = P.scene.params
    key = params.friction_key(gr.pad_material, spec.material)
    # a robust plan's keyframes hold the payload with 2 PAYLOAD_SLACK of the needed
    # friction to spare, its motions with PAYLOAD_SLACK (translate.PAYLOAD_SLACK)
    return Payload(obj, m.mass, tuple(X_TO.act(np.array(m.com_O)).tolist()), grip,
                   needed.get(key, params[key]),
                   gr.pad_radius, gr.c_disc, spec.round_axis,
                   spec.round_radius, PAYLOAD_SLACK if key in needed else 0.0)


def motion_specs(ctx: Context, skeleton, kf: KeyframeSolution, values) -> list[MotionSpec]:
    """Split the plan into one-arm motions, in execution order (``motion.paths``): after
    keyframe k-1 first the retreats of the contacts it broke, then the idle arms stepping
    aside, then the acting arm's transit / transfer to its approach pose and the approach."""
    walk = _MotionWalk(ctx, kf)
    for rec, a in zip(kf.records, skeleton, strict=True):
        walk.retreats(rec.index - 1)
        walk.arrive(rec, a, values[rec.index])
        walk.keyframe(rec, a, values[rec.index])
    walk.retreats(len(kf.records) - 1)
    return walk.specs


class _MotionWalk:
    """The scene's state between keyframes as the plan executes: each arm's configuration
    and opening, the objects' poses and supports, closed vises, what each arm carries or
    holds (with the grasp's X_TO and grip), and the motions emitted so far."""

    def __init__(self, ctx: Context, kf: KeyframeSolution) -> None:
        self.ctx, self.P = ctx, ctx.problem
        scene = self.P.scene
        self.rmods = ctx.robots
        self.q_cur = {r: m.q_home.copy() for r, m in self.rmods.items()}
        self.op_cur = {r: MAX_OPENING_M for r in self.rmods}
        self.poses = {m.name: m.X_W_init for m in scene.movables}
        self.support = {m.name: frozenset({m.support, scene.table.name, *m.rests_also})
                        for m in scene.movables}
        self.closed: frozenset = frozenset()
        self.carried: dict[str, str] = {}  # object -> robot
        self.held: dict[str, str] = {}
        self.X_TO: dict[str, pin.SE3] = {}
        self.grip: dict[str, float] = {}
        self.specs: list[MotionSpec] = []
        self.pending: list = []  # retreats of the keyframe just passed
        self.needed = needed_friction(kf)

    def tcp(self, r: str, q: np.ndarray) -> pin.SE3:
        rm = self.rmods[r]
        data = rm.model.createData()
        pin.framesForwardKinematics(rm.model, data, q)
        return data.oMf[rm.frame_id(rm.ee_frame)]

    def emit(self, r, k, phase, q_end, opening, *, touch=None, carry=None,
             resting=frozenset(), touching=frozenset(), exempt_parts=frozenset()) -> None:
        """Arm ``r``'s motion from where it is to ``q_end`` (none if it is there)."""
        if np.allclose(q_end, self.q_cur[r], atol=1e-9):
            return
        obj = carry if carry is not None else next(
            (o for o, rb in self.carried.items() if rb == r), None)
        if phase == "transit" and obj is not None:
            phase = "transfer"
        others = {o: (self.q_cur[o], self.op_cur[o]) for o in self.rmods if o != r}
        self.specs.append(MotionSpec(
            r, k, phase, self.q_cur[r].copy(), np.asarray(q_end, float).copy(), others,
            dict(self.poses), opening, self.closed, obj, self.X_TO.get(obj), touch, resting,
            touching, exempt_parts, {o: rb for o, rb in self.held.items() if rb != r},
            _payload(self.ctx, r, obj, self.X_TO[obj], self.grip[r], self.needed)
            if obj is not None else None))
        self.q_cur[r] = np.asarray(q_end, float).copy()
        if obj is not None:
            self.poses[obj] = self.tcp(r, self.q_cur[r]) * self.X_TO[obj]

    def retreats(self, k: int) -> None:
        """The retreats of the contacts keyframe ``k`` broke."""
        for aux, q in self.pending:
            rs = self.support[aux.carried] if aux.carried else frozenset()
            self.emit(aux.robot, k, "retreat", q, aux.opening, touch=aux.touch,
                      carry=aux.carried, resting=frozenset((aux.carried, b) for b in rs),
                      touching=_tool_touching(self.P, aux), exempt_parts=_tool_parts(self.P, aux))
            self.op_cur[aux.robot] = aux.opening
        self.pending.clear()

    def arrive(self, rec, a, v: dict) -> None:
        """Every arm whose configuration changes at keyframe ``rec.index`` moves there, the
        acting arm last: a transit (or transfer), and through its approach pose when the
        keyframe has one."""
        P, k = self.P, rec.index
        changed = [r for r in self.rmods if not np.allclose(v["q"][r], self.q_cur[r], atol=1e-7)]
        pres = {aux.robot: aux for aux in rec.aux if aux.role == "pre"}
        for r in [r for r in changed if r != a.robot] + [r for r in changed if r == a.robot]:
            pre = pres.get(r)
            if pre is None:
                self.emit(r, k - 1, "transit", v["q"][r], self.op_cur[r])
                continue
            q_pre = v["aux"][(r, "pre")]
            self.emit(r, k - 1, "transit", q_pre,
                      pre.opening if pre.carried is None else self.op_cur[r])
            lowering = pre.carried is not None and pre.carried != (P.data.tool.name if
                                                                     P.data.tool else None)
            rs = _place_support(P, a) if lowering else frozenset()
            host = _place_host(P, a) if lowering else None
            self.emit(r, k - 1, "approach", v["q"][r], pre.opening, touch=pre.touch,
                      carry=pre.carried, resting=frozenset((pre.carried, b) for b in rs),
                      touching=_tool_touching(P, pre) | (
                          {frozenset((pre.carried, host))} if host else frozenset()),
                      exempt_parts=_tool_parts(P, pre))

    def keyframe(self, rec, a, v: dict) -> None:
        """The keyframe itself: grasps close, objects change hands, vises change state."""
        for r in self.rmods:
            self.q_cur[r] = np.asarray(v["q"][r], float).copy()
            self.op_cur[r] = rec.opening[r]
        self.poses = dict(v["poses"])
        self.closed = rec.closed_vises
        for mode in a.modes:
            if mode.kind in (ModeKind.PLACE_ON, ModeKind.PLACE_IN_VISE):
                self.support[mode.arg("obj")] = _place_support(self.P, a)
        self.carried = dict(rec.carried)
        self.held.update({mode.arg("obj"): a.robot for mode in a.modes
                          if mode.kind is ModeKind.HOLD})
        for o, r in self.carried.items():
            if o not in self.X_TO or a.robot == r and any(
                    m.kind in (ModeKind.GRASP, ModeKind.GRASP_AS) and m.arg("obj") == o
                    for m in a.modes):
                self.X_TO[o] = self.tcp(r, self.q_cur[r]).actInv(self.poses[o])
                self.grip[r] = v["forces"][f"grip_{r}"]
        self.pending.extend((aux, v["aux"][(aux.robot, "post")]) for aux in rec.aux
                            if aux.role == "post")


def _place_support(problem, action) -> frozenset:
    """World bodies an object placed by ``action`` rests on (the surface and the table;
    only the table under a place on a movable)."""
    for mode in action.modes:
        if mode.kind is ModeKind.PLACE_ON and problem.scene.region(mode.arg("surface")) is None:
            return frozenset({mode.arg("surface"), problem.scene.table.name})
        if mode.kind is ModeKind.PLACE_IN_VISE:  # the table and the vise's bed (if a body)
            return frozenset({problem.scene.table.name,
                              problem.scene.vise(mode.arg("vise")).bed.name})
    return frozenset({problem.scene.table.name})


def _place_host(problem, action) -> str | None:
    """The movable ``action`` puts an object down on (a weight on the beam), if any."""
    for mode in action.modes:
        if mode.kind is ModeKind.PLACE_ON:
            region = problem.scene.region(mode.arg("surface"))
            if region is not None:
                return region.obj
    return None


def _tool_touching(problem, aux) -> frozenset:
    tool = problem.data.tool
    if tool is None or aux.carried != tool.name:
        return frozenset()
    return frozenset({frozenset((tool.name, problem.data.task.obj))})


def _tool_parts(problem, aux) -> frozenset:
    tool = problem.data.tool
    if tool is None or aux.carried != tool.name:
        return frozenset()
    return frozenset({frozenset((part, problem.data.task.face_part))
                      for part in tool.contact_parts})


def motions_json(ctx, specs, paths) -> list[dict]:
    out = []
    for s, path in zip(specs, paths, strict=True):
        rm = ctx.robots[s.robot]
        t = polyline_times(path, rm.v_max, rm.a_max)
        out.append({"robot": s.robot, "after_action": s.after_action, "phase": s.phase,
                    "q": path.tolist(), "t": t.tolist(), "duration_s": float(t[-1]),
                    "gripper_opening": s.opening, "carried": s.carried, "touch": s.touch,
                    "payload": s.payload.to_json() if s.payload else None})
    return out


def check_json(report) -> dict:
    """What ``lgp_force.check.plan_check`` said of the plan when it was solved (``solve`` reports a
    plan as solved only if it passes)."""
    def clear(c):
        return None if c is None else {"distance_m": c.distance, "pair": c.pair,
                                       "where": c.where}
    return {"ok": report.ok, "samples": report.n_samples, "seconds": report.seconds,
            "keyframe_clearance": clear(report.keyframe_clearance),
            "motion_clearance": clear(report.motion_clearance)}

TIME_LIMIT = "time limit reached while planning motions"

def plan_checker():
    """``check_plan`` with the checker's own Panda description read once per process
    (``PandaDescription.load``: the URDF and SRDF, measured 3-7 ms of every check, 1-1.5 %
    of a warm plan; the description is frozen, each check copies its model)."""
    import functools

    from lgp_force.check.plan_check import check_plan

    return functools.partial(check_plan, panda=_panda_description())


@functools.cache
def _panda_description():
    """The checker's Panda description (immutable), loaded on first use."""
    from lgp_force.check.plan_check import PandaDescription

    return PandaDescription.load()


#: repair rounds of the dense motion check (each splits the failing motions' segments)
REPAIR_ROUNDS = 2


def motions_checked(ctx, skel, kf, specs, values, band, timing, deadline=np.inf):
    """Solve the motions, time and schedule their executed trajectories and check the whole
    executed plan densely with the independent checker (``lgp_force.check.plan_check``; timing and
    order repaired by ``schedule.execute_and_check``), and split the segments of every
    motion whose waypoints it still finds in collision; at most ``REPAIR_ROUNDS`` times.
    Returns (result, ``schedule.Execution``, report) or (None, None, reason)."""
    from lgp_force.motion.schedule import execute_and_check
    from lgp_force.motion.trajectory import TimingError

    split: dict[int, int] = {}
    last = 0.0  # duration of the previous round: a round that cannot finish is not begun
    for _attempt in range(REPAIR_ROUNDS + 1):
        t_round = time.perf_counter()
        left = deadline - t_round
        if left <= 0 or left < last:
            return None, None, TIME_LIMIT
        mres = solve_motions(ctx.problem, ctx.robots, ctx.kin, specs, split=split,
                             options=replace(MOTION_OPTIONS, max_wall_time=min(60.0, left)),
                             deadline=deadline)
        timing["nlp_build_s"] += mres.build_s
        timing["nlp_solve_s"] += mres.solve_s
        timing["motion_s"] = timing.get("motion_s", 0.0) + mres.build_s + mres.solve_s
        timing["nlps_solved"] += 1
        say(ctx, f"    motions: {'ok' if mres.ok else 'FAILED'} ({mres.iterations} it, "
                  f"{sum(len(p) for p in mres.paths)} waypoints, min clearance "
                  f"{mres.min_distance * 1000:.1f} mm beyond margin)"
                  + ("" if mres.ok else f"; {mres.reason}"))
        if mres.reason == TIME_LIMIT_REASON:
            return None, None, TIME_LIMIT
        if not mres.ok:
            if not mres.failing or _attempt == REPAIR_ROUNDS:
                return None, None, ("keyframes feasible but no collision-free motion: "
                                    f"{mres.reason}")
            for i in mres.failing:  # more (shorter) segments for the motions that failed
                split[i] = split.get(i, 0) + 1
            last = time.perf_counter() - t_round
            continue
        motions = motions_json(ctx, specs, mres.paths)
        data = extract_plan_data(ctx, skel, kf, motions, band, {}, values)
        try:  # the executed trajectories, timed, scheduled and checked (``motion.schedule``)
            run = execute_and_check(data, motions, ctx.robots, check=plan_checker(),
                                    plan_format=PLAN_FORMAT, deadline=deadline)
        except TimingError as exc:  # the motion's waypoints are at fault: more segments
            if exc.motion is None or _attempt == REPAIR_ROUNDS:
                return None, None, f"keyframes and motions feasible but not executable: {exc}"
            say(ctx, f"    timing: {exc}; splitting motion {exc.motion}")
            split[exc.motion] = split.get(exc.motion, 0) + 1
            last = time.perf_counter() - t_round
            continue
        timing["check_s"] = timing.get("check_s", 0.0) + run.check_s
        timing["trajectory_s"] = timing.get("trajectory_s", 0.0) + run.timing_s
        report = run.report
        if run.ok:
            return mres, run.execution, report
        if run.timed_out:
            return None, None, TIME_LIMIT
        # the waypoints at fault: the motions the trajectories' repairs could not fix
        bad = sorted(run.replan or report.failed_motions)
        say(ctx, f"    dense check: {len(report.violations)} violations "
                  f"({report.violations[0]}); splitting motions {bad}")
        if not bad:
            break
        for i in bad:
            split[i] = split.get(i, 0) + 1
        last = time.perf_counter() - t_round
    return None, None, "plan fails the independent check: " + "; ".join(report.violations[:3])
