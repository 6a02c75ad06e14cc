"""Keyframe templates (``keyframes.KeyframeTemplate``) and the long-lived ``Planner``.

A template is the keyframe NLP of one skeleton built with the movables' start poses as
parameters: for every problem of its family it must be the very NLP a build with those
poses as constants gives (rows, distances, Jacobian), and a ``Planner`` reusing it must
return the plan a fresh solve returns.
"""

import casadi as ca
import numpy as np
import pytest

import domains.bottle as bottle
import domains.cutting as cutting
import lgp_force
from lgp_force.model.problem import family_key
from lgp_force.nlp.buffered import BufferedFunction
from lgp_force.nlp.solver import NLPWorkspace, PairScreen, compile_nlp, source_poses
from lgp_force.physics.relaxation import param_values
from lgp_force.planners import lgp as planner
from lgp_force.planners import stage
from lgp_force.translate.translator import KeyframeTranslator
from tests.checking import assert_executable


def _skeleton(problem, n_actions):
    ctx = stage.make_context(problem, False)
    tree = planner.SkeletonTree(problem.symbolic_domain, problem.symbolic_problem,
                                max_depth=4)
    return ctx, next(s for s in tree.iter_skeletons() if len(s) == n_actions)


def test_family_key_ignores_start_poses_only():
    k0 = family_key(bottle.problem("fixturing", seed=0))
    assert k0 == family_key(bottle.problem("fixturing", seed=7))  # another start pose
    assert k0 != family_key(bottle.problem("fixturing", seed=0, without=("second_arm",)))
    assert k0 != family_key(bottle.problem("fixturing", seed=0,
                                           overrides={"friction.bottle.table": 0.2}))
    assert k0 != family_key(bottle.problem("fixturing", seed=0,
                                           overrides={"mass.bottle": 0.31}))
    # distractor boxes are world bodies at seeded spots: another seed, another family
    assert family_key(bottle.problem("fixturing", seed=0, distractors=2)) != \
        family_key(bottle.problem("fixturing", seed=1, distractors=2))


@pytest.mark.parametrize("seed", [3, 11])
def test_template_is_the_constant_build_at_every_start_pose(seed):
    """The parametric phase-1 NLP of the two-arm bottle, built for seed 0 and evaluated
    with seed ``seed``'s start pose, equals the NLP built for seed ``seed`` with its pose
    as constants: every smooth row, every candidate distance pair and the rows' Jacobian,
    at random points."""
    template_problem = bottle.problem("fixturing", seed=0)
    problem = bottle.problem("fixturing", seed=seed)
    ctx, skel = _skeleton(template_problem, 2)
    rng = np.random.default_rng(0)
    ws_t = NLPWorkspace()
    KeyframeTranslator(template_problem, ctx.robots, ctx.kin, parametric=True).build(
        skel, ws_t, rng, approach=False)
    ws_c = NLPWorkspace()
    KeyframeTranslator(problem, ctx.robots, ctx.kin).build(skel, ws_c, rng, approach=False)
    assert ws_t.x_names == ws_c.x_names
    assert [t.name for t in ws_t.terms] == [t.name for t in ws_c.terms]
    nlp_t, nlp_c = compile_nlp(ws_t), compile_nlp(ws_c)
    p_t, p_c = param_values(problem, ws_t), param_values(problem, ws_c)
    assert p_t.size == p_c.size + 12 * len(problem.scene.movables)
    screen_t, screen_c = PairScreen(ws_t, p=p_t), PairScreen(ws_c, p=p_c)
    assert [p[:2] for p in screen_t.pairs] == [p[:2] for p in screen_c.pairs]
    x_sx = ca.vertcat(*ws_t.x)
    jac_t = ca.Function("j", [x_sx, ca.vertcat(*ws_t.p)], [ca.jacobian(ca.vertcat(*ws_t.g),
                                                                       x_sx)])
    x_sc = ca.vertcat(*ws_c.x)
    jac_c = ca.Function("j", [x_sc, ca.vertcat(*ws_c.p)], [ca.jacobian(ca.vertcat(*ws_c.g),
                                                                       x_sc)])
    x0 = np.concatenate(ws_c.x0)
    for _ in range(3):
        x = x0 + rng.uniform(-0.3, 0.3, x0.size)
        np.testing.assert_allclose(np.array(nlp_t.eval_g(x, p_t)[0]),
                                   np.array(nlp_c.eval_g(x, p_c)[0]), atol=1e-10)
        np.testing.assert_allclose(np.array(jac_t(x, p_t)), np.array(jac_c(x, p_c)),
                                   atol=1e-9)
        np.testing.assert_allclose(screen_t.distances(x, 10.0), screen_c.distances(x, 10.0),
                                   atol=1e-9)


def test_a_warm_planner_returns_the_fresh_plan():
    """A ``Planner`` that solved other seeds of the family (its templates, relaxation
    results and solvers built) returns for a seed the plan a fresh solve returns, number
    for number."""
    kept = lgp_force.Planner()
    kept.solve(cutting.problem("board", seed=5), seed=5, max_depth=cutting.MAX_DEPTH)
    warm = kept.solve(cutting.problem("board", seed=2), seed=2, max_depth=cutting.MAX_DEPTH)
    fresh = lgp_force.solve(cutting.problem("board", seed=2), seed=2,
                            max_depth=cutting.MAX_DEPTH)
    a, b = warm.to_json(), fresh.to_json()
    assert a["strategy"] == b["strategy"]
    for ka, kb in zip(a["actions"], b["actions"], strict=True):
        for r in ka["keyframe"]["q"]:
            np.testing.assert_allclose(ka["keyframe"]["q"][r], kb["keyframe"]["q"][r],
                                       atol=1e-9)
        assert ka.get("band") == kb.get("band")
    for ma, mb in zip(a["motions"], b["motions"], strict=True):
        np.testing.assert_allclose(ma["q"], mb["q"], atol=1e-9)
    assert_executable(warm)
    # one family, one template per skeleton tried, built once
    fam, = kept._families.values()
    assert len(fam.templates) == 1


def test_bands_are_verified_when_the_plan_is_read():
    """A plan's feasible bands are pending work (``Plan.pending``): the solve does not run
    it, the first read of ``data`` does, once."""
    plan = lgp_force.solve(bottle.problem("push-twist", seed=0), seed=0)
    assert plan.pending and "bands_s" not in plan.timing
    band = next(a["band"] for a in plan.data["actions"] if a.get("band"))
    assert not plan.pending and plan.timing["bands_s"] > 0.0
    assert band["verified"] is not None
    lo, hi = band["verified"]
    assert band["statics"][0] <= lo <= hi <= band["statics"][1]
    assert plan.to_json()["actions"][0]["band"] == band


def test_buffered_function_equals_the_function_call():
    """``BufferedFunction``: the numbers of a DM call, sparse outputs as nonzeros or (with
    ``dense``) filled in."""
    x, p = ca.SX.sym("x", 4), ca.SX.sym("p", 2)
    sparse = ca.vertcat(x[0] * p[0], ca.SX(1, 1), ca.sin(x[3]))  # a structural zero
    f = ca.Function("f", [x, p], [sparse, ca.jacobian(sparse, x)])
    rng = np.random.default_rng(1)
    dense = BufferedFunction(f, dense=True)
    nz = BufferedFunction(f)
    for _ in range(3):
        xv, pv = rng.normal(size=4), rng.normal(size=2)
        ref = [np.array(ca.densify(v)) for v in f(xv, pv)]
        out = dense(xv, pv)
        np.testing.assert_allclose(out[0], ref[0].ravel(order="F"))
        np.testing.assert_allclose(out[1], ref[1].ravel(order="F"))
        assert nz(xv, pv)[0].size == f.nnz_out(0) == 2


def test_source_poses_take_the_parameters():
    """A template's collision sources at a start pose that is a parameter: the pose
    Function's value at the problem's parameters is the movable's start pose."""
    problem = bottle.problem("fixturing", seed=4)
    ctx, skel = _skeleton(problem, 2)
    ws = NLPWorkspace()
    KeyframeTranslator(problem, ctx.robots, ctx.kin, parametric=True).build(
        skel, ws, np.random.default_rng(0), approach=False)
    fn, _ = source_poses(ws)
    poses = np.array(fn(np.concatenate(ws.x0), param_values(problem, ws))).ravel()
    i = list(ws.source_exprs).index("k0/bottle")
    X = problem.scene.movable("bottle").X_W_init
    np.testing.assert_allclose(poses[12 * i:12 * i + 3], X.translation, atol=1e-12)
    np.testing.assert_allclose(poses[12 * i + 3:12 * i + 12].reshape(3, 3, order="F"),
                               X.rotation, atol=1e-12)
