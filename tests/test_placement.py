"""``lgp_force.physics.placement``: where a weight can stand on the beam clear of the spanner on
the nut, against a hand calculation and a brute-force scan with coal built here from the
scene's parts."""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest

import domains.nut as nut
from domains.nut.scene import WEIGHT_RADIUS
from lgp_force.nlp.clearance import COLLISION_MARGIN
from lgp_force.physics.placement import SLAB, clear_place


@pytest.fixture(scope="module")
def problem():
    return nut.problem("fixturing", without=("second_arm",), seed=0)


def _u_star(problem) -> float:
    """Hand calculation: the spanner's jaws (0.03 m boxes centred 0.003 m behind the nut's
    axis, inner faces at +-R = radius.nut) end 0.018 m beyond the axis on the open side;
    the weight (radius r) best faces that side, and its axis must keep r + margin from
    the jaws' inner tip corners (0.018, +-R): u* = 0.018 + sqrt((r + margin)^2 - R^2)."""
    R = problem.scene.params["radius.nut"]
    return 0.018 + math.sqrt((WEIGHT_RADIUS + COLLISION_MARGIN) ** 2 - R ** 2)


@pytest.mark.parametrize("weight", ["weight_light", "weight_medium", "weight_heavy"])
def test_clear_place_is_the_hand_calculation(problem, weight):
    region = problem.scene.regions[0]
    place = clear_place(problem, problem.data.task_for("twist_nut_tool"), "beam", weight,
                        region)
    u_star = _u_star(problem)  # 0.0614 m
    # sound (an outer bound: never past the true edge) and within one slab of it
    assert u_star - SLAB - 1e-9 <= place.lo[0] <= u_star
    assert place.hi[0] == pytest.approx(region.hi[0])
    assert (place.lo[1], place.hi[1]) == pytest.approx((region.lo[1], region.hi[1]))
    assert "clear of the spanner" in place.note


def _min_distance(problem, u: float, theta: float) -> float:
    """The least signed distance between the spanner's parts on the nut (J on the nut's top
    face, z_J into the nut, turned by theta) and the weight standing upright at u on the
    beam's top, in the beam's frame."""
    scene = problem.scene
    beam, spanner = scene.movable("beam"), scene.movable("spanner")
    weight = scene.movable("weight_light")
    X_F = beam.frame("nut_top")
    R_J = X_F.rotation @ np.diag([1.0, -1.0, -1.0]) @ pin.rpy.rpyToMatrix(0, 0, theta)
    X_spanner = pin.SE3(R_J, X_F.translation) * problem.data.tool.X_OJ.inverse()
    X_weight = beam.frame("top") * pin.SE3(np.eye(3), np.array([u, 0.0, 0.0]))
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    out = np.inf
    for pw in weight.parts:
        Xw = X_weight * pw.X_OP
        for ps in spanner.parts:
            Xs = X_spanner * ps.X_OP
            res.clear()
            out = min(out, coal.distance(
                ps.shape.to_coal(), coal.Transform3s(Xs.rotation, Xs.translation),
                pw.shape.to_coal(), coal.Transform3s(Xw.rotation, Xw.translation), req, res))
    return out


def test_every_certified_place_collides_at_every_angle(problem):
    """Brute force over 720 angles: below the certified edge no angle keeps the margin; 1 mm
    past the hand-calculated edge one does (the bound is tight)."""
    region = problem.scene.regions[0]
    place = clear_place(problem, problem.data.task_for("twist_nut_tool"), "beam",
                        "weight_light", region)
    thetas = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    for u in np.linspace(region.lo[0], place.lo[0], 6):
        best = max(_min_distance(problem, u, t) for t in thetas)
        assert best < COLLISION_MARGIN, (u, best)
    u = _u_star(problem) + 1e-3
    assert max(_min_distance(problem, u, t) for t in thetas) >= COLLISION_MARGIN


def test_a_place_wholly_blocked_prunes_the_action(problem):
    """A place that ends before the clear edge holds no plan: the relaxation prunes with
    the reason, and the success bound is 0."""
    from dataclasses import replace

    from lgp_force.physics.chain import FixtureState
    from lgp_force.physics.relaxation import check_action, success_bound

    region = problem.scene.regions[0]
    r = replace(region, hi=(0.055, region.hi[1]))
    prob = replace(problem, scene=replace(problem.scene, regions=(r,)))
    state = FixtureState("table", loads=("weight_medium",))
    res = check_action(prob, "tool", state)
    assert not res.feasible and res.proven
    assert "weight_medium cannot stand on beam_top" in res.reason
    assert success_bound(prob, "tool", state).p_max == 0.0
