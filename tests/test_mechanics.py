"""Mechanics (DESIGN section 3): hand-computed limits and independent implementations.

* wrench transport against ``pin.SE3.act(pin.Force)``;
* grasp / patch limit surfaces against hand-computed capacities (just inside / outside);
* the friction-cone hull against an independent HiGHS LP (``scipy.optimize.linprog``);
* the beam load model against statics done by hand and by quadrature;
* joint torques against ``pin.rnea`` with the external force placed on the robot's joint.
Every casadi path is compared with the numpy path.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

from lgp_force.physics import mechanics as mech

G = 9.81
MU, N_GRIP, R_PAD = 0.5, 20.0, 0.02
EPS = 1e-6  # relative step for "just below / just above" a limit


def _rand_rot(rng: np.random.Generator) -> np.ndarray:
    return pin.exp3(rng.normal(size=3) * 2.0)


# --------------------------------------------------------------------- transport
def test_transport_matches_pinocchio_act():
    rng = np.random.default_rng(0)
    for _ in range(50):
        R, p, w = _rand_rot(rng), rng.normal(size=3), rng.normal(size=6) * 10.0
        ref = pin.SE3(R, p).act(pin.Force(w)).vector
        np.testing.assert_allclose(mech.transport_wrench(w, R, p), ref, atol=1e-12)


def test_transport_casadi_matches_numpy():
    rng = np.random.default_rng(1)
    for Sym in (ca.SX, ca.MX):
        w_s, R_s, p_s = Sym.sym("w", 6), Sym.sym("R", 3, 3), Sym.sym("p", 3)
        f = ca.Function("tr", [w_s, R_s, p_s], [mech.transport_wrench(w_s, R_s, p_s)])
        for _ in range(10):
            R, p, w = _rand_rot(rng), rng.normal(size=3), rng.normal(size=6)
            out = np.asarray(f(w, R, p)).ravel()
            np.testing.assert_allclose(out, mech.transport_wrench(w, R, p), atol=1e-12)
    # mixed: numeric pose, symbolic wrench (how the NLP uses it)
    w_s = ca.SX.sym("w", 6)
    R, p, w = _rand_rot(rng), rng.normal(size=3), rng.normal(size=6)
    expr = mech.transport_wrench(w_s, R, p)
    assert isinstance(expr, ca.SX)
    out = np.asarray(ca.Function("tr", [w_s], [expr])(w)).ravel()
    np.testing.assert_allclose(out, pin.SE3(R, p).act(pin.Force(w)).vector, atol=1e-12)


def test_transport_lever_arm_by_hand():
    # 10 N along x at B = (0, 0.5, 0) in A: torque about A's origin = p x f = (0, 0, -5) N m
    w_A = mech.transport_wrench([10.0, 0, 0, 0, 0, 0], np.eye(3), [0.0, 0.5, 0.0])
    np.testing.assert_allclose(w_A, [10.0, 0, 0, 0, 0, -5.0], atol=1e-15)


# ------------------------------------------------------------------ grasp (3a)
def _grasp(w, **kw):
    kw = {"mu": MU, "r": R_PAD, **kw}
    return mech.grasp_margins(np.asarray(w, dtype=float), N_GRIP, **kw)["ellipsoid"]


def _unit(i: int, value: float) -> np.ndarray:
    w = np.zeros(6)
    w[i] = value
    return w


def test_grasp_hand_computed_limits():
    force_cap = 2 * 0.5 * 20.0  # 20 N in-plane (f_x, f_z), both pads
    torsion_cap = 2 * 0.5 * 20.0 * 0.6 * 0.02  # 0.24 N m about the pad normal y
    assert mech.grasp_force_capacity(MU, N_GRIP) == pytest.approx(force_cap)
    assert mech.grasp_torsion_capacity(MU, N_GRIP, R_PAD) == pytest.approx(torsion_cap)
    for i, cap in ((0, force_cap), (2, force_cap), (4, torsion_cap)):
        for sign in (1.0, -1.0):
            assert _grasp(_unit(i, sign * cap * (1 - EPS))) >= 0.0
            assert _grasp(_unit(i, sign * cap * (1 + EPS))) < 0.0
    # margin at zero wrench is the full capacity (2 mu N)^2 = 400 N^2
    assert _grasp(np.zeros(6)) == pytest.approx(400.0)
    # a point on the ellipsoid: (12/20)^2 + (0.192/0.24)^2 = 0.36 + 0.64 = 1
    w = np.array([12.0, 0, 0, 0, 0.192, 0])
    assert _grasp(w * (1 - EPS)) >= 0.0 > _grasp(w * (1 + EPS))
    # grip force N = 0 holds nothing frictional
    assert mech.grasp_margins(_unit(0, 1e-3), 0.0, mu=MU, r=R_PAD)["ellipsoid"] < 0.0


def test_grasp_geometric_directions_unlimited():
    for i in (1, 3, 5):  # f_y, tau_x, tau_z: resisted by the fingers' geometry
        assert _grasp(_unit(i, 1e4)) == pytest.approx(400.0)
    # round about z (cap from above): tau_z now frictional, tau_x still geometric
    assert _grasp(_unit(3, 1e4), round_axis="z", part_radius=0.03) == pytest.approx(400.0)
    assert _grasp(_unit(5, 1e4), round_axis="x", part_radius=0.03) == pytest.approx(400.0)


@pytest.mark.parametrize("axis, idx", [("z", 5), ("x", 3)])
def test_grasp_round_part_twist_limit(axis, idx):
    R = 0.025
    cap = 2 * 0.5 * 20.0 * 0.025  # 2 mu N R = 0.5 N m
    assert mech.grasp_twist_capacity(MU, N_GRIP, R) == pytest.approx(cap)
    for sign in (1.0, -1.0):
        w_in, w_out = _unit(idx, sign * cap * (1 - EPS)), _unit(idx, sign * cap * (1 + EPS))
        assert _grasp(w_in, round_axis=axis, part_radius=R) >= 0.0
        assert _grasp(w_out, round_axis=axis, part_radius=R) < 0.0
    with pytest.raises(ValueError):
        _grasp(np.zeros(6), round_axis=axis)  # part radius missing
    with pytest.raises(ValueError):
        _grasp(np.zeros(6), round_axis="y", part_radius=R)


def test_grasp_utilisation_and_casadi():
    u = mech.grasp_utilisation(_unit(4, 0.12), N_GRIP, mu=MU, r=R_PAD)
    assert u.u == pytest.approx(0.25) and u.margin == pytest.approx(0.75)
    assert mech.grasp_utilisation(_unit(0, 1.0), 0.0, mu=MU, r=R_PAD).u == float("inf")
    rng = np.random.default_rng(2)
    w_s, N_s, mu_s = ca.SX.sym("w", 6), ca.SX.sym("N"), ca.SX.sym("mu")
    expr = mech.grasp_margins(w_s, N_s, mu=mu_s, r=R_PAD, round_axis="z", part_radius=0.03)
    f = ca.Function("g", [w_s, N_s, mu_s], [expr["ellipsoid"]])
    for _ in range(20):
        w, N, mu = rng.normal(size=6), rng.uniform(1, 70), rng.uniform(0.2, 1.0)
        ref = mech.grasp_margins(w, N, mu=mu, r=R_PAD, round_axis="z", part_radius=0.03)
        assert float(f(w, N, mu)) == pytest.approx(float(ref["ellipsoid"]), rel=1e-12)
        # margin sign agrees with the normalised utilisation
        ut = mech.grasp_utilisation(w, N, mu=mu, r=R_PAD, round_axis="z", part_radius=0.03)
        assert (ut.margin >= 0) == (ref["ellipsoid"] >= 0)


# ------------------------------------------------------------------ patch (3b)
def _patch(w):
    return mech.patch_margins(np.asarray(w, dtype=float), mu=MU, r=R_PAD)


def test_patch_hand_computed_limits():
    N = 20.0
    torsion = 0.6 * 0.02 * 0.5 * 20.0  # mu N c r = 0.12 N m (one patch)
    shear = 0.5 * 20.0  # mu N = 10 N
    tilt = 0.02 * 20.0  # r N = 0.4 N m
    assert mech.patch_torsion_capacity(MU, N, R_PAD) == pytest.approx(torsion)
    assert mech.patch_shear_capacity(MU, N) == pytest.approx(shear)
    assert mech.patch_tilt_capacity(N, R_PAD) == pytest.approx(tilt)
    for i, cap, key in ((5, torsion, "friction"), (0, shear, "friction"),
                        (1, shear, "friction"), (3, tilt, "cop"), (4, tilt, "cop")):
        for sign in (1.0, -1.0):
            w_in = _unit(i, sign * cap * (1 - EPS))
            w_out = _unit(i, sign * cap * (1 + EPS))
            w_in[2] = w_out[2] = N
            m_in, m_out = _patch(w_in), _patch(w_out)
            assert min(m_in.values()) >= 0.0
            assert m_out[key] < 0.0
    assert _patch([0, 0, N, 0, 0, 0])["unilateral"] == pytest.approx(20.0)


def test_patch_pulling_fails():
    m = _patch([0, 0, -20.0, 0, 0, 0])
    assert m["unilateral"] < 0.0
    # the quadratic terms alone cannot tell pull from push: that is why "unilateral" exists
    assert m["friction"] >= 0.0 and m["cop"] >= 0.0
    ut = mech.patch_utilisation([0, 0, -20.0, 0, 0, 0], mu=MU, r=R_PAD)
    assert ut["friction"].margin < 0.0


def test_patch_utilisation_and_casadi():
    ut = mech.patch_utilisation([5.0, 0, 20.0, 0, 0.2, 0], mu=MU, r=R_PAD)
    assert ut["friction"].u == pytest.approx(0.25)  # (5/10)^2
    assert ut["cop"].u == pytest.approx(0.25)  # (0.2/0.4)^2
    rng = np.random.default_rng(3)
    w_s = ca.MX.sym("w", 6)
    m_s = mech.patch_margins(w_s, mu=MU, r=R_PAD)
    f = ca.Function("p", [w_s], [m_s["unilateral"], m_s["friction"], m_s["cop"]])
    for _ in range(20):
        w = rng.normal(size=6) * 5
        ref = _patch(w)
        out = [float(v) for v in f(w)]
        np.testing.assert_allclose(out, [ref["unilateral"], ref["friction"], ref["cop"]],
                                   rtol=1e-12, atol=1e-12)


# ------------------------------------------------------- friction-cone hull (3c)
def _hull_matrix_reference(corners, N, mu, m):
    """Independent construction: each generator as a 3-D force at a 3-D point, torque by
    np.cross, z component kept."""
    cols = []
    for p, n in zip(corners, N, strict=True):
        for j in range(m):
            a = 2 * np.pi * j / m
            force = np.array([np.cos(a), np.sin(a), 0.0]) * mu * n
            torque = np.cross(np.array([p[0], p[1], 0.0]), force)
            cols.append([force[0], force[1], torque[2]])
    return np.array(cols).T  # 3 x (k m)


def _lp_feasible(corners, N, mu, wrench, m):
    """Is ``wrench`` = (f_x, f_y, tau_n) in the hull? HiGHS feasibility LP."""
    A = _hull_matrix_reference(corners, N, mu, m)
    k = len(N)
    sums = np.kron(np.eye(k), np.ones((1, m)))
    res = linprog(np.zeros(k * m), A_ub=sums, b_ub=np.ones(k), A_eq=A, b_eq=wrench,
                  bounds=(0, None), method="highs")
    assert res.status in (0, 2)
    return res.status == 0


def _lp_max_scale(corners, N, mu, direction, m):
    A = _hull_matrix_reference(corners, N, mu, m)
    k = len(N)
    sums = np.kron(np.eye(k), np.ones((1, m)))
    A_eq = np.hstack([A, -np.asarray(direction)[:, None]])
    A_ub = np.hstack([sums, np.zeros((k, 1))])
    c = np.zeros(k * m + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=A_ub, b_ub=np.ones(k), A_eq=A_eq, b_eq=np.zeros(3),
                  bounds=(0, None), method="highs")
    assert res.status == 0
    return res.x[-1]


def _hull_cases(rng):
    """(corners, N, mu, generators): a loaded beam, a square, a skewed quad, a triangle."""
    beam = mech.beam_corners(0.4, 0.06)
    N_beam = mech.beam_corner_normal_forces(0.4, 1.0 * G, 3.5 * G, 0.1, 0.1)
    quad = np.array([[-0.05, -0.03], [0.07, -0.04], [0.06, 0.05], [-0.04, 0.02]]) + 0.01
    tri = np.array([[0.0, 0.0], [0.1, 0.0], [0.03, 0.08]])
    return [
        (beam, N_beam, 0.4, 8),
        (mech.beam_corners(0.2, 0.2, centred=True), np.full(4, 5.0), 0.6, 8),
        (quad, rng.uniform(1, 10, 4), 0.5, 6),
        (tri, rng.uniform(1, 10, 3), 0.3, 5),
    ]


def test_cone_hull_agrees_with_independent_lp():
    rng = np.random.default_rng(4)
    n_checked = n_inside = 0
    for corners, N, mu, m in _hull_cases(rng):
        F = mu * np.sum(N)
        ell = np.max(np.linalg.norm(corners, axis=1))
        for _ in range(25):
            direction = rng.normal(size=3) * np.array([F, F, F * ell])
            s_star = _lp_max_scale(corners, N, mu, direction, m)
            for wrench in (direction * rng.uniform(0.2, 2.0),
                           direction * s_star * (1 - 1e-3),
                           direction * s_star * (1 + 1e-3)):
                inside, margin = mech.cone_hull_contains(
                    corners, N, mu, wrench[:2], wrench[2], generators=m)
                assert inside == _lp_feasible(corners, N, mu, wrench, m)
                assert inside == (margin >= 0.0)
                # margin = (max scale of this wrench) - 1, same number as the LP's
                s_ref = min(s_star * np.linalg.norm(direction) / np.linalg.norm(wrench), 10.0)
                assert margin == pytest.approx(s_ref - 1.0, abs=1e-6)
                n_checked += 1
                n_inside += inside
    assert n_checked >= 200
    assert 0.3 * n_checked < n_inside < 0.7 * n_checked  # both sides really exercised


def test_cone_hull_hand_computed_capacities():
    # square patch, corners (+-a, +-a), equal N: pure force along x holds mu sum N
    # (a generator points along x); at 22.5 deg (between generators) mu sum N cos(22.5 deg);
    # pure torsion: every corner pushes perpendicular to its radius a sqrt(2) (generators at
    # 135 deg etc. for m = 8): tau = 4 mu N a sqrt(2).
    a, N, mu = 0.1, 5.0, 0.6
    corners = mech.beam_corners(2 * a, 2 * a, centred=True)
    Nv = np.full(4, N)
    cap_f = mu * 4 * N
    checks = [
        (np.array([cap_f, 0.0]), 0.0),
        (cap_f * np.cos(np.pi / 8) * np.array([np.cos(np.pi / 8), np.sin(np.pi / 8)]), 0.0),
        (np.zeros(2), 4 * mu * N * a * np.sqrt(2)),
        (np.zeros(2), -4 * mu * N * a * np.sqrt(2)),
    ]
    for f_t, tau in checks:
        for scale, expect in ((1 - 1e-6, True), (1 + 1e-6, False)):
            inside, margin = mech.cone_hull_contains(corners, Nv, mu, f_t * scale, tau * scale)
            assert inside is expect, (f_t, tau, scale, margin)
    # zero wrench: contained, margin saturates at max_scale - 1
    assert mech.cone_hull_contains(corners, Nv, mu, [0, 0], 0.0) == (True, 9.0)
    # no normal force: nothing but the zero wrench
    assert mech.cone_hull_contains(corners, np.zeros(4), mu, [1e-3, 0], 0.0)[0] is False
    with pytest.raises(ValueError):
        mech.cone_generators(3)


def test_cone_hull_residuals_zero_for_feasible_lambda():
    rng = np.random.default_rng(5)
    for corners, N, mu, m in _hull_cases(rng):
        k = len(N)
        for _ in range(10):
            lam = rng.uniform(0, 1, (k, m))
            lam /= lam.sum(axis=1, keepdims=True) * rng.uniform(1.0, 3.0, (k, 1))
            wrench = _hull_matrix_reference(corners, N, mu, m) @ lam.ravel()
            for lam_in in (lam, lam.ravel()):
                eq, marg = mech.cone_hull_residuals(
                    corners, N, mu, lam_in, wrench[:2], wrench[2], generators=m)
                np.testing.assert_allclose(eq, 0.0, atol=1e-12)
                assert np.all(marg["lambda"] >= 0) and np.all(marg["lambda_sum"] >= 0)
                np.testing.assert_allclose(marg["lambda_sum"], 1 - lam.sum(axis=1))
                np.testing.assert_allclose(marg["normal"], N)
            # such a wrench is in the hull (numeric test agrees)
            assert mech.cone_hull_contains(corners, N, mu, wrench[:2], wrench[2],
                                           generators=m)[0]
            # a wrong target leaves the residual = the difference
            eq, _ = mech.cone_hull_residuals(corners, N, mu, lam, wrench[:2] + [1.0, 0.0],
                                             wrench[2], generators=m)
            np.testing.assert_allclose(eq, [-1.0, 0.0, 0.0], atol=1e-12)


def test_cone_hull_residuals_casadi_matches_numpy():
    rng = np.random.default_rng(6)
    corners = mech.beam_corners(0.4, 0.06)
    k, m = 4, 8
    lam_s, ft_s, tn_s = ca.SX.sym("lam", k * m), ca.SX.sym("ft", 2), ca.SX.sym("tn")
    xc_s = ca.SX.sym("x_c")
    N_s = mech.beam_corner_normal_forces(0.4, G, 3.5 * G, xc_s, 0.1)
    eq, marg = mech.cone_hull_residuals(corners, N_s, 0.4, lam_s, ft_s, tn_s)
    f = ca.Function("hull", [lam_s, ft_s, tn_s, xc_s],
                    [eq, marg["lambda"], marg["lambda_sum"], marg["normal"]])
    assert ca.depends_on(eq, xc_s)
    for _ in range(10):
        lam, ft, tn, xc = rng.uniform(0, 0.3, k * m), rng.normal(size=2), rng.normal(), 0.2
        N = mech.beam_corner_normal_forces(0.4, G, 3.5 * G, xc, 0.1)
        eq_n, marg_n = mech.cone_hull_residuals(corners, N, 0.4, lam, ft, tn)
        out = f(lam, ft, tn, xc)
        for got, ref in zip(out, (eq_n, marg_n["lambda"], marg_n["lambda_sum"],
                                  marg_n["normal"]), strict=True):
            np.testing.assert_allclose(np.asarray(got).ravel(), ref, atol=1e-12)
    # a k x m symbolic matrix works too (corner-major = row i)
    lam_m = ca.SX.sym("L", k, m)
    eq_m, _ = mech.cone_hull_residuals(corners, np.ones(4), 0.4, lam_m, [0, 0], 0.0)
    lam = rng.uniform(0, 0.3, (k, m))
    out = np.asarray(ca.Function("h", [lam_m], [eq_m])(lam)).ravel()
    eq_n, _ = mech.cone_hull_residuals(corners, np.ones(4), 0.4, lam, [0, 0], 0.0)
    np.testing.assert_allclose(out, eq_n, atol=1e-12)


# --------------------------------------------------------------- beam load model
def test_beam_reactions_hand_formula():
    L, W_beam, W, x_c, l = 0.4, 1.0 * G, 3.5 * G, 0.1, 0.1
    R_0, R_L = mech.beam_support_reactions(L, W_beam, W, x_c, l)
    # by hand: beam half each = 4.905 N; weight 34.335 N at 1/4 of the span:
    # R_L = 34.335 * 0.1 / 0.4 = 8.58375 N, R_0 = 34.335 - 8.58375 = 25.75125 N
    assert R_0 == pytest.approx(4.905 + 25.75125, rel=1e-12)
    assert R_L == pytest.approx(4.905 + 8.58375, rel=1e-12)
    assert R_0 + R_L == pytest.approx(4.5 * G)
    N = mech.beam_corner_normal_forces(L, W_beam, W, x_c, l)
    corners = mech.beam_corners(L, 0.06)
    np.testing.assert_allclose(N, [R_0 / 2, R_0 / 2, R_L / 2, R_L / 2])
    np.testing.assert_allclose(corners[:, 0], [0, 0, L, L])
    np.testing.assert_allclose(corners[:, 1], [-0.03, 0.03, -0.03, 0.03])


def test_beam_statics_by_quadrature_with_point_load():
    """Force and moment balance about x = 0, with the distributed load integrated."""
    L, W_beam, W, x_c, l = 0.5, 12.0, 30.0, 0.32, 0.12
    P, x_p = 15.0, 0.45
    R_0, R_L = mech.beam_support_reactions(L, W_beam, W, x_c, l, point_loads=[(P, x_p)])
    xs = np.linspace(x_c - l / 2, x_c + l / 2, 2001)
    xm = 0.5 * (xs[1:] + xs[:-1])
    q = W / l * np.diff(xs)  # load per strip [N]
    xb = np.linspace(0, L, 2001)
    xbm = 0.5 * (xb[1:] + xb[:-1])
    qb = W_beam / L * np.diff(xb)
    total = q.sum() + qb.sum() + P
    moment = (q * xm).sum() + (qb * xbm).sum() + P * x_p
    assert R_0 + R_L == pytest.approx(total, rel=1e-12)
    assert R_L * L == pytest.approx(moment, rel=1e-9)
    m = mech.beam_load_margins(L, x_c, l)
    assert m["load_start"] == pytest.approx(0.26) and m["load_end"] == pytest.approx(0.12)


def test_beam_reactions_casadi_smooth_in_position():
    x_s = ca.SX.sym("x_c")
    R_0, R_L = mech.beam_support_reactions(0.4, G, 3.5 * G, x_s, 0.1)
    f = ca.Function("b", [x_s], [R_0, R_L, ca.jacobian(R_L, x_s)])
    for xc in (0.05, 0.2, 0.33):
        r0, rl, drl = (float(v) for v in f(xc))
        ref = mech.beam_support_reactions(0.4, G, 3.5 * G, xc, 0.1)
        assert (r0, rl) == pytest.approx(ref, rel=1e-12)
        assert drl == pytest.approx(3.5 * G / 0.4)  # weight moves its share linearly
    # the weight beyond the far end lifts the near end (negative reaction = tipping)
    R_0, _ = mech.beam_support_reactions(0.4, G, 3.5 * G, 0.5, 0.1)
    assert R_0 < 0.0
    with pytest.raises(ValueError):
        mech.beam_support_reactions(0.0, G, G, 0.1, 0.1)


# --------------------------------------------------------------- joint torques (3d)
@pytest.fixture(scope="module")
def arm():
    from lgp_force.model.robot import load_panda

    return load_panda("left")


def _rnea_with_exerted_wrench(arm, q, w):
    """Independent reference: hand exerts w (world axes, at the tcp origin) on the world, so
    the robot feels -w there; put it on the tcp's parent joint in that joint's local frame."""
    model = arm.model
    data = model.createData()
    fid = arm.frame_id("panda_hand_tcp")
    pin.framesForwardKinematics(model, data, q)
    p_tcp = data.oMf[fid].translation
    f_world = pin.SE3(np.eye(3), p_tcp).act(pin.Force(-w))  # world frame, about world origin
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    jid = model.frames[fid].parentJoint
    fext[jid] = data.oMi[jid].actInv(f_world)
    zero = np.zeros(model.nv)
    return pin.rnea(model, data, q, zero, zero, fext)


def _numeric_J_g(arm, q):
    model = arm.model
    data = model.createData()
    fid = arm.frame_id("panda_hand_tcp")
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    g = pin.computeGeneralizedGravity(model, data, q)
    return g, J


def test_joint_torques_match_rnea_with_external_force(arm):
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(arm.q_lower, arm.q_upper)
        w = rng.normal(size=6) * np.array([20, 20, 20, 2, 2, 2])
        g, J = _numeric_J_g(arm, q)
        tau = mech.joint_torques(g, J, w)
        np.testing.assert_allclose(tau, _rnea_with_exerted_wrench(arm, q, w), atol=1e-9)
        marg = mech.joint_torque_margins(g, J, w, arm.tau_max)
        np.testing.assert_allclose(marg["tau_upper"], arm.tau_max - tau)
        np.testing.assert_allclose(marg["tau_lower"], arm.tau_max + tau)


def test_joint_torque_sign_by_hand(arm):
    # pushing down (the hand exerts -z on the table) needs the same torques as carrying a
    # weight of that size: tau = g + J^T (0, 0, -F, 0, 0, 0) lifts against the push
    q = arm.q_home
    g, J = _numeric_J_g(arm, q)
    w = np.array([0, 0, -30.0, 0, 0, 0])
    np.testing.assert_allclose(mech.joint_torques(g, J, w) - g, -30.0 * J[2], atol=1e-12)
    np.testing.assert_allclose(arm.tau_max, [87, 87, 87, 87, 12, 12, 12])
    # a push big enough saturates a joint: its margin goes negative
    marg = mech.joint_torque_margins(g, J, w * 100, arm.tau_max)
    assert min(marg["tau_upper"].min(), marg["tau_lower"].min()) < 0.0


def test_joint_torques_casadi_path(arm):
    from lgp_force.nlp.kinematics import SymbolicKinematics

    kin = SymbolicKinematics(arm)
    q_s, w_s = ca.SX.sym("q", 7), ca.SX.sym("w", 6)
    J_s = kin.jacobian("panda_hand_tcp")(q_s)
    g_s = kin.gravity(q_s)
    marg = mech.joint_torque_margins(g_s, J_s, w_s, arm.tau_max)
    f = ca.Function("tau", [q_s, w_s],
                    [mech.joint_torques(g_s, J_s, w_s), marg["tau_upper"], marg["tau_lower"]])
    rng = np.random.default_rng(8)
    for _ in range(10):
        q = rng.uniform(arm.q_lower, arm.q_upper)
        w = rng.normal(size=6) * 10
        tau, up, lo = (np.asarray(v).ravel() for v in f(q, w))
        ref = _rnea_with_exerted_wrench(arm, q, w)
        np.testing.assert_allclose(tau, ref, atol=1e-9)
        np.testing.assert_allclose(up, arm.tau_max - ref, atol=1e-9)
        np.testing.assert_allclose(lo, arm.tau_max + ref, atol=1e-9)


# ------------------------------------------------- grasp tilt (3a revised, issue 25)
def test_grasp_tilt_limit_by_hand():
    """A flat part tilted about the approach axis z: the two pads' pressure holds up to
    2 N r = 2 x 20 x 0.02 = 0.8 N m; about a round axis it is the twist term instead."""
    assert mech.grasp_tilt_capacity(N_GRIP, R_PAD) == pytest.approx(0.8)
    for i in (3, 5):
        inside = mech.grasp_margins(_unit(i, 0.8 * (1 - EPS)), N_GRIP, mu=MU, r=R_PAD)
        outside = mech.grasp_margins(_unit(i, 0.8 * (1 + EPS)), N_GRIP, mu=MU, r=R_PAD)
        assert inside["tilt"] >= 0.0 > outside["tilt"]
    # a tilt vector: the pressure disc, not a box -- (0.6, 0.6) has |t| = 0.85 > 0.8
    assert mech.grasp_margins(np.array([0, 0, 0, 0.6, 0, 0.6]), N_GRIP, mu=MU,
                              r=R_PAD)["tilt"] < 0.0
    # round about z (a cap): tau_z is the twist, tau_x still tilts
    m = mech.grasp_margins(_unit(5, 5.0), N_GRIP, mu=MU, r=R_PAD, round_axis="z",
                           part_radius=0.03)
    assert m["tilt"] == pytest.approx((2 * N_GRIP * R_PAD) ** 2)


def test_grasp_friction_couple_across_the_gap():
    """What the pressure does not hold, the pads hold as a couple: pads w = 0.02 m apart
    with 2 mu N = 20 N of friction carry (w/2) 2 mu N = 0.2 N m. tau_z = 1.0 N m with the
    pressure at its 0.8 N m leaves 0.2: on the limit surface."""
    w = _unit(5, 1.0)
    split = np.array([0.0, 0.8])  # (p_x, p_z)
    m = mech.grasp_margins(w, N_GRIP, mu=MU, r=R_PAD, pad_gap=0.02, tilt=split)
    assert m["tilt"] == pytest.approx(0.0, abs=1e-12)
    assert m["ellipsoid"] == pytest.approx(0.0, abs=1e-9)
    assert mech.grasp_tilt_excess(w, N_GRIP, R_PAD) == pytest.approx(0.2)
    u = mech.grasp_utilisation(w, N_GRIP, mu=MU, r=R_PAD, pad_gap=0.02)
    assert u.u == pytest.approx(1.0)
    # the couple shares the friction: with f_x = 12 N (0.36 of it) the same tilt is out
    assert mech.grasp_utilisation(np.r_[12.0, 0, 0, 0, 0, 1.0], N_GRIP, mu=MU, r=R_PAD,
                                  pad_gap=0.02).u == pytest.approx(1.36)
    # the optimal split leaves the least to friction: any other split needs more
    for p_z in (0.5, 0.7):
        worse = mech.grasp_margins(w, N_GRIP, mu=MU, r=R_PAD, pad_gap=0.02,
                                   tilt=np.array([0.0, p_z]))
        assert worse["ellipsoid"] < 0.0
