"""Timing a carry within what its grasp holds: the payload's inertia, not only its weight.

The payload terms of the keyframe and motion NLPs are quasi-static: the grasp holds the
carried object's weight ``m g`` at its centre of mass. Executed at the polyline's
time-optimal timing (the Franka's joint acceleration limits, ``timing.py``), a carry
accelerates the object's centre of mass by a_com, and the hand must supply

    f_W = m (a_com - g),   tau_W = (p_com - p_T) x f_W          (about the TCP, world axes)

(the object's own rotational inertia left out: its weight's lever dominates). Measured in
simulation (issue 25): the 4.4 kg weight, grasped near its top, 0.073 m above its centre
of mass, met 7.5 m/s^2 in its transfer; its pads' torsion (2 mu N c r = 0.28 N m at 70 N)
holds the swing that gives only up to 0.9 m/s^2, and the weight swung out of the hand.

``carry_time_scale`` stretches a carrying motion's times by the least factor k >= 1 that
keeps the grasp within its limit surface along the whole timed path. Stretching time by k
scales every acceleration by 1 / k^2 (velocities by 1 / k), so the timed path stays
within the joint limits and a_com(t; k) = a_com(t / k; 1) / k^2: the check at k needs no
new timing, only the unit-k samples scaled.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lgp_force import mechanics as mech
from lgp_force.timing import segment_profile

#: samples per segment of the timed path (each segment's trapezoid)
SAMPLES = 24
#: the largest stretch looked for; beyond it the carry keeps it (and the checker decides)
K_MAX = 8.0
#: the grasp's utilisation the stretched carry may reach: the executed path lags and
#: overshoots the planned one (measured in simulation: at 0.98 the 3.5 kg weight's pads
#: turned 5.2 degrees in a carry that held at 0.8)
U_MAX = 0.8


def _com_track(rm, path: np.ndarray, t: np.ndarray, com_T) -> tuple:
    """Centre-of-mass positions p_com, TCP positions p_T and rotations R_T at SAMPLES
    instants per segment of the unit-k timing (each segment's trapezoid,
    ``timing.segment_profile``), and those instants."""
    data = rm.model.createData()
    ee = rm.frame_id(rm.ee_frame)
    times, p_com, p_T, R_T = [], [], [], []
    com_T = np.asarray(com_T, float)
    for i in range(len(path) - 1):
        T = t[i + 1] - t[i]
        prof = segment_profile(path[i + 1] - path[i], rm.v_max, rm.a_max, T)
        for s in np.linspace(0.0, 1.0, SAMPLES, endpoint=False):
            q = path[i] + prof(s * T)[0] * (path[i + 1] - path[i])
            pin.framesForwardKinematics(rm.model, data, q)
            X = data.oMf[ee]
            times.append(t[i] + s * T)
            p_T.append(X.translation.copy())
            R_T.append(X.rotation.copy())
            p_com.append(X.act(com_T))
    return np.array(times), np.array(p_com), np.array(p_T), np.array(R_T)


def carry_time_scale(rm, path: np.ndarray, t: np.ndarray, payload) -> float:
    """The least stretch k in [1, K_MAX] of a carrying motion's waypoint times ``t`` [s]
    (path ``path``, the arm's model ``rm``) at which its payload's grasp (``payload``:
    ``motion.Payload``) holds the weight and the inertia of the carried object at every
    sampled instant (module docstring): the grasp limit surface of ``mechanics.grasp_margins``
    with the pressure carrying the tilt, as the motion NLP's payload terms, at utilisation
    ``U_MAX`` at most."""
    path = np.asarray(path, float)
    t = np.asarray(t, float)
    if len(path) < 2 or t[-1] <= 0.0:
        return 1.0
    times, p_com, p_T, R_T = _com_track(rm, path, t, payload.com_T)
    # a_com by central differences over the samples (unit k)
    a = np.zeros_like(p_com)
    dt1, dt2 = np.diff(times)[:-1], np.diff(times)[1:]
    v1 = (p_com[1:-1] - p_com[:-2]) / dt1[:, None]
    v2 = (p_com[2:] - p_com[1:-1]) / dt2[:, None]
    a[1:-1] = (v2 - v1) / (0.5 * (dt1 + dt2))[:, None]
    g_up = np.array([0.0, 0.0, 9.81])

    # the wrench in the TCP frame, w_T = (R^T f, R^T (r x f)) with f = m (a / k^2 + g):
    # linear in the acceleration part, so both parts are rotated once
    r = p_com - p_T
    Rt = np.transpose(R_T, (0, 2, 1))
    axes = mech.tilt_axes(payload.round_axis)
    c, rp = payload.c, payload.pad_radius
    mu, N = payload.mu * U_MAX, payload.grip_N * U_MAX

    def wrench(f):
        return np.concatenate([np.einsum("nij,nj->ni", Rt, f),
                               np.einsum("nij,nj->ni", Rt, np.cross(r, f))], axis=1)

    w_a, w_g = wrench(payload.mass * a), wrench(payload.mass * np.broadcast_to(g_up, a.shape))

    def holds(k: float) -> bool:
        """The grasp limit surface (``mechanics.grasp_margins``, the pressure carrying
        the tilt) at every sample, at stretch k."""
        w = w_g + w_a / k ** 2
        lhs = w[:, 0] ** 2 + w[:, 2] ** 2 + w[:, 4] ** 2 / (c * rp) ** 2
        if payload.round_axis is not None:
            lhs = lhs + w[:, 3 if payload.round_axis == "x" else 5] ** 2 / \
                payload.round_radius ** 2
        tilt = np.sum(w[:, list(axes)] ** 2, axis=1)
        return bool(np.all(lhs <= (2 * mu * N) ** 2) and np.all(tilt <= (2 * N * rp) ** 2))

    if holds(1.0):
        return 1.0
    if not holds(K_MAX):
        return K_MAX
    lo, hi = 1.0, K_MAX
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if holds(mid) else (mid, hi)
    return hi
