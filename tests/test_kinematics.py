"""CasADi SX kinematics vs Pinocchio (DESIGN section 2): FK, frame Jacobians, g(q)."""

import time

import numpy as np
import pinocchio as pin
import pytest

from lgp_force.model.robot import load_panda
from lgp_force.nlp.kinematics import SymbolicKinematics

BASES = [
    pin.SE3(np.eye(3), np.array([0.0, 0.30, 0.0])),
    pin.SE3(pin.rpy.rpyToMatrix(0.2, -0.1, 2.5), np.array([0.4, -0.3, 0.15])),
]
FRAMES = ["panda_hand_tcp", "panda_link4", "panda_hand", "panda_link7"]


@pytest.mark.parametrize("base", range(len(BASES)))
def test_fk_jacobian_gravity_match_pinocchio(base):
    robot = load_panda("arm", BASES[base])
    kin = SymbolicKinematics(robot)
    data = robot.model.createData()
    rng = np.random.default_rng(base)
    err = 0.0
    for _ in range(60):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        pin.framesForwardKinematics(robot.model, data, q)
        for f in FRAMES:
            fid = robot.frame_id(f)
            p, R = kin.fk(f)(q)
            err = max(err, np.abs(np.array(p).ravel() - data.oMf[fid].translation).max(),
                      np.abs(np.array(R) - data.oMf[fid].rotation).max())
            J = pin.computeFrameJacobian(robot.model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            err = max(err, np.abs(np.array(kin.jacobian(f)(q)) - J).max())
        g = pin.computeGeneralizedGravity(robot.model, data, q)
        err = max(err, np.abs(np.array(kin.gravity(q)).ravel() - g).max())
    assert err <= 1e-9


def test_stacked_frame_poses_match_pinocchio_with_one_chain():
    """``frames_fk``: every capsule frame's pose at once, equal to Pinocchio's; fewer SX
    nodes than one ``fk`` per frame (the joints they share are computed once)."""
    import casadi as ca

    robot = load_panda("arm", BASES[1])
    kin = SymbolicKinematics(robot)
    frames = tuple(dict.fromkeys(c.frame for c in robot.capsules))
    data = robot.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        pin.framesForwardKinematics(robot.model, data, q)
        v = np.array(kin.frames_fk(frames)(q)).ravel()
        for i, f in enumerate(frames):
            X = data.oMf[robot.frame_id(f)]
            np.testing.assert_allclose(v[12 * i:12 * i + 3], X.translation, atol=1e-12)
            np.testing.assert_allclose(v[12 * i + 3:12 * i + 12].reshape(3, 3, order="F"),
                                       X.rotation, atol=1e-12)
    q = ca.SX.sym("q", robot.nq)
    one = ca.Function("one", [q], [kin.frames_fk(frames)(q)]).n_nodes()
    each = ca.Function("each", [q], [ca.vertcat(*(ca.vertcat(p, ca.vec(R)) for p, R in (
        kin.fk(f)(q) for f in frames)))]).n_nodes()
    assert one < each / 2


def test_base_pose_is_folded_in():
    robot = load_panda("arm", BASES[1])
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_home)
    X0 = data.oMf[robot.frame_id("panda_link0")]
    assert np.allclose(X0.homogeneous, BASES[1].homogeneous, atol=1e-12)


def test_jacobian_matches_finite_differences_of_fk():
    robot = load_panda("arm", BASES[0])
    kin = SymbolicKinematics(robot)
    q = robot.q_home + 0.1
    J = np.array(kin.jacobian("panda_hand_tcp")(q))
    h = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        p1 = np.array(kin.fk("panda_hand_tcp")(q + dq)[0]).ravel()
        p0 = np.array(kin.fk("panda_hand_tcp")(q - dq)[0]).ravel()
        assert np.allclose((p1 - p0) / (2 * h), J[:3, i], atol=1e-7)


def test_capsules_merge_cylinder_and_spheres():
    robot = load_panda("arm")
    assert len(robot.capsules) == 13
    hand = [c for c in robot.capsules if c.frame == "panda_hand"][0]
    assert hand.radius == pytest.approx(0.05) and hand.half_length == pytest.approx(0.075)


def test_fk_jacobian_timing(capsys):
    robot = load_panda("arm")
    kin = SymbolicKinematics(robot)
    fk, jac = kin.fk("panda_hand_tcp"), kin.jacobian("panda_hand_tcp")
    q = robot.q_home
    n = 2000
    t = time.perf_counter()
    for _ in range(n):
        fk(q)
        jac(q)
    dt = (time.perf_counter() - t) / n
    with capsys.disabled():
        print(f"\nFK + Jacobian (casadi Function call from Python): {dt * 1e6:.1f} us")
    assert dt < 5e-3
