"""Tests of lgp_force.nlp.collision: coal distances, witness-point Jacobians, the CasADi Callback.

References: ``pin.computeDistances`` (one robot + world-fixed bodies), coal directly on
``pin.framesForwardKinematics`` poses (pairs spanning two Pinocchio models), central
finite differences of the numeric distances w.r.t. q (Jacobian), IPOPT with exact
Hessians (Callback in an NLP). Run with ``-s`` to see the iteration count and timings.
"""

from __future__ import annotations

import time

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
import pytest

from lgp_force.model.geometry import Shape
from lgp_force.model.robot import load_panda
from lgp_force.nlp.collision import (
    POSE_SIZE,
    CollisionObject,
    DecisionDistanceCallback,
    DistanceCallback,
    DistanceModel,
    capsule_distances,
    cross_pairs,
    numeric_pose_vector,
    pose_to_vector,
    pose_vector,
    pose_vector_function,
    robot_body_pairs,
    robot_geometries,
    robot_robot_pairs,
    robot_sources,
    se3_to_vector,
    self_collision_pairs,
    symbolic_pose_vector,
)
from lgp_force.nlp.kinematics import SymbolicKinematics


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


# ------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def arms():
    left = load_panda("left", pin.SE3(np.eye(3), np.array([0.0, 0.35, 0.0])))
    right = load_panda("right", pin.SE3(_rz(0.4), np.array([0.0, -0.35, 0.0])))
    return left, right


@pytest.fixture(scope="module")
def kins(arms):
    return tuple(SymbolicKinematics(r) for r in arms)


def _table() -> CollisionObject:
    return CollisionObject(
        "table", Shape("box", (1.2, 1.6, 0.05)), None,
        pin.SE3(np.eye(3), np.array([0.55, 0.0, -0.03])),
    )


def _obstacles() -> list[CollisionObject]:
    """A world-fixed box and a tilted cylinder within reach of both arms."""
    return [
        CollisionObject(
            "crate", Shape("box", (0.2, 0.3, 0.25)), None,
            pin.SE3(_rz(0.3), np.array([0.5, 0.05, 0.45])),
        ),
        CollisionObject(
            "can", Shape("cylinder", (0.08, 0.3)), None,
            pin.SE3(_rx(0.5), np.array([0.45, -0.35, 0.35])),
        ),
    ]


def _movable_box() -> CollisionObject:
    """A box moving with source "obj" (its pose comes from NLP variables)."""
    return CollisionObject("obj_box", Shape("box", (0.08, 0.12, 0.1)), "obj",
                           pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.05])))


def _random_q(robot, rng, n):
    lo, hi = robot.q_lower, robot.q_upper
    return lo + (hi - lo) * rng.random((n, robot.nq))


def _is_capsule(g: coal.CollisionGeometry) -> bool:
    return isinstance(g, coal.Capsule | coal.Sphere)


# ---------------------------------------------------------------- pose vector layout
def test_pose_vector_layout_matches_pinocchio(arms, kins):
    left, _ = arms
    kin = kins[0]
    rng = np.random.default_rng(0)
    f = pose_vector_function(kin, left)
    srcs = robot_sources(left)
    assert f.size1_out(0) == POSE_SIZE * len(srcs)
    assert all(s.startswith("left/") for s in srcs) and "left/panda_link0" not in srcs
    for q in _random_q(left, rng, 3):
        ref = numeric_pose_vector(left, q)
        np.testing.assert_allclose(np.array(f(q)).ravel(), ref, atol=1e-12)
        np.testing.assert_allclose(np.array(pose_vector(kin, left, ca.DM(q))).ravel(), ref,
                                   atol=1e-12)
    X = pin.SE3(_rz(0.7), np.array([1.0, 2.0, 3.0]))
    v = se3_to_vector(X)
    np.testing.assert_array_equal(v[3:].reshape(3, 3, order="F"), X.rotation)
    np.testing.assert_array_equal(
        np.array(ca.DM(symbolic_pose_vector(ca.DM(X.translation), ca.DM(X.rotation)))).ravel(), v
    )
    np.testing.assert_array_equal(pose_to_vector(X.translation, X.rotation), v)


# ----------------------------------------------------------------- distance values
def _pin_body_geometry_model(robot, bodies):
    gm = robot.geometry_model()
    for b in bodies:
        gm.addGeometryObject(pin.GeometryObject(b.name, 0, 0, b.X_SG, b.coal_geometry()))
    return gm


def test_distances_match_pinocchio_compute_distances(arms):
    """Robot capsules vs world-fixed box/cylinder, and self pairs, vs pin.computeDistances."""
    rng = np.random.default_rng(1)
    bodies = _obstacles() + [_table()]
    for robot in arms:
        pairs = robot_body_pairs(robot, bodies) + self_collision_pairs(robot)
        model = DistanceModel(list(robot_geometries(robot)) + bodies, pairs)
        gm = _pin_body_geometry_model(robot, bodies)
        for a, b in pairs:
            gm.addCollisionPair(pin.CollisionPair(gm.getGeometryId(a), gm.getGeometryId(b)))
        gd = pin.GeometryData(gm)
        for req in gd.distanceRequests:  # same coal tolerances as the model's requests
            req.gjk_tolerance = model.gjk_tolerance
            req.epa_tolerance = model.epa_tolerance
        data = robot.model.createData()
        curved = np.array(["can" in (a, b) for a, b in pairs])
        n_neg, err = 0, 0.0
        for q in _random_q(robot, rng, 25):
            pin.computeDistances(robot.model, data, gm, gd, q)
            ref = np.array([r.min_distance for r in gd.distanceResults])
            ref_n = np.array([r.normal for r in gd.distanceResults])
            w = model.distances_and_witnesses(numeric_pose_vector(robot, q))
            np.testing.assert_allclose(w.d, ref, atol=1e-9, rtol=0)
            # GJK on the curved cylinder: the witness direction converges like sqrt(gap)
            np.testing.assert_allclose(w.n[~curved], ref_n[~curved], atol=1e-8)
            np.testing.assert_allclose(w.n[curved], ref_n[curved], atol=1e-4)
            err = max(err, float(np.abs(w.d - ref).max()))
            np.testing.assert_allclose(np.einsum("ki,ki->k", w.n, w.p2 - w.p1), w.d, atol=1e-9)
            np.testing.assert_allclose(np.linalg.norm(w.n, axis=1), 1.0, atol=1e-9)
            n_neg += int((ref < 0).sum())
        assert n_neg > 0  # penetrating (signed) distances were compared too
        print(f"\n[collision] {robot.name}: {len(pairs)} pairs x 25 q vs pin.computeDistances, "
              f"max |d - d_pin| = {err:.1e} m ({n_neg} penetrating)")


def test_robot_robot_distances_match_coal(arms):
    """Pairs spanning the two Pinocchio models: coal on framesForwardKinematics poses."""
    left, right = arms
    rng = np.random.default_rng(2)
    pairs = robot_robot_pairs(left, right)
    assert len(pairs) == 13 * 13 - 1  # all but world-fixed link0 vs world-fixed link0
    model = DistanceModel(robot_geometries(left) + robot_geometries(right), pairs)
    caps = {c.name: (r, c) for r in arms for c in r.capsules}
    datas = {r.name: r.model.createData() for r in arms}
    for ql, qr in zip(_random_q(left, rng, 15), _random_q(right, rng, 15), strict=True):
        for r, q in ((left, ql), (right, qr)):
            pin.framesForwardKinematics(r.model, datas[r.name], q)
        poses = np.concatenate([numeric_pose_vector(left, ql), numeric_pose_vector(right, qr)])
        w = model.distances_and_witnesses(poses)
        for k, (a, b) in enumerate(pairs):
            T = []
            for n in (a, b):
                r, c = caps[n]
                X = datas[r.name].oMf[r.frame_id(c.frame)] * c.X_FC
                T.append(coal.Transform3s(X.rotation, X.translation))
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            req.enable_signed_distance = True
            ref = coal.distance(caps[a][1].coal_geometry(), T[0], caps[b][1].coal_geometry(),
                                T[1], req, res)
            assert w.d[k] == pytest.approx(ref, abs=1e-9)
            if abs(ref) > 1e-3:
                np.testing.assert_allclose(w.p1[k], res.getNearestPoint1(), atol=1e-6)
                np.testing.assert_allclose(w.p2[k], res.getNearestPoint2(), atol=1e-6)
            np.testing.assert_allclose(w.n[k], res.normal, atol=1e-6)


def test_pair_helpers_and_validation(arms):
    left, right = arms
    table = _table()
    geoms = robot_geometries(left)
    pairs = robot_body_pairs(left, [table], allowed={"left/panda_hand_10",
                                                    ("table", "left/panda_leftfinger_11")})
    names = {a for a, _ in pairs}
    assert "left/panda_link0_0" not in names  # world-fixed vs world-fixed
    assert "left/panda_hand_10" not in names and "left/panda_leftfinger_11" not in names
    assert "left/panda_rightfinger_12" in names
    assert len(pairs) == 13 - 3
    self_pairs = self_collision_pairs(left)
    by_name = {g.name: g for g in geoms}
    for a, b in self_pairs:
        assert by_name[a].source != by_name[b].source
    assert ("left/panda_link1_1", "left/panda_link2_2") not in self_pairs
    assert ("left/panda_link1_1", "left/panda_link4_4") in self_pairs
    with pytest.raises(ValueError):
        robot_robot_pairs(left, left)
    with pytest.raises(ValueError):
        DistanceModel(list(geoms) + [table], [("left/panda_link0_0", "table")])
    with pytest.raises(ValueError):
        DistanceModel(geoms, [("left/panda_link7_8", "left/panda_link7_9")])
    with pytest.raises(KeyError):
        DistanceModel(geoms, [("left/panda_link7_8", "nope")])
    obj = _movable_box()
    assert cross_pairs([obj], [table]) == [("obj_box", "table")]


# -------------------------------------------------------------------- the scene
def _scene(arms):
    """Two arms vs table, each other, world-fixed obstacles and one movable box."""
    left, right = arms
    bodies = [_table()] + _obstacles() + [_movable_box()]
    geoms = list(robot_geometries(left)) + list(robot_geometries(right)) + bodies
    pairs = (robot_body_pairs(left, bodies) + robot_body_pairs(right, bodies)
             + robot_robot_pairs(left, right))
    sources = robot_sources(left) + robot_sources(right) + ("obj",)
    return DistanceModel(geoms, pairs, sources), bodies


def _obj_pose_sx(o):
    """Movable box pose from (x, y, yaw): on the table, rotated about z."""
    c, s = ca.cos(o[2]), ca.sin(o[2])
    R = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    return symbolic_pose_vector(ca.vertcat(o[0], o[1], 0.0), R)


def _obj_pose_np(o):
    return pose_to_vector(np.array([o[0], o[1], 0.0]), _rz(o[2]))


def _scene_function(arms, kins, model, cb):
    left, right = arms
    ql, qr, o = ca.MX.sym("ql", 7), ca.MX.sym("qr", 7), ca.MX.sym("o", 3)
    poses = ca.vertcat(pose_vector(kins[0], left, ql), pose_vector(kins[1], right, qr),
                       _obj_pose_sx(o))
    v = ca.vertcat(ql, qr, o)
    d = cb(poses)
    return ca.Function("dist_q", [v], [d, ca.jacobian(d, v)], ["v"], ["d", "J"])


def _numeric_distances(arms, model, v):
    left, right = arms
    poses = np.concatenate([numeric_pose_vector(left, v[:7]), numeric_pose_vector(right, v[7:14]),
                            _obj_pose_np(v[14:])])
    return model.distances(poses)


def _random_v(arms, rng):
    left, right = arms
    o = np.array([0.5, 0.0, 0.0]) + np.array([0.15, 0.3, np.pi]) * (2 * rng.random(3) - 1)
    return np.concatenate([_random_q(left, rng, 1)[0], _random_q(right, rng, 1)[0], o])


# -------------------------------------------------------------------- jacobians
def test_callback_jacobian_matches_finite_differences(arms, kins):
    """dd/dq through the SX FK and the witness-point Jacobian callback vs central FD of the
    numeric (Pinocchio FK + coal) distances. Compared rows: capsule-capsule and
    capsule-box pairs with d > 1 cm whose FD with h = 1e-6 and h = 1e-5 agree (rejects
    near-degenerate witness jumps, e.g. near-parallel segments)."""
    model, _ = _scene(arms)
    cb = DistanceCallback(model)
    F = _scene_function(arms, kins, model, cb)
    geom = {g.name: g.coal_geometry() for g in model.geometries}
    smooth = np.array([
        _is_capsule(geom[a]) and (_is_capsule(geom[b]) or isinstance(geom[b], coal.Box))
        for a, b in model.pairs
    ])
    rng = np.random.default_rng(3)
    n_checked = n_rejected = 0
    worst = 0.0
    for _ in range(6):
        v = _random_v(arms, rng)
        d, J = F(v)
        d, J = np.array(d).ravel(), np.array(J)
        np.testing.assert_allclose(d, _numeric_distances(arms, model, v), atol=1e-9)
        rows = np.flatnonzero(smooth & (d > 0.01))
        fd = {}
        for h in (1e-6, 1e-5):
            G = np.zeros((model.npairs, v.size))
            for j in range(v.size):
                e = np.zeros(v.size)
                e[j] = h
                G[:, j] = (_numeric_distances(arms, model, v + e)
                           - _numeric_distances(arms, model, v - e)) / (2 * h)
            fd[h] = G[rows]
        scale = np.maximum(np.abs(fd[1e-6]).max(axis=1), 1e-2)
        agree = np.abs(fd[1e-6] - fd[1e-5]).max(axis=1) <= 1e-6 * scale
        n_rejected += int((~agree).sum())
        rel = np.abs(J[rows] - fd[1e-6]).max(axis=1) / scale
        worst = max(worst, float(rel[agree].max(initial=0.0)))
        assert np.all(rel[agree] <= 1e-5), (rel[agree].max(), model.pairs[rows[agree][0]])
        n_checked += int(agree.sum())
    print(f"\n[collision] FD check: {n_checked} rows ok (max rel err {worst:.1e}), "
          f"{n_rejected} rejected as degenerate")
    assert n_checked > 0.8 * (n_checked + n_rejected) and n_checked > 300


def test_jacobian_sparsity_and_cache(arms):
    model, _ = _scene(arms)
    cb = DistanceCallback(model)
    Jcb = cb.jacobian()
    sp = Jcb.sparsity_out(0)
    assert sp.size() == (model.npairs, model.npose)
    src = {g.name: g.source for g in model.geometries}
    n_moving = [int(src[a] is not None) + int(src[b] is not None) for a, b in model.pairs]
    assert sp.nnz() == POSE_SIZE * sum(n_moving) < 0.2 * model.npairs * model.npose
    assert Jcb.sparsity_in(1).nnz() == 0  # nominal output not used
    rng = np.random.default_rng(4)
    v = _random_v(arms, rng)
    left, right = arms
    poses = np.concatenate([numeric_pose_vector(left, v[:7]), numeric_pose_vector(right, v[7:14]),
                            _obj_pose_np(v[14:])])
    ws = cb.workspace
    n0 = ws.n_evaluations
    d = np.array(cb(poses)).ravel()
    J = Jcb(poses, ca.DM(model.npairs, 1))
    assert ws.n_evaluations == n0 + 1  # the Jacobian at the same poses re-used coal's results
    np.testing.assert_allclose(d, model.distances(poses), atol=0)
    np.testing.assert_allclose(np.array(J.full()), model.jacobian(poses), atol=0)


def test_jacobian_callback_has_structurally_zero_jacobian(arms):
    model, _ = _scene(arms)
    cb = DistanceCallback(model)
    Jcb = cb.jacobian()
    JJ = Jcb.jacobian()
    assert JJ.n_out() == 2
    for i in range(JJ.n_out()):
        assert JJ.sparsity_out(i).nnz() == 0
    assert JJ.sparsity_out(0).size() == (Jcb.sparsity_out(0).numel(), model.npose)
    assert len(cb.jacobian_callbacks) == 1 and cb.jacobian_callback is cb.jacobian_callbacks[0]
    # the Hessian of sum(d) w.r.t. the poses is structurally zero
    P = ca.MX.sym("P", model.npose)
    H = ca.hessian(ca.sum1(cb(P)), P)[0]
    assert H.sparsity().nnz() == 0


def test_hessian_keeps_fk_curvature(arms, kins):
    """Through q, the Hessian of lam^T d(P(q)) is sum_k (J_d^T lam)_k d2P_k/dq2: the FK
    curvature weighted by the frozen witness-point Jacobian (distance curvature dropped)."""
    left, right = arms
    geoms = list(robot_geometries(left)) + [_table()] + _obstacles()[:1]
    model = DistanceModel(geoms, robot_body_pairs(left, geoms[-2:]), robot_sources(left))
    cb = DistanceCallback(model)
    q = ca.MX.sym("q", 7)
    P_q = pose_vector(kins[0], left, q)
    rng = np.random.default_rng(6)
    lam = rng.random(model.npairs)
    H = ca.Function("H", [q], [ca.hessian(ca.dot(ca.DM(lam), cb(P_q)), q)[0]])
    q0 = _random_q(left, rng, 1)[0]
    w0 = model.jacobian(numeric_pose_vector(left, q0)).T @ lam  # dd/dP^T lam, frozen
    H_ref = ca.Function("H_ref", [q], [ca.hessian(ca.dot(ca.DM(w0), P_q), q)[0]])
    H0 = np.array(H(q0))
    assert np.abs(H0).max() > 1e-3
    np.testing.assert_allclose(H0, np.array(H_ref(q0)), atol=1e-12)


# -------------------------------------------------------------------------- IPOPT
def test_ipopt_exact_hessian_with_distance_callback(arms, kins):
    """min ||q - q_target||^2 s.t. d(hand capsules, box) >= 2 cm, q_target penetrating."""
    left, _ = arms
    kin = kins[0]
    margin = 0.02
    data = left.model.createData()
    pin.framesForwardKinematics(left.model, data, left.q_home)
    p_tcp = data.oMf[left.frame_id(left.ee_frame)].translation
    box = CollisionObject("obstacle", Shape("box", (0.2, 0.2, 0.2)), None,
                          pin.SE3(np.eye(3), p_tcp + np.array([0.03, 0.0, -0.08])))
    hand = [g for g in robot_geometries(left)
            if any(k in g.name for k in ("link6", "link7", "hand", "finger"))]
    model = DistanceModel(list(robot_geometries(left)) + [box],
                          cross_pairs(hand, [box]), robot_sources(left))
    q_target = left.q_home.copy()
    d0 = model.distances(numeric_pose_vector(left, q_target))
    assert d0.min() < 0.0  # the target penetrates the box

    cb = DistanceCallback(model)
    q = ca.MX.sym("q", 7)
    g = cb(pose_vector(kin, left, q))
    nlp = {"x": q, "f": ca.sumsqr(q - q_target), "g": g}
    opts = {"ipopt.hessian_approximation": "exact", "ipopt.print_level": 0, "print_time": 0,
            "ipopt.sb": "yes", "ipopt.tol": 1e-8}
    solver = ca.nlpsol("s", "ipopt", nlp, opts)
    t0 = time.perf_counter()
    sol = solver(x0=q_target, lbx=left.q_lower, ubx=left.q_upper, lbg=margin, ubg=ca.inf)
    elapsed = time.perf_counter() - t0
    stats = solver.stats()
    q_sol = np.array(sol["x"]).ravel()
    d_sol = model.distances(numeric_pose_vector(left, q_sol))
    print(f"\n[collision] IPOPT exact Hessian: {stats['return_status']}, "
          f"{stats['iter_count']} iterations, {elapsed * 1e3:.1f} ms, "
          f"{model.npairs} pairs, min d {d_sol.min() * 100:.3f} cm "
          f"(start {d0.min() * 100:.2f} cm)")
    assert stats["return_status"] == "Solve_Succeeded"
    assert d_sol.min() >= margin - 1e-6
    assert np.all(q_sol >= left.q_lower - 1e-8) and np.all(q_sol <= left.q_upper + 1e-8)
    assert np.linalg.norm(q_sol - q_target) > 1e-3  # it had to move


def _decision_callback(arms, kins, model):
    """The planner's form: distances as a function of the decision vector (ql, qr, o)."""
    left, right = arms
    v = ca.SX.sym("v", 17)
    poses = ca.vertcat(pose_vector(kins[0], left, v[:7]), pose_vector(kins[1], right, v[7:14]),
                       _obj_pose_sx(v[14:]))
    return DecisionDistanceCallback(model, ca.Function("poses", [v], [poses]), 17)


def test_decision_callback_matches_pose_callback_and_is_sparse(arms, kins):
    """x-level callback == pose-level callback composed with FK (values and Jacobian), its
    Jacobian pattern is the structural product, and its second derivative is zero."""
    model, _ = _scene(arms)
    dcb = _decision_callback(arms, kins, model)
    pose_cb = DistanceCallback(model)  # keep a reference: CasADi does not own callbacks
    F = _scene_function(arms, kins, model, pose_cb)
    X = ca.MX.sym("x", 17)
    G = ca.Function("g", [X], [dcb(X), ca.jacobian(dcb(X), X)])
    rng = np.random.default_rng(11)
    for _ in range(4):
        v = _random_v(arms, rng)
        d1, J1 = (np.array(a) for a in F(v))
        d2, J2 = (np.array(a) for a in G(v))
        np.testing.assert_allclose(d2, d1, atol=1e-12)
        np.testing.assert_allclose(J2, J1, atol=1e-9)
    Jsp = G.sparsity_out(1)
    # row k of a left-arm-vs-world pair depends on the 7 left joints only
    assert Jsp.nnz() < 0.6 * Jsp.numel()
    lam = ca.MX.sym("lam", model.npairs)
    H = ca.hessian(ca.dot(lam, dcb(X)), X)[0]
    assert H.sparsity().nnz() == 0


def test_ipopt_converges_with_decision_callback(arms, kins):
    """A keyframe-like NLP: both arms reach over the movable box (cost) while all
    distances stay >= 1 cm; exact Hessians; re-checked with plain coal afterwards."""
    left, right = arms
    bodies = [_table(), _movable_box()]
    geoms = [g for g in list(robot_geometries(left)) + list(robot_geometries(right))
             if "link1" not in g.name and not g.world_fixed] + bodies  # link1 on the table
    arm_geoms = geoms[:-2]
    pairs = [(a.name, b.name) for a in arm_geoms for b in bodies] + [
        (a.name, b.name) for a in arm_geoms for b in arm_geoms
        if a.name.startswith("left") and b.name.startswith("right")]
    sources = robot_sources(left) + robot_sources(right) + ("obj",)
    model = DistanceModel(geoms, pairs, sources)
    dcb = _decision_callback(arms, kins, model)
    X = ca.MX.sym("x", 17)
    p_tcp_l = kins[0].fk(left.ee_frame)(X[:7])[0]
    p_tcp_r = kins[1].fk(right.ee_frame)(X[7:14])[0]
    target = ca.vertcat(X[14], X[15], 0.2)
    side = ca.DM([0.0, 0.12, 0.0])
    f = (ca.sumsqr(p_tcp_l - target - side) + ca.sumsqr(p_tcp_r - target + side)
         + 1e-3 * ca.sumsqr(X))
    solver = ca.nlpsol("s", "ipopt", {"x": X, "f": f, "g": dcb(X)},
                       {"ipopt.hessian_approximation": "exact", "ipopt.print_level": 0,
                        "print_time": 0, "ipopt.sb": "yes"})
    x0 = np.concatenate([left.q_home, right.q_home, [0.5, 0.0, 0.0]])
    lbx = np.concatenate([left.q_lower, right.q_lower, [0.3, -0.3, -np.pi]])
    ubx = np.concatenate([left.q_upper, right.q_upper, [0.7, 0.3, np.pi]])
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=0.01, ubg=ca.inf)
    assert solver.stats()["return_status"] == "Solve_Succeeded"
    x = np.array(sol["x"]).ravel()
    assert _numeric_distances(arms, model, x).min() >= 0.01 - 1e-6


# -------------------------------------------------------------------------- timing
def test_timing_batched_distance_and_jacobian(arms, kins):
    """One batched distance + Jacobian call, two arms (13 capsules each) vs table, each
    other, two obstacles and a movable box. Printed for the lead (run with -s)."""
    model, _ = _scene(arms)
    cb = DistanceCallback(model)
    F = _scene_function(arms, kins, model, cb)
    rng = np.random.default_rng(5)
    vs = [_random_v(arms, rng) for _ in range(40)]
    left, right = arms
    poses = [np.concatenate([numeric_pose_vector(left, v[:7]),
                             numeric_pose_vector(right, v[7:14]), _obj_pose_np(v[14:])])
             for v in vs]
    ws = model.workspace()

    def bench(fn, items):
        fn(items[0])
        ts = []
        for x in items:
            t = time.perf_counter()
            fn(x)
            ts.append(time.perf_counter() - t)
        return 1e3 * float(np.median(ts))

    t_dist = bench(lambda P: ws.evaluate(P), poses)
    ws2 = model.workspace()
    t_dist_jac = bench(lambda P: model.jacobian_nonzeros(P, ws2.evaluate(P)), poses)
    n0 = cb.workspace.n_evaluations
    t_full = bench(lambda v: F(v), vs)
    # warm-up + 40 calls, the first repeating the warm-up point: one coal batch per point,
    # shared by d and J
    assert cb.workspace.n_evaluations == n0 + len(vs)
    print(f"\n[collision] {model.npairs} pairs, {model.nsources} sources "
          f"({model.npose} pose entries), Jacobian nnz {model.jacobian_sparsity.nnz()}:\n"
          f"  coal distances + witnesses        {t_dist:.3f} ms\n"
          f"  + witness Jacobian (pose space)   {t_dist_jac:.3f} ms\n"
          f"  casadi q -> (d, dd/dq), 17 vars   {t_full:.3f} ms")
    assert t_full < 1000.0


def test_capsule_pairs_in_closed_form_match_coal():
    """``capsule_distances`` (the workspace's closed form for capsule pairs) against coal's
    signed distance and witness points: random poses, lengths and radii, separated and
    overlapping, parallel axes, a zero-length capsule (a sphere)."""
    rng = np.random.default_rng(3)
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    n_overlap = 0
    for trial in range(400):
        ra, rb = rng.uniform(0.01, 0.08, 2)
        la, lb = rng.uniform(0.0, 0.3, 2) * (trial % 7 != 0)
        Ra = pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))
        Rb = Ra if trial % 5 == 0 else pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))
        ca_, cb_ = rng.uniform(-0.15, 0.15, 3), rng.uniform(-0.15, 0.15, 3)
        res = coal.DistanceResult()
        d_ref = coal.distance(coal.Capsule(ra, la), coal.Transform3s(Ra, ca_),
                              coal.Capsule(rb, lb), coal.Transform3s(Rb, cb_), req, res)
        d, p1, p2, n, ok = capsule_distances(
            ca_[None], Ra[:, 2][None], np.array([la / 2]), np.array([ra]),
            cb_[None], Rb[:, 2][None], np.array([lb / 2]), np.array([rb]))
        if not ok[0]:
            continue
        n_overlap += d_ref < 0
        assert abs(d[0] - d_ref) < 1e-6, (trial, d[0], d_ref)
        np.testing.assert_allclose(p2[0] - p1[0], d[0] * n[0], atol=1e-12)
        if d_ref > 1e-4:  # unique witnesses: coal's
            np.testing.assert_allclose(p1[0], res.getNearestPoint1(), atol=1e-5)
            np.testing.assert_allclose(p2[0], res.getNearestPoint2(), atol=1e-5)
    assert n_overlap > 20  # overlapping pairs were exercised


def test_workspace_capsule_pairs_equal_coal_pairs():
    """A model whose pairs are capsule pairs and others: the workspace's distances and
    witness normals equal plain coal's on every pair."""
    caps = [CollisionObject(f"c{i}", coal.Capsule(0.03 + 0.01 * i, 0.1 + 0.05 * i), f"s{i}")
            for i in range(3)]
    box = CollisionObject("box", coal.Box(0.2, 0.1, 0.3), "sb")
    model = DistanceModel(caps + [box], [("c0", "c1"), ("c0", "c2"), ("c1", "c2"),
                                         ("c0", "box"), ("box", "c2")])
    rng = np.random.default_rng(8)
    ws = model.workspace()
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    for _ in range(20):
        X = [pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)),
                     rng.uniform(-0.2, 0.2, 3)) for _ in range(4)]
        w = ws.evaluate(np.concatenate([se3_to_vector(x) for x in X]))
        geoms = {g.name: (g.coal_geometry(), X[i]) for i, g in enumerate(caps + [box])}
        for k, (a, b) in enumerate(model.pairs):
            (ga, Xa), (gb, Xb) = geoms[a], geoms[b]
            d = coal.distance(ga, coal.Transform3s(Xa.rotation, Xa.translation), gb,
                              coal.Transform3s(Xb.rotation, Xb.translation), req,
                              coal.DistanceResult())
            assert abs(w.d[k] - d) < 1e-6
            np.testing.assert_allclose(np.linalg.norm(w.n[k]), 1.0, atol=1e-9)
