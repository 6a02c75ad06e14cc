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
#: the grasp's utilisation the stretched carry may reach (the planner's keyframe margin)
U_MAX = 0.98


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

    def holds(k: float) -> bool:
        f = payload.mass * (a / k ** 2 + g_up)
        for i in range(len(f)):
            w_W = np.r_[f[i], np.cross(p_com[i] - p_T[i], f[i])]
            R = R_T[i]
            w_T = np.r_[R.T @ w_W[:3], R.T @ w_W[3:]]
            m = mech.grasp_margins(w_T, U_MAX * payload.grip_N, mu=payload.mu * U_MAX,
                                   r=payload.pad_radius, c=payload.c,
                                   round_axis=payload.round_axis,
                                   part_radius=payload.round_radius)
            if m["ellipsoid"] < 0.0 or m["tilt"] < 0.0:
                return False
        return True

    if holds(1.0):
        return 1.0
    if not holds(K_MAX):
        return K_MAX
    lo, hi = 1.0, K_MAX
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if holds(mid) else (mid, hi)
    return hi
