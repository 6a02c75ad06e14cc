"""Motions that stay out of the motion NLP (``motion.paths._numeric_check``): a transit whose
straight joint line already satisfies every term is returned as that line, an approach
line seeded by IK is on its TCP line; a motion in collision, or one the dense check split,
goes through the NLP."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import domains.bottle as bottle
import lgp_force.motion.paths as motion
import lgp_force.planners.lgp as planner
from lgp_force.model.robot import MAX_OPENING_M
from lgp_force.planners import assembly, keyframes, stage


@pytest.fixture(scope="module")
def ctx():
    return stage.make_context(bottle.problem("fixturing", without=("second_arm",), seed=0),
                            False)


def _tcp(rm, q) -> pin.SE3:
    data = rm.model.createData()
    pin.framesForwardKinematics(rm.model, data, np.asarray(q, float))
    return data.oMf[rm.frame_id(rm.ee_frame)]


def _transit(rm, q_start, q_end, bodies=None, phase="transit"):
    return motion.MotionSpec("left", -1, phase, np.asarray(q_start, float),
                             np.asarray(q_end, float), {}, dict(bodies or {}), MAX_OPENING_M,
                             frozenset())


def _solve(ctx, specs, monkeypatch, *, nlp_allowed, split=None):
    built = []
    orig = motion.compile_nlp

    def counting(ws, **kw):
        built.append(len(ws.x))
        return orig(ws, **kw)

    monkeypatch.setattr(motion, "compile_nlp", counting)
    res = motion.solve_motions(ctx.problem, ctx.robots, ctx.kin, specs, split=split)
    assert bool(built) is nlp_allowed, built
    return res


def test_a_clear_transit_is_its_straight_joint_line_without_an_nlp(ctx, monkeypatch):
    rm = ctx.robots["left"]
    q_end = rm.q_home + np.array([0.4, 0.1, 0.0, 0.2, 0.0, -0.1, 0.3])
    res = _solve(ctx, [_transit(rm, rm.q_home, q_end)], monkeypatch, nlp_allowed=False)
    assert res.ok and res.iterations == 0 and res.min_distance >= 0.0
    path = res.paths[0]
    s = np.linspace(0.0, 1.0, len(path))[:, None]
    assert np.max(np.abs(path - ((1 - s) * rm.q_home + s * q_end))) < 1e-12


def test_an_approach_line_is_seeded_on_its_tcp_line(ctx, monkeypatch):
    rm = ctx.robots["left"]
    q_end = rm.q_home
    X_end = _tcp(rm, q_end)
    back = pin.SE3(X_end.rotation, X_end.translation - 0.05 * X_end.rotation[:, 2])
    q_start, err = keyframes.best_ik(rm, back, [q_end])
    assert err < 1e-6
    res = _solve(ctx, [_transit(rm, q_start, q_end, phase="approach")], monkeypatch,
                 nlp_allowed=False)
    assert res.ok
    X_a = _tcp(rm, q_start)
    path = res.paths[0]
    for t, q in enumerate(path[1:-1], start=1):
        s = t / (len(path) - 1)
        X = _tcp(rm, q)
        target = (1 - s) * X_a.translation + s * X_end.translation
        assert np.linalg.norm(X.translation - target) < 1e-9
        assert np.linalg.norm(pin.log3(X.rotation.T @ X_end.rotation)) < 1e-9


def test_a_transit_through_a_body_goes_through_the_nlp_and_clears_it(ctx, monkeypatch):
    """The bottle stands where the straight joint line's middle puts the hand: the warm
    start collides, so the NLP moves the motion around it."""
    rm = ctx.robots["left"]
    q_end = rm.q_home + np.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    X_mid = _tcp(rm, 0.5 * (rm.q_home + q_end))
    bottle_pose = pin.SE3(np.eye(3), X_mid.translation - np.array([0.0, 0.0, 0.10]))
    spec = _transit(rm, rm.q_home, q_end, bodies={"bottle": bottle_pose})
    res = _solve(ctx, [spec], monkeypatch, nlp_allowed=True)
    assert res.ok and res.iterations > 0 and res.min_distance >= -1e-5
    s = np.linspace(0.0, 1.0, len(res.paths[0]))[:, None]
    straight = (1 - s) * rm.q_home + s * q_end
    assert np.max(np.abs(res.paths[0] - straight)) > 1e-3


def test_a_motion_the_dense_check_split_is_not_settled(ctx, monkeypatch):
    rm = ctx.robots["left"]
    q_end = rm.q_home + np.array([0.4, 0.1, 0.0, 0.2, 0.0, -0.1, 0.3])
    res = _solve(ctx, [_transit(rm, rm.q_home, q_end)], monkeypatch, nlp_allowed=True,
                 split={0: 1})
    assert res.ok



def test_lifted_waypoints_lie_on_the_polyline_with_bounded_steps():
    """``motion._on_polyline``: n - 1 interior points on the corners' polyline, every step
    (max-norm) at most the polyline's max-norm length over n."""
    rng = np.random.default_rng(4)
    Q = np.cumsum(rng.normal(0, 0.3, (4, 7)), axis=0)
    total = float(np.sum(np.max(np.abs(np.diff(Q, axis=0)), axis=1)))
    for n in (3, 7, 12):
        inner = motion._on_polyline(Q, n)
        assert len(inner) == n - 1
        path = np.vstack([Q[0], *inner, Q[-1]])
        assert np.max(np.abs(np.diff(path, axis=0))) <= total / n + 1e-12
        for q in inner:  # on one of the polyline's segments
            d = []
            for a, b in zip(Q[:-1], Q[1:], strict=True):
                t = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
                d.append(np.linalg.norm(a + t * (b - a) - q))
            assert min(d) < 1e-12


def test_vise_cutting_transits_are_lifted_instead_of_solved(monkeypatch):
    """The vise cutting plan (seed 0): three transits / transfers sweep the hand or the
    blocker through what it just released or lifted out of the vise; lifted 8 or 15 cm
    (``motion._lifted``) every one is settled, so no motion NLP is built, and the plan
    passes the independent checker. A lifted motion's TCP rises above both its ends."""
    import domains.cutting as cutting
    from tests.checking import assert_executable

    built = []
    orig = motion.compile_nlp
    monkeypatch.setattr(motion, "compile_nlp",
                        lambda ws, **kw: built.append(1) or orig(ws, **kw))
    plan = planner.solve(cutting.problem("vise", seed=0), seed=0, max_depth=cutting.MAX_DEPTH)
    assert plan.solved and not built
    assert_executable(plan)
    rm = planner.load_panda("left", cutting.problem("vise", seed=0).scene.robots[0].X_W_base)
    rises = []
    for m in plan.to_json()["motions"]:
        if m["phase"] not in ("transit", "transfer"):
            continue
        z = [_tcp(rm, qi).translation[2] for qi in np.array(m["q"])]
        rises.append(max(z) - max(z[0], z[-1]))
    assert max(rises) >= 0.08 - 1e-3


def test_the_numeric_check_is_the_motion_nlp_at_its_warm_start(monkeypatch):
    """``motion._numeric_check`` (numbers, one Pinocchio FK per point) against the motion
    NLP itself: every motion of the vise cutting plan (seed 1) and the bottle's (one arm,
    seed 0), built as variables (``_build_motions``) and evaluated at the same waypoints:
    settled exactly when every term, bound and distance pair of that NLP holds there, with
    the same least clearance beyond the margin."""
    import casadi as ca

    import domains.cutting as cutting
    from lgp_force.nlp.solver import PairScreen, TermKind, smooth_margins

    seen = []
    orig = motion.solve_motions

    def capture(problem, robots, kin, specs, **kw):
        seen.append((problem, robots, kin, specs))
        return orig(problem, robots, kin, specs, **kw)

    monkeypatch.setattr(assembly, "solve_motions", capture)
    firsts = []  # each plan's first motion solve (a repaired plan makes more)
    for problem, kw in [(cutting.problem("vise", seed=1), {"max_depth": cutting.MAX_DEPTH}),
                        (bottle.problem("fixturing", without=("second_arm",), seed=0), {})]:
        seen.clear()
        assert planner.solve(problem, seed=0, **kw).solved
        firsts.append(seen[0])
    settled_any = unsettled_any = False
    for problem, robots, kin, specs in firsts:
        starts = {m: motion._straight_start(robots[s.robot], s, motion.segment_count(s))
                  for m, s in enumerate(specs)}
        ws, spans = motion._build_motions(problem, robots, kin, specs, {}, np.inf,
                                          starts=starts)
        x0 = np.concatenate(ws.x0)
        X = ca.vertcat(*ws.x)
        gv, sv = (np.array(v).ravel() for v in ca.Function(
            "t", [X], [ca.vertcat(*ws.g), ca.vertcat(*ws.g_scale)])(x0))
        screen = PairScreen(ws)
        bad = {k for _, _, _, k in screen.violated(x0, tol=0.0)}
        for t, m in smooth_margins(ws.terms, gv, sv):
            if np.min(m) < (-1e-9 if t.kind is TermKind.EQ else 0.0):
                bad.add(t.keyframe)
        lbx, ubx = np.concatenate(ws.lbx), np.concatenate(ws.ubx)
        for m in spans:
            r = slice(*_rows(ws, spans[m]))
            if np.any(x0[r] < lbx[r]) or np.any(x0[r] > ubx[r]):
                bad.add(m)
        d = screen.distances(x0, motion.ACTIVE_DISTANCE) - screen.margins
        for m, spec in enumerate(specs):
            got = motion._numeric_check(problem, robots, kin, spec, starts[m])
            assert (got is not None) == (m not in bad), m
            if got is not None:
                settled_any = True
                mine = np.array([k == m for _, _, _, k in screen.pairs])
                assert got == pytest.approx(float(np.min(d[mine], initial=np.inf)), abs=1e-12)
            else:
                unsettled_any = True
    assert settled_any and unsettled_any


def _rows(ws, span):
    """The rows of x of a motion's variables."""
    off = np.cumsum([0] + [v.numel() for v in ws.x])
    return int(off[span.x[0]]), int(off[span.x[1]])
