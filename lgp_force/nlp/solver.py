"""NLP workspace: named variables, named constraint terms, costs, and the IPOPT solve.

A constraint is a named residual plus a set (``eq``: r = 0, ``ineq``: r >= 0); a cost a
named residual plus a weight (as aligator / crocoddyl). Every term carries a *scale* so
results can report a normalised signed margin (>= 0 holds; for friction and torque terms
0 = at the limit, 1 = unloaded). Variables are SX; coal distances enter through ONE
batched ``DistanceCallback`` (MX), so the NLP is an MX graph calling SX Functions, with
exact Hessians (DESIGN section 5).

Sections are built in a fixed order by the translators: variables, objective,
constraints by family, initial guess; then ``solve`` and ``extract``.
"""

from __future__ import annotations

import functools
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from enum import StrEnum

import casadi as ca
import coal
import numpy as np

from lgp_force.nlp.buffered import BufferedFunction
from lgp_force.nlp.collision import (
    CollisionObject,
    DecisionDistanceCallback,
    DistanceJacobianX,
    DistanceModel,
    capsule_distances,
)

#: the name prefix of a pose parameter (``NLPWorkspace.param_pose``)
POSE_PARAM = "X_W_"
#: a warm-started re-solve (e.g. a push band's end) converges in a few iterations or not at
#: all near the previous solution: past this many it counts as not verified
WARM_MAX_ITER = 40


class TermKind(StrEnum):
    EQ = "eq"
    INEQ = "ineq"
    DISTANCE = "distance"  # coal signed distance minus margin >= 0


@dataclass(frozen=True)
class TermInfo:
    name: str
    kind: TermKind
    size: int
    keyframe: int
    statics: bool = False  # a wrench-stability or torque term (``NLPWorkspace.statics``)


@dataclass
class NLPWorkspace:
    """Per-solve Data side: grows while a translator walks a skeleton."""

    x: list[ca.SX] = field(default_factory=list)
    x_names: list[str] = field(default_factory=list)
    x_scale: list[np.ndarray] = field(default_factory=list)  # physical = scale * x
    x_roles: dict[str, str] = field(default_factory=dict)  # variable name -> role
    lbx: list[np.ndarray] = field(default_factory=list)
    ubx: list[np.ndarray] = field(default_factory=list)
    x0: list[np.ndarray] = field(default_factory=list)
    p: list[ca.SX] = field(default_factory=list)
    p_names: list[str] = field(default_factory=list)
    g: list[ca.SX] = field(default_factory=list)
    g_scale: list[ca.SX] = field(default_factory=list)
    terms: list[TermInfo] = field(default_factory=list)
    cost: list[tuple[str, ca.SX, float]] = field(default_factory=list)
    objective: list[tuple[str, ca.SX, float]] = field(default_factory=list)  # weight * expr
    #: chance-constrained friction: table key -> (FrictionSpec, its needed-mu variable)
    chance_pairs: dict = field(default_factory=dict)
    geometries: dict[str, CollisionObject] = field(default_factory=dict)
    source_exprs: dict[str, ca.SX] = field(default_factory=dict)
    pairs: list[tuple[str, str, float, int]] = field(default_factory=list)  # a, b, margin, k
    cache: dict = field(default_factory=dict, repr=False)  # derived SX (the Lagrangian Hessian)
    _statics: int = field(default=0, repr=False)  # depth of ``with ws.statics()``

    # ------------------------------------------------------------- variables
    def var(self, name: str, n: int, lo, hi, x0, *, scale: float = 1.0, role: str = ""
            ) -> ca.SX:
        """A decision variable of physical value ``scale * v`` (returned as that SX
        expression): IPOPT sees ``v`` of order one (forces in newtons would otherwise sit
        next to angles in radians; measured: steps of 240 N threw the vise NLP off).
        ``role`` tags what the variable is (e.g. "grip", "push") for code that acts on
        variables of a kind without parsing their names."""
        v = ca.SX.sym(name, n)
        self.x.append(v)
        self.x_names.append(name)
        self.x_roles[name] = role
        self.x_scale.append(np.full(n, float(scale)))
        self.lbx.append(np.broadcast_to(np.asarray(lo, float) / scale, (n,)).copy())
        self.ubx.append(np.broadcast_to(np.asarray(hi, float) / scale, (n,)).copy())
        self.x0.append(np.broadcast_to(np.asarray(x0, float) / scale, (n,)).copy())
        return v if scale == 1.0 else scale * v

    def param(self, name: str, n: int = 1) -> ca.SX:
        """The parameter ``name`` (``n`` entries), created on first use: a number the NLP
        is built for symbolically and solved for at a value
        (``physics.relaxation.param_values``)."""
        if name in self.p_names:
            return self.p[self.p_names.index(name)]
        s = ca.SX.sym(name, n)
        self.p.append(s)
        self.p_names.append(name)
        return s

    def param_pose(self, name: str) -> tuple[ca.SX, ca.SX]:
        """The pose parameter ``X_W_<name>`` as ``(p_W, R_W)``: 12 entries ``[p; vec(R)]``
        (``vec`` column-major, as ``collision.pose_to_vector``), e.g. a movable's start
        pose in a template built once for every start pose."""
        v = self.param(f"{POSE_PARAM}{name}", 12)
        return v[0:3], ca.reshape(v[3:12], 3, 3)

    def depends_on_x(self, expr) -> bool:
        """Whether the SX ``expr`` depends on a decision variable (not only on parameters
        and constants)."""
        expr = ca.SX(expr)
        if expr.is_constant() or not self.x:
            return False
        return any(ca.depends_on(expr, v) for v in self.x)

    # ------------------------------------------------------------ constraints
    @contextmanager
    def statics(self):
        """Terms added inside are statics (contact models, joint torques, the chance
        constraint): ``CompiledNLP.kinematic_bounds`` can leave them out of a solve."""
        self._statics += 1
        try:
            yield
        finally:
            self._statics -= 1

    def eq(self, name: str, expr, keyframe: int, scale=1.0):
        expr = ca.SX(expr)
        self._add(name, TermKind.EQ, expr, scale, keyframe)

    def ineq(self, name: str, expr, keyframe: int, scale=1.0):
        expr = ca.SX(expr)
        self._add(name, TermKind.INEQ, expr, scale, keyframe)

    def _add(self, name, kind, expr, scale, keyframe):
        expr = ca.vec(expr)
        self.g.append(expr)
        self.g_scale.append(ca.vec(ca.SX(scale)) * ca.SX.ones(expr.numel()))
        self.terms.append(TermInfo(name, kind, expr.numel(), keyframe, self._statics > 0))

    def add_cost(self, name: str, expr, weight: float):
        """Least-squares cost ``weight * ||expr||^2``."""
        self.cost.append((name, ca.SX(expr), float(weight)))

    def add_objective(self, name: str, expr, weight: float):
        """A scalar objective term ``weight * expr`` (e.g. ``-log P(success)``)."""
        self.objective.append((name, ca.SX(expr), float(weight)))

    def add_geometry(self, obj: CollisionObject, source_expr: ca.SX | None):
        self.geometries[obj.name] = obj
        if obj.source is not None and obj.source not in self.source_exprs:
            self.source_exprs[obj.source] = source_expr

    def distance(self, a: str, b: str, margin: float, keyframe: int):
        self.pairs.append((a, b, margin, keyframe))


#: a constraint row or bound holds within this, in its own units (IPOPT's constr_viol_tol)
FEASIBLE_ABS = 1e-7


class _Stopper(ca.Callback):
    """IPOPT iteration callback (casadi nlpsol option ``iteration_callback``: a non-zero
    return stops the solver with ``User_Requested_Stop``). It stops the solve

    * once ``time.perf_counter()`` passes ``deadline``: the planner's time limit is
      honoured to one iteration, whatever the build took;
    * once the best feasible objective (over the iterates with every constraint and bound
      within ``FEASIBLE_ABS``, in the residuals' own units, as IPOPT's
      ``constr_viol_tol``) has improved by less than ``STALL_RTOL * (|f| + 1e-2)`` in the
      last ``STALL_WINDOW`` iterations, feasible or not. The objective is a regulariser
      (smoothness, distance to the seed) or, robustly, the log success probability: a
      plan is judged by its terms, and the caller re-checks every term at the returned
      point. Measured on the nut's one-arm keyframes: IPOPT was feasible from iteration
      49 on and spent the next 150 iterations with the barrier stuck at 6e-4 and the
      objective rising by 0.2 %; on its phase 2, it stepped out of the feasible set every
      few iterations for 70 iterations while the objective changed by 3 % (a window
      that restarted at every infeasible iterate never closed). ``returned_x`` gives the
      best feasible iterate when the objective stalled or IPOPT's last iterate is
      infeasible;
    * once it is hopeless: for ``STUCK_WINDOW`` iterations the least constraint violation
      has not fallen below ``STUCK_FACTOR`` times the least before them, and is still
      above ``STUCK_ABS``. A restart from another seed is cheaper (measured on the nut's
      two-arm keyframes: failing restarts crawled from 0.3 to 0.01 in 50 iterations, then
      diverged, and each cost 200 iterations with the continuation; converging ones are
      feasible within 10 to 40). Measured too: a window of 20 and a factor of 0.1 stopped
      the nut's robust (P >= 0.985) keyframes on their way to a plan.

    * with ``feasible_only`` (a feasibility question, as a band end's: any point that holds
      every term answers it), at the first iterate with every constraint and bound within
      ``FEASIBLE_ABS``; ``returned_x`` gives it.

    With ``objective_is_result`` (the objective is what the plan reports, robustly its
    success probability) a window is not a stall while any of its iterates, feasible or
    not, has an objective ``PROGRESS_RTOL * (|f| + 1e-2)`` below the best feasible one:
    IPOPT is still on its way (measured on the nut's robust medium-weight keyframes: no
    iterate between 17 and 27 was feasible to 1e-7 while the objective fell from 1.434 to
    1.287; the stall rule returned iteration 17's point, P 0.978 of a bound of 0.996).

    ``arm(deadline, lbx, ubx, lbg, ubg, feasible_only=False, stall_window=None,
    objective_is_result=False)`` is called before each solve (``stall_window``: this
    solve's window, default ``STALL_WINDOW``)."""

    STALL_WINDOW = 10
    STALL_RTOL = 1e-3
    PROGRESS_RTOL = 1e-2
    FEASIBLE_ABS = FEASIBLE_ABS
    STUCK_WINDOW = 30
    STUCK_FACTOR = 0.5
    STUCK_ABS = 1e-3

    def __init__(self, nx: int, ng: int):
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.deadline = np.inf
        self.bounds = (np.full(nx, -np.inf), np.full(nx, np.inf), np.full(ng, -np.inf),
                       np.full(ng, np.inf))
        self.history: list[float] = []  # best feasible objective so far, at every iterate
        self.objectives: list[float] = []  # the objective at every iterate
        self.objective_is_result = False
        self.violations: list[float] = []  # constraint violation at every iterate
        self.best_f, self.best_x = np.inf, None  # the best feasible iterate
        self.stalled = self.stuck = self.found = False
        self.feasible_only = False
        self.stall_window = self.STALL_WINDOW
        self.construct("stopper", {})

    def arm(self, deadline, lbx, ubx, lbg, ubg, feasible_only: bool = False,
            stall_window: int | None = None, objective_is_result: bool = False):
        self.deadline = deadline
        self.feasible_only = feasible_only
        self.objective_is_result = objective_is_result
        self.stall_window = self.STALL_WINDOW if stall_window is None else stall_window
        self.bounds = (np.asarray(lbx, float), np.asarray(ubx, float),
                       np.asarray(lbg, float), np.asarray(ubg, float))
        self.history = []
        self.objectives = []
        self.violations = []
        self.best_f, self.best_x = np.inf, None
        self.stalled = self.stuck = self.found = False

    def named(self, stats: dict) -> dict:
        """IPOPT's stats with ``return_status`` saying why this callback stopped the solve
        (``Feasible_Stalled`` / ``Infeasible_Stuck`` / ``Feasible_Found``; the deadline stays
        ``User_Requested_Stop``)."""
        if stats.get("return_status") == "User_Requested_Stop" and (
                self.stalled or self.stuck or self.found):
            stats = dict(stats, return_status="Feasible_Stalled" if self.stalled
                         else "Feasible_Found" if self.found else "Infeasible_Stuck")
        return stats

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        return [self._step(np.asarray(arg[0]).ravel(), float(arg[1]),
                           np.asarray(arg[2]).ravel())]

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        """``eval`` on numpy views of IPOPT's iterate (no DM per iteration)."""
        out = np.frombuffer(res[0], dtype=np.float64, count=1)
        x = np.frombuffer(arg[0], dtype=np.float64, count=self.nx)
        f = float(np.frombuffer(arg[1], dtype=np.float64, count=1)[0])
        g = np.frombuffer(arg[2], dtype=np.float64, count=self.ng) if self.ng else \
            np.zeros(0)
        out[0] = self._step(x, f, g)
        return 0

    def _step(self, x: np.ndarray, f: float, g: np.ndarray) -> float:
        if time.perf_counter() > self.deadline:
            return 1.0
        lbx, ubx, lbg, ubg = self.bounds
        viol = max(float(np.max(lbx - x, initial=0.0)), float(np.max(x - ubx, initial=0.0)),
                   float(np.max(lbg - g, initial=0.0)), float(np.max(g - ubg, initial=0.0)))
        self.violations.append(viol if viol == viol else np.inf)
        if viol <= self.FEASIBLE_ABS and f == f and f < self.best_f:
            self.best_f, self.best_x = f, x.copy()
            if self.feasible_only:
                self.found = True
                return 1.0
        self.history.append(self.best_f)
        self.objectives.append(f if f == f else np.inf)
        w = self.stall_window
        h = self.history
        if len(h) > w and h[-w - 1] < np.inf and \
                h[-w - 1] - h[-1] < self.STALL_RTOL * (abs(h[-1]) + 1e-2) and not (
                    self.objective_is_result and min(self.objectives[-w:]) <
                    h[-1] - self.PROGRESS_RTOL * (abs(h[-1]) + 1e-2)):
            self.stalled = True
            return 1.0
        if not viol <= self.FEASIBLE_ABS:  # also NaN
            w = self.STUCK_WINDOW
            v = self.violations
            if len(v) > 2 * w:
                recent = min(v[-w:])
                if recent > self.STUCK_ABS and recent > self.STUCK_FACTOR * min(v[:-w]):
                    self.stuck = True
                    return 1.0
        return 0.0

    def returned_x(self, x: np.ndarray) -> np.ndarray:
        """The point a solve returns: the best feasible iterate when the objective stalled
        or the last iterate is infeasible (IPOPT returns its last), else IPOPT's ``x``."""
        if self.best_x is not None and (self.stalled or self.found or not self.violations or
                                        not self.violations[-1] <= self.FEASIBLE_ABS):
            return self.best_x
        return x


#: initial barrier of a solve from a start that nearly holds every term (``CompiledNLP.solve``).
#: Measured on the vise cutting keyframes (6 seeds): phase-1 iterations 142 at 1e-3, 132 at
#: 3e-4, 119 at 1e-4 (the first barrier level took 14 of 26 iterations at 1e-3); same-run
#: medians against 1e-3 (8 seeds): vise 0.81, nut 0.85-0.89, the bottle on a mat 0.95 ->
#: 0.52 s, the others unchanged; no restart failed more
NEAR_MU_INIT = 1e-4
#: solver construction per structural nonzero of the constraint Jacobian [s]: measured over
#: the first keyframe NLP of 9 cutting, nut and bottle plans, 14-66 us (the SX Hessian
#: dominates); the largest, so the estimate is an upper one
SOLVER_S_PER_JAC_NZ = 70e-6


@dataclass(frozen=True)
class SolveOptions:
    max_iter: int = 400
    tol: float = 1e-7
    constr_viol_tol: float = 1e-7
    print_level: int = 0
    max_wall_time: float = 60.0


@dataclass
class _Solver:
    """What ``CompiledNLP`` builds on its first solve: IPOPT and its derivatives."""

    solver: ca.Function
    callbacks: list  # Python references to every Callback (CasADi does not own them)
    problem: dict  # the nlpsol dict (MX)
    options: dict


@dataclass
class CompiledNLP:
    """The NLP: bounds and the functions that evaluate its terms at a point, built at once;
    the solver (the SX Hessian of the Lagrangian, the first derivatives, the distance
    Callbacks, IPOPT) built on the first ``solve`` (``solver``). A point that already
    satisfies every term needs no solver (measured: phase 2's start, the phase-1
    keyframes with IK-seeded approach poses, held in 9 of 11 nut, cutting and bottle
    plans; its solver took 0.2-0.7 s to build)."""

    ws: NLPWorkspace
    lbx: np.ndarray
    ubx: np.ndarray
    x0: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    eval_g: ca.Function  # (x, p) -> (g_smooth, g_scale)
    eval_d: object  # (x, p) -> distances (numpy), or None without pairs
    distance_model: DistanceModel | None
    n_smooth: int
    x_slices: dict[str, slice]
    pairs: list = field(default_factory=list)  # the distance pairs of this NLP (a, b, m, k)
    x_scale: np.ndarray = field(default_factory=lambda: np.zeros(0))  # physical = scale * x
    jac_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # dg/dx pattern
    jac_cols: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    last: dict = field(default_factory=dict, repr=False)  # x, lam_x, lam_g of the last solve
    _build: object = field(default=None, repr=False)  # () -> _Solver
    _built: list = field(default_factory=list, repr=False)
    _warm: list = field(default_factory=list, repr=False)
    _distance_terms: list = field(default_factory=list, repr=False)  # ``term_margins``'s
    _near: list = field(default_factory=list, repr=False)
    _rewarm: list = field(default_factory=list, repr=False)
    solver_build_s: float = 0.0  # how long building the solver took (0 until it is built)

    @property
    def solver_built(self) -> bool:
        return bool(self._built)

    @property
    def solver_build_estimate_s(self) -> float:
        """An upper estimate of the solver's construction [s], before it is built:
        ``SOLVER_S_PER_JAC_NZ`` per structural nonzero of the constraint Jacobian."""
        return SOLVER_S_PER_JAC_NZ * self.jac_rows.size

    @property
    def solver_parts(self) -> _Solver:
        if not self._built:
            t0 = time.perf_counter()
            self._built.append(self._build())
            self.solver_build_s = time.perf_counter() - t0
        return self._built[0]

    @property
    def solver(self) -> ca.Function:
        return self.solver_parts.solver

    @property
    def callbacks(self) -> list:
        return self.solver_parts.callbacks

    @property
    def problem(self) -> dict:
        return self.solver_parts.problem

    @property
    def options(self) -> dict:
        return self.solver_parts.options

    def solve(self, x0: np.ndarray, p: np.ndarray, *, lbx=None, ubx=None, lbg=None,
              ubg=None, deadline: float = np.inf, near: bool = False,
              stall_window: int | None = None, objective_is_result: bool = False):
        """Solve from ``x0``; IPOPT stops at ``deadline`` (``time.perf_counter()`` s).
        ``near``: the start nearly holds every term, so the barrier starts small
        (``NEAR_MU_INIT``, monotone) instead of IPOPT's adaptive 0.1. ``stall_window``:
        the iterations over which a stalled feasible objective stops the solve (default
        ``_Stopper.STALL_WINDOW``); ``objective_is_result``: the objective is the result (robust
        planning), so a window of lower infeasible iterates is no stall (``_Stopper``)."""
        lbx = self.lbx if lbx is None else lbx
        ubx = self.ubx if ubx is None else ubx
        lbg = self.lbg if lbg is None else lbg
        ubg = self.ubg if ubg is None else ubg
        self.callbacks[-1].arm(deadline, lbx, ubx, lbg, ubg, stall_window=stall_window,
                               objective_is_result=objective_is_result)
        solver = self.solver
        if near:
            if not self._near:
                opts = dict(self.options)
                opts.update({"ipopt.mu_strategy": "monotone", "ipopt.mu_init": NEAR_MU_INIT})
                self._near.append(ca.nlpsol("near", "ipopt", self.problem, opts))
            solver = self._near[0]
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self.callbacks[-1].named(solver.stats())
        self.last = {"lam_x": np.array(sol["lam_x"]).ravel(),
                     "lam_g": np.array(sol["lam_g"]).ravel()}
        return self.callbacks[-1].returned_x(np.array(sol["x"]).ravel()), stats

    def solve_from(self, x0: np.ndarray, p: np.ndarray, previous: CompiledNLP, *,
                   deadline: float = np.inf, stall_window: int | None = None,
                   objective_is_result: bool = False):
        """Re-solve from ``previous``'s solution ``x0`` with IPOPT's warm start: its
        multipliers carried over row by row (the smooth rows are the same; a distance
        pair's by its names; a pair new here starts at 0), a small monotone barrier and no
        push off the bounds, so the point IPOPT starts from is ``x0`` itself. Meant for the
        broad phase's re-solve with the pairs the last solution brought close (measured
        on the two-arm bottle: restarted cold, such re-solves took 48-67 iterations to
        clear a link of the vise jaws by a few millimetres)."""
        if not self._rewarm:
            opts = dict(self.options)
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
                         "ipopt.warm_start_bound_push": 1e-9,
                         "ipopt.warm_start_mult_bound_push": 1e-9,
                         "ipopt.mu_strategy": "monotone"})
            self._rewarm.append(ca.nlpsol("rewarm", "ipopt", self.problem, opts))
        lam_g = np.zeros(self.lbg.size)
        old = previous.last.get("lam_g")
        if old is not None and old.size == previous.lbg.size:
            lam_g[:self.n_smooth] = old[:previous.n_smooth]
            index = {(a, b): i for i, (a, b, _, _) in enumerate(previous.pairs)}
            for j, (a, b, _, _) in enumerate(self.pairs):
                i = index.get((a, b))
                if i is not None:
                    lam_g[self.n_smooth + j] = old[previous.n_smooth + i]
        lam_x = previous.last.get("lam_x", np.zeros(self.lbx.size))
        solver = self._rewarm[0]
        self.callbacks[-1].arm(deadline, self.lbx, self.ubx, self.lbg, self.ubg,
                               stall_window=stall_window,
                               objective_is_result=objective_is_result)
        sol = solver(x0=x0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg,
                     lam_x0=lam_x, lam_g0=lam_g)
        stats = self.callbacks[-1].named(solver.stats())
        self.last = {"lam_x": np.array(sol["lam_x"]).ravel(),
                     "lam_g": np.array(sol["lam_g"]).ravel()}
        return self.callbacks[-1].returned_x(np.array(sol["x"]).ravel()), stats

    def solve_warm(self, x0: np.ndarray, p: np.ndarray, *, lbx=None, ubx=None,
                   deadline: float = np.inf, feasible_only: bool = False):
        """Re-solve near a previous solution with IPOPT's warm start (its multipliers, a
        small initial barrier); the warm solver is built once, on first use.
        ``feasible_only``: stop at the first feasible iterate (``_Stopper``)."""
        if not self._warm:
            opts = dict(self.options)
            opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
                         "ipopt.warm_start_bound_push": 1e-9,
                         "ipopt.warm_start_mult_bound_push": 1e-9,
                         "ipopt.mu_strategy": "monotone", "ipopt.max_iter": WARM_MAX_ITER})
            self._warm.append(ca.nlpsol("warm", "ipopt", self.problem, opts))
        solver = self._warm[0]
        lbx = self.lbx if lbx is None else lbx
        ubx = self.ubx if ubx is None else ubx
        self.callbacks[-1].arm(deadline, lbx, ubx, self.lbg, self.ubg, feasible_only)
        sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg,
                     lam_x0=self.last.get("lam_x", 0), lam_g0=self.last.get("lam_g", 0))
        return (self.callbacks[-1].returned_x(np.array(sol["x"]).ravel()),
                self.callbacks[-1].named(solver.stats()))

    def kinematic_bounds(self) -> dict[str, np.ndarray]:
        """Constraint bounds with every statics row (``TermInfo.statics``) unbounded: the
        kinematic, geometric and clearance terms alone."""
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        i = 0
        for t in self.ws.terms:
            if t.statics:
                lbg[i:i + t.size], ubg[i:i + t.size] = -np.inf, np.inf
            i += t.size
        return {"lbg": lbg, "ubg": ubg}

    def frozen_bounds(self, x: np.ndarray, p: np.ndarray, frozen: np.ndarray, *,
                      tol: float = 1e-7) -> dict[str, np.ndarray] | None:
        """Bounds that fix the variables of the mask ``frozen`` at their values in ``x``,
        with every constraint row that depends on frozen variables only left unbounded:
        such a row has a zero Jacobian once the variables are fixed, and kept as an
        equality (or an active inequality) it makes the constraint Jacobian rank deficient
        (IPOPT then regularises every step; measured: 100 iterations without converging).
        Those rows cannot change, so they must already hold at ``x`` to ``tol`` (IPOPT's
        ``constr_viol_tol``, in the rows' units); ``None`` when one does not (measured: a
        keyframe accepted at the planner's looser normalised tolerance, frozen, put a
        cone hull 1e-6 outside the independent checker's)."""
        free_cols = np.flatnonzero(~frozen)
        touches = np.zeros(self.lbg.size, dtype=bool)
        if free_cols.size:
            touches[np.unique(self.jac_rows[np.isin(self.jac_cols, free_cols)])] = True
        g = self.rows(x, p)
        viol = np.maximum(self.lbg - g, g - self.ubg)
        if np.any(viol[~touches] > tol):
            return None
        return {"lbx": np.where(frozen, x, self.lbx), "ubx": np.where(frozen, x, self.ubx),
                "lbg": np.where(touches, self.lbg, -np.inf),
                "ubg": np.where(touches, self.ubg, np.inf)}

    def rows(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Every constraint row at ``x``, in ``lbg`` / ``ubg`` order: the smooth terms, then
        this NLP's distance pairs [m]."""
        g = np.array(self.eval_g(x, p)[0]).ravel()
        if self.eval_d is None:
            return g
        return np.concatenate([g, np.asarray(self.eval_d(x, p)).ravel()])

    def holds(self, x: np.ndarray, p: np.ndarray, *, lbg=None, ubg=None,
              tol: float = _Stopper.FEASIBLE_ABS) -> bool:
        """Every row (smooth terms and this NLP's distance pairs) and every bound holds at
        ``x`` to ``tol`` in its own units (IPOPT's ``constr_viol_tol``)."""
        lbg = self.lbg if lbg is None else lbg
        ubg = self.ubg if ubg is None else ubg
        g = self.rows(x, p)
        viol = np.maximum(lbg - g, g - ubg)
        return bool(np.all(np.isfinite(g)) and np.max(viol, initial=0.0) <= tol and
                    self.bound_violation(x) <= tol)

    def split(self, x: np.ndarray) -> dict[str, np.ndarray]:
        return {k: x[s] for k, s in self.x_slices.items()}

    def term_margins(self, x: np.ndarray, p: np.ndarray) -> list[tuple[TermInfo, np.ndarray]]:
        """Normalised signed margins per term (>= 0 holds); eq terms report -|residual|."""
        g, scale = (np.array(v).ravel() for v in self.eval_g(x, p))
        out = smooth_margins(self.ws.terms, g, scale)
        if self.eval_d is not None:
            d = np.array(self.eval_d(x, p)).ravel()
            if not self._distance_terms:  # the pairs' terms, named once per NLP
                self._distance_terms.extend(
                    TermInfo(f"k{kf}/collision/{a}|{b}", TermKind.DISTANCE, 1, kf)
                    for a, b, _, kf in self.pairs)
            dm = d[:len(self.pairs)] - np.array([m for _, _, m, _ in self.pairs], float)
            out.extend((t, dm[k:k + 1]) for k, t in enumerate(self._distance_terms))
        return out

    def bound_violation(self, x: np.ndarray) -> float:
        return float(max(0.0, np.max(self.lbx - x), np.max(x - self.ubx)))


def smooth_margins(terms: list[TermInfo], g: np.ndarray, scale: np.ndarray
                   ) -> list[tuple[TermInfo, np.ndarray]]:
    """Per term, its rows of ``g`` as normalised signed margins (>= 0 holds): an inequality
    ``g / |scale|``, an equality ``-|g|`` (in its own units)."""
    sizes = [t.size for t in terms]
    n = sum(sizes)
    if g.size < n or scale.size < n:  # fewer rows than terms: each term its own slice
        out = []
        i = 0
        for t in terms:
            r = g[i:i + t.size]
            s = np.abs(scale[i:i + t.size]) + 1e-12
            out.append((t, -np.abs(r) if t.kind is TermKind.EQ else r / s))
            i += t.size
        return out
    # every row at once, then each term's slice (the same numbers as term by term: the
    # per-term numpy calls were most of a keyframe NLP's margins, ~3 us a term)
    m = g[:n] / (np.abs(scale[:n]) + 1e-12)
    eq = np.repeat(np.array([t.kind is TermKind.EQ for t in terms], bool), sizes)
    m[eq] = -np.abs(g[:n][eq])
    ends = np.cumsum(sizes).tolist()
    return [(t, m[e - t.size:e]) for t, e in zip(terms, ends, strict=True)]


def source_poses(ws: NLPWorkspace) -> tuple[ca.Function, ca.SX]:
    """The stacked poses of every collision source of ``ws``: the Function ``(x, p) ->
    poses`` and its SX expression, built once per set of sources (cached in ``ws.cache``;
    shared by the pair screen and every compile). ``p``: the workspace's parameters (a
    template's objects' start poses enter the sources' poses)."""
    sources = list(ws.source_exprs)
    x_sx = ca.vertcat(*ws.x) if ws.x else ca.SX(0, 1)
    p_sx = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
    key = ("poses", len(sources), x_sx.numel(), p_sx.numel())
    if ws.cache.get("poses_key") != key:
        pose_sx = ca.vertcat(*[ca.SX(ws.source_exprs[s]) for s in sources]) if sources \
            else ca.SX(0, 1)
        ws.cache.update(poses_key=key, jac_poses=None, poses=(
            ca.Function("source_poses", [x_sx, p_sx], [pose_sx], ["x", "p"], ["poses"]),
            pose_sx))
    return ws.cache["poses"]


def _jacobian_sparsity(ws: NLPWorkspace, expr, x_sx, what: str = "g") -> ca.Sparsity:
    """``casadi.jacobian_sparsity(expr, x)``, once per workspace, expression kind and size
    (a template's NLPs per active pair set share it)."""
    key = ("jac_sp", what, expr.numel(), x_sx.numel())
    memo = ws.cache.setdefault("jac_sparsity", {})
    if key not in memo:
        memo[key] = ca.jacobian_sparsity(expr, x_sx)
    return memo[key]


def _common_subexpressions(ws: NLPWorkspace, g_sx) -> ca.SX:
    """``g_sx`` with its common subexpressions merged (``casadi.cse``), once per workspace
    and row count: the solver's functions and derivatives are built from it. Measured on
    the vise cutting keyframes (160 rows): 6413 -> 4286 nodes, their Lagrangian Hessian
    built in 0.081 s instead of 0.112 s, and the solver's evaluations 15 % faster."""
    key = ("cse", g_sx.numel())
    if ws.cache.get("cse_key") != key:
        ws.cache.update(cse_key=key, cse=ca.cse(g_sx))
    return ws.cache["cse"]


def _hess_lag(ws: NLPWorkspace, x_sx, p_sx, f_sx, g_sx, npairs: int) -> ca.Function:
    """``triu(d^2/dx^2 (lam_f f + lam_g[:ng]^T g))`` as nlpsol's ``hess_lag`` Function
    (inputs x, p, lam_f, lam_g with lam_g over the smooth terms then the ``npairs``
    distances). The SX Hessian is built once per workspace and reused by recompiles."""
    key = ("hess", x_sx.numel(), g_sx.numel())
    if ws.cache.get("hess_key") != key:
        lam_f = ca.SX.sym("lam_f")
        lam_s = ca.SX.sym("lam_g", g_sx.numel())
        H = ca.triu(ca.hessian(lam_f * f_sx + ca.dot(lam_s, g_sx), x_sx)[0])
        ws.cache.update(hess_key=key, hess=(lam_f, lam_s, H))
    lam_f, lam_s, H = ws.cache["hess"]
    memo = ws.cache.setdefault("hess_fn", {})  # per pair count (the NLPs of a template)
    if npairs not in memo:
        lam_g = ca.vertcat(lam_s, ca.SX.sym("lam_d", npairs))
        memo[npairs] = ca.Function("nlp_hess_l", [x_sx, p_sx, lam_f, lam_g], [H],
                                   ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return memo[npairs]


def _first_derivatives(ws: NLPWorkspace, x_sx, p_sx, f_sx, g_sx, X, P, g_mx, callbacks
                       ) -> dict:
    """nlpsol's ``grad_f`` ``(x, p) -> (f, grad_f_x)`` and ``jac_g`` ``(x, p) -> (g,
    jac_g_x)`` options: the smooth rows' SX Jacobian (built once per workspace, cached like
    the Hessian) stacked on the distance Callback's chain-rule Jacobian."""
    key = ("jac", x_sx.numel(), g_sx.numel())
    if ws.cache.get("jac_key") != key:
        jac = ca.Function("jac_smooth", [x_sx, p_sx], [ca.jacobian(g_sx, x_sx)], ["x", "p"],
                          ["jac"])
        grad = ca.Function("nlp_grad_f", [x_sx, p_sx], [f_sx, ca.gradient(f_sx, x_sx)],
                           ["x", "p"], ["f", "grad_f_x"])
        ws.cache.update(jac_key=key, jac=(jac, grad))
    jac, grad = ws.cache["jac"]
    J = jac(X, P)
    if callbacks:
        cb = callbacks[0]
        jd = DistanceJacobianX("jac_distances", cb)
        callbacks.append(jd)
        J = ca.vertcat(J, jd(X, P, ca.MX(cb.model.npairs, 1))[0])
    return {"grad_f": grad,
            "jac_g": ca.Function("nlp_jac_g", [X, P], [g_mx, J], ["x", "p"], ["g", "jac_g_x"])}


def _build_solver(ws: NLPWorkspace, x_sx: ca.SX, p_sx: ca.SX, f_sx: ca.SX, g_sx: ca.SX,
                  pose_sx: ca.SX | None, dmodel: DistanceModel | None, npairs: int,
                  options: SolveOptions) -> _Solver:
    """IPOPT over ``ws``: MX inputs calling the SX smooth rows, the distances' Callback
    appended, SX first and second derivatives (built on the first solve, kept by
    `CompiledNLP`)."""
    g_cse = _common_subexpressions(ws, g_sx)
    X = ca.MX.sym("x", x_sx.numel())
    P = ca.MX.sym("p", p_sx.numel())
    if "smooth" not in ws.cache or ws.cache["smooth"][0] is not g_cse:
        ws.cache["smooth"] = (g_cse, ca.Function("smooth", [x_sx, p_sx], [f_sx, g_cse],
                                                 ["x", "p"], ["f", "g"]))
    f_mx, g_mx = ws.cache["smooth"][1](X, P)
    callbacks: list = []
    if dmodel is not None:
        if ws.cache.get("jac_poses") is None:
            ws.cache["jac_poses"] = ca.Function("jac_poses", [x_sx, p_sx],
                                                [ca.jacobian(pose_sx, x_sx)])
        cb = DecisionDistanceCallback(dmodel, ws.cache["poses"][0], x_sx.numel(),
                                      ws.cache["jac_poses"])
        callbacks.append(cb)
        g_mx = ca.vertcat(g_mx, cb(X, P))
    nlp = {"x": X, "p": P, "f": f_mx, "g": g_mx}
    opts = {
        # the Hessian of the Lagrangian, built in SX (~4x faster to construct than
        # CasADi's MX derivative of the embedded SX call); the distances' curvature is
        # zero, as their Callback declares (DESIGN section 5)
        "hess_lag": _hess_lag(ws, x_sx, p_sx, f_sx, g_cse, npairs),
        # the constraint Jacobian and the objective gradient likewise, from SX
        # (measured on the nut's phase 2, 130 variables: nlpsol built its own in
        # 0.47 s, the SX Jacobian takes 0.07 s and is reused by every recompile)
        **_first_derivatives(ws, x_sx, p_sx, f_sx, g_cse, X, P, g_mx, callbacks),
        "ipopt.print_level": options.print_level,
        "print_time": False,
        "ipopt.max_iter": options.max_iter,
        "ipopt.tol": options.tol,
        "ipopt.constr_viol_tol": options.constr_viol_tol,
        "ipopt.hessian_approximation": "exact",
        "ipopt.max_wall_time": options.max_wall_time,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.sb": "yes",
    }
    stopper = _Stopper(x_sx.numel(), int(g_mx.numel()))
    callbacks.append(stopper)  # the last callback (CompiledNLP.solve sets its deadline)
    opts["iteration_callback"] = stopper
    return _Solver(ca.nlpsol("keyframes", "ipopt", nlp, opts), callbacks, nlp, opts)


def _stacked(ws: NLPWorkspace) -> tuple:
    """The workspace's variables, parameters, term rows, their scales and the objective as
    SX columns, stacked once per workspace and size (a template's NLPs per pair set share
    them; measured 1-3 ms of every compile, the objective's sum of squares most)."""
    key = (len(ws.x), len(ws.p), len(ws.g), len(ws.g_scale), len(ws.cost),
           len(ws.objective))
    if ws.cache.get("stacked_key") != key:
        x_sx = ca.vertcat(*ws.x)
        p_sx = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
        g_sx = ca.vertcat(*ws.g) if ws.g else ca.SX(0, 1)
        s_sx = ca.vertcat(*ws.g_scale) if ws.g_scale else ca.SX(0, 1)
        f_sx = sum((w * ca.sumsqr(e) for _, e, w in ws.cost), ca.SX(0)) + sum(
            (w * e for _, e, w in ws.objective), ca.SX(0))
        ws.cache.update(stacked_key=key, stacked=(x_sx, p_sx, g_sx, s_sx, f_sx))
    return ws.cache["stacked"]


def compile_nlp(ws: NLPWorkspace, *, options: SolveOptions = SolveOptions()) -> CompiledNLP:
    """Fixed section order: variables, objective, constraints, (initial guess), solver.
    The NLP's distance pairs are ``ws.pairs`` now (the solver, built later, keeps them)."""
    x_sx, p_sx, g_sx, s_sx, f_sx = _stacked(ws)
    key = ("terms", g_sx.numel(), x_sx.numel(), p_sx.numel())
    if ws.cache.get("terms_key") != key:  # once per workspace (its NLPs per pair set share it)
        ws.cache.update(terms_key=key, terms=ca.Function(
            "terms", [x_sx, p_sx], [g_sx, s_sx], ["x", "p"], ["g", "scale"]))
    eval_g = ws.cache["terms"]
    lbg, ubg = [], []
    for t in ws.terms:
        lbg.append(np.zeros(t.size))
        ubg.append(np.zeros(t.size) if t.kind is TermKind.EQ else np.full(t.size, np.inf))
    dmodel = None
    eval_d = None
    pose_sx = None
    if ws.pairs:
        sources = list(ws.source_exprs)
        dmodel = DistanceModel(list(ws.geometries.values()), [(a, b) for a, b, _, _ in ws.pairs],
                               sources)
        pose_fn, pose_sx = source_poses(ws)
        d_ws = dmodel.shared_workspace()  # the solver's distance callback's too
        poses = BufferedFunction(pose_fn, dense=True)

        def eval_d(x, p, poses=poses, d_ws=d_ws):
            return d_ws.evaluate(poses(x, p)[0]).d.copy()

        margins = np.array([m for _, _, m, _ in ws.pairs])
        lbg.append(margins)
        ubg.append(np.full(len(margins), np.inf))
    # the pattern of dg/dx (smooth rows, then distances: a pair depends on its sources'
    # variables), without building the derivatives themselves
    sp = _jacobian_sparsity(ws, g_sx, x_sx)
    if dmodel is not None:
        sp = ca.vertcat(sp, (ca.DM(dmodel.jacobian_sparsity, 1.0) @ ca.DM(
            _jacobian_sparsity(ws, pose_sx, x_sx, "poses"), 1.0)).sparsity())
    rows, cols = (np.array(v, int) for v in sp.get_triplet())

    slices, i = {}, 0
    for name, v in zip(ws.x_names, ws.x, strict=True):
        slices[name] = slice(i, i + v.numel())
        i += v.numel()
    return CompiledNLP(
        jac_rows=rows, jac_cols=cols,
        ws=ws, lbx=np.concatenate(ws.lbx), ubx=np.concatenate(ws.ubx),
        x0=np.concatenate(ws.x0), lbg=np.concatenate(lbg) if lbg else np.zeros(0),
        ubg=np.concatenate(ubg) if ubg else np.zeros(0), eval_g=eval_g, eval_d=eval_d,
        distance_model=dmodel, n_smooth=int(g_sx.numel()),
        x_slices=slices, pairs=list(ws.pairs),
        _build=functools.partial(_build_solver, ws, x_sx, p_sx, f_sx, g_sx, pose_sx,
                                 dmodel, len(ws.pairs), options),
        x_scale=np.concatenate(ws.x_scale) if ws.x_scale else np.zeros(0),
    )


def _shape_key(g) -> tuple:
    """A coal geometry's type and dimensions."""
    if isinstance(g, coal.Capsule | coal.Cylinder):
        return (type(g).__name__, g.radius, g.halfLength)
    if isinstance(g, coal.Sphere):
        return ("Sphere", g.radius)
    if isinstance(g, coal.Box):
        return ("Box", *np.asarray(g.halfSide, float).tolist())
    raise TypeError(f"no shape key for {type(g).__name__}")


def _bounding_radius(obj: CollisionObject) -> float:
    """Radius [m] of a sphere about the geometry's frame origin that contains it."""
    g = obj.coal_geometry()
    if isinstance(g, coal.Capsule):
        return g.radius + g.halfLength
    if isinstance(g, coal.Sphere):
        return g.radius
    if isinstance(g, coal.Cylinder):
        return float(np.hypot(g.radius, g.halfLength))
    if isinstance(g, coal.Box):
        return float(np.linalg.norm(g.halfSide))
    raise TypeError(f"no bounding radius for {type(g).__name__}")


class PairScreen:
    """Broad phase over a workspace's candidate distance pairs (all of ``ws.pairs``).

    ``near(x, cutoff)`` returns the pairs whose coal distance at the decision vector ``x``
    is below ``cutoff``: a bounding-sphere lower bound ``|c_a - c_b| - r_a - r_b`` first
    (vectorised), coal only for the pairs that bound does not clear. ``violated(x)`` lists
    the pairs below their margin (every candidate, not only the active ones). Built once
    per workspace; the source-pose Function is built once. ``pose_fn``: ``x -> poses`` of
    the workspace's sources instead of that Function (a numeric check's poses by
    Pinocchio at each point); its pairs are kept as they are (duplicates only repeat a
    distance: the least margin they leave is the same). ``p``: the workspace's parameter
    values the poses are evaluated with (``bind`` sets them for another instance of a
    template: the screen is the template's, its parameters the solve's).
    """

    def __init__(self, ws: NLPWorkspace, *, pose_fn=None, p=None):
        self.ws = ws
        n_p = int(sum(v.numel() for v in ws.p))
        self.p = np.zeros(n_p) if p is None else np.asarray(p, float).ravel()
        self.pairs = list(ws.pairs)
        self.sources = list(ws.source_exprs)
        geoms = list(ws.geometries.values())
        gindex = {g.name: i for i, g in enumerate(geoms)}
        sindex = {s: i for i, s in enumerate(self.sources)}
        self._geoms = geoms
        self._src = np.array([-1 if g.source is None else sindex[g.source] for g in geoms])
        self._p_SG = np.array([g.X_SG.translation for g in geoms]).reshape(-1, 3)
        self._rad = np.array([_bounding_radius(g) for g in geoms])
        self._ga = np.array([gindex[a] for a, _, _, _ in self.pairs], dtype=int)
        self._gb = np.array([gindex[b] for _, b, _, _ in self.pairs], dtype=int)
        self.margins = np.array([m for _, _, m, _ in self.pairs])
        if pose_fn is None:
            buffered = BufferedFunction(source_poses(ws)[0], dense=True)
            self._pose = lambda x: buffered(x, self.p)[0]
        else:
            self._pose = pose_fn
        self._R_SG = np.array([g.X_SG.rotation for g in geoms]).reshape(-1, 3, 3)
        # world-fixed geometries' rotations in W (a moving one's is set per point)
        self._R_SG_world = np.where((self._src < 0)[:, None, None], self._R_SG, np.eye(3))
        self._cg = [g.coal_geometry() for g in geoms]
        capsule = np.array([isinstance(g, coal.Capsule) for g in self._cg], dtype=bool)
        self._is_capsule = capsule
        self._cap_r = np.array([g.radius if k else 0.0 for g, k in zip(self._cg, capsule,
                                                                         strict=True)])
        self._half = np.array([g.halfLength if k else 0.0 for g, k in zip(self._cg, capsule,
                                                                            strict=True)])
        self._coal: dict[int, object] = {}  # pair index -> its coal distance functor
        self._req = coal.DistanceRequest()
        self._req.enable_signed_distance = True
        self._res = coal.DistanceResult()
        if pose_fn is None:
            self._dedupe()

    def _dedupe(self) -> None:
        """Keep one pair of every set of pairs between the same two bodies: the same shape
        at the same pose for every x (the arm that holds an object through several
        keyframes keeps one configuration variable, so its capsules appear under each
        keyframe's tag; a keyframe's clearance at the approach opening repeats every
        capsule but the fingers). Duplicate rows make the constraint Jacobian rank
        deficient where they are active, and IPOPT's multipliers then diverge (measured:
        dual infeasibility 1e9 to 1e18 on the nut's two-arm keyframes). The kept pair has
        the largest margin of its set (``d >= m1`` and ``d >= m2`` is ``d >= max``).

        Same pose for every x is tested at one random x (seeded): two different pose
        expressions agree there with probability zero."""
        if not self.pairs:
            return
        rng = np.random.default_rng(0)
        x0 = np.concatenate([np.ravel(v) for v in self.ws.x0]) if self.ws.x0 else np.zeros(0)
        p = self.p
        self.p = p + rng.uniform(-0.5, 0.5, p.size)  # any parameters: a generic point
        try:
            c, R, _ = self._bounds(x0 + rng.uniform(-0.5, 0.5, x0.size))
        finally:
            self.p = p
        shapes: dict[tuple, int] = {}
        sid = np.array([shapes.setdefault(_shape_key(g), len(shapes)) for g in self._cg])
        # one id per body (shape, position, orientation); one key per unordered pair of ids
        _, body = np.unique(np.column_stack([sid, np.round(c, 9),
                                             np.round(R.reshape(-1, 9), 9)]),
                            axis=0, return_inverse=True)
        body = body.ravel()
        a, b = body[self._ga], body[self._gb]
        key = np.minimum(a, b) * (int(body.max()) + 1) + np.maximum(a, b)
        # per key the largest margin, the first pair among equal ones
        n = len(self.pairs)
        order = np.lexsort((np.arange(n), -self.margins, key))
        first = np.ones(n, dtype=bool)
        first[1:] = key[order][1:] != key[order][:-1]
        keep = np.sort(order[first])
        if keep.size == len(self.pairs):
            return
        self.pairs = [self.pairs[i] for i in keep]
        self._ga, self._gb, self.margins = self._ga[keep], self._gb[keep], self.margins[keep]

    @property
    def _capsule_pair(self) -> np.ndarray:
        """Whether each candidate pair is two capsules."""
        return self._is_capsule[self._ga] & self._is_capsule[self._gb]

    def bind(self, p) -> None:
        """Evaluate the sources' poses with the parameter values ``p`` from now on."""
        self.p = np.asarray(p, float).ravel()

    def _centres(self, x):
        poses = np.asarray(self._pose(x), float).ravel()
        P = poses.reshape(-1, 12)
        c = self._p_SG.copy()  # world-fixed: X_SG is the pose in W
        mv = self._src >= 0
        s = self._src[mv]
        R = P[s, 3:].reshape(-1, 3, 3).transpose(0, 2, 1)  # vec(R) column-major
        c[mv] = P[s, :3] + np.einsum("kij,kj->ki", R, self._p_SG[mv])
        return c, poses

    def distances(self, x, cutoff: float) -> np.ndarray:
        """Distances of every candidate pair; pairs the bound clears get the bound (a lower
        bound >= cutoff) instead of their exact distance."""
        c, R, lb = self._bounds(x)
        d = lb.copy()
        tf: dict[int, coal.Transform3s] = {}
        for i in np.flatnonzero(lb < cutoff).tolist():
            d[i] = self._exact(i, c, R, tf)
        return d

    def least_clearance(self, x, cutoff: float, mask: np.ndarray | None = None) -> float:
        """``min(distances(x, cutoff) - margins)`` over the pairs of ``mask`` (default
        all; inf when none), with coal called only while a pair's bound could still set
        the minimum (pairs by increasing bound minus margin; the bound never exceeds the
        distance)."""
        c, R, lb = self._bounds(x)
        m = self.margins
        keep = np.ones(lb.size, dtype=bool) if mask is None else np.asarray(mask, bool)
        near = keep & (lb < cutoff)
        best = float(np.min((lb - m)[keep & ~near], initial=np.inf))
        idx = np.flatnonzero(near)
        tf: dict[int, coal.Transform3s] = {}
        for i in idx[np.argsort((lb - m)[idx], kind="stable")].tolist():
            if lb[i] - m[i] >= best:
                break
            best = min(best, self._exact(i, c, R, tf) - m[i])
        return best

    def least_clearance_poses(self, poses: np.ndarray, cutoff: float) -> float:
        """``min`` over the rows of ``poses`` (S, 12 nsources: the sources' stacked poses at
        S points, e.g. a motion's waypoints and midpoints) of ``least_clearance`` at that
        point: one vectorised bound for all points and pairs, coal only while a pair's bound
        at a point could still set the minimum (in increasing order of bound minus
        margin). Below zero: some pair is below its margin at some point."""
        P = np.asarray(poses, float).reshape(len(poses), -1, 12)
        S, G = P.shape[0], len(self._geoms)
        c = np.broadcast_to(self._p_SG, (S, G, 3)).copy()
        R = np.broadcast_to(self._R_SG_world, (S, G, 3, 3)).copy()
        mv = self._src >= 0
        if mv.any():
            src = self._src[mv]
            R_WS = P[:, src, 3:].reshape(S, -1, 3, 3).transpose(0, 1, 3, 2)
            c[:, mv] = P[:, src, :3] + np.einsum("skij,kj->ski", R_WS, self._p_SG[mv])
            R[:, mv] = R_WS @ self._R_SG[mv]
        lb = np.linalg.norm(c[:, self._ga] - c[:, self._gb], axis=2) - \
            self._rad[self._ga] - self._rad[self._gb]
        slack = lb - self.margins
        near = lb < cutoff
        best = float(np.min(slack[~near], initial=np.inf))
        # capsule pairs in closed form, all at once (``collision.capsule_distances``)
        exact = np.full(lb.shape, np.nan)
        cc = near & self._capsule_pair[None, :]
        if cc.any():
            ss, ii = np.nonzero(cc)
            ga, gb = self._ga[ii], self._gb[ii]
            d, _, _, _, ok = capsule_distances(
                c[ss, ga], R[ss, ga, :, 2], self._half[ga], self._cap_r[ga],
                c[ss, gb], R[ss, gb, :, 2], self._half[gb], self._cap_r[gb])
            exact[ss[ok], ii[ok]] = d[ok]
        idx = np.flatnonzero(near)
        order = idx[np.argsort(slack.ravel()[idx], kind="stable")]
        tf: dict = {}
        n_pairs = lb.shape[1]
        flat_exact = exact.ravel()
        for flat in order.tolist():
            s_, i = divmod(flat, n_pairs)
            if slack[s_, i] >= best:
                break
            d = flat_exact[flat]
            if d != d:  # not a capsule pair (or its axes meet): coal
                d = self._exact_at(i, s_, c[s_], R[s_], tf)
            best = min(best, d - self.margins[i])
        return best

    def _exact_at(self, i: int, s: int, c, R, tf: dict) -> float:
        """``_exact`` at point ``s`` of a batch (``tf`` keyed by (point, geometry))."""
        fn = self._coal.get(i)
        ga, gb = int(self._ga[i]), int(self._gb[i])
        if fn is None:
            fn = self._coal[i] = coal.ComputeDistance(self._cg[ga], self._cg[gb])
        ta = tf.get((s, ga))
        if ta is None:
            ta = tf[(s, ga)] = coal.Transform3s(R[ga], c[ga])
        tb = tf.get((s, gb))
        if tb is None:
            tb = tf[(s, gb)] = coal.Transform3s(R[gb], c[gb])
        self._res.clear()
        return float(fn(ta, tb, self._req, self._res))

    def _bounds(self, x):
        c, poses = self._centres(x)
        P = poses.reshape(-1, 12)
        R = np.repeat(np.eye(3)[None], len(self._geoms), axis=0)
        mv = self._src >= 0
        R[~mv] = [g.X_SG.rotation for g, m in zip(self._geoms, mv, strict=True) if not m]
        R_WS = P[self._src[mv], 3:].reshape(-1, 3, 3).transpose(0, 2, 1)
        R[mv] = R_WS @ self._R_SG[mv]
        lb = np.linalg.norm(c[self._ga] - c[self._gb], axis=1) - self._rad[self._ga] - \
            self._rad[self._gb]
        return c, R, lb

    def _exact(self, i: int, c, R, tf: dict) -> float:
        """Signed coal distance of candidate pair i (its functor cached; ``tf``: geometry
        index -> its coal transform at this x, filled on first use)."""
        fn = self._coal.get(i)
        ga, gb = int(self._ga[i]), int(self._gb[i])
        if fn is None:
            fn = self._coal[i] = coal.ComputeDistance(self._cg[ga], self._cg[gb])
        ta = tf.get(ga)
        if ta is None:
            ta = tf[ga] = coal.Transform3s(R[ga], c[ga])
        tb = tf.get(gb)
        if tb is None:
            tb = tf[gb] = coal.Transform3s(R[gb], c[gb])
        self._res.clear()
        return float(fn(ta, tb, self._req, self._res))

    def near_indices(self, x, cutoff: float) -> np.ndarray:
        """Indices of the candidate pairs closer than ``cutoff`` at ``x``."""
        return np.flatnonzero(self.distances(x, cutoff) < cutoff)

    def near(self, x, cutoff: float) -> list:
        return [self.pairs[i] for i in self.near_indices(x, cutoff)]

    def violated_indices(self, x, tol: float = 1e-5) -> np.ndarray:
        """Indices of every candidate pair (active in an NLP or not) below its margin."""
        d = self.distances(x, float(np.max(self.margins, initial=0.0)) + 1e-3)
        return np.flatnonzero(d < self.margins - tol)

    def violated(self, x, tol: float = 1e-5) -> list:
        return [self.pairs[i] for i in self.violated_indices(x, tol)]
