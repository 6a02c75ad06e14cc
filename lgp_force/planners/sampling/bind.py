"""Binding a skeleton's continuous parameters action by action, with backtracking.

The tests are the keyframe NLP's own terms: ``SkeletonProgram`` builds the full keyframe
NLP of the skeleton once (``translate.KeyframeTranslator``, approach / retreat poses
included) and evaluates its named terms numerically (``ws.g`` and its scales, the same
normalised margins ``nlp.CompiledNLP.term_margins`` reports; coal distances through
``nlp.PairScreen`` on the NLP's own distance pairs). Nothing is optimised over the
kinematics: every variable is sampled or computed.

Per action (keyframe k), cheap first (PDDLStream's focused order):

1. the TCP target from a stream (``streams``) and its IK (seeded damped least squares,
   ``ik.solve_ik``; starts: the arm's previous configuration, then random ones);
2. every approach / retreat pose by IK along the contact's straight line, 1 cm steps,
   the standoff ``s`` uniform in ``SamplingOptions.standoff``;
3. grip forces and the stage's parameters (the push) uniform in their bounds; the
   remaining force variables (support normal forces, cone-hull friction components),
   linear in the terms once the rest is fixed, by a small QP (proxsuite) that maximises
   the smallest normalised margin of the linearised terms (re-linearised twice);
4. the keyframe's geometric, stability and torque terms (``FEAS_TOL``, as the LGP
   planner accepts a solution), then its collision pairs.

A failed test draws a new sample; after ``level_tries`` failures at keyframe k the
search backtracks to k - 1 (depth first).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import pinocchio as pin
import proxsuite

from lgp_force.motion.ik import solve_ik
from lgp_force.nlp.solver import NLPWorkspace, PairScreen, TermInfo, TermKind
from lgp_force.physics.relaxation import param_values
from lgp_force.planners.sampling.streams import sample_face_contact, sample_grasp, sample_placement
from lgp_force.planners.stage import FEAS_TOL, x_slices
from lgp_force.translate.approach import STANDOFF, STANDOFF_MAX
from lgp_force.translate.translator import KeyframeTranslator
from skeletons import ModeKind

#: IK accepted below this weighted SE(3) error (``ik.solve_ik``'s norm)
IK_TOL = 1e-6
#: largest joint step between two IK points of a straight line [rad] (a bigger one is a
#: branch change)
LINE_JUMP = 0.15
#: distance pairs closer than this are reported in the plan's ``terms`` [m]
REPORT_DISTANCE = 0.05


@dataclass(frozen=True)
class SamplingOptions:
    """Options of the sampling planner (``lgp_force.planners.sampling.solve``).

    Attributes:
        level_tries: samples per action before backtracking to the previous one.
        ik_starts: random IK starts after the previous configuration.
        standoff: range of the approach / retreat travel [m] (the plan format needs
            >= 0.05 m; the keyframe NLP allows up to 0.12 m).
        line_step: TCP step of the straight-line IK [m].
        rrt_time_s: OMPL RRT-Connect budget per motion [s].
        rrt_range: RRT-Connect's extension length [rad].
        resolution_rad: collision-checking step along motions [rad] (L2 in joint
            space, hence also per joint; the checker samples every 0.02 rad).
        simplify_rounds: most rounds of OMPL's vertex-reducing shortcuts per motion (a
            round that shortens nothing ends them).
        min_success: reject plans whose Monte-Carlo success probability over the
            friction distributions is below this (None: nominal planning).
        mc_samples: Monte-Carlo samples of that estimate.
        prune_statics: prune skeletons with the statics relaxation like the LGP planner
            (off: a pure sampling planner, which learns infeasibility from failed samples).
    """

    level_tries: int = 6
    ik_starts: int = 3
    standoff: tuple[float, float] = (0.055, 0.09)
    line_step: float = 0.01
    rrt_time_s: float = 3.0
    rrt_range: float = 0.6
    resolution_rad: float = 0.01
    simplify_rounds: int = 3
    min_success: float | None = None
    mc_samples: int = 2000
    prune_statics: bool = False

    def __post_init__(self) -> None:
        lo, hi = self.standoff
        if not STANDOFF <= lo <= hi <= STANDOFF_MAX:
            raise ValueError(f"standoff {self.standoff}: must lie in [{STANDOFF}, "
                             f"{STANDOFF_MAX}] m (the keyframe NLP's standoff bounds)")
        if self.min_success is not None and not 0.0 <= self.min_success <= 1.0:
            raise ValueError(f"min_success={self.min_success}: a probability in [0, 1]")
        for name in ("level_tries", "mc_samples"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 1")
        for name in ("line_step", "rrt_time_s", "rrt_range", "resolution_rad"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)} must be > 0")


@dataclass
class Stats:
    """Where the time goes [s] and what failed (counts per test)."""

    seconds: Counter = field(default_factory=Counter)
    counts: Counter = field(default_factory=Counter)
    failures: Counter = field(default_factory=Counter)

    def timed(self, key: str, t0: float) -> float:
        t = time.perf_counter()
        self.seconds[key] += t - t0
        return t


@dataclass
class BindState:
    """Numeric state after a keyframe: every arm's configuration (for the next keyframe),
    every object's pose, the carried objects' poses in their carrier's TCP frame."""

    q: dict[str, np.ndarray]
    poses: dict[str, pin.SE3]
    X_TO: dict[str, pin.SE3]

    def copy(self) -> BindState:
        return BindState({r: q.copy() for r, q in self.q.items()}, dict(self.poses),
                         dict(self.X_TO))


class _RejectedError(Exception):
    """A sample of a keyframe fails the test ``test`` (``SkeletonProgram.sample_keyframe``)."""

    def __init__(self, test: str):
        super().__init__(test)
        self.test = test


@dataclass(frozen=True)
class NumericNLP:
    """What plan extraction (``planners.assembly.record_values``) needs of an NLP: its workspace."""

    ws: NLPWorkspace


class SkeletonProgram:
    """The keyframe NLP of one skeleton as a set of numeric tests (module docstring)."""

    def __init__(self, ctx, skeleton):
        self.ctx = ctx
        self.problem = ctx.problem
        self.skeleton = skeleton
        ws = NLPWorkspace()
        self.records = KeyframeTranslator(ctx.problem, ctx.robots, ctx.kin).build(
            skeleton, ws, np.random.default_rng(0), approach=True)
        self.ws = ws
        self.slices = x_slices(ws)
        self.scale = np.concatenate(ws.x_scale)
        self.lbx = np.concatenate(ws.lbx)
        self.ubx = np.concatenate(ws.ubx)
        self.x0 = np.concatenate(ws.x0)
        self.p = param_values(ctx.problem, ws)
        X = ca.vertcat(*ws.x)
        P = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
        g = ca.vertcat(*ws.g)
        self.eval_g = ca.Function("terms", [X, P], [g, ca.vertcat(*ws.g_scale)])
        rows, i = [], 0
        for t in ws.terms:
            rows.append(slice(i, i + t.size))
            i += t.size
        self.rows = rows
        K = len(self.records)
        self.terms_of = [[j for j, t in enumerate(ws.terms) if t.keyframe == k]
                         for k in range(K)]
        self._screens: dict = {}  # per keyframe (None: all pairs), built on first use
        # the terms of each keyframe that use its approach / retreat poses (tested after
        # those are made: the stability and torque terms at the keyframe come first)
        aux = [v for n, v in zip(ws.x_names, ws.x, strict=True) if n.startswith("standoff_")
               or n.startswith("q_") and n.endswith(("_pre", "_post"))]
        aux_sym = ca.vertcat(*aux) if aux else None
        self.uses_aux = [aux_sym is not None and bool(ca.depends_on(e, aux_sym))
                         for e in ws.g]
        # the grasps' tilt splits, set to their closed form (``chain.GraspModel``: the
        # pads' pressure part of the tilt, the tilt projected onto |p| <= 2 r N) before the
        # QP decides the rest, and again after it
        splits = ws.cache.get("tilt_split", [])
        self.split_names = [n for n, _ in splits]
        self.eval_split = ca.Function("tilt_split", [X, P], [ca.vertcat(
            *(e for _, e in splits))]) if splits else None
        # the force variables completed by the QP: neither kinematic, nor offsets,
        # standoffs, grips, stage parameters or tilt splits; per keyframe, those its
        # terms use
        sampled = ("q_", "h_", "standoff_")
        comp = [n for n in ws.x_names if not n.startswith(sampled)
                and ws.x_roles.get(n) not in ("grip", "stage") and n not in self.split_names]
        cols = np.concatenate([np.arange(self.slices[n].start, self.slices[n].stop)
                               for n in comp]) if comp else np.zeros(0, int)
        sym = {n: v for n, v in zip(ws.x_names, ws.x, strict=True)}
        J = ca.jacobian(g, ca.vertcat(*[sym[n] for n in comp])) if comp else \
            ca.SX(g.numel(), 0)
        self.eval_J = ca.Function("terms_jac", [X, P], [J])
        sp = J.sparsity()
        nz_rows, nz_cols = (np.array(v, int) for v in sp.get_triplet())
        self.comp_cols = cols
        self.comp_of: list[np.ndarray] = []
        self.comp_rows: list[np.ndarray] = []
        for k in range(K):
            krows = np.concatenate([np.arange(rows[j].start, rows[j].stop)
                                    for j in self.terms_of[k]]) if self.terms_of[k] \
                else np.zeros(0, int)
            used = np.unique(nz_cols[np.isin(nz_rows, krows)])
            self.comp_of.append(used)
            self.comp_rows.append(np.unique(nz_rows[np.isin(nz_rows, krows) &
                                                     np.isin(nz_cols, used)]))
        self.eq_row = np.zeros(g.numel(), bool)
        for j, t in enumerate(ws.terms):
            if t.kind is TermKind.EQ:
                self.eq_row[rows[j]] = True

    # ---------------------------------------------------------------- evaluation
    def screen(self, k: int | None) -> PairScreen:
        """The broad phase over the distance pairs of keyframe ``k`` (None: every pair)."""
        if k not in self._screens:
            ws = self.ws if k is None else replace(
                self.ws, pairs=[pr for pr in self.ws.pairs if pr[3] == k])
            self._screens[k] = PairScreen(ws)
        return self._screens[k]

    def margins(self, x: np.ndarray, k: int | None = None, aux: bool | None = None
                ) -> list[tuple[TermInfo, np.ndarray]]:
        """Normalised margins (>= 0 holds) of the terms of keyframe ``k`` (None: all);
        ``aux`` True / False: only the terms that do / do not use approach poses."""
        g, s = (np.array(v).ravel() for v in self.eval_g(x, self.p))
        idx = range(len(self.ws.terms)) if k is None else self.terms_of[k]
        if aux is not None:
            idx = [j for j in idx if self.uses_aux[j] == aux]
        out = []
        for j in idx:
            t, r = self.ws.terms[j], self.rows[j]
            out.append((t, -np.abs(g[r]) if t.kind is TermKind.EQ else
                        g[r] / (np.abs(s[r]) + 1e-12)))
        return out

    def plan_margins(self, x: np.ndarray) -> list[tuple[TermInfo, np.ndarray]]:
        """Every term, and every distance pair closer than ``REPORT_DISTANCE``."""
        out = self.margins(x)
        scr = self.screen(None)
        d = scr.distances(x, REPORT_DISTANCE)
        for i in np.flatnonzero(d < REPORT_DISTANCE):
            a, b, m, kf = scr.pairs[i]
            out.append((TermInfo(f"k{kf}/collision/{a}|{b}", TermKind.DISTANCE, 1, kf),
                        np.array([d[i] - m])))
        return out

    def set_var(self, x: np.ndarray, name: str, value) -> None:
        sl = self.slices[name]
        x[sl] = np.asarray(value, float) / self.scale[sl]

    def get_var(self, x: np.ndarray, name: str) -> np.ndarray:
        sl = self.slices[name]
        return x[sl] * self.scale[sl]

    # ---------------------------------------------------------------- one keyframe
    def sample_keyframe(self, k: int, x: np.ndarray, st: BindState, rng, opts: SamplingOptions,
                        stats: Stats):
        """One sample of keyframe ``k`` from ``x`` / ``st`` (not modified). Returns
        ``(x, state)`` or ``(None, failed test)``.

        The steps (module docstring), cheap first; each raises ``_RejectedError`` naming the
        failed test: the idle arms, the contact's stream and the keyframe's IK, the
        objects following the keyframe, the forces, the keyframe's own tests, the approach
        / retreat poses and their tests, the bounds, the collisions."""
        rec = self.records[k]
        robot = rec.action.robot
        x = x.copy()
        st = st.copy()
        try:
            t0 = time.perf_counter()
            self._idle_arms(k, robot, x, st, rng)
            target, after = self._stream(k, rec.action, x, st, rng)
            stats.timed("streams", t0)
            self._keyframe_ik(k, robot, target, x, st, rng, opts, stats)
            self._objects_follow(robot, after, st)
            x = self._forces(k, x, rng, stats)
            self._test(x, k, False, stats)
            self._aux_poses(k, rec, x, st, rng, opts, stats)
            self._test(x, k, True, stats)
            if np.any(x < self.lbx - 1e-9) or np.any(x > self.ubx + 1e-9):
                raise _RejectedError("bounds")
            self._collisions(k, x, stats)
        except _RejectedError as exc:
            return None, exc.test
        return x, st

    def _idle_arms(self, k: int, robot: str | None, x: np.ndarray, st: BindState,
                   rng) -> None:
        """Every other arm with a configuration at keyframe k keeps its configuration
        (probability 0.7) or steps back home, into ``x`` and ``st``."""
        for other, rm in self.ctx.robots.items():
            key = f"q_{other}_k{k}"
            if other != robot and key in self.slices:
                q = st.q[other] if rng.uniform() < 0.7 else rm.q_home
                self.set_var(x, key, q)
                st.q[other] = np.asarray(q, float).copy()

    def _stream(self, k: int, action, x: np.ndarray, st: BindState, rng):
        """The stream of the action's contact: its TCP target in W (``pin.SE3`` or None:
        the arm keeps its configuration) and what happens to an object after the keyframe
        (``("grasp", obj)``, ``("place", obj, X_WO)`` or None); a sampled grasp's offset
        along the part goes into its ``h_`` variable of ``x``. The modes are sampled in
        order, a later one's target replacing an earlier one's."""
        target, h_value, after = None, None, None
        for mode in action.modes:
            t, h, a = self._mode_sample(k, mode, action.robot, st, rng)
            target = t if t is not None else target
            h_value = h if h is not None else h_value
            after = a if a is not None else after
        if h_value is not None:
            self.set_var(x, *h_value)
        return target, after

    def _mode_sample(self, k: int, mode, robot: str | None, st: BindState, rng):
        """One mode's stream: ``(target, (h variable, value), after)``, each None when the
        mode sets none (``_stream``). A grasp or hold: a grasp of its family
        (``streams.sample_grasp``); a placement: a stable pose of the object on the surface
        or in the vise (``streams.sample_placement``; ``_RejectedError("placement")`` when there
        is none), the TCP target ``X_WO X_TO^-1`` carrying it; a push or a tool contact:
        a pose of the hand's patch or the tool's joint frame on the task frame
        (``streams.sample_face_contact``), or a grasp on the task part."""
        P, scene, kind = self.problem, self.problem.scene, mode.kind
        if kind in (ModeKind.GRASP, ModeKind.HOLD):
            obj = mode.arg("obj")
            spec = P.data.grasps[obj]
            gs = sample_grasp(spec, st.poses[obj], scene.movable(obj).frame(spec.frame),
                              self.ctx.robots[robot].X_W_base.translation, rng)
            return gs.X_WT, (f"h_{obj}_k{k}", gs.h), \
                ("grasp", obj) if kind is ModeKind.GRASP else None
        if kind in (ModeKind.PLACE_ON, ModeKind.PLACE_IN_VISE):
            obj = mode.arg("obj")
            X_WO = sample_placement(
                scene, mode.arg("surface") if kind is ModeKind.PLACE_ON else None,
                mode.arg("vise") if kind is ModeKind.PLACE_IN_VISE else None,
                scene.movable(obj), st.poses[obj], st.poses, rng)
            if X_WO is None:
                raise _RejectedError("placement")
            return X_WO * st.X_TO[obj].inverse(), None, ("place", obj, X_WO)
        if kind is ModeKind.EXERT_WRENCH:
            task = P.data.task
            obj = mode.arg("obj")
            contact = mode.arg("contact")
            X_WF = st.poses[obj] * scene.movable(obj).frame(task.frame)
            if contact == "grasp":
                spec = task.grasp
                gs = sample_grasp(spec, st.poses[obj], scene.movable(obj).frame(spec.frame),
                                  self.ctx.robots[robot].X_W_base.translation, rng)
                return gs.X_WT, (f"h_{spec.part.replace('/', '_')}_k{k}", gs.h), None
            return sample_face_contact(X_WF, P.data.patches[contact].X_TH.inverse(),
                                       rng), None, None
        if kind is ModeKind.TOOL_WRENCH:
            task, tool = P.data.task, P.data.tool
            obj = mode.arg("obj")
            X_WF = st.poses[obj] * scene.movable(obj).frame(task.frame)
            X_CT = (st.X_TO[tool.name] * tool.X_OJ).inverse()
            return sample_face_contact(X_WF, X_CT, rng), None, None
        return None, None, None

    def _keyframe_ik(self, k: int, robot: str | None, target, x: np.ndarray, st: BindState,
                     rng, opts: SamplingOptions, stats: Stats) -> None:
        """The acting arm's configuration at keyframe k: its previous one without a
        target, else the IK of the target (starts: the previous configuration, then
        ``opts.ik_starts`` uniform in the joint limits); ``_RejectedError("ik")`` when it fails
        or leaves the variable's bounds."""
        key = f"q_{robot}_k{k}" if robot is not None else None
        if key is None or key not in self.slices:
            return
        rm = self.ctx.robots[robot]
        if target is None:
            q = st.q[robot]
        else:
            t0 = time.perf_counter()
            q = self._ik(rm, target, [st.q[robot]] + [
                rng.uniform(rm.q_lower, rm.q_upper) for _ in range(opts.ik_starts)], stats)
            stats.timed("ik", t0)
            if q is None or not self._inside(key, q):
                raise _RejectedError("ik")
        self.set_var(x, key, q)
        st.q[robot] = q

    def _objects_follow(self, robot: str | None, after, st: BindState) -> None:
        """A grasped object's pose in the TCP frame, ``X_TO = X_WT^-1 X_WO``; a placed
        object's new pose in W (no longer carried)."""
        if after is not None and after[0] == "grasp":
            st.X_TO[after[1]] = self._tcp(robot, st.q[robot]).actInv(st.poses[after[1]])
        elif after is not None and after[0] == "place":
            st.poses[after[1]] = after[2]
            st.X_TO.pop(after[1], None)

    def _forces(self, k: int, x: np.ndarray, rng, stats: Stats) -> np.ndarray:
        """Grips and stage parameters of keyframe k uniform in their bounds (in place), the
        remaining force variables by the QP (``_complete``; with none, the tilt splits'
        closed form, ``_splits``)."""
        t0 = time.perf_counter()
        for name in self.ws.x_names:
            if self.ws.x_roles.get(name) in ("grip", "stage") and name.endswith(f"_k{k}"):
                sl = self.slices[name]
                x[sl] = rng.uniform(self.lbx[sl], self.ubx[sl])
        t0 = stats.timed("streams", t0)
        x = self._complete(k, x) if len(self.comp_of[k]) else self._splits(x)
        stats.timed("force_qp", t0)
        return x

    def _test(self, x: np.ndarray, k: int, aux: bool, stats: Stats) -> None:
        """The terms of keyframe k that do (``aux``) / do not use its approach / retreat
        poses (``_failed``): ``_RejectedError`` naming the worst failing term's family."""
        t0 = time.perf_counter()
        failed = self._failed(x, k, aux=aux)
        stats.timed("tests", t0)
        if failed:
            raise _RejectedError(failed)

    def _aux_poses(self, k: int, rec, x: np.ndarray, st: BindState, rng,
                   opts: SamplingOptions, stats: Stats) -> None:
        """Every approach / retreat pose of keyframe k by IK along its straight line from
        the keyframe's configuration (``_line_pose``; ``_RejectedError("line_ik")``); a retreat
        pose is the arm's configuration afterwards, and the carried objects move with
        their carriers' TCPs (``X_WO = X_WT X_TO``)."""
        q_key = {r: st.q[r].copy() for r in st.q}
        for aux in rec.aux:
            q_a = self._line_pose(k, aux, x, q_key[aux.robot], rng, opts, stats)
            if q_a is None:
                raise _RejectedError("line_ik")
            if aux.role == "post":
                st.q[aux.robot] = q_a
        for o, r in rec.carried.items():
            if o in st.X_TO:
                st.poses[o] = self._tcp(r, st.q[r]) * st.X_TO[o]

    def _collisions(self, k: int, x: np.ndarray, stats: Stats) -> None:
        """The distance pairs of keyframe k and its approach / retreat poses
        (``screen(k)``): ``_RejectedError("collision")`` when one is violated."""
        t0 = time.perf_counter()
        bad = self.screen(k).violated_indices(x)
        stats.timed("collision", t0)
        if len(bad):
            raise _RejectedError("collision")

    # ---------------------------------------------------------------- helpers
    def _failed(self, x: np.ndarray, k: int, *, aux: bool) -> str:
        """The family of the worst failing term of keyframe k (``""``: all hold)."""
        worst, name = np.inf, ""
        for t, m in self.margins(x, k, aux=aux):
            v = float(np.min(m))
            if v < worst:
                worst, name = v, t.name
        return _term_family(name) if worst < -FEAS_TOL else ""

    def _tcp(self, robot: str, q) -> pin.SE3:
        rm = self.ctx.robots[robot]
        data = rm.model.createData()
        pin.framesForwardKinematics(rm.model, data, np.asarray(q, float))
        return data.oMf[rm.frame_id(rm.ee_frame)]

    def _inside(self, key: str, q) -> bool:
        sl = self.slices[key]
        return bool(np.all(q >= self.lbx[sl]) and np.all(q <= self.ubx[sl]))

    def _ik(self, rm, target: pin.SE3, starts, stats: Stats):
        for q0 in starts:
            stats.counts["ik_calls"] += 1
            q, err = solve_ik(rm, target, q0)
            if err < IK_TOL:
                return q
        return None

    def _line_pose(self, k, aux, x, q_k, rng, opts: SamplingOptions, stats: Stats):
        """The approach / retreat pose ``aux`` of keyframe k: IK at 1 cm steps back along
        the contact's approach axis (the axis as the NLP's line term defines it: with the
        pose at the keyframe and s = 1 its residual is the axis itself)."""
        t0 = time.perf_counter()
        rm = self.ctx.robots[aux.robot]
        qn, sn = f"q_{aux.robot}_k{k}_{aux.role}", f"standoff_{aux.robot}_k{k}_{aux.role}"
        self.set_var(x, qn, q_k)
        self.set_var(x, sn, 1.0)
        line = f"{self.records[k].action.schema_name}/{aux.robot}_{aux.role}_line"
        j = next(j for j in self.terms_of[k] if self.ws.terms[j].name == f"k{k}/{line}")
        g, _ = self.eval_g(x, self.p)
        axis = np.array(g).ravel()[self.rows[j]]
        axis /= np.linalg.norm(axis)
        s = float(rng.uniform(*opts.standoff))
        X_k = self._tcp(aux.robot, q_k)
        n = int(np.ceil(s / opts.line_step))
        q = q_k
        for i in range(1, n + 1):
            stats.counts["ik_calls"] += 1
            qi, err = solve_ik(rm, pin.SE3(X_k.rotation, X_k.translation - (i / n) * s * axis),
                               q)
            if err >= IK_TOL or np.max(np.abs(qi - q)) > LINE_JUMP:
                stats.timed("ik", t0)
                return None
            q = qi
        stats.timed("ik", t0)
        if not self._inside(qn, q):
            return None
        self.set_var(x, qn, q)
        self.set_var(x, sn, s)
        return q

    def _splits(self, x: np.ndarray) -> np.ndarray:
        """``x`` with every grasp's tilt split at its closed form (a holding grasp's wrench
        depends on the QP's support force, so this follows each QP)."""
        if self.eval_split is None:
            return x
        x = x.copy()
        v = np.array(self.eval_split(x, self.p)).ravel()
        i = 0
        for name in self.split_names:
            sl = self.slices[name]
            n = sl.stop - sl.start
            self.set_var(x, name, v[i:i + n])
            i += n
        return x

    def _complete(self, k: int, x: np.ndarray, iters: int = 3) -> np.ndarray:
        """The force variables of keyframe k that the QP decides (module docstring):
        ``max t`` s.t. the linearised equalities hold and every linearised inequality's
        normalised margin >= t, within their bounds (proxsuite, dense); the grasps' tilt
        splits at their closed form before each linearisation and after the last."""
        cols = self.comp_cols[self.comp_of[k]]
        rows = self.comp_rows[k]
        x = self._splits(x)
        if not len(rows):
            return x
        eq = self.eq_row[rows]
        n = len(cols)
        lb, ub = self.lbx[cols], self.ubx[cols]
        for _ in range(iters):
            x = self._splits(x)
            g, s = (np.array(v).ravel() for v in self.eval_g(x, self.p))
            g, s = g[rows], np.abs(s[rows]) + 1e-9
            if np.all(np.abs(g[eq]) < 0.1 * FEAS_TOL) and np.all(g[~eq] / s[~eq] >= 0.0) \
                    and _ > 0:
                break  # the linearisation was exact enough: every row holds
            J = np.array(ca.DM(self.eval_J(x, self.p)))[:, self.comp_of[k]][rows]
            v0 = x[cols]
            # unknowns (v, t): g + J (v - v0) = 0 (eq);  (g + J (v - v0)) / s - t >= 0
            H = np.diag(np.r_[np.full(n, 1e-6), 1e-6])
            c = np.r_[np.zeros(n), -1.0]
            A = np.hstack([J[eq], np.zeros((int(eq.sum()), 1))])
            b = -(g[eq] - J[eq] @ v0)
            Js = J[~eq] / s[~eq, None]
            C = np.vstack([np.hstack([Js, -np.ones((len(Js), 1))]),
                           np.hstack([np.eye(n), np.zeros((n, 1))]),
                           np.r_[np.zeros(n), 1.0][None]])
            lo = np.r_[-(g[~eq] - J[~eq] @ v0) / s[~eq], np.maximum(lb, -1e20), -1e3]
            hi = np.r_[np.full(len(Js), 1e20), np.minimum(ub, 1e20), 1.0]
            qp = proxsuite.proxqp.dense.QP(n + 1, A.shape[0], C.shape[0])
            qp.settings.eps_abs = 1e-9
            qp.settings.verbose = False
            qp.init(H, c, A, b, C, lo, hi)
            qp.solve()
            v = np.asarray(qp.results.x[:n])
            if not np.all(np.isfinite(v)):
                return x
            x = x.copy()
            x[cols] = np.clip(v, lb, ub)
        return self._splits(x)


def _term_family(name: str) -> str:
    """``k1/push_twist/grasp_ellipsoid`` -> ``grasp_ellipsoid`` (the failure statistics)."""
    return name.split("/")[-1]


def bind_skeleton(prog: SkeletonProgram, rng, opts: SamplingOptions, stats: Stats,
                  deadline: float):
    """Depth-first binding of every keyframe (module docstring). Returns x or None."""
    ctx = prog.ctx
    K = len(prog.records)
    st0 = BindState({r: m.q_home.copy() for r, m in ctx.robots.items()},
                    {m.name: m.X_W_init for m in ctx.problem.scene.movables}, {})
    xs: list = [prog.x0.copy()] + [None] * K
    states: list = [st0] + [None] * K
    tries = [0] * (K + 1)
    k = 0
    while k < K:
        if time.perf_counter() > deadline:
            return None
        if tries[k] >= opts.level_tries:
            if k == 0:
                return None
            tries[k] = 0
            k -= 1
            stats.counts["backtracks"] += 1
            continue
        tries[k] += 1
        stats.counts["samples"] += 1
        x, st = prog.sample_keyframe(k, xs[k], states[k], rng, opts, stats)
        if x is None:
            stats.failures[st] += 1
            continue
        xs[k + 1], states[k + 1] = x, st
        k += 1
        tries[k] = 0
    return xs[K]
