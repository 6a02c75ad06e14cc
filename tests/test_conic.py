"""Second-order cones recognised from multiplied-out terms, and Clarabel's certificates."""

import casadi as ca
import numpy as np
import pytest

from lgp_force.physics.conic import ConicStatus, NotConicError, solve_socp


def test_recognised_cone_matches_the_term_it_came_from():
    """A term (2 mu N)^2 - |A x + b|^2 (N a variable, as a grasp ellipsoid) is rebuilt as
    ||u|| <= t: minimising -x0 subject to it lands on the cone's boundary, which the
    original expression confirms (margin 0 there, negative just beyond)."""
    rng = np.random.default_rng(3)
    x = ca.SX.sym("x", 4)  # x[3] plays the grip force N
    A = rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    u = ca.mtimes(ca.DM(A), x[0:3]) + ca.DM(b)
    g = (2 * 0.6 * x[3]) ** 2 - ca.sumsqr(u)
    lb, ub = np.array([-5, -5, -5, 2.0]), np.array([5, 5, 5, 70.0])
    res = solve_socp(-x[0], x, lb, ub, np.array([0, 0, 0, 35.0]), [("ellipsoid", g)])
    assert res.status is ConicStatus.OPTIMAL
    gf = ca.Function("g", [x], [g])
    assert abs(float(gf(res.x))) < 1e-5 * 70 ** 2 or res.x[0] == pytest.approx(5.0, abs=1e-6)
    # the optimum is a maximiser: a slightly larger x0 leaves the cone (or the box)
    z = res.x.copy()
    z[0] += 1e-3
    assert float(gf(z)) < 0 or z[0] > 5.0


def test_infeasible_program_comes_with_a_certificate():
    x = ca.SX.sym("x", 2)
    terms = [("disc", 1.0 - ca.sumsqr(x)), ("far", x[0] - 2.0)]
    res = solve_socp(x[1], x, np.array([-10, -10.0]), np.array([10, 10.0]), np.zeros(2),
                     terms)
    assert res.status is ConicStatus.INFEASIBLE


def test_non_conic_term_is_refused():
    x = ca.SX.sym("x", 2)
    with pytest.raises(NotConicError, match="bilinear"):
        solve_socp(x[0], x, -np.ones(2), np.ones(2), np.zeros(2),
                   [("bilinear", x[0] * x[1] + x[0] ** 2 + x[1] ** 2)])
    with pytest.raises(NotConicError, match="cubic"):
        solve_socp(x[0], x, -np.ones(2), np.ones(2), np.zeros(2), [("cubic", x[0] ** 3)])


def test_mccormick_lifting_replaces_bilinear_monomials_and_refuses_the_rest():
    """``relaxation._Lifter``: ``x y`` becomes a variable z within the McCormick envelope
    of the bounds (its four inequalities hold at every corner product), linear rows pass
    unchanged, a square and a cubic are refused naming the row."""
    import casadi as ca
    import numpy as np

    from lgp_force.nlp.solver import NLPWorkspace
    from lgp_force.physics.relaxation import _Lifter

    ws = NLPWorkspace()
    x = ws.var("x", 1, -1.0, 2.0, 0.5)
    y = ws.var("y", 1, 0.5, 3.0, 1.0)
    lifter = _Lifter()
    lifted = lifter.lift(ws, 0, "joint", ca.vertcat(3.0 * x * y + x, 2.0 * y))
    assert ws.x_names[-1].startswith("mccormick_") and len(ws.x) == 3
    z = ws.x[-1]
    X = ca.vertcat(*ws.x)
    # the envelope's bounds are symbols (one build serves every bound a program sets)
    B = ca.vertcat(*(v for i in sorted(lifter.bounds) for v in lifter.bounds[i]))
    f = ca.Function("f", [X, B], [lifted, ws.g[-1]])
    box = [-1.0, 2.0, 0.5, 3.0]  # x's bounds, then y's
    for xv, yv in [(-1.0, 0.5), (-1.0, 3.0), (2.0, 0.5), (2.0, 3.0)]:
        w, env = (np.array(v).ravel() for v in f([xv, yv, xv * yv], box))
        np.testing.assert_allclose(w, [3.0 * xv * yv + xv, 2.0 * yv], atol=1e-12)
        assert np.all(env >= -1e-12)  # z = x y lies in the envelope at the corners
    assert ca.depends_on(lifted[0], z) and not ca.depends_on(lifted[1], z)
    # with x's bounds at x = 2 the envelope is exact: z = 2 y, and nothing else
    pinned = [2.0, 2.0, 0.5, 3.0]
    for yv in (0.5, 1.7, 3.0):
        assert np.all(np.array(f([2.0, yv, 2.0 * yv], pinned)[1]) >= -1e-12)
        assert np.min(np.array(f([2.0, yv, 2.0 * yv + 1e-3], pinned)[1])) < 0.0
        assert np.min(np.array(f([2.0, yv, 2.0 * yv - 1e-3], pinned)[1])) < 0.0
    with pytest.raises(NotConicError, match="row 1 has a square"):
        _Lifter().lift(ws, 0, "joint", ca.vertcat(x, x * x))
    with pytest.raises(NotConicError, match="row 0 is not quadratic"):
        _Lifter().lift(ws, 0, "joint", ca.vertcat(x * x * y, y))


def test_one_analysis_serves_programs_over_subsets_of_its_terms():
    """``conic_rows`` records a non-conic row instead of raising: a program over the other
    terms solves (and agrees with ``solve_socp`` on them), one that includes it is refused
    naming it; a fixed bound (lb = ub) holds exactly."""
    from lgp_force.physics.conic import conic_rows, solve_conic

    x = ca.SX.sym("x", 3)
    terms = [("disc", 1.0 - x[0] ** 2 - x[1] ** 2), ("bilinear", x[0] * x[1] + x[2]),
             ("plane", x[0] + x[1] + x[2] - 0.5, True)]
    lb, ub = np.array([-2.0, -2.0, 0.25]), np.array([2.0, 2.0, 0.25])
    rows = conic_rows(x, np.zeros(3), terms)
    assert [len(r) for r in rows] == [1, 1, 1]
    assert rows[1][0].error and "bilinear" in rows[1][0].error
    c = np.array([-1.0, 0.0, 0.0])
    res = solve_conic(c, lb, ub, rows[0] + rows[2])
    ref = solve_socp(-x[0], x, lb, ub, np.zeros(3), [terms[0], terms[2]])
    assert res.status is ConicStatus.OPTIMAL
    np.testing.assert_allclose(res.x, ref.x, atol=1e-6)
    assert res.x[2] == pytest.approx(0.25, abs=1e-8)  # the fixed bound
    # max x0 on the unit disc with x0 + x1 = 0.25: x0 = (0.25 + sqrt(2 - 0.0625)) / 2
    assert res.x[0] == pytest.approx((0.25 + np.sqrt(2 - 0.0625)) / 2, abs=1e-6)
    with pytest.raises(NotConicError, match="bilinear"):
        solve_conic(c, lb, ub, [r for per in rows for r in per])
