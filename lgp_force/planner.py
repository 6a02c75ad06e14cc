"""Planner driver: skeleton tree search + one keyframe NLP per skeleton + motions.

``solve`` walks skeletons breadth-first (``skeletons.SkeletonTree``). For each skeleton:

1. every forceful action is checked by the statics relaxation (``relaxation.py``, cached
   per (contact, fixture)); an infeasible one labels the prefix ending in that action
   infeasible, which prunes its whole subtree (sound: the relaxation's constraints are a
   subset of those of every extension);
2. the keyframe NLP is built and solved with up to ``restarts`` seeded restarts from
   numeric IK seeds; the first solution whose every term holds wins;
3. the motion NLP is warm-started from the keyframes and solved; the plan is extracted.

Same problem + same seed -> same plan (all randomness flows from ``seed``).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.ik import best_ik
from lgp_force.kinematics import SymbolicKinematics
from lgp_force.motion import MotionSpec, solve_motions
from lgp_force.nlp import NLPWorkspace, SolveOptions, compile_nlp
from lgp_force.plan import Plan, Status, Tried, pose7
from lgp_force.relaxation import check_action, mu_values
from lgp_force.robot import load_panda
from lgp_force.translate import KeyframeTranslator
from skeletons import ModeKind, SkeletonTree, simulate

FEAS_TOL = 1e-5  # normalised margin tolerance for "holds"


@dataclass
class Context:
    """Per-problem cache of robots, kinematics and relaxation results (Data side)."""

    problem: object
    robots: dict
    kin: dict
    relax: dict
    progress: object


def _context(problem, progress) -> Context:
    robots = {r.name: load_panda(r.name, r.X_W_base) for r in problem.scene.robots}
    kin = {n: SymbolicKinematics(m) for n, m in robots.items()}
    return Context(problem, robots, kin, {}, progress)


def _say(ctx, msg):
    if ctx.progress:
        print(msg, file=sys.stderr, flush=True)


def action_str(a) -> str:
    return f"{a.schema_name}({', '.join(a.args)})"


def _forceful(a):
    for m in a.modes:
        if m.kind is ModeKind.EXERT_WRENCH:
            return m.arg("contact"), m.arg("fixture")
        if m.kind is ModeKind.TOOL_WRENCH:
            return "tool", m.arg("fixture")
    return None


@dataclass
class KeyframeSolution:
    ok: bool
    x: np.ndarray
    p: np.ndarray
    nlp: object
    records: list
    margins: list
    reason: str
    build_s: float
    solve_s: float
    nlps: int


def solve_keyframes(ctx: Context, skeleton, *, seed: int, restarts: int = 3,
                    time_left: float = 60.0) -> KeyframeSolution:
    build_s = solve_s = 0.0
    last = None
    nlps = 0
    translator = KeyframeTranslator(ctx.problem, ctx.robots, ctx.kin)
    nlp = records = None
    for r in range(restarts):
        rng = np.random.default_rng([seed, r])
        t0 = time.perf_counter()
        # the NLP's structure does not depend on the restart: compile it once; later
        # restarts walk the skeleton again only for their (random) IK seed targets
        ws_r = NLPWorkspace()
        records_r = translator.build(skeleton, ws_r, rng)
        if nlp is None:
            ws, records = ws_r, records_r
            nlp = compile_nlp(ws, options=SolveOptions(max_iter=100,
                                                        max_wall_time=max(1.0, time_left)))
        x0 = nlp.x0.copy()
        q_prev = {n: m.q_home.copy() for n, m in ctx.robots.items()}
        for rec in records_r:
            for robot in ctx.robots:  # idle arms: start where they were
                key = f"q_{robot}_k{rec.index}"
                if robot not in rec.seeds and key in nlp.x_slices:
                    x0[nlp.x_slices[key]] = q_prev[robot]
            for robot, targets in rec.seeds.items():
                rm = ctx.robots[robot]
                starts = [q_prev[robot], rm.q_home] + [
                    np.clip(rm.q_home + rng.normal(0, 0.5, rm.nq), rm.q_lower, rm.q_upper)
                    for _ in range(3)]
                q, _ = best_ik(rm, targets[0], starts)
                key = f"q_{robot}_k{rec.index}"
                if key in nlp.x_slices:
                    x0[nlp.x_slices[key]] = q
                q_prev[robot] = q
        p = mu_values(ctx.problem, ws)
        t1 = time.perf_counter()
        x, stats = nlp.solve(x0, p)
        t2 = time.perf_counter()
        nlps += 1
        build_s += t1 - t0
        solve_s += t2 - t1
        margins = nlp.term_margins(x, p)
        worst = sorted(((float(np.min(m)), t.name) for t, m in margins))
        # accepted when every term holds at the returned point, whatever IPOPT's status
        # (a feasible iterate at the iteration limit is a valid plan, only not cost-optimal)
        ok = bool(np.all(np.isfinite(x))) and (not worst or worst[0][0] >= -FEAS_TOL) and \
            nlp.bound_violation(x) < 1e-6
        viol = [f"{n} ({v:+.3g})" for v, n in worst[:3] if v < -FEAS_TOL]
        reason = "" if ok else ("keyframe NLP failed after restarts; worst terms: " +
                                (", ".join(viol) if viol else stats["return_status"]))
        last = KeyframeSolution(ok, x, p, nlp, records, margins, reason, build_s, solve_s, nlps)
        _say(ctx, f"    restart {r}: {stats['return_status']} in {stats['iter_count']} it, "
                  f"{t2 - t1:.2f} s" + ("" if ok else f"; {reason}"))
        if ok:
            return last
    return last


def _holds(nlp, x, p) -> bool:
    """Every term of ``nlp`` holds at ``x`` (normalised margins >= -FEAS_TOL)."""
    if not np.all(np.isfinite(x)):
        return False
    return min((float(np.min(m)) for _, m in nlp.term_margins(x, p)), default=0.0) >= -FEAS_TOL


def push_bands(ctx: Context, kf: KeyframeSolution, statics: dict) -> dict[int, list | None]:
    """Feasible push band of each forceful keyframe, verified with the full keyframe NLP.

    The statics band (relaxation, kinematics dropped) is an outer bound of the true band;
    each of its ends (0.1 % inside) is checked with the whole keyframe NLP (kinematics,
    torques, collisions): first the plan itself with F moved there (and every grip force at
    its maximum, which no grasp term penalises), else the NLP
    re-solved with F fixed there, warm-started at the plan. Both ends
    feasible -> the band holds for the full model; otherwise ``None`` (not verified).
    """
    out = {}
    for key, sl in kf.nlp.x_slices.items():
        if not key.startswith("push_k"):
            continue
        k = int(key[len("push_k"):])
        band = statics.get(k)
        if band is None:
            out[k] = None
            continue
        # ends nudged 0.1 % of the band inward: at the exact end a friction term is active
        # with zero slack for every remaining variable (degenerate for an interior point)
        inset = 1e-3 * (band[1] - band[0])
        ends = [band[0] + inset, band[1] - inset]
        ok_all = True
        for F in ends:
            lbx, ubx = kf.nlp.lbx.copy(), kf.nlp.ubx.copy()
            lbx[sl] = ubx[sl] = F
            x0 = kf.x.copy()
            x0[sl] = F
            for name, gsl in kf.nlp.x_slices.items():  # a firmer grip never hurts a grasp
                if name.startswith("grip_"):
                    x0[gsl] = kf.nlp.ubx[gsl]
            if _holds(kf.nlp, x0, kf.p):  # the plan itself still holds with F moved there
                continue
            x, _ = kf.nlp.solve_warm(x0, kf.p, lbx=lbx, ubx=ubx)
            ok_all &= _holds(kf.nlp, x, kf.p) and bool(
                np.all(x >= lbx - 1e-6) and np.all(x <= ubx + 1e-6))
        out[k] = ends if ok_all else None
    return out


def record_values(kf: KeyframeSolution) -> list[dict]:
    """Numeric values of every recorded expression (q, poses, wrenches, torques, forces) of
    every keyframe, from ONE CasADi Function built for this solution."""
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
        if rec.task_wrench_W is not None:
            reg((i, "task_w", None), rec.task_wrench_W)
            reg((i, "task_p", None), rec.task_point_W[0])
            reg((i, "task_R", None), rec.task_point_W[1])
    X = ca.vertcat(*kf.nlp.ws.x)
    P = ca.vertcat(*kf.nlp.ws.p) if kf.nlp.ws.p else ca.SX(0, 1)
    fn = ca.Function("plan_values", [X, P], [ca.vertcat(*exprs)])
    flat = np.array(fn(kf.x, kf.p)).ravel()
    out = [dict(q={}, poses={}, ee={}, tau={}, forces={}, task_w=None, task_X=None)
           for _ in kf.records]
    i0 = 0
    raw: dict = {}
    for key, e in zip(names, exprs, strict=True):
        raw[key] = flat[i0:i0 + e.numel()]
        i0 += e.numel()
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
        elif kind == "task_w":
            o["task_w"] = v
            o["task_X"] = pin.SE3(raw[(i, "task_R", None)].reshape(3, 3, order="F"),
                                  raw[(i, "task_p", None)])
    return out


def _bodies_json(problem, poses: dict[str, pin.SE3], twist_angle: dict[str, float]):
    scene = problem.scene
    out = []
    for part in scene.world_parts():
        out.append(_body(part.name, part.shape, part.X_OP, part.material))
    for m in scene.movables:
        X = poses[m.name]
        for part in m.parts:
            Xp = X * part.X_OP
            if part.name.endswith("/cap") and m.name in twist_angle:
                Xp = Xp * pin.SE3(pin.rpy.rpyToMatrix(0, 0, twist_angle[m.name]), np.zeros(3))
            out.append(_body(part.name, part.shape, Xp, part.material))
    return out


def _body(name, shape, X, material):
    return {"name": name, "shape": shape.kind.value, "dims": list(shape.dims), "X_W": pose7(X),
            "material": material}


def extract_plan_data(ctx: Context, skeleton, kf: KeyframeSolution, motions, band: dict,
                      full_band: dict):
    problem = ctx.problem
    values = record_values(kf)
    by_kf: dict[int, list] = {}
    for t, m in kf.margins:
        by_kf.setdefault(t.keyframe, []).append({
            "name": t.name, "kind": t.kind.value, "margin": float(np.min(m))})
    actions = []
    for rec, a in zip(kf.records, skeleton, strict=True):
        v = values[rec.index]
        q = {r: v["q"][r].tolist() for r in ctx.robots}
        poses = v["poses"]
        twist = {problem.data.task.obj: 0.6} if _forceful(a) else {}
        ee = {r: w.tolist() for r, w in v["ee"].items()}
        tq = {r: t.tolist() for r, t in v["tau"].items()}
        forces = v["forces"]
        kfj = {
            "q": q,
            "bodies": _bodies_json(problem, poses, twist),
            "contacts": [list(c) for c in rec.contacts],
            "task_wrench_W": None if v["task_w"] is None else v["task_w"].tolist(),
            "task_frame_W": None if v["task_X"] is None else pose7(v["task_X"]),
            "ee_wrench_W": ee,
            "joint_torques": tq,
            "terms": by_kf.get(rec.index, []),
        }
        entry = {"name": a.schema_name, "args": list(a.args), "robot": a.robot,
                 "contact": rec.contact, "fixture": rec.fixture, "forces": forces,
                 "keyframe": kfj}
        if _forceful(a):
            entry["push_band"] = full_band.get(rec.index)
            entry["statics_band"] = band.get(_forceful(a))
        actions.append(entry)
    scene = problem.scene
    initial = {
        "q": {r: m.q_home.tolist() for r, m in ctx.robots.items()},
        "bodies": _bodies_json(problem, {m.name: m.X_W_init for m in scene.movables}, {}),
    }
    return {
        "scene": {"robots": [{"name": r.name, "model": "panda", "X_W_base": pose7(r.X_W_base),
                              "ee_frame": ctx.robots[r.name].ee_frame} for r in scene.robots]},
        "initial": initial,
        "actions": actions,
        "motions": motions,
    }


def motion_specs(ctx: Context, skeleton, kf: KeyframeSolution) -> list[MotionSpec]:
    values = record_values(kf)
    q_prev = {r: m.q_home.copy() for r, m in ctx.robots.items()}
    poses_prev = {m.name: m.X_W_init for m in ctx.problem.scene.movables}
    carried_prev: dict[str, str] = {}
    specs = []
    for rec, a in zip(kf.records, skeleton, strict=True):
        q_now = values[rec.index]["q"]
        poses_now = values[rec.index]["poses"]
        changed = [r for r in ctx.robots if not np.allclose(q_now[r], q_prev[r], atol=1e-7)]
        order = [r for r in changed if r != a.robot] + [r for r in changed if r == a.robot]
        q_during = dict(q_prev)
        for r in order:
            carried = next((o for o, rb in carried_prev.items() if rb == r), None)
            X_TO = None
            if carried is not None:
                data = ctx.robots[r].model.createData()
                pin.framesForwardKinematics(ctx.robots[r].model, data, q_prev[r])
                X_TO = data.oMf[ctx.robots[r].frame_id(ctx.robots[r].ee_frame)].actInv(
                    poses_prev[carried])
            touch = tuple(o for (rb, o) in rec.contacts if rb == r) + tuple(
                o for o, rb in carried_prev.items() if rb == r)
            if r == a.robot and a.schema_name == "push_twist_tool":
                touch = touch + tuple(a.args)
            specs.append(MotionSpec(r, rec.index - 1, q_prev[r], q_now[r],
                                    {o: q_during[o] for o in ctx.robots if o != r},
                                    dict(poses_prev), carried, X_TO, touch))
            q_during[r] = q_now[r]
        q_prev = q_now
        poses_prev = poses_now
        carried_prev = dict(rec.carried)
    return specs


def is_minimal(problem, skeleton) -> bool:
    """False when dropping one action still reaches the goal symbolically (the action is
    idle in the strategy, e.g. a hold that is not the fixture). ``enumerate_strategies``
    lists only minimal strategies; ``solve`` tries every skeleton."""
    goal = set(problem.symbolic_problem.goal)
    for i in range(len(skeleton)):
        sub = tuple(skeleton[:i]) + tuple(skeleton[i + 1:])
        try:
            states = simulate(problem.symbolic_domain, problem.symbolic_problem, sub)
        except ValueError:
            continue
        if goal <= set(states[-1]):
            return False
    return True


def _relax(ctx, contact, fixture):
    key = (contact, fixture)
    if key not in ctx.relax:
        ctx.relax[key] = check_action(ctx.problem, contact, fixture)
    return ctx.relax[key]


def _search(problem, *, seed, time_limit_s, max_depth, progress, collect, limit,
            motions=True):
    t_start = time.perf_counter()
    ctx = _context(problem, progress)
    tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem, max_depth=max_depth)
    tried: list[Tried] = []
    found: list[Plan] = []
    timing = {"search_s": 0.0, "nlp_build_s": 0.0, "nlp_solve_s": 0.0, "skeletons_tried": 0,
              "nlps_solved": 0}
    status = Status.INFEASIBLE
    for skel in tree.iter_skeletons():
        elapsed = time.perf_counter() - t_start
        if elapsed > time_limit_s:
            status = Status.TIMEOUT
            break
        strat = tuple(action_str(a) for a in skel)
        if collect and not is_minimal(problem, skel):
            continue
        timing["skeletons_tried"] += 1
        _say(ctx, f"[{elapsed:6.2f} s] skeleton {timing['skeletons_tried']}: {' ; '.join(strat)}")
        pruned = False
        band = {}
        for i, a in enumerate(skel):
            f = _forceful(a)
            if f is None:
                continue
            t0 = time.perf_counter()
            rel = _relax(ctx, *f)
            timing["nlp_solve_s"] += time.perf_counter() - t0
            if not rel.feasible:
                tree.label_infeasible(tuple(skel[: i + 1]))
                tried.append(Tried(strat, Status.INFEASIBLE, rel.reason))
                _say(ctx, f"    pruned: {rel.reason}")
                pruned = True
                break
            band[f] = list(rel.push_band) if rel.push_band else None
        if pruned:
            continue
        kf = solve_keyframes(ctx, skel, seed=seed,
                             time_left=time_limit_s - (time.perf_counter() - t_start))
        timing["nlp_build_s"] += kf.build_s
        timing["nlp_solve_s"] += kf.solve_s
        timing["nlps_solved"] += kf.nlps
        if not kf.ok:
            tree.label_infeasible(tuple(skel))
            tried.append(Tried(strat, Status.INFEASIBLE, kf.reason))
            continue
        motions_json = []
        if motions:
            specs = motion_specs(ctx, skel, kf)
            mres = solve_motions(problem, ctx.robots, ctx.kin, specs)
            timing["nlp_build_s"] += mres.build_s
            timing["nlp_solve_s"] += mres.solve_s
            timing["nlps_solved"] += 1
            _say(ctx, f"    motions: {'ok' if mres.ok else 'FAILED'} ({mres.iterations} it, "
                      f"min distance {mres.min_distance:.4f} m)")
            if not mres.ok:
                tried.append(Tried(strat, Status.INFEASIBLE,
                                   "keyframes feasible but no collision-free motion found"))
                tree.label_infeasible(tuple(skel))
                continue
            motions_json = [{"robot": s.robot, "after_action": s.after_action,
                             "q": path.tolist()} for s, path in zip(specs, mres.paths,
                                                                    strict=True)]
        tried.append(Tried(strat, Status.SOLVED, ""))
        t0 = time.perf_counter()
        statics = {i: band.get(_forceful(a)) for i, a in enumerate(skel) if _forceful(a)}
        full_band = push_bands(ctx, kf, statics)
        timing["nlp_solve_s"] += time.perf_counter() - t0
        timing["nlps_solved"] += 2 * len(full_band)
        data = extract_plan_data(ctx, skel, kf, motions_json, band, full_band)
        found.append(Plan(Status.SOLVED, "", problem.domain, problem.setting, seed, strat, data))
        if not collect or len(found) >= limit:
            break
    timing["total_s"] = time.perf_counter() - t_start
    timing["search_s"] = timing["total_s"] - timing["nlp_build_s"] - timing["nlp_solve_s"]
    return found, tried, timing, status


def _finish(plan: Plan, tried, timing) -> Plan:
    from dataclasses import replace

    return replace(plan, tried=tuple(tried), timing=dict(timing))


def solve(problem, *, seed: int = 0, time_limit_s: float = 120.0, max_depth: int = 4,
          progress: bool = False) -> Plan:
    """Find the shortest feasible strategy and its continuous parameters.

    >>> import lgp_force, domains.bottle
    >>> plan = lgp_force.solve(domains.bottle.problem("fixturing"), seed=0)
    >>> plan.status.value, plan.strategy[-1].startswith("push_twist")
    ('solved', True)

    Returns a ``Plan`` with ``Status.SOLVED``, or ``INFEASIBLE`` / ``TIMEOUT`` with the
    reasons of every skeleton tried.
    """
    found, tried, timing, status = _search(problem, seed=seed, time_limit_s=time_limit_s,
                                           max_depth=max_depth, progress=progress,
                                           collect=False, limit=1)
    if found:
        return _finish(found[0], tried, timing)
    reasons = sorted({t.reason for t in tried if t.reason})
    reason = ("time limit reached" if status is Status.TIMEOUT else
              f"no feasible strategy up to {max_depth} actions") + (
        ": " + " | ".join(reasons) if reasons else "")
    return Plan(status, reason, problem.domain, problem.setting, seed, (), {}, tuple(tried),
                timing)


def enumerate_strategies(problem, *, max_depth: int = 2, limit: int = 20, seed: int = 0,
                         time_limit_s: float = 300.0, progress: bool = False) -> list[Plan]:
    """All feasible strategies up to ``max_depth`` actions, ranked (shortest first, then
    search order), each with its plan; at most ``limit``.

    >>> import lgp_force, domains.bottle
    >>> plans = lgp_force.enumerate_strategies(domains.bottle.problem("push-twist"),
    ...                                        max_depth=2)
    """
    found, tried, timing, _ = _search(problem, seed=seed, time_limit_s=time_limit_s,
                                      max_depth=max_depth, progress=progress, collect=True,
                                      limit=limit)
    return [_finish(p, tried, timing) for p in found]


__all__ = ["enumerate_strategies", "solve"]
