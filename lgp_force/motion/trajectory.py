"""Executed trajectories: one motion's path made smooth and timed as fast as the Panda allows.

A motion of a plan is a polyline of joint waypoints (``motion.paths``, the sampling planner's
RRT-Connect). Stopping at every corner of it (``timing.py``) is what a polyline needs and
what no robot should do. This module turns the waypoints into the trajectory the robot
runs:

**Path.** A clamped cubic B-spline ``q(u)`` (C2) whose control polygon is the waypoint
polyline (:class:`BSplinePath`). It starts and ends exactly at the motion's first and last
waypoints, with its tangent along the first / last segment, and every piece of it lies in
the convex hull of four consecutive control points: it never strays further from the
polyline than its corners, and on collinear waypoints it *is* the polyline (approach and
retreat lines, straight joint lines). The knots follow the control points' chord lengths
(de Boor's averaging), so ``u`` runs at nearly constant joint-space speed. How closely the
path follows the polyline at each interior waypoint is its *hug level*
(:func:`control_polygon`): 0, the default on an empty hand's transit (``schedule.py``),
cuts a sharp corner (a turn of more than ``SHARP_TURN``, e.g. where a lifted transit turns
from its lift) by moving its control point ``CORNER_CUT`` of the way towards its
neighbours' midpoint, by at most ``CORNER_CUT_MAX`` per joint -- a turn of that radius is
taken faster; 1 keeps the waypoint as control point (the path passes about ``|P_i-1 - 2
P_i + P_i+1| / 6`` from it, 0.012 rad at a right angle of 0.05 rad steps); 2 and 3 add
control points ``HUG_EPS`` of each leg from it (eps times closer); ``STOP_LEVEL`` stops
there (the motion is timed in pieces, rest to rest at that waypoint, so between two stops
the trajectory runs on the polyline's own segment). The planner raises the level of the
corners next to a sample the independent checker finds in collision or off its line
(``schedule.py``), so a spline that cuts a corner into an obstacle converges to the
checked polyline, never to an accepted collision.

**Time law.** TOPP-RA (``toppra``, Pham & Pham 2018: the time-optimal path
parameterisation by reachability analysis, one 2-variable LP per stage with toppra's
Seidel solver) on ``x = u_dot^2``, ``v = u_ddot`` at gridpoints ``u_i``, with, per joint,

* velocity ``|q_u| u_dot <= v_max`` (URDF ``velocity``),
* acceleration ``|q_u v + q_uu x| <= a_max`` (Franka datasheet),
* torque ``|M(q) (q_u v + q_uu x) + C(q, q_u u_dot) q_u u_dot + g(q)| <= tau_max`` (URDF
  ``effort``), by Pinocchio's RNEA with the payload (a point mass at its centre of mass on
  the hand) in the arm's last body: ``tau = M q_u`` at ``(v, x) = (1, 0)``, ``M q_uu + C
  q_u q_u`` at ``(0, 1)``, ``g`` at ``(0, 0)``, so the J^T w of the payload's weight and
  inertia is in it;
* payload grasp (DESIGN 3(a)): the pads must transmit ``w = (f, c x f)`` with ``f = m (a_c
  - g)`` in the TCP frame, ``a_c = J_c (q_u v + q_uu x) + J_c_dot q_u x`` the classical
  acceleration of the centre of mass: linear in ``(v, x)``. The utilisation is ``U(w) =
  ||z||^2`` with ``z`` linear in ``f`` (:func:`_stage_rows`); ``U <= rho^2`` is kept by a
  polytope inside that ball whose facets crowd around the direction of ``z`` at rest at
  each gridpoint (:func:`cap_directions`: exact to 0.003 % there), so a grasp held at 99 %
  of its friction at rest can still be accelerated, slowly.

The torque and grasp rows join only when a law without them exceeds those limits (a law
that keeps a limit without its rows is optimal with them too). Where a limit is exceeded
at rest (the waypoints keep it, the spline between them may not), the corners there hug
the polyline one level more (:func:`time_motion`).

Limits enter at ``TimingOptions.plan_share`` of their values. TOPP-RA gives ``u(t)``
piecewise quadratic with a piecewise constant ``u_ddot``: unbounded jerk at its switches.
**Jerk.** The time law is averaged over a window ``w`` (``TimingOptions.jerk_window_s``):
``u~(t) = (1/w) int_{t-w}^{t} u(tau) dtau`` (``u = 0`` before the start, ``u = u_end``
after the end). Then ``u~' = (u(t) - u(t - w))/w``, ``u~'' = (u_dot(t) - u_dot(t - w))/w``,
``u~''' = (u_ddot(t) - u_ddot(t - w))/w``: the speed and acceleration stay within the range
of the original's over the window and ``|u~'''| <= 2 max|u_ddot| / w`` -- with the
datasheet's jerk-to-acceleration ratio of 500 1/s for every joint, ``w = 5 ms`` leaves the
jerk at 4/5 of its limit plus the path's own share (``q_uuu u~'^3 + 3 q_uu u~' u~''``;
checked below). The motion starts and ends at rest with zero acceleration, and lasts ``w``
longer.

**Samples.** The duration is stretched (``t -> t / kappa``, ``kappa >= 1``: speeds scale by
``1/kappa``, accelerations ``1/kappa^2``, jerks ``1/kappa^3``) to a whole number of steps
``dt`` (<= 10 ms), and ``q``, ``q_dot`` are sampled exactly at ``k dt``. **Verification**
(:func:`_stretch_needed`), at every sample and every break of the time law: velocity,
acceleration and jerk (analytic, from the spline's derivatives) against the full limits;
joint torques by RNEA and the payload grasp utilisation (``mechanics.grasp_utilisation``,
vectorised) with the samples' finite differences, as the checker computes them. A
violation stretches the motion by the smallest ``kappa`` that removes it, and it is
sampled again.

Units: radians, seconds, metres, newtons, newton metres, kilograms. Frames: W the world
(z up), T the TCP (``panda_hand_tcp``); the arm models are ``RobotModel.model`` (base pose
folded in: Pinocchio's world is W, gravity (0, 0, -9.81) m/s^2).
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.interpolate import BSpline

from lgp_force.physics import mechanics as mech

#: Joint jerk limits [rad/s^3] of the Franka Emika Panda (Franka Control Interface
#: datasheet, "Robot and interface specifications", limits for Panda:
#: https://frankaemika.github.io/docs/control_parameters.html#limits-for-panda), with
#: the accelerations ``robot.PANDA_ACCEL_LIMITS`` (15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2)
#: and velocities (2.175 x 4, 2.61 x 3 rad/s, equal to the URDF's) of the same table.
PANDA_JERK_LIMITS = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
#: Hug levels of a waypoint: 0 its control point (a sharp corner's moved inwards, see
#: CORNER_CUT), 1 the waypoint itself, 2, 3 the waypoint with extra control points on both
#: legs at these fractions of their lengths, STOP_LEVEL a stop at the waypoint.
HUG_EPS = (0.25, 0.0625)
STOP_LEVEL = len(HUG_EPS) + 2
#: level 0 at a sharp corner (the polyline turning by more than SHARP_TURN [rad]): its
#: control point moves CORNER_CUT of the way towards its neighbours' midpoint
SHARP_TURN = math.radians(30.0)
CORNER_CUT = 0.8
#: and by at most this much of any joint [rad] (a turn back on itself stays a turn)
CORNER_CUT_MAX = 0.1
GRAVITY_W = np.array([0.0, 0.0, -9.81])  # [m/s^2], Pinocchio's default


class TimingError(RuntimeError):
    """A motion has no feasible time law (e.g. its payload grasp has no room to accelerate
    anywhere along it, even on its polyline); the message names the limit, ``motion`` the
    motion's index in the plan when known (``schedule.execute`` sets it)."""

    motion: int | None = None


class _StaticLimitError(Exception):
    """A limit exceeded at rest at path parameter ``u`` of a piece (the path leaves the
    checked polyline there): :func:`time_motion` hugs the corners there."""

    def __init__(self, u: float, what: str):
        super().__init__(what)
        self.u, self.what = float(u), what


@dataclass(frozen=True)
class ArmLimits:
    """Joint limits of one Panda arm (7 joints): velocity [rad/s] and torque [N m] from the
    URDF, acceleration [rad/s^2] and jerk [rad/s^3] from the Franka datasheet."""

    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    tau: np.ndarray

    @staticmethod
    def of(robot) -> ArmLimits:
        """The limits of a ``robot.RobotModel`` (its URDF velocities, accelerations and
        torques, and :data:`PANDA_JERK_LIMITS`)."""
        return ArmLimits(np.asarray(robot.v_max, float), np.asarray(robot.a_max, float),
                         np.array(PANDA_JERK_LIMITS), np.asarray(robot.tau_max, float))


@dataclass(frozen=True)
class TimingOptions:
    """How motions are timed (module docstring).

    Attributes:
        dt: sample step of the executed trajectory [s] (the plan JSON's ``traj.dt``).
        plan_share: share of the velocity, acceleration and torque limits TOPP-RA plans
            with (the verification holds the full limits).
        grasp_share: share s of the payload grasp's headroom that the inertia may take
            in TOPP-RA's plan: ``||D w|| <= r_0 + s (1 - r_0)``, r_0 the weight's share
            of the grasp's capacity at rest (the largest along the path; ``||D w||^2`` is
            the utilisation). <= 1; the verification holds the full limit. 0.4 from the
            simulation (docs/simulation.md): the 4.4 kg weight (r_0 0.83) held at s 0.54
            and slipped at 0.70, the 2.6 kg one (r_0 0.44) held at 0.45, slipped at 0.59.
        jerk_window_s: width w of the time law's moving average [s].
        grid_step: TOPP-RA gridpoint spacing along the path (joint-space arc length)
            [rad]; at least ``min_grid`` stages per piece.
        max_stretch_rounds: verification rounds (each stretches the motion once).
    """

    dt: float = 0.01
    plan_share: float = 0.998
    grasp_share: float = 0.4
    jerk_window_s: float = 0.005
    grid_step: float = 0.025
    min_grid: int = 8
    max_stretch_rounds: int = 4

    def __post_init__(self):
        for name in ("dt", "plan_share", "grasp_share", "jerk_window_s", "grid_step"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"TimingOptions.{name} must be a positive number, got {v!r}")
        if self.dt > 0.01:
            raise ValueError(f"TimingOptions.dt must be <= 0.01 s, got {self.dt}")
        if self.plan_share > 1 or self.grasp_share > 1:
            raise ValueError("TimingOptions.plan_share and grasp_share must be <= 1, got "
                             f"{self.plan_share}, {self.grasp_share}")


# ------------------------------------------------------------------------------ dynamics


@dataclass(frozen=True)
class PayloadModel:
    """A carried object as the hand feels it: a point mass ``mass`` [kg] at ``com_T`` (TCP
    frame) [m], held by a two-pad grasp (DESIGN 3(a)) with grip ``grip_N`` per pad [N],
    friction ``mu``, pad radius ``pad_radius`` [m], ``c``, and ``round_axis`` /
    ``round_radius`` [m] of a part round about the TCP's x or z axis (the plan JSON's
    ``motions[].payload``)."""

    mass: float
    com_T: tuple[float, float, float]
    grip_N: float
    mu: float
    pad_radius: float
    c: float
    round_axis: str | None = None
    round_radius: float | None = None

    @staticmethod
    def from_json(pl: dict) -> PayloadModel:
        return PayloadModel(float(pl["mass"]), tuple(float(v) for v in pl["com_T"]),
                            float(pl["grip_N"]), float(pl["mu"]), float(pl["pad_radius"]),
                            float(pl["c"]), pl.get("round_axis"),
                            None if pl.get("round_radius") is None else float(pl["round_radius"]))

    def weights(self) -> np.ndarray:
        """Diagonal D (6,) with ``U(w) = ||D w||^2`` the grasp utilisation of a wrench
        ``w = (f, tau)`` in the TCP frame (f_y, and tau_x, tau_z unless round, weigh 0)."""
        cap = 2.0 * self.mu * self.grip_N
        d = np.array([1.0, 0.0, 1.0, 0.0, 1.0 / (self.c * self.pad_radius), 0.0]) / cap
        if self.round_axis is not None:
            d[3 if self.round_axis == "x" else 5] = 1.0 / (cap * self.round_radius)
        return d

    def utilisation(self, W_T: np.ndarray) -> np.ndarray:
        """Grasp utilisation of wrenches ``W_T`` (..., 6): ``mechanics.grasp_utilisation``
        vectorised (a test holds them equal)."""
        return np.sum((np.asarray(W_T) * self.weights()) ** 2, axis=-1)

    def tilt_weights(self) -> np.ndarray:
        """Diagonal D_t (6,) with ``||D_t w||^2 = |tau_t|^2 / (2 N r)^2``: the tilting torque
        (about the in-plane axes x, z but the round one, ``mechanics.tilt_axes``) as a share
        of what the pads' pressure holds. Along a motion the pressure alone holds it (the
        motion NLP's ``payload_tilt``: no friction couple credited)."""
        d = np.zeros(6)
        d[list(mech.tilt_axes(self.round_axis))] = 1.0 / (2.0 * self.grip_N * self.pad_radius)
        return d

    def limit(self, W_T: np.ndarray) -> np.ndarray:
        """The largest of the ellipsoid's utilisation and the tilt's share (<= 1 holds)."""
        W = np.asarray(W_T)
        return np.maximum(self.utilisation(W), np.sum((W * self.tilt_weights()) ** 2, axis=-1))


@dataclass(frozen=True)
class ArmDynamics:
    """Rigid-body dynamics of one arm carrying ``payload`` (or nothing): a copy of the
    arm's Pinocchio model with the payload's point mass added to the body of the TCP's
    joint and a frame ``payload_com`` at its centre of mass."""

    model: pin.Model
    tcp_frame: int
    com_frame: int | None
    payload: PayloadModel | None

    @staticmethod
    def build(robot, payload: PayloadModel | None) -> ArmDynamics:
        model = pin.Model(robot.model)
        tcp = model.getFrameId(robot.ee_frame)
        com = None
        if payload is not None:
            fr = model.frames[tcp]
            X_JC = fr.placement * pin.SE3(np.eye(3), np.asarray(payload.com_T, float))
            model.inertias[fr.parentJoint] = model.inertias[fr.parentJoint] + pin.Inertia(
                payload.mass, X_JC.translation, np.zeros((3, 3)))
            com = model.addFrame(pin.Frame("payload_com", fr.parentJoint, tcp, X_JC,
                                           pin.FrameType.OP_FRAME))
        return ArmDynamics(model, tcp, com, payload)

    def torques(self, data, Q, Qd, Qdd) -> np.ndarray:
        """Joint torques (S, 7) [N m] of RNEA at each sample (payload included)."""
        out = np.empty_like(Q)
        for s in range(len(Q)):
            out[s] = pin.rnea(self.model, data, Q[s], Qd[s], Qdd[s])
        return out

    def tcp_rotations_and_com(self, data, Q) -> tuple[np.ndarray, np.ndarray]:
        """TCP rotations R_WT (S, 3, 3) and payload centre of mass positions p_WC (S, 3)."""
        R, P = np.empty((len(Q), 3, 3)), np.empty((len(Q), 3))
        for s in range(len(Q)):
            pin.forwardKinematics(self.model, data, Q[s])
            R[s] = pin.updateFramePlacement(self.model, data, self.tcp_frame).rotation
            P[s] = pin.updateFramePlacement(self.model, data, self.com_frame).translation
        return R, P

    def grasp_wrenches(self, R: np.ndarray, A_com: np.ndarray) -> np.ndarray:
        """Wrenches (S, 6) the pads transmit, TCP frame, about the TCP origin, ``w = (f, c
        x f)`` with ``f = m R^T (a_c - g)`` for TCP rotations R (S, 3, 3) and centre of
        mass accelerations ``A_com`` (S, 3) (world)."""
        pl = self.payload
        f = pl.mass * np.einsum("sji,sj->si", R, A_com - GRAVITY_W)
        c = np.broadcast_to(np.asarray(pl.com_T, float), f.shape)
        return np.concatenate([f, np.cross(c, f)], axis=1)


# ---------------------------------------------------------------------------------- path


class BSplinePath:
    """A clamped cubic B-spline ``q(u)``, ``u in [0, u_end]``, with the control points
    ``P`` (n, 7) (module docstring). Duck-types toppra's geometric path (``__call__(u,
    order)``, ``dof``, ``path_interval``)."""

    def __init__(self, P: np.ndarray):
        P = np.asarray(P, float)
        if len(P) < 4:
            raise ValueError(f"a cubic B-spline needs >= 4 control points, got {len(P)}")
        chord = np.linalg.norm(np.diff(P, axis=0), axis=1)
        ubar = np.concatenate([[0.0], np.cumsum(np.maximum(chord, 1e-12))])
        n = len(P)
        inner = (ubar[1:n - 3] + ubar[2:n - 2] + ubar[3:n - 1]) / 3.0
        end = ubar[-1]
        self.knots = np.r_[[0.0] * 4, inner, [end] * 4]
        self.P = P
        self.spline = BSpline(self.knots, P, 3)
        self.u_end = float(end)

    def __call__(self, u, order: int = 0) -> np.ndarray:
        return self.spline(np.clip(u, 0.0, self.u_end), nu=order)

    @property
    def dof(self) -> int:
        return self.P.shape[1]

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self.u_end])


def control_polygon(W: np.ndarray, hug: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Control points of the waypoints ``W`` (n, 7) with hug levels ``hug`` (n,) (< STOP
    at every waypoint of the piece), and for each control point the waypoint it belongs to
    (inserted points: their corner)."""
    P, owner = [W[0]], [0]
    for i in range(1, len(W) - 1):
        lvl = int(hug[i])
        if lvl >= 2:
            eps = HUG_EPS[min(lvl - 2, len(HUG_EPS) - 1)]
            P += [W[i] + eps * (W[i - 1] - W[i]), W[i], W[i] + eps * (W[i + 1] - W[i])]
            owner += [i, i, i]
            continue
        a, b = W[i] - W[i - 1], W[i + 1] - W[i]
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        sharp = na > 1e-12 and nb > 1e-12 and float(a @ b) < math.cos(SHARP_TURN) * na * nb
        if lvl == 0 and sharp:
            move = CORNER_CUT * (0.5 * (W[i - 1] + W[i + 1]) - W[i])
            P.append(W[i] + move * min(1.0, CORNER_CUT_MAX / float(np.max(np.abs(move)))))
        else:
            P.append(W[i])
        owner.append(i)
    P.append(W[-1])
    owner.append(len(W) - 1)
    P, owner = np.array(P), np.array(owner)
    while len(P) < 4:  # subdivide until a cubic has enough control points (exact on lines)
        mids = 0.5 * (P[:-1] + P[1:])
        P = np.vstack([np.vstack([a, m]) for a, m in zip(P[:-1], mids, strict=True)]
                      + [P[-1:]])
        owner = np.concatenate([np.ravel(np.stack([owner[:-1], owner[:-1]], axis=1)),
                                owner[-1:]])
    return P, owner


# ------------------------------------------------------------------------------ time law


@dataclass(frozen=True)
class TimeLaw:
    """``u(t)`` of TOPP-RA's solution: gridpoints ``u`` (N+1,) reached at ``T`` (N+1,) with
    speeds ``ud`` (N+1,), constant acceleration ``udd`` (N,) per stage; averaged over
    ``w`` [s] (module docstring) and stretched by ``kappa``: the executed parameter at time
    t is ``u~(t / kappa)``, over ``[0, kappa (T[-1] + w)]``."""

    u: np.ndarray
    T: np.ndarray
    ud: np.ndarray
    udd: np.ndarray
    w: float
    kappa: float = 1.0

    @property
    def duration(self) -> float:
        return self.kappa * (float(self.T[-1]) + self.w)

    def _raw(self, t: np.ndarray):
        """u, u_dot, u_ddot and the integral of u from 0, at raw times t (vectorised; u
        extended by 0 before the start and u_end after the end)."""
        T, u, ud, udd = self.T, self.u, self.ud, self.udd
        i = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(udd) - 1)
        tau = t - T[i]
        U = u[i] + ud[i] * tau + 0.5 * udd[i] * tau ** 2
        Ud = ud[i] + udd[i] * tau
        Udd = udd[i].copy()
        # integral of u: per stage cubic; cumulative at the stage starts
        dT = np.diff(T)
        seg = u[:-1] * dT + 0.5 * ud[:-1] * dT ** 2 + udd * dT ** 3 / 6.0
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        S = cum[i] + u[i] * tau + 0.5 * ud[i] * tau ** 2 + udd[i] * tau ** 3 / 6.0
        before, after = t < T[0], t > T[-1]
        U[before], Ud[before], Udd[before], S[before] = 0.0, 0.0, 0.0, 0.0
        U[after], Ud[after], Udd[after] = u[-1], 0.0, 0.0
        S[after] = cum[-1] + u[-1] * (t[after] - T[-1])
        return U, Ud, Udd, S

    def at(self, t) -> tuple[np.ndarray, ...]:
        """Executed u, u_dot, u_ddot, u_dddot at times ``t`` [s] (vectorised)."""
        tr = np.asarray(t, float) / self.kappa
        w = self.w
        U1, Ud1, Udd1, S1 = self._raw(tr)
        U0, Ud0, Udd0, S0 = self._raw(tr - w)
        k = self.kappa
        return ((S1 - S0) / w, (U1 - U0) / (w * k), (Ud1 - Ud0) / (w * k * k),
                (Udd1 - Udd0) / (w * k ** 3))

    def breaks(self) -> np.ndarray:
        """Times [s] at which the executed acceleration has a kink (jerk steps)."""
        return self.kappa * np.concatenate([self.T, self.T + self.w])

    def stretched(self, kappa: float) -> TimeLaw:
        return TimeLaw(self.u, self.T, self.ud, self.udd, self.w, kappa)


def _toppra():
    """toppra's modules, imported on first use (the import takes ~1 s: matplotlib)."""
    import toppra
    import toppra.algorithm
    import toppra.constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)
    return toppra


@functools.cache
def _rows_class():
    """A toppra canonical linear constraint from precomputed rows (the class is built on
    first use, when toppra is imported)."""
    ta = _toppra()
    LinearConstraint = ta.constraint.LinearConstraint
    interp = ta.constraint.linear_constraint.canlinear_colloc_to_interpolate

    class _Rows(LinearConstraint):
        """``F_i (a_i v + b_i x + c_i) <= g_i`` at gridpoint i, and ``0 <= x <= xmax_i``;
        ``F`` (k, m) and ``g`` (k,) the same at every gridpoint, or (N+1, k, m) and (N+1,
        k) one per gridpoint."""

        def __init__(self, a, b, c, F, g, xmax=None):
            super().__init__()
            self.a, self.b, self.c, self.F, self.g, self.xmax = a, b, c, F, g, xmax
            self.dof = a.shape[1]
            self.identical = F.ndim == 2
            self._format_string = ""
            self.set_discretization_type(ta.constraint.DiscretizationType.Interpolation)

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            xbound = None if self.xmax is None else np.stack(
                [np.zeros(len(self.xmax)), self.xmax], axis=1)
            # (a, b, c, F, g, ubound, xbound): toppra's interpolation helper passes its
            # last two arguments through in order
            return interp(self.a, self.b, self.c, self.F, self.g, None, xbound, gridpoints,
                          identical=self.identical)

    return _Rows


@functools.cache
def cap_directions(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions n_j (k, dim), dense around the pole e_dim and sparser away from it,
    and ``cos(phi_j)`` with phi_j the angular radius of n_j's Voronoi cell on the sphere.
    For every z with ``n_j . z <= rho cos(phi_j)`` for all j: z's direction lies in some
    cell j, at an angle <= phi_j from n_j, so ``|z| cos(phi_j) <= n_j . z <= rho
    cos(phi_j)``: the polytope lies inside the ball of radius rho, and near the pole it
    nearly touches it (cos(phi_pole) ~ 0.99997). Rotated onto the static wrench's
    direction (:func:`_rotation_to`), it bounds a grasp's utilisation with little loss
    where the wrench is, even a grasp held at 99 % of its friction at rest (phi from the
    cells' exact vertices, scipy's SphericalVoronoi, plus 0.01 degree)."""
    if dim == 1:
        return np.array([[1.0], [-1.0]]), np.array([1.0, 1.0])
    deg = [0.0, 0.6, 1.6, 3.5, 7.0, 12.0, 20.0, 32.0, 48.0, 72.0, 100.0, 135.0, 180.0]
    if dim == 2:  # angles from the pole both ways; a cell reaches half way to each neighbour
        ang = np.radians(np.unique(np.r_[deg, -np.array(deg[1:-1])]))
        N = np.stack([np.sin(ang), np.cos(ang)], axis=1)
        gaps = np.diff(np.r_[ang, ang[0] + 2.0 * np.pi])
        phi = 0.5 * np.maximum(gaps, np.roll(gaps, 1))
    else:  # rings about the pole; the cells' exact spherical Voronoi vertices
        from scipy.spatial import SphericalVoronoi

        counts = [1, 6, 8, 10, 12, 14, 16, 18, 20, 20, 18, 12, 1]
        pts = []
        for r, (polar, n) in enumerate(zip(deg, counts, strict=True)):
            t = np.radians(polar)
            for k in range(n):
                az = 2.0 * np.pi * (k + 0.5 * (r % 2)) / n
                pts.append([np.sin(t) * np.cos(az), np.sin(t) * np.sin(az), np.cos(t)])
        N = np.array(pts)
        sv = SphericalVoronoi(N)
        phi = np.array([np.max(np.arccos(np.clip(sv.vertices[reg] @ N[j], -1.0, 1.0)))
                        for j, reg in enumerate(sv.regions)])
    return N, np.cos(phi + np.radians(0.01))


def _rotation_to(u: np.ndarray) -> np.ndarray:
    """A rotation (dim, dim) taking the last axis e_dim to the unit vector u (dim 1: the
    sign; else a Householder reflection composed to a rotation)."""
    dim = len(u)
    e = np.zeros(dim)
    e[-1] = 1.0
    if dim == 1:
        return np.array([[1.0 if u[0] >= 0 else -1.0]])
    v = e - u
    if np.linalg.norm(v) < 1e-12:
        return np.eye(dim)
    H = np.eye(dim) - 2.0 * np.outer(v, v) / (v @ v)  # reflection: e -> u
    if dim == 2:
        return H @ np.diag([-1.0, 1.0])  # H e = u still; det +1
    return H @ np.diag([-1.0, 1.0, 1.0])


def _skew(c: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def _stage_rows(path: BSplinePath, grid: np.ndarray, limits: ArmLimits, dyn: ArmDynamics,
                data, opts: TimingOptions, dynamic: frozenset = frozenset()) -> list:
    """TOPP-RA's constraints at the gridpoints (module docstring), as argument tuples of
    the rows class: the velocity bounds and the acceleration (and, named in ``dynamic``,
    ``"torque"``) rows; with ``"grasp"`` and a payload the grasp rows.

    The payload grasp: the pads transmit ``w = L f``, ``L = [I; [c]x]``, ``f = m R^T (a_c
    - g)`` (TCP frame); ``U = ||D w||^2 = ||z||^2`` with ``z = G f``, ``G = Q^T D L`` (Q an
    orthonormal basis of the range of ``D L``); ``U <= rho^2`` is held by the polytope
    ``n_j . z <= rho cos(phi_j)`` of :func:`cap_directions`, turned at each gridpoint so
    that its pole is the direction of z at rest (where z stays for small accelerations)."""
    q, qu, quu = path(grid, 0), path(grid, 1), path(grid, 2)
    share = opts.plan_share
    with np.errstate(divide="ignore"):
        xmax = np.min(np.where(np.abs(qu) > 1e-12, (share * limits.v / np.abs(qu)) ** 2,
                               np.inf), axis=1)
    xmax = np.minimum(xmax, 1e12)
    n, z, dof = len(grid), np.zeros(path.dof), path.dof
    model = dyn.model
    A, B, C, box = [qu], [quu], [np.zeros_like(qu)], [share * limits.a]
    if "torque" in dynamic:
        ta_, tb_, tc_ = np.empty((n, dof)), np.empty((n, dof)), np.empty((n, dof))
        for i in range(n):
            g = pin.rnea(model, data, q[i], z, z)
            ta_[i] = pin.rnea(model, data, q[i], z, qu[i]) - g
            tb_[i] = pin.rnea(model, data, q[i], qu[i], quu[i]) - g
            tc_[i] = g
        A, B, C = A + [ta_], B + [tb_], C + [tc_]
        box.append(share * limits.tau)
    box = np.concatenate(box)
    m = len(box)
    out = [(np.hstack(A), np.hstack(B), np.hstack(C), np.vstack([np.eye(m), -np.eye(m)]),
            np.concatenate([box, box]), xmax)]
    if dyn.payload is not None and "grasp" in dynamic:
        pl = dyn.payload
        for D in (pl.weights(), pl.tilt_weights()):  # the ellipsoid, the pressure's tilt
            out.append(_grasp_rows(D, grid, path, dyn, data, opts))
    return out


def _grasp_rows(D: np.ndarray, grid: np.ndarray, path: BSplinePath, dyn: ArmDynamics, data,
                opts: TimingOptions) -> tuple:
    """The rows that hold ``||D w|| <= r_0 + s (1 - r_0)`` for the payload's wrench ``w``
    (:func:`_constraint_rows`), as TOPP-RA's canonical linear ``F (a u + b x + c) <= g``:
    ``r_0 = max ||D w_0||`` along the path for the weight alone (the square root of the
    utilisation at rest: a share of the grasp's force capacity), ``s`` the
    ``grasp_share`` of the headroom above it that the inertia may take."""
    q, qu, quu = path(grid, 0), path(grid, 1), path(grid, 2)
    n, model, pl = len(grid), dyn.model, dyn.payload
    L = np.vstack([np.eye(3), _skew(np.asarray(pl.com_T, float))])
    DL = D[:, None] * L
    U_, S_, _ = np.linalg.svd(DL, full_matrices=False)
    r = int(np.sum(S_ > 1e-9 * max(S_[0], 1e-300)))
    G = U_[:, :r].T @ DL  # (r, 3)
    N_dirs, cos_phi = cap_directions(r)
    za, zb, zc = np.empty((n, r)), np.empty((n, r)), np.empty((n, r))
    F = np.empty((n, len(N_dirs), r))
    for i in range(n):
        pin.forwardKinematics(model, data, q[i], qu[i], quu[i])
        pin.updateFramePlacement(model, data, dyn.com_frame)
        R = pin.updateFramePlacement(model, data, dyn.tcp_frame).rotation
        vel = pin.getFrameVelocity(model, data, dyn.com_frame,
                                   pin.LOCAL_WORLD_ALIGNED).linear
        acc = pin.getFrameClassicalAcceleration(model, data, dyn.com_frame,
                                                pin.LOCAL_WORLD_ALIGNED).linear
        K = pl.mass * G @ R.T
        za[i], zb[i], zc[i] = K @ vel, K @ acc, K @ (-GRAVITY_W)
        u0 = np.linalg.norm(zc[i])
        F[i] = N_dirs @ _rotation_to(zc[i] / u0 if u0 > 1e-12 else np.eye(r)[-1]).T
    r_rest = math.sqrt(float(np.max(np.sum(zc ** 2, axis=1))))
    rho = r_rest + opts.grasp_share * (1.0 - r_rest) if r_rest < 1.0 else 1.0
    za, zb, zc = za / rho, zb / rho, zc / rho
    u0 = np.linalg.norm(zc, axis=1)
    full = u0 >= cos_phi[np.argmax(N_dirs[:, -1])]  # the pole's own row at rest
    if np.any(full):
        i = int(np.argmax(u0))
        raise _StaticLimitError(grid[i], f"the payload grasp at {(u0[i] * rho) ** 2:.4f} of "
                                f"its limit at rest (planning with {rho ** 2:.4f})")
    return (za, zb, zc, F, np.repeat(cos_phi[None], n, axis=0), None)


def time_law(path: BSplinePath, limits: ArmLimits, dyn: ArmDynamics, data,
             opts: TimingOptions, dynamic: frozenset = frozenset()) -> TimeLaw:
    """TOPP-RA's time-optimal law along ``path`` from rest to rest (module docstring),
    with the torque and grasp rows named in ``dynamic``."""
    ta = _toppra()
    L = path.u_end
    N = max(opts.min_grid, int(math.ceil(L / opts.grid_step)))
    grid = np.linspace(0.0, L, N + 1)
    rows = _rows_class()
    cons = [rows(*args) for args in _stage_rows(path, grid, limits, dyn, data, opts, dynamic)]
    inst = ta.algorithm.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel")
    udd, ud, _ = inst.compute_parameterization(0.0, 0.0)
    if udd is None or not np.all(np.isfinite(ud)):
        raise TimingError("TOPP-RA found no feasible time law (the path is not controllable "
                          "within the limits)")
    ud = np.maximum(ud, 0.0)
    dT = 2.0 * np.diff(grid) / np.maximum(ud[1:] + ud[:-1], 1e-12)
    T = np.concatenate([[0.0], np.cumsum(dT)])
    # the stage accelerations consistent with the speeds (TOPP-RA's are up to its tolerance)
    udd = (ud[1:] ** 2 - ud[:-1] ** 2) / (2.0 * np.diff(grid))
    return TimeLaw(grid, T, ud, udd, opts.jerk_window_s)


# ---------------------------------------------------------------------------- one piece


@dataclass(frozen=True)
class Piece:
    """A rest-to-rest part of a motion: the path through waypoints ``first..last`` and its
    stretched time law; samples ``start .. start + steps`` of the motion."""

    first: int
    last: int
    path: BSplinePath
    owner: np.ndarray  # control point -> waypoint index (within the motion)
    law: TimeLaw
    start: int
    steps: int


@dataclass(frozen=True)
class Peaks:
    """Largest ratios to the limits over a motion (<= 1 holds): joint velocity,
    acceleration, jerk, torque, and the payload grasp utilisation (0 without payload)."""

    v: float
    a: float
    j: float
    tau: float
    grasp: float = 0.0


@dataclass(frozen=True)
class MotionTrajectory:
    """The executed trajectory of one motion: ``q``, ``qd`` (n, 7) at ``t = k dt``,
    ``k = 0 .. n - 1``, at rest at both ends and at every stop; its pieces and peaks."""

    q: np.ndarray
    qd: np.ndarray
    dt: float
    pieces: tuple[Piece, ...]
    peaks: Peaks
    stretches: int = 0
    hug: tuple[int, ...] = field(default=())

    @property
    def duration(self) -> float:
        return (len(self.q) - 1) * self.dt

    @property
    def stops(self) -> int:
        """Interior stops (the motion's own end not counted)."""
        return len(self.pieces) - 1

    def corners_at(self, t: float) -> list[int]:
        """Interior waypoints whose control points shape the trajectory at time ``t`` [s]
        from the motion's start (a cubic B-spline's point at u depends on the four control
        points whose support contains u): the corners to hug when the trajectory collides
        there. Empty when only the motion's ends shape it (a straight line)."""
        k = t / self.dt
        pc = next((p for p in self.pieces if k <= p.start + p.steps + 1e-9), self.pieces[-1])
        u = float(pc.law.at(np.array([max(0.0, t - pc.start * self.dt)]))[0][0])
        kn = pc.path.knots
        span = int(np.clip(np.searchsorted(kn, u, side="right") - 1, 3, len(pc.path.P) - 1))
        out = {int(pc.owner[i]) + pc.first for i in range(span - 3, span + 1)}
        n = len(self.hug)
        return sorted(i for i in out if 0 < i < n - 1)


def _sample(piece_path: BSplinePath, law: TimeLaw, times: np.ndarray):
    u, ud, udd, uddd = law.at(times)
    d0, d1, d2, d3 = (piece_path(u, k) for k in range(4))
    qd = d1 * ud[:, None]
    qdd = d2 * (ud ** 2)[:, None] + d1 * udd[:, None]
    qddd = d3 * (ud ** 3)[:, None] + 3.0 * d2 * (ud * udd)[:, None] + d1 * uddd[:, None]
    return d0, qd, qdd, qddd


def _stretch_needed(path, law, limits: ArmLimits, dyn: ArmDynamics, data, dt: float
                    ) -> tuple[float, Peaks]:
    """Verify the sampled piece (module docstring); returns the stretch (>= 1) that makes
    it hold and its peaks."""
    n = int(round(law.duration / dt))
    ts = np.arange(n + 1) * dt
    times = np.concatenate([ts, np.clip(law.breaks(), 0.0, law.duration)])
    q_all, qd, qdd, qddd = _sample(path, law, times)
    rv = float(np.max(np.abs(qd) / limits.v))
    ra = float(np.max(np.abs(qdd) / limits.a))
    rj = float(np.max(np.abs(qddd) / limits.j))
    # torques and grasp from the samples' finite differences, as the checker computes them
    Q, Qd = q_all[:n + 1], qd[:n + 1]
    Qdd = np.zeros_like(Qd)
    Qdd[1:-1] = (Qd[2:] - Qd[:-2]) / (2.0 * dt)
    if n >= 1:  # one-sided at the ends
        Qdd[0], Qdd[-1] = (Qd[1] - Qd[0]) / dt, (Qd[-1] - Qd[-2]) / dt
    tau = dyn.torques(data, Q, Qd, Qdd)
    rt = float(np.max(np.abs(tau) / limits.tau))
    k_tau = 1.0
    if rt > 1.0:  # tau = g + (tau - g) / kappa^2 when stretched
        g = dyn.torques(data, Q, 0 * Qd, 0 * Qd)
        room = limits.tau - np.abs(g)
        if np.any(room <= 0.01 * limits.tau):
            s, jt = np.unravel_index(np.argmin(room / limits.tau), room.shape)
            raise _StaticLimitError(law.at(ts[s:s + 1])[0][0], (
                f"joint {jt + 1}'s torque at rest {g[s, jt]:.2f} N m, at the limit of "
                f"+-{limits.tau[jt]:g} N m"))
        k_tau = math.sqrt(float(np.max(np.abs(tau - g) / room)))
    rg, k_grasp = 0.0, 1.0
    if dyn.payload is not None:
        R, P = dyn.tcp_rotations_and_com(data, Q)
        A = np.zeros_like(P)
        if len(P) >= 3:  # the checker's stencils: central, the next / previous at the ends
            A[1:-1] = (P[2:] - 2.0 * P[1:-1] + P[:-2]) / dt ** 2
            A[0], A[-1] = A[1], A[-2]
        W = dyn.grasp_wrenches(R, A)
        rg = float(np.max(dyn.payload.limit(W)))
        if rg > 1.0:  # the inertial part scales with 1/kappa^2: bisect the stretch
            W0 = dyn.grasp_wrenches(R, 0 * A)

            def worst(kappa):
                return float(np.max(dyn.payload.limit(W0 + (W - W0) / kappa ** 2)))

            U0 = dyn.payload.limit(W0)
            if np.max(U0) > 1.0 + 1e-6:  # the checker's tolerance (check.SURFACE_TOL)
                s = int(np.argmax(U0))
                raise _StaticLimitError(law.at(ts[s:s + 1])[0][0], (
                    f"the payload grasp at {U0[s]:.4f} of its limit at rest"))
            lo, hi = 1.0, 2.0
            while worst(hi) > 1.0:
                lo, hi = hi, 2.0 * hi
            for _ in range(12):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if worst(mid) > 1.0 else (lo, mid)
            k_grasp = hi
    kappa = max(1.0, rv, math.sqrt(ra), rj ** (1.0 / 3.0), k_tau, k_grasp)
    return kappa, Peaks(rv, ra, rj, rt, rg)


def time_piece(W: np.ndarray, hug: np.ndarray, limits: ArmLimits, dyn: ArmDynamics, data,
               opts: TimingOptions) -> tuple[BSplinePath, np.ndarray, TimeLaw, Peaks, int]:
    """Path, control-point owners, verified time law (a whole number of steps), peaks and
    stretch rounds of the rest-to-rest piece through waypoints ``W``.

    TOPP-RA runs first with the kinematic rows alone (velocity, acceleration); when the
    verification finds the torques or the payload grasp over their limits, again with
    those rows (a law that keeps a limit without its rows is optimal with them too)."""
    P, owner = control_polygon(W, hug)
    path = BSplinePath(P)
    dynamic: frozenset = frozenset()
    law = time_law(path, limits, dyn, data, opts)
    kappa, rounds = 1.0, 0
    while True:
        steps = max(1, int(math.ceil(law.duration / opts.dt - 1e-9)))
        law = law.stretched(law.kappa * steps * opts.dt / law.duration)
        more, peaks = _stretch_needed(path, law, limits, dyn, data, opts.dt)
        if more <= 1.0 + 1e-12:
            return path, owner, law, peaks, rounds
        over = frozenset(k for k, r in (("torque", peaks.tau), ("grasp", peaks.grasp))
                         if r > 1.0) - dynamic
        if over:
            dynamic = dynamic | over
            law = time_law(path, limits, dyn, data, opts, dynamic)
            continue
        rounds += 1
        if rounds > opts.max_stretch_rounds:
            raise TimingError(f"the time law still exceeds its limits by {more:.4f} after "
                              f"{rounds - 1} stretches ({peaks})")
        kappa = law.kappa * more * (1.0 + 1e-6)
        law = law.stretched(kappa)


def time_motion(W: np.ndarray, *, limits: ArmLimits, dyn: ArmDynamics,
                opts: TimingOptions = TimingOptions(), hug=None) -> MotionTrajectory:
    """The executed trajectory of the motion with waypoints ``W`` (n, 7) (module
    docstring): rest to rest, stopping at the waypoints whose hug level is STOP_LEVEL.

    Where the path exceeds a limit even at rest (a payload grasp or a joint torque next to
    its limit: the waypoints hold it, the spline between them may not), the corners
    shaping it there hug the polyline one level more, and the motion is timed again.

    Raises TimingError when a piece has no feasible time law."""
    W = np.asarray(W, float)
    hug = np.zeros(len(W), int) if hug is None else np.asarray(hug, int).copy()
    data = dyn.model.createData()
    while True:
        try:
            return _time_pieces(W, hug, limits, dyn, data, opts)
        except _StaticLimitError as exc:
            a, b, path, owner = exc.piece
            kn = path.knots
            span = int(np.clip(np.searchsorted(kn, exc.u, side="right") - 1, 3,
                               len(path.P) - 1))
            corners = sorted({int(owner[i]) + a for i in range(span - 3, span + 1)}
                             & set(range(1, len(W) - 1)))
            up = [c for c in corners if hug[c] < STOP_LEVEL]
            if not up:
                raise TimingError(f"{exc.what} between waypoints {a} and {b}, along the "
                                  "polyline itself") from None
            hug[up] += 1


def _time_pieces(W, hug, limits, dyn, data, opts) -> MotionTrajectory:
    cuts = [0] + [i for i in range(1, len(W) - 1) if hug[i] >= STOP_LEVEL] + [len(W) - 1]
    pieces, Q, Qd = [], [W[:1]], [np.zeros((1, W.shape[1]))]
    start, rounds = 0, 0
    peaks = Peaks(0.0, 0.0, 0.0, 0.0, 0.0)
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        if np.max(np.abs(W[b] - W[a])) < 1e-12 and b == a + 1:
            continue
        try:
            path, owner, law, pk, r = time_piece(W[a:b + 1], hug[a:b + 1], limits, dyn, data,
                                                 opts)
        except _StaticLimitError as exc:
            P, own = control_polygon(W[a:b + 1], hug[a:b + 1])
            exc.piece = (a, b, BSplinePath(P), own)
            raise
        steps = int(round(law.duration / opts.dt))
        q, qd, _, _ = _sample(path, law, np.arange(1, steps + 1) * opts.dt)
        q[-1], qd[-1] = W[b], 0.0  # the piece ends at rest on its last waypoint (exactly)
        Q.append(q)
        Qd.append(qd)
        pieces.append(Piece(a, b, path, owner, law, start, steps))
        start += steps
        rounds += r
        peaks = Peaks(*(max(x, y) for x, y in zip(
            (peaks.v, peaks.a, peaks.j, peaks.tau, peaks.grasp),
            (pk.v, pk.a, pk.j, pk.tau, pk.grasp), strict=True)))
    return MotionTrajectory(np.vstack(Q), np.vstack(Qd), opts.dt, tuple(pieces), peaks,
                            rounds, tuple(int(h) for h in hug))
