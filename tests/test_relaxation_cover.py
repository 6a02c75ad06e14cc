"""The statics relaxation on stages that are not symmetric about the task axis (issue 26).

A fixed exerter angle is no outer bound once the stage has sideways parts: the nominal
relaxation would prune feasible skeletons. ``relaxation._cover_chains`` covers the angle by
intervals (the wrench turned with (cos, sin) in the arc's convex hull and McCormick
envelopes). Checked here against a brute-force scan that does not use the relaxation at
all: the cap's top grasp (pads mu 0.6, up to 70 N, round about its axis, R = 0.02 m) must
hold the push-twist plus a sideways force and torque on the cap; for every angle theta of
the grasp about the cap axis, every push and grasp height on a grid, the largest twist
scale s the checker's own limit surface (``check.grasp_utilisation``, a convex quadratic in
s) admits -- a lower bound of the true optimum. Sound: the cover's capacity is at least
the scan's, and it never prunes where the scan holds. Tight where it decides: cases 5 %
either side of 1 (the scan's twist rescaled), and 1 %, are decided the right way.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import domains.bottle as bottle
from lgp_force.check.plan_check import grasp_utilisation
from lgp_force.model.tasks import WrenchStage
from lgp_force.physics import relaxation as rx
from lgp_force.physics.chain import FixtureState

THETA = np.linspace(-math.pi, math.pi, 121)
PUSH = np.linspace(10.0, 40.0, 16)


@pytest.fixture(scope="module")
def problem():
    return bottle.problem("push-twist", seed=0)


def _task(problem, *, side=0.0, torque=0.0, twist=None, h=None):
    """The push-twist with a fixed sideways force ``side`` [N] along x_F and torque
    ``torque`` [N m] about x_F (stage parameters with equal bounds), the twist ``twist``
    [N m] (the scaled part), the grasp height fixed at ``h`` [m] when given."""
    t = problem.data.task
    w0 = t.stage.w0 if twist is None else (0.0, 0.0, 0.0, 0.0, 0.0, twist)
    stage = WrenchStage("push_twist_side", w0,
                        basis=(*t.stage.basis, (1.0, 0, 0, 0, 0, 0), (0, 0, 0, 1.0, 0, 0)),
                        params=("push", "side", "tilt"),
                        bounds=(*t.stage.bounds, (side, side), (torque, torque)),
                        units=("N", "N", "N m"), band="push")
    grasp = t.grasp if h is None else replace(t.grasp, h_range=(h, h))
    return replace(t, stage=stage, grasp=grasp)


def _with(problem, task):
    return replace(problem, data=replace(problem.data, task=task))


def scan(problem, task) -> np.ndarray:
    """Per angle of ``THETA``: the largest twist scale the top grasp on the cap holds over
    the push grid and the grasp's heights (the exertion chain alone; grip at its max)."""
    P = problem.scene.params
    obj = problem.scene.movable("bottle")
    spec = task.grasp
    X_OG, X_OF = obj.frame(spec.frame), obj.frame(task.frame)
    prm = dict(grip_N=P["grip.max"], mu=P["friction.pad.cap"], pad_radius=P["radius.pad"],
               c=0.6, round_axis="z", round_radius=spec.round_radius)
    w0 = np.asarray(task.stage.w0, float)
    side, torque = task.stage.bounds[1][0], task.stage.bounds[2][0]
    down = np.diag([1.0, -1.0, -1.0])  # z_T = -z_F (GraspSpec.nominal_X_FT), x_T = x_F
    hs = np.unique(np.linspace(*spec.h_range, 3))
    best = np.zeros(len(THETA))
    for k, th in enumerate(THETA):
        Rz = pin_rz(th)
        R_OT = X_OG.rotation @ Rz @ down
        for h in hs:
            p_OT = X_OG.translation + X_OG.rotation @ np.array([0.0, 0.0, h])
            for F in PUSH:
                def w_T(s, F=F, R_OT=R_OT, p_OT=p_OT):
                    w = s * w0 + np.array([side, 0.0, -F, torque, 0.0, 0.0])
                    f, tau = X_OF.rotation @ w[:3], X_OF.rotation @ w[3:]
                    tau = tau + np.cross(X_OF.translation - p_OT, f)
                    return np.concatenate([R_OT.T @ f, R_OT.T @ tau])
                u0, u1, u2 = (grasp_utilisation(w_T(s), **prm) for s in (0.0, 1.0, 2.0))
                if u0 > 1.0:
                    continue
                a, b = (u2 - 2 * u1 + u0) / 2, (u1 - u0) - (u2 - 2 * u1 + u0) / 2
                s = (-b + math.sqrt(b * b - 4 * a * (u0 - 1))) / (2 * a) if a > 1e-15 else \
                    rx.SCALE_MAX
                best[k] = max(best[k], min(s, rx.SCALE_MAX))
    return best


def pin_rz(th: float) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cover(problem, task, chains=("exertion",)):
    state = FixtureState("red_mat")
    axis, why = rx._free_angle(problem, "grasp", state, task)
    assert axis is not None and not why
    ch = rx._Chains(problem, "grasp", state, task, None, True, {}, axis)
    return rx._cover_chains(problem, ch, chains, task, None, axis)


@pytest.mark.parametrize("side,torque", [(100.0, 0.0), (40.0, 0.2), (100.0, 1.5)])
def test_cover_is_sound_against_the_scan(problem, side, torque):
    task = _task(problem, side=side, torque=torque)
    s_scan = scan(problem, task)
    res = cover(_with(problem, task), task)
    assert res.proven
    if s_scan.max() >= 1.0:
        assert res.feasible, (s_scan.max(), res.reason)
        assert res.scale_max >= s_scan.max() - 1e-6
    if not res.feasible:  # a certificate: no angle of the scan holds the twist
        assert s_scan.max() < 1.0 and "certified" in res.reason
        assert res.scale_max >= s_scan.max() - 1e-6


def test_a_fixed_angle_would_prune_a_feasible_stage(problem):
    """100 N sideways: at the nominal angle (theta = 0) it lies in the pads' plane, beyond
    2 mu N = 84 N; turned a quarter it is along the pad normal (the fingers' geometry).
    The cover keeps the action, with the scan's capacity."""
    task = _task(problem, side=100.0)
    s_scan = scan(problem, task)
    assert s_scan[np.argmin(np.abs(THETA))] < 1.0 < s_scan.max()
    res = cover(_with(problem, task), task)
    assert res.feasible and res.proven
    assert res.scale_max == pytest.approx(s_scan.max(), rel=1e-3)
    assert res.band is not None and res.band[0] == pytest.approx(10.0, abs=1e-6)


@pytest.mark.parametrize("target", [0.95, 0.99, 1.01, 1.05])
def test_cover_decides_near_the_boundary(problem, target):
    """Grasp height fixed (no offset envelope): 70 N sideways and 0.3 N m about x_F, and
    the twist scaled so that the scan's best angle holds ``target`` times it."""
    base = _task(problem, side=70.0, torque=0.3, h=0.0045)
    s0 = scan(problem, base).max()
    twist = base.stage.w0[5] * s0 / target
    task = _task(problem, side=70.0, torque=0.3, h=0.0045, twist=twist)
    s_scan = scan(problem, task)
    assert s_scan.max() == pytest.approx(target, rel=1e-6)
    res = cover(_with(problem, task), task)
    assert res.proven and res.feasible is (target > 1.0), res.reason
    if not res.feasible:
        assert "a cover of" in res.reason and "certified by a conic solver" in res.reason


@pytest.mark.parametrize("contact", ["grasp", "tool", "palm", "fingertips"])
def test_an_asymmetric_stage_of_zero_adds_nothing(problem, contact):
    """The stage declared with its sideways parts at 0: the cover (grasp, tool) or the
    exact program (patches) gives the symmetric relaxation's capacity and band."""
    state = FixtureState("red_mat")
    sym = rx.check_action(problem, contact, state)
    task = _task(problem)
    res = rx.check_action(_with(problem, task), contact, state, task=task)
    assert res.proven and res.feasible == sym.feasible
    assert res.scale_max == pytest.approx(sym.scale_max, rel=1e-4)
    assert res.band == pytest.approx(sym.band, abs=1e-4)


def test_where_it_must_abstain_it_says_why_and_tried_records_it(problem, capsys):
    """A second arm's side grasp on the bottle has a free angle of its own: abstained, the
    reason printed and kept in ``tried`` (the skeleton is then solved by the NLP)."""
    import lgp_force

    p = bottle.problem("fixturing", seed=0)
    task = _task(p, side=1.0)
    p = _with(p, task)
    res = rx.check_action(p, "grasp", FixtureState("table", held_by="left"), task=task)
    assert not res.proven and res.feasible
    assert "free angle" in res.reason and "not symmetric about the task axis" in res.reason
    plan = lgp_force.solve(p, seed=0, progress=True)
    held = [t for t in plan.tried if t.strategy[0].startswith("hold(")]
    assert held and all("statics relaxation abstained (not pruned:" in t.reason for t in held)
    assert "statics relaxation abstained" in capsys.readouterr().err
