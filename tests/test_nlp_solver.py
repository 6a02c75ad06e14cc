"""The keyframe solver's mechanics (``lgp_force.nlp.solver``): when IPOPT is stopped early, which
rows a frozen solve leaves unbounded, and which distance pairs count as duplicates."""

from __future__ import annotations

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lgp_force.nlp.collision import CollisionObject, symbolic_pose_vector
from lgp_force.nlp.solver import NLPWorkspace, PairScreen, _Stopper, compile_nlp


def _iterate(stopper: _Stopper, x, f, g) -> bool:
    """Feed one IPOPT iterate to the callback; True: it asks IPOPT to stop."""
    z = ca.DM.zeros(0, 1)
    return stopper.eval([ca.DM(x), ca.DM(f), ca.DM(g), ca.DM(x) * 0, ca.DM(g) * 0, z])[0] == 1


def _stopper() -> _Stopper:
    s = _Stopper(1, 1)
    s.arm(np.inf, np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([np.inf]))
    return s


def test_a_feasible_iterate_whose_objective_stalls_stops_after_the_window():
    s = _stopper()
    w = _Stopper.STALL_WINDOW
    stops = [_iterate(s, [0.0], 1.0 - 1e-5 * i, [0.5]) for i in range(w + 1)]
    assert stops == [False] * w + [True] and s.stalled and not s.stuck
    assert s.named({"return_status": "User_Requested_Stop"})["return_status"] == \
        "Feasible_Stalled"


def test_a_feasible_iterate_still_improving_goes_on():
    s = _stopper()
    # 1 % per iteration: far above STALL_RTOL over the window
    assert not any(_iterate(s, [0.0], 0.99 ** i, [0.5]) for i in range(100))


def test_infeasible_iterates_between_feasible_ones_do_not_restart_the_stall_window():
    """IPOPT often steps out of the feasible set and back (measured on the nut's phase 2:
    the violation rose above 1e-7 every few iterations for 70 iterations while the
    objective changed 3 %). The window counts the best feasible objective, so it stops;
    the point returned is that best feasible iterate, not IPOPT's last (infeasible) one."""
    s = _stopper()
    w = _Stopper.STALL_WINDOW
    stops = []
    for i in range(w + 1):
        g = 0.5 if i % 2 == 0 else -1e-3  # every odd iterate violates g >= 0
        stops.append(_iterate(s, [0.01 * i], 1.0 - 1e-6 * i, [g]))
    assert stops == [False] * w + [True] and s.stalled
    best = s.returned_x(np.array([123.0]))
    assert best == [0.01 * w] and s.best_f == 1.0 - 1e-6 * w


def test_a_result_objective_falling_through_infeasible_iterates_is_no_stall():
    """Robustly the objective is the plan's success probability: a window of infeasible
    iterates whose objective lies well below the best feasible one is progress (the rule
    above would return the old feasible point); once the objective stops falling, the
    window stops the solve again."""
    def run(objective_is_result):
        s = _stopper()
        s.arm(np.inf, np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([np.inf]),
              objective_is_result=objective_is_result)
        _iterate(s, [0.0], 1.0, [0.5])  # feasible, f = 1
        stops = [_iterate(s, [0.0], 1.0 - 0.05 * (i + 1), [-1e-4]) for i in range(15)]
        return s, stops

    s, stops = run(False)
    w = _Stopper.STALL_WINDOW
    assert stops.index(True) == w - 1 and s.stalled and s.returned_x(np.array([9.0])) == [0.0]
    s, stops = run(True)
    assert not any(stops) and not s.stalled
    # falling by 5 % per iterate is far beyond PROGRESS_RTOL; a flat infeasible window
    # (the objective no lower than the best feasible one) stops as before
    s = _stopper()
    s.arm(np.inf, np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([np.inf]),
          objective_is_result=True)
    _iterate(s, [0.0], 1.0, [0.5])
    stops = [_iterate(s, [0.0], 1.0 + 1e-3, [-1e-4]) for _ in range(w)]
    assert stops == [False] * (w - 1) + [True] and s.stalled


def test_the_last_iterate_is_returned_when_it_is_feasible_and_not_stalled():
    s = _stopper()
    _iterate(s, [0.2], 1.0, [0.5])
    _iterate(s, [0.3], 0.5, [0.5])
    assert s.returned_x(np.array([0.3])) == [0.3]
    _iterate(s, [0.4], 0.1, [-1.0])  # infeasible last iterate: the best feasible one
    assert s.returned_x(np.array([0.4])) == [0.3]


def test_an_infeasible_run_that_does_not_halve_its_violation_is_stopped():
    s = _stopper()
    w = _Stopper.STUCK_WINDOW
    # g = -0.1 < lbg = 0, improving 1 % per iteration: 0.74x over a window, not 0.5x
    stops = [_iterate(s, [0.0], 1.0, [-0.1 * 0.99 ** i]) for i in range(2 * w + 1)]
    assert stops == [False] * (2 * w) + [True] and s.stuck
    assert s.named({"return_status": "User_Requested_Stop"})["return_status"] == \
        "Infeasible_Stuck"


def test_an_infeasible_run_converging_fast_enough_goes_on():
    s = _stopper()
    # halves every 10 iterations: 0.125x per window
    assert not any(_iterate(s, [0.0], 1.0, [-0.1 * 0.5 ** (i / 10)]) for i in range(150))


def test_the_deadline_stops_at_once_and_stays_user_requested():
    s = _stopper()
    s.arm(0.0, np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([np.inf]))
    assert _iterate(s, [0.0], 1.0, [0.5])
    assert s.named({"return_status": "User_Requested_Stop"})["return_status"] == \
        "User_Requested_Stop"


def _three_rows():
    """a (2 variables), b (1): row 0 ``a0 + a1 = 1`` and row 2 ``a1 >= 0.2`` depend on a
    only, row 1 ``b = a0`` on both."""
    ws = NLPWorkspace()
    a = ws.var("a", 2, -1.0, 1.0, 0.0)
    b = ws.var("b", 1, -1.0, 1.0, 0.0)
    ws.eq("sum", a[0] + a[1] - 1.0, 0)
    ws.eq("copy", b - a[0], 0)
    ws.ineq("floor", a[1] - 0.2, 0)
    ws.add_cost("small_b", b, 1.0)
    return compile_nlp(ws)


def test_frozen_bounds_leave_the_rows_of_frozen_variables_unbounded():
    nlp = _three_rows()
    frozen = np.array([True, True, False])
    x = np.array([0.6, 0.4, 0.0])
    bounds = nlp.frozen_bounds(x, np.zeros(0), frozen)
    np.testing.assert_array_equal(bounds["lbx"][:2], x[:2])
    np.testing.assert_array_equal(bounds["ubx"][:2], x[:2])
    assert bounds["lbx"][2] == -1.0 and bounds["ubx"][2] == 1.0
    np.testing.assert_array_equal(bounds["lbg"], [-np.inf, 0.0, -np.inf])
    np.testing.assert_array_equal(bounds["ubg"], [np.inf, 0.0, np.inf])
    sol, _ = nlp.solve(x, np.zeros(0), **bounds)
    np.testing.assert_allclose(sol, [0.6, 0.4, 0.6], atol=1e-7)
    assert min(float(np.min(m)) for _, m in nlp.term_margins(sol, np.zeros(0))) > -1e-7


def test_frozen_bounds_refuse_a_frozen_row_that_does_not_hold():
    nlp = _three_rows()
    frozen = np.array([True, True, False])
    # a0 + a1 = 1.1: the sum row, which no free variable can repair, is off by 0.1
    assert nlp.frozen_bounds(np.array([0.7, 0.4, 0.0]), np.zeros(0), frozen) is None
    # within IPOPT's constr_viol_tol it is accepted
    assert nlp.frozen_bounds(np.array([0.6 + 5e-8, 0.4, 0.0]), np.zeros(0), frozen) is not None


def test_the_solver_is_built_on_the_first_solve_only():
    """Evaluating, freezing and checking a point need no solver; a start that already
    holds every row is recognised (``holds``) and costs no IPOPT construction."""
    nlp = _three_rows()
    frozen = np.array([True, True, False])
    x = np.array([0.6, 0.4, 0.6])  # every row holds: a0 + a1 = 1, b = a0, a1 >= 0.2
    bounds = nlp.frozen_bounds(x, np.zeros(0), frozen)
    assert nlp.holds(x, np.zeros(0), lbg=bounds["lbg"], ubg=bounds["ubg"])
    assert not nlp.holds(np.array([0.6, 0.4, 0.5]), np.zeros(0))  # b = a0 violated by 0.1
    assert not nlp.holds(np.array([0.6, 0.4, 1.5]), np.zeros(0))  # b beyond its bound
    nlp.term_margins(x, np.zeros(0))
    assert not nlp._built
    nlp.solve(x, np.zeros(0))
    assert len(nlp._built) == 1


def test_the_jacobian_pattern_matches_the_solvers_jacobian():
    """``jac_rows`` / ``jac_cols`` come from the structural pattern (no derivatives); they
    equal the pattern of the ``jac_g`` Function IPOPT gets."""
    ws = NLPWorkspace()
    q = ws.var("q", 3, -1.0, 1.0, 0.0)
    r = ws.var("r", 2, -1.0, 1.0, 0.0)
    ws.eq("plane", q[0] + r[1], 0)
    ws.ineq("floor", r[0] - 0.1, 0)
    ball = coal.Sphere(0.05)
    ws.add_geometry(CollisionObject("k0/ball", ball, "k0/src", pin.SE3.Identity()),
                    symbolic_pose_vector(q, ca.SX.eye(3)))
    ws.add_geometry(CollisionObject("world/wall", coal.Box(0.1, 1.0, 1.0), None,
                                    pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.0]))), None)
    ws.distance("k0/ball", "world/wall", 0.01, 0)
    ws.add_cost("small", ca.vertcat(q, r), 1.0)
    for nlp in (_three_rows(), compile_nlp(ws)):
        jac = nlp.options["jac_g"].sparsity_out(1)
        rows, cols = (np.array(v, int) for v in jac.get_triplet())
        assert sorted(zip(rows, cols, strict=True)) == \
            sorted(zip(nlp.jac_rows, nlp.jac_cols, strict=True))


def test_pair_screen_keeps_one_pair_per_body_pair_with_the_largest_margin():
    ws = NLPWorkspace()
    q = ws.var("q", 3, -1.0, 1.0, 0.0)
    pose = symbolic_pose_vector(q, ca.SX.eye(3))
    ball = coal.Sphere(0.05)
    # the same sphere on the same source under two keyframes' tags, and one offset
    ws.add_geometry(CollisionObject("k0/ball", ball, "k0/src", pin.SE3.Identity()), pose)
    ws.add_geometry(CollisionObject("k1/ball", ball, "k1/src", pin.SE3.Identity()), pose)
    ws.add_geometry(CollisionObject("k1/ball_offset", ball, "k1/src",
                                    pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))), pose)
    ws.add_geometry(CollisionObject("world/wall", coal.Box(0.1, 1.0, 1.0), None,
                                    pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.0]))), None)
    ws.distance("k0/ball", "world/wall", 0.01, 0)
    ws.distance("k1/ball", "world/wall", 0.02, 1)
    ws.distance("world/wall", "k1/ball_offset", 0.01, 1)
    screen = PairScreen(ws)
    assert screen.pairs == [("k1/ball", "world/wall", 0.02, 1),
                            ("world/wall", "k1/ball_offset", 0.01, 1)]
    np.testing.assert_array_equal(screen.margins, [0.02, 0.01])
    # the kept pairs' distances are the coal distances of those bodies
    d = screen.distances(np.array([0.5, 0.0, 0.0]), 10.0)
    np.testing.assert_allclose(d, [0.5 - 0.05 - 0.05] * 2, atol=1e-6)


def _ball_screen(numeric: bool):
    """Three balls of one source and two walls and a box; ``numeric``: no variables, the
    balls' source pose given by a pose function (as a motion's numeric check screens)."""
    ws = NLPWorkspace()
    if numeric:
        pose = np.concatenate([[0.1, -0.2, 0.3], np.eye(3).ravel(order="F")])
    else:
        pose = symbolic_pose_vector(ws.var("q", 3, -1.0, 1.0, 0.0), ca.SX.eye(3))
    for i, r in enumerate((0.05, 0.1, 0.02)):
        ws.add_geometry(CollisionObject(f"ball{i}", coal.Sphere(r), "src",
                                        pin.SE3(np.eye(3), np.array([0.0, 0.15 * i, 0.0]))),
                        pose)
    walls = [("wall_x", coal.Box(0.1, 1.0, 1.0), [0.6, 0.0, 0.0]),
             ("wall_y", coal.Box(1.0, 0.1, 1.0), [0.0, 0.7, 0.0]),
             ("block", coal.Box(0.2, 0.2, 0.2), [-0.3, -0.3, 0.1])]
    for name, g, p in walls:
        ws.add_geometry(CollisionObject(name, g, None, pin.SE3(np.eye(3), np.array(p))), None)
    for i in range(3):
        for j, (name, _, _) in enumerate(walls):
            ws.distance(f"ball{i}", name, 0.01 * (i + j), 0)
    return PairScreen(ws, pose_fn=(lambda x: pose) if numeric else None)


@settings(max_examples=40, deadline=None)
@given(x=st.lists(st.floats(-0.6, 0.6), min_size=3, max_size=3),
       cutoff=st.floats(0.0, 1.0), mask=st.lists(st.booleans(), min_size=9, max_size=9))
def test_least_clearance_is_the_least_screened_distance_minus_margin(x, cutoff, mask):
    """``least_clearance`` (coal only while a bound could set the minimum) equals the
    minimum of ``distances`` (coal for every pair below the cutoff) minus the margins."""
    screen = _ball_screen(numeric=False)
    x, mask = np.array(x), np.array(mask)
    expect = float(np.min((screen.distances(x, cutoff) - screen.margins)[mask],
                          initial=np.inf))
    assert screen.least_clearance(x, cutoff, mask) == pytest.approx(expect, abs=1e-12)
    assert screen.least_clearance(x, cutoff) == pytest.approx(
        float(np.min(screen.distances(x, cutoff) - screen.margins)), abs=1e-12)


def test_a_numeric_workspace_screens_the_poses_it_was_given():
    """A screen of a workspace without variables whose pose function gives the sources'
    poses (a motion's numeric check): its distances are those of the same shapes with the
    variables at those values."""
    numeric, symbolic = _ball_screen(numeric=True), _ball_screen(numeric=False)
    np.testing.assert_allclose(numeric.distances(np.zeros(0), 10.0),
                               symbolic.distances(np.array([0.1, -0.2, 0.3]), 10.0),
                               atol=1e-12)


def test_a_feasibility_question_stops_at_the_first_feasible_iterate():
    s = _Stopper(1, 1)
    s.arm(np.inf, np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([np.inf]),
          feasible_only=True)
    assert not _iterate(s, [0.3], 2.0, [-0.1])  # g >= 0 violated: go on
    assert _iterate(s, [0.4], 3.0, [0.2])
    assert s.named({"return_status": "User_Requested_Stop"})["return_status"] == \
        "Feasible_Found"
    assert s.returned_x(np.array([9.0])) == [0.4]
    s.arm(np.inf, np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([np.inf]))
    assert not _iterate(s, [0.4], 3.0, [0.2])  # an optimisation goes on


def test_kinematic_bounds_free_exactly_the_statics_rows():
    ws = NLPWorkspace()
    q = ws.var("q", 2, -1.0, 1.0, 0.0)
    ws.eq("reach", q[0] - 0.5, 0)
    with ws.statics():
        ws.ineq("torque", ca.vertcat(0.1 - q[1], q[1] + 0.1), 0)
        with ws.statics():
            ws.ineq("nested", q[0] + q[1], 0)
    ws.ineq("clear", q[1] + 0.9, 0)
    assert [t.statics for t in ws.terms] == [False, True, True, False]
    nlp = compile_nlp(ws)
    b = nlp.kinematic_bounds()
    np.testing.assert_array_equal(b["lbg"], [0.0, -np.inf, -np.inf, -np.inf, 0.0])
    np.testing.assert_array_equal(b["ubg"], [0.0, np.inf, np.inf, np.inf, np.inf])
    np.testing.assert_array_equal(nlp.lbg, [0.0, 0.0, 0.0, 0.0, 0.0])  # the NLP's own


def test_a_near_start_solves_with_a_small_monotone_barrier_to_the_same_point():
    """``solve(near=True)``: a second IPOPT on the same problem with a monotone barrier
    from ``NEAR_MU_INIT``, built once. From a start that nearly holds every row it
    reaches what the default solve reaches: min b^2 s.t. a0 + a1 = 1, b = a0, a1 >= 0.2
    has a = (0, 1), b = 0 (both stop within the stall rule's 1e-3 of it)."""
    from lgp_force.nlp.solver import NEAR_MU_INIT

    nlp = _three_rows()
    x0 = np.array([0.05, 0.96, 0.05])
    x_def, _ = nlp.solve(x0, np.zeros(0))
    x_near, _ = nlp.solve(x0, np.zeros(0), near=True)
    np.testing.assert_allclose(x_near, [0.0, 1.0, 0.0], atol=1e-3)
    np.testing.assert_allclose(x_def, [0.0, 1.0, 0.0], atol=1e-3)
    assert len(nlp._near) == 1 and nlp._near[0] is not nlp.solver
    assert nlp._near[0].name() == "near"
    assert NEAR_MU_INIT < 0.1  # IPOPT's default first barrier
    nlp.solve(x0, np.zeros(0), near=True)
    assert len(nlp._near) == 1
