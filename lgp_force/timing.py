"""Time parameterisation of a joint-space polyline within velocity and acceleration limits.

A motion is executed as the straight joint-space segments between its waypoints (the path
the planner and the checker verify). A polyline has a corner at every interior waypoint,
where the direction of motion jumps, so any non-zero speed there needs an infinite
acceleration: the time-optimal traversal of a polyline under box limits stops at every
waypoint, and within a segment ``q(s) = q_a + s (q_b - q_a)`` it is bang-coast-bang in s.
This is what TOPP-RA would return on the polyline itself; a spline through the waypoints
would be faster but would leave the checked path, so we time the polyline exactly.

Per segment, joint j travels ``d_j = |dq_j|``; with limits ``v_j`` [rad/s], ``a_j`` [rad/s^2]
the rest-to-rest minimum time of that joint alone is

    T_j = 2 sqrt(d_j / a_j)            if d_j <= v_j^2 / a_j   (triangular profile)
    T_j = d_j / v_j + v_j / a_j        otherwise               (trapezoidal profile)

and the segment takes ``T = max_j T_j`` (all joints share the one profile in s, scaled, so
each stays within its own limits).
"""

from __future__ import annotations

import numpy as np


def segment_time(dq: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> float:
    """Rest-to-rest minimum time [s] of one straight joint-space segment ``dq`` [rad]."""
    d = np.abs(np.asarray(dq, float))
    v = np.asarray(v_max, float)
    a = np.asarray(a_max, float)
    tri = d <= v * v / a
    t = np.where(tri, 2.0 * np.sqrt(d / a), d / v + v / a)
    return float(np.max(t)) if t.size else 0.0


def polyline_times(path: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """Time at each waypoint of ``path`` (n, nq) [s from the start], stopping at each one.

    >>> polyline_times(np.array([[0.0], [1.0]]), np.array([1.0]), np.array([1.0]))
    array([0., 2.])
    """
    path = np.asarray(path, float)
    dts = [segment_time(b - a, v_max, a_max) for a, b in zip(path[:-1], path[1:], strict=True)]
    return np.concatenate([[0.0], np.cumsum(dts)])



def segment_profile(dq: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, T: float):
    """``s(tau), ds/dtau`` on [0, T] of the rest-to-rest traversal of a straight segment
    ``dq`` in time T: the trapezoid (or triangle) of its binding joint -- the joint whose
    own minimum time ``segment_time`` is -- scaled to T (the executed profile of a timed
    polyline: every joint follows it, each within its own limits)."""
    d = np.abs(np.asarray(dq, float))
    v = np.asarray(v_max, float)
    a = np.asarray(a_max, float)
    if T <= 0.0 or not np.any(d > 0):
        return lambda tau: (1.0, 0.0)
    tri = d <= v * v / a
    Tj = np.where(tri, 2.0 * np.sqrt(d / a), d / v + v / a)
    j = int(np.argmax(Tj))
    ta = T * (0.5 if tri[j] else (v[j] / a[j]) / Tj[j])  # the accelerating share of T
    peak = 1.0 / (T - ta)  # ds/dtau while coasting: the trapezoid's area is 1

    def profile(tau: float) -> tuple[float, float]:
        tau = min(max(tau, 0.0), T)
        if tau < ta:
            return 0.5 * peak * tau ** 2 / ta, peak * tau / ta
        if tau > T - ta:
            r = T - tau
            return 1.0 - 0.5 * peak * r ** 2 / ta, peak * r / ta
        return 0.5 * peak * ta + peak * (tau - ta), peak

    return profile
