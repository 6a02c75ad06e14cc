"""The search's restarts (``lgp_force.planners.lgp``): each restart starts somewhere new, and a
skeleton whose keyframes failed every first-pass restart gets a second pass when nothing
else was found."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import domains.bottle as bottle
import domains.cutting as cutting
import domains.nut as nut
import lgp_force.planners.lgp as planner
from lgp_force.model.plan import Status
from lgp_force.planners import bands, keyframes, stage
from skeletons import SkeletonTree
from tests.checking import assert_executable


def _two_arm_cut_skeleton(problem):
    """The two-arm board's plan skeleton: the left arm holds, the right one cuts."""
    wanted = ("hold(left, cucumber, board)", "pick_knife(right, knife, side)",
              "press(right, knife, cucumber, left)", "slice(right, knife, cucumber, left)")
    tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem, max_depth=4)
    return next(s for s in tree.iter_skeletons()
                if tuple(stage.action_str(a) for a in s) == wanted)


def _failing_phase(starts: list):
    """A phase solve that records its start and fails (its NLP a placeholder: None would
    say the time limit came first)."""

    def failing_phase(comp, x0, p, deadline, *args, **kwargs):
        starts.append(np.array(x0, copy=True))
        return keyframes.PhaseResult(x0, {"return_status": "test", "iter_count": 0}, object(),
                                   False, "failed by the test", [], 0, 0)

    return failing_phase


def test_restarts_start_from_distinct_seeds(monkeypatch):
    """Two-arm cutting, seed 8: the skeleton's random seed choices (which side of the
    handle, which way round) drew the same start for restarts 0-2 before starts were made
    distinct. Every phase-1 solve is replaced by a failure, so all restarts run."""
    problem = cutting.problem("board-two-arm", seed=8)
    skel = _two_arm_cut_skeleton(problem)
    starts = []
    failing_phase = _failing_phase(starts)

    monkeypatch.setattr(keyframes, "_solve_phase", failing_phase)
    monkeypatch.setattr(keyframes._Compiled, "get", lambda self, active, deadline: None)
    ctx = stage.make_context(problem, False)
    kf = keyframes.solve_keyframes(ctx, skel, seed=8)
    assert not kf.ok
    ik = starts[:keyframes.RESTARTS]  # the last one is the kinematic start (restart 0's seed)
    assert len(ik) == keyframes.RESTARTS
    for i in range(len(ik)):
        for j in range(i):
            assert np.max(np.abs(ik[i] - ik[j])) > 1e-6, (i, j)


def test_a_restart_starts_from_its_cleanest_draw(monkeypatch):
    """Two-arm cutting, seed 0: restart 0's first draws reach the knife through the hand
    that holds the vegetable. A restart scores up to ``SCORED_DRAWS`` distinct draws
    (IK error left plus the depth of every pair below its margin, recomputed here from the
    screen's distances) and starts from the lowest; a clean draw (score at most
    ``CLEAN_START``) ends the drawing. Every phase-1 solve is replaced by a failure, so
    all restarts run."""
    problem = cutting.problem("board-two-arm", seed=0)
    skel = _two_arm_cut_skeleton(problem)
    scored, starts = [], []
    orig = keyframes._start_score

    def score(comp, x0, ik_error):
        s = orig(comp, x0, ik_error)
        d = comp.screen.distances(x0, 1.0)
        depth = float(np.sum(np.clip(comp.screen.margins - d, 0.0, None)))
        assert s == pytest.approx(ik_error + depth, abs=1e-9)
        scored.append((len(starts), s, np.array(x0, copy=True)))
        return s

    failing_phase = _failing_phase(starts)

    monkeypatch.setattr(keyframes, "_start_score", score)
    monkeypatch.setattr(keyframes, "_solve_phase", failing_phase)
    monkeypatch.setattr(keyframes._Compiled, "get", lambda self, active, deadline: None)
    kf = keyframes.solve_keyframes(stage.make_context(problem, False), skel, seed=0)
    assert not kf.ok
    for r in range(keyframes.RESTARTS):
        draws = [(s, x) for i, s, x in scored if i == r]
        assert 1 <= len(draws) <= keyframes.SCORED_DRAWS
        best = min(draws, key=lambda sx: sx[0])
        np.testing.assert_array_equal(starts[r], best[1])
        # drawing stops at the first clean draw, else after SCORED_DRAWS of them
        assert draws[-1][0] <= keyframes.CLEAN_START or len(draws) == keyframes.SCORED_DRAWS
        assert all(s > keyframes.CLEAN_START for s, _ in draws[:-1])
    assert scored[0][1] > 0.1  # restart 0's first draw is far from clean


def test_a_second_pass_solves_a_skeleton_whose_first_restarts_failed(monkeypatch):
    """Every first-pass keyframe solve is made to fail: nothing is found in the tree, so the
    second pass retries the failed skeletons with restarts 4 on, shortest first, and the
    plan it finds replaces the first pass's failure in ``tried``."""
    calls = []
    orig = keyframes.solve_keyframes

    def first_pass_fails(ctx, skel, **kw):
        calls.append((tuple(stage.action_str(a) for a in skel), kw.get("first", 0)))
        kf = orig(ctx, skel, **kw)
        return replace(kf, ok=False, reason="failed by the test") if kw.get("first", 0) == 0 \
            else kf

    monkeypatch.setattr(planner, "solve_keyframes", first_pass_fails)
    plan = planner.solve(bottle.problem("fixturing", seed=0), seed=0, max_depth=2)
    assert plan.status is Status.SOLVED
    firsts = [s for s, f in calls if f == 0]
    seconds = [(s, f) for s, f in calls if f > 0]
    assert seconds and all(f == keyframes.RESTARTS for _, f in seconds)
    assert seconds[-1][0] == plan.strategy
    # the second pass visits the failed skeletons in the first pass's order
    assert [s for s, _ in seconds] == firsts[:len(seconds)]
    assert not any(t.strategy == plan.strategy and t.status is Status.INFEASIBLE
                   for t in plan.tried)
    assert_executable(plan)


def test_band_ends_verified_through_phase_1_as_by_the_full_nlp(monkeypatch):
    """The press band of a board cut, verified with phase 1's NLP and IK approach poses
    (``_band_end_by_phase1``), is the band the plan's own NLP re-solved verifies."""
    import domains.cutting as cutting

    def press_band(plan):
        act = next(a for a in plan.to_json()["actions"] if a["name"] == "press")
        return act["band"]["verified"]

    problem = cutting.problem("board", seed=0)
    fast = planner.solve(problem, seed=0, max_depth=cutting.MAX_DEPTH)
    calls = []
    orig = bands._band_end_by_phase1

    def counted(*args, **kwargs):
        calls.append(orig(*args, **kwargs))
        return calls[-1]

    monkeypatch.setattr(bands, "_band_end_by_phase1", counted)
    # the bands are verified when the plan is first read (``Plan.pending``)
    press_band(planner.solve(problem, seed=0, max_depth=cutting.MAX_DEPTH))
    assert calls and any(calls)  # the phase-1 path verified at least one end
    monkeypatch.setattr(bands, "_band_end_by_phase1", lambda *a, **k: False)
    full = planner.solve(problem, seed=0, max_depth=cutting.MAX_DEPTH)
    assert press_band(fast) is not None and press_band(fast) == press_band(full)


@pytest.mark.parametrize("problem", [
    cutting.problem("vise", seed=3), cutting.problem("board-two-arm", seed=1),
    bottle.problem("push-twist", seed=0), nut.problem("fixturing", seed=2)],
    ids=["cutting-vise", "cutting-two-arm", "bottle-push-twist", "nut"])
def test_a_new_draw_replays_the_seed_steps_a_build_would_take(problem):
    """A restart's later draws do not walk the skeleton again: ``reseed`` replays the
    build's seed steps (picks, places, grasps, patches, tools) with the new random
    stream. Over the first skeletons of each tree: the same IK targets as a whole new
    build with that stream, and the stream left in the same state."""
    from lgp_force.nlp.solver import NLPWorkspace
    from lgp_force.translate.translator import KeyframeTranslator

    ctx = stage.make_context(problem, False)
    tr = KeyframeTranslator(problem, ctx.robots, ctx.kin)
    tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem,
                        max_depth=cutting.MAX_DEPTH if problem.domain == "cutting" else 4)
    checked = 0
    for skel in tree.iter_skeletons():
        try:
            records = tr.build(skel, NLPWorkspace(), np.random.default_rng([0, 0]),
                               approach=False)
        except ValueError:  # a skeleton the planner skips
            continue
        for draw in (1, 2):
            rng_a, rng_b = (np.random.default_rng([0, 0, draw]) for _ in range(2))
            full = tr.build(skel, NLPWorkspace(), rng_a, approach=False)
            again = tr.reseed(records, rng_b)
            for a, b in zip(full, again, strict=True):
                assert a.seeds.keys() == b.seeds.keys()
                for robot in a.seeds:
                    for Xa, Xb in zip(a.seeds[robot], b.seeds[robot], strict=True):
                        np.testing.assert_allclose(Xa.homogeneous, Xb.homogeneous, atol=1e-12)
            assert rng_a.uniform() == rng_b.uniform()
        checked += 1
        if checked == 12:
            break
    assert checked == 12


def test_an_infeasible_exertion_chain_prunes_every_fixture_without_a_build(monkeypatch):
    """The exertion chain is built on the task's nominal frame whatever the fixture, so
    once it alone is certified infeasible (the top grasp on the knife pivots under the
    hard cut's press) the action is pruned for every other fixture from that result
    (``check_action(exertion=)``): the same result as a full check, and no build."""
    import lgp_force.physics.relaxation as relaxation

    problem = cutting.problem("vise", seed=0)
    calls = []
    orig = stage.check_action

    def record(*args, **kwargs):
        calls.append((args, kwargs))
        return orig(*args, **kwargs)

    monkeypatch.setattr(stage, "check_action", record)
    assert planner.solve(problem, seed=0, max_depth=cutting.MAX_DEPTH).solved
    cache: dict = {}
    pivots = []
    for args, kwargs in calls:
        kw = dict(kwargs, exertion=None)
        fresh = orig(*args, **kw)
        built = []
        init = relaxation._Chains.__init__

        def counting(self, *a, init=init, built=built, **k):
            built.append(1)
            init(self, *a, **k)

        monkeypatch.setattr(relaxation._Chains, "__init__", counting)
        got = orig(*args, **dict(kwargs, exertion=cache))
        monkeypatch.setattr(relaxation._Chains, "__init__", init)
        assert (got.feasible, got.proven, got.reason) == \
            (fresh.feasible, fresh.proven, fresh.reason)
        if not got.feasible and "pivot torque" in got.reason:
            pivots.append(bool(built))
    # the top grasp's press is pruned for table, tray and vise: built once, then cached
    assert pivots.count(True) == 1 and pivots.count(False) >= 2, pivots
