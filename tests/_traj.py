"""Executed trajectories for hand-built plans (``lgp-force/plan@3``), without planner code.

Every segment between two waypoints is a quintic rest-to-rest blend ``q(t) = a + (b - a)
s(t/T)``, ``s(u) = 10 u^3 - 15 u^4 + 6 u^5``: its largest speed, acceleration and jerk are
``1.875 d/T``, ``(10 / sqrt 3) d/T^2`` and ``60 d/T^3`` for a joint travelling d, so T (a
whole number of steps ``DT``) is chosen from the Franka limits with 5 % to spare. Motions
run one after another in the plan's order, each action at the end of the motions before
it (the plan's sequence, no two arms at once).
"""

from __future__ import annotations

import math

import numpy as np

DT = 0.01  # [s]
V_MAX = np.array([2.175] * 4 + [2.61] * 3)  # [rad/s] URDF
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])  # [rad/s^2] datasheet
J_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])  # [rad/s^3]


def segment_duration(d: np.ndarray) -> float:
    """Steps x DT of a quintic blend over joint travels ``d`` within every limit."""
    d = np.abs(np.asarray(d, float))
    T = max(float(np.max(1.875 * d / V_MAX)), float(np.max(np.sqrt(10 / math.sqrt(3) * d
                                                                     / A_MAX))),
            float(np.max(np.cbrt(60.0 * d / J_MAX)))) * 1.05
    return max(1, math.ceil(T / DT)) * DT


def trajectory(W) -> tuple[list, list]:
    """Samples ``q``, ``qd`` every DT through the waypoints W (n, 7), stopping at each."""
    W = np.asarray(W, float)
    Q, Qd = [W[0]], [np.zeros(7)]
    for a, b in zip(W[:-1], W[1:], strict=True):
        T = segment_duration(b - a)
        n = int(round(T / DT))
        u = np.arange(1, n + 1) / n
        s = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
        sd = (30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4) / T
        Q.extend(a + s[:, None] * (b - a))
        Qd.extend(sd[:, None] * (b - a))
    Q[-1], Qd[-1] = W[-1], np.zeros(7)
    return [q.tolist() for q in Q], [v.tolist() for v in Qd]


def timed(plan: dict) -> dict:
    """``plan`` with every motion's ``traj``, ``t0_s`` and ``duration_s``, every action's
    ``t_s`` and the makespan, in the plan's sequence (from the waypoints ``q``)."""
    t = 0.0
    n = len(plan["actions"])
    for k in range(-1, n):
        for m in plan["motions"]:
            if m["after_action"] != k:
                continue
            q, qd = trajectory(m["q"])
            m.pop("t", None)
            m["traj"] = {"dt": DT, "q": q, "qd": qd}
            m["t0_s"] = t
            m["duration_s"] = (len(q) - 1) * DT
            t = round((t + m["duration_s"]) / DT) * DT
        if k + 1 < n:
            plan["actions"][k + 1]["t_s"] = t
    plan["execution_time_s"] = t
    return plan
