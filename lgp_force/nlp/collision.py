"""Batched coal distances as one CasADi Callback with witness-point Jacobians (DESIGN section 5).

Frames and sources
------------------
W is the world frame. A *source* S is one moving rigid frame whose world pose
``X_WS = (p_WS, R_WS)`` the NLP computes: a robot link frame (source name
``f"{robot.name}/{frame}"``) or a movable object's body frame (any unique name). A
*collision geometry* G is a coal shape rigidly attached to a source at the constant pose
``X_SG``; a geometry whose source is ``None`` is world-fixed and ``X_SG`` is then ``X_WG``
(table, walls; robot links attached to the universe joint, e.g. ``panda_link0``).

Pose vector layout
------------------
All source poses are passed as ONE flat vector, 12 numbers per source in the order of
``DistanceModel.sources``::

    poses[12 k + 0 : 12 k + 3]  = p_WS_k                    (metres)
    poses[12 k + 3 : 12 k + 12] = vec(R_WS_k), column-major  (R[0,0], R[1,0], R[2,0], R[0,1], ...)

i.e. ``vertcat(p, ca.vec(R))`` in CasADi, ``np.concatenate([p, R.ravel(order="F")])`` in
numpy.

Distances and their derivative
------------------------------
For a pair (a, b) coal returns the signed distance d (negative when penetrating), the
witness points ``p1`` on a and ``p2`` on b (world frame) and the unit normal n from a to b,
with ``d = n . (p2 - p1)``. The witness points are material points of their bodies:
``p2 = p_Sb + R_Sb r2`` with ``r2 = R_Sb^T (p2 - p_Sb)`` constant. Since d is a minimum over
point pairs, its first derivative is that of ``n . (p2 - p1)`` at frozen ``n, r1, r2``
(envelope theorem, valid where the witness points are unique), hence::

    dd/dp_Sb = n,          dd/dR_Sb[i, j] = n_i r2_j,
    dd/dp_Sa = -n,         dd/dR_Sa[i, j] = -n_i r1_j,

and world-fixed geometries contribute nothing. Composed in the NLP with the symbolic FK
``poses(q)`` this gives ``dd/dq = n^T (J_p2(q) - J_p1(q))``, the witness-point Jacobian.

``DistanceCallback`` exposes all distances of an NLP as one ``casadi.Callback`` whose
Jacobian callback reports a structurally zero Jacobian: CasADi then builds the exact
Hessian of everything else in the graph, the distance curvature w.r.t. the poses being
taken as zero (the FK curvature weighted by ``J^T lambda`` is kept). Keep a Python
reference to every callback while CasADi functions that use it are alive: CasADi does not
own Python callbacks (``DistanceCallback`` itself keeps its Jacobian callbacks).

Units: metres, radians.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import coal
import numpy as np
import pinocchio as pin

from lgp_force.model.geometry import Shape
from lgp_force.model.robot import RobotModel
from lgp_force.nlp.buffered import BufferedFunction, triplets
from lgp_force.nlp.kinematics import SymbolicKinematics

#: Numbers per source in the pose vector: p (3) then vec(R) column-major (9).
POSE_SIZE = 12
#: Below this |d| [m] the normal is read from coal instead of (p2 - p1) / d.
_NORMAL_FROM_POINTS_MIN_D = 1e-6

#: Element of an ``allowed`` set: a geometry name (excludes every pair containing it) or a
#: 2-tuple / frozenset of geometry names (excludes that pair, in either order).
Allowed = Iterable[str | tuple[str, str] | frozenset]


# --------------------------------------------------------------------------- geometries
@dataclass(frozen=True)
class CollisionObject:
    """One collision geometry rigidly attached to a source frame.

    Attributes:
        name: unique name (used in pairs and in constraint names).
        shape: a ``Shape`` or a coal ``CollisionGeometry``, in the geometry frame G.
        source: name of the moving source frame S, or ``None`` if world-fixed.
        X_SG: pose of G in S (or in W when ``source is None``).
    """

    name: str
    shape: Shape | coal.CollisionGeometry
    source: str | None = None
    X_SG: pin.SE3 = field(default_factory=pin.SE3.Identity)

    def coal_geometry(self) -> coal.CollisionGeometry:
        return self.shape.to_coal() if isinstance(self.shape, Shape) else self.shape

    @property
    def world_fixed(self) -> bool:
        return self.source is None


@dataclass(frozen=True)
class Witnesses:
    """Distances and witness data of every pair (world frame, metres).

    ``d[k] = n[k] . (p2[k] - p1[k])``; ``p1`` on geometry a, ``p2`` on geometry b, ``n`` the
    unit normal from a to b. Shapes: d (npairs,), p1/p2/n (npairs, 3).
    """

    d: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    n: np.ndarray


def pose_to_vector(p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Numeric 12-vector ``[p; vec(R)]`` (column-major R) of one source pose."""
    return np.concatenate([np.asarray(p, float).ravel(), np.asarray(R, float).ravel(order="F")])


def se3_to_vector(X: pin.SE3) -> np.ndarray:
    """``pose_to_vector(X.translation, X.rotation)``."""
    return pose_to_vector(X.translation, X.rotation)


def symbolic_pose_vector(p, R):
    """``vertcat(p, vec(R))`` for SX/MX (e.g. a movable object's pose from NLP variables)."""
    return ca.vertcat(ca.vec(p), ca.vec(R))


# ------------------------------------------------------------------------------ model
class DistanceModel:
    """Immutable description of which distances an NLP evaluates (Model side).

    Args:
        geometries: all collision geometries (unique names).
        pairs: ``(name_a, name_b)`` per distance, in output order. A pair must involve at
            least one moving geometry and two different sources.
        sources: source order of the pose vector. Defaults to the order of first
            appearance in ``geometries``; if given it must contain every source used (extra
            sources are allowed and get all-zero Jacobian columns).
        gjk_tolerance / epa_tolerance: coal request tolerances [m]. The tight default makes
            polytope and curved-shape distances accurate enough for finite-difference checks.

    The coal objects live in a ``DistanceWorkspace`` (Data side); ``distances`` and
    ``distances_and_witnesses`` use one default workspace owned by the model (not
    thread-safe: create one ``workspace()`` per thread).
    """

    def __init__(
        self,
        geometries: Sequence[CollisionObject],
        pairs: Sequence[tuple[str, str]],
        sources: Sequence[str] | None = None,
        *,
        gjk_tolerance: float = 1e-10,
        epa_tolerance: float = 1e-8,
    ):
        self.geometries: tuple[CollisionObject, ...] = tuple(geometries)
        self.pairs: tuple[tuple[str, str], ...] = tuple((str(a), str(b)) for a, b in pairs)
        self.gjk_tolerance = float(gjk_tolerance)
        self.epa_tolerance = float(epa_tolerance)
        names = [g.name for g in self.geometries]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"duplicate geometry names: {dup}")
        self._gindex = {n: i for i, n in enumerate(names)}
        if sources is None:
            order: list[str] = []
            for g in self.geometries:
                if g.source is not None and g.source not in order:
                    order.append(g.source)
            sources = order
        self.sources: tuple[str, ...] = tuple(sources)
        if len(set(self.sources)) != len(self.sources):
            raise ValueError("duplicate source names")
        sindex = {s: i for i, s in enumerate(self.sources)}
        missing = {g.source for g in self.geometries if g.source is not None} - set(sindex)
        if missing:
            raise ValueError(f"sources {sorted(missing)} are used but not listed")
        if not self.sources:
            raise ValueError("a DistanceModel needs at least one moving source")

        self._geom_src = np.array(
            [-1 if g.source is None else sindex[g.source] for g in self.geometries], dtype=int
        )
        self._R_SG = np.array([g.X_SG.rotation for g in self.geometries]).reshape(-1, 3, 3)
        self._p_SG = np.array([g.X_SG.translation for g in self.geometries]).reshape(-1, 3)
        self._coal = tuple(g.coal_geometry() for g in self.geometries)

        ga, gb = [], []
        for a, b in self.pairs:
            for n in (a, b):
                if n not in self._gindex:
                    raise KeyError(f"pair ({a!r}, {b!r}): unknown geometry {n!r}")
            ia, ib = self._gindex[a], self._gindex[b]
            sa, sb = self._geom_src[ia], self._geom_src[ib]
            if sa < 0 and sb < 0:
                raise ValueError(f"pair ({a!r}, {b!r}): both geometries are world-fixed")
            if sa == sb:
                raise ValueError(f"pair ({a!r}, {b!r}): both geometries move with one source")
            ga.append(ia)
            gb.append(ib)
        self._pair_ga = np.array(ga, dtype=int)
        self._pair_gb = np.array(gb, dtype=int)
        self._pair_sa = self._geom_src[self._pair_ga] if ga else np.zeros(0, int)
        self._pair_sb = self._geom_src[self._pair_gb] if gb else np.zeros(0, int)
        self._jac_sparsity: ca.Sparsity | None = None  # built on first use (plain distance
        # checks never need it)
        self._default_ws: DistanceWorkspace | None = None

    # ------------------------------------------------------------------ sizes
    @property
    def npairs(self) -> int:
        return len(self.pairs)

    @property
    def nsources(self) -> int:
        return len(self.sources)

    @property
    def npose(self) -> int:
        """Length of the pose vector, ``12 * nsources``."""
        return POSE_SIZE * len(self.sources)

    def _ensure_jacobian_pattern(self) -> None:
        if self._jac_sparsity is None:
            self._build_jacobian_pattern()

    def _build_jacobian_pattern(self) -> None:
        """CCS sparsity of dd/dposes: row k has the 12 columns of each of its moving sources.

        ``_pos_a[k, c]`` (``_pos_b``) is the nonzero index of entry (k, 12 s_a + c) in CCS
        (column-major) order, -1 if a is world-fixed.
        """
        npairs, ncol = self.npairs, self.npose
        # one block of 12 entries per (pair, moving side), pair by pair, side a first
        src = np.column_stack([self._pair_sa, self._pair_sb]).reshape(-1).astype(int)
        tag_k = np.repeat(np.arange(npairs), 2)[src >= 0]
        tag_side = np.tile([0, 1], npairs)[src >= 0]
        src = src[src >= 0]
        r = np.repeat(tag_k, POSE_SIZE)
        c = (POSE_SIZE * src[:, None] + np.arange(POSE_SIZE)).reshape(-1)
        order = np.lexsort((r, c))  # column-major: sort by column, then row
        pos = np.empty_like(order)
        pos[order] = np.arange(order.size)
        colind = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=ncol))]).astype(int)
        self._jac_sparsity = ca.Sparsity(npairs, ncol, colind.tolist(), r[order].tolist())
        self._pos_a = -np.ones((npairs, POSE_SIZE), dtype=int)
        self._pos_b = -np.ones((npairs, POSE_SIZE), dtype=int)
        blocks = pos.reshape(-1, POSE_SIZE)
        self._pos_a[tag_k[tag_side == 0]] = blocks[tag_side == 0]
        self._pos_b[tag_k[tag_side == 1]] = blocks[tag_side == 1]
        self._mask_a = self._pair_sa >= 0
        self._mask_b = self._pair_sb >= 0
        self._pos_a_flat = self._pos_a[self._mask_a].ravel()
        self._pos_b_flat = self._pos_b[self._mask_b].ravel()

    @property
    def jacobian_sparsity(self) -> ca.Sparsity:
        """Sparsity (npairs x 12 nsources) of dd/dposes."""
        self._ensure_jacobian_pattern()
        return self._jac_sparsity

    # ------------------------------------------------------------------ numerics
    def workspace(self) -> DistanceWorkspace:
        """A fresh workspace (coal requests/results/transforms) for this model."""
        return DistanceWorkspace(self)

    def _ws(self) -> DistanceWorkspace:
        if self._default_ws is None:
            self._default_ws = DistanceWorkspace(self)
        return self._default_ws

    def shared_workspace(self) -> DistanceWorkspace:
        """The model's own workspace (the one ``distances`` uses), made on first use: for
        callers that read each evaluation before the next one (an NLP's distance callback
        and its numeric distances share it)."""
        return self._ws()

    def distances(self, poses: np.ndarray) -> np.ndarray:
        """Signed distances [m] (npairs,) at the stacked source poses (layout: module doc)."""
        return self._ws().evaluate(poses).d.copy()

    def distances_and_witnesses(self, poses: np.ndarray) -> Witnesses:
        """Distances, witness points and normals (world frame), copies."""
        w = self._ws().evaluate(poses)
        return Witnesses(w.d.copy(), w.p1.copy(), w.p2.copy(), w.n.copy())

    def jacobian_nonzeros(self, poses: np.ndarray, w: Witnesses | None = None) -> np.ndarray:
        self._ensure_jacobian_pattern()
        """Nonzeros of dd/dposes in the CCS order of ``jacobian_sparsity``."""
        poses = np.asarray(poses, dtype=float).ravel()
        if w is None:
            w = self._ws().evaluate(poses)
        out = np.zeros(self._jac_sparsity.nnz())
        self._fill_jacobian(poses, w, out)
        return out

    def jacobian(self, poses: np.ndarray) -> np.ndarray:
        """Dense dd/dposes (npairs x 12 nsources), for checks."""
        nz = self.jacobian_nonzeros(poses)
        return np.array(ca.DM(self._jac_sparsity, nz).full())

    def pose_gradients(self, poses: np.ndarray, w: Witnesses):
        """dd/dposes per side of every pair (module doc): for side "a" and side "b", the
        mask of the pairs whose geometry on that side moves, their sources and the 12
        values ``(dd/dp_S, dd/dvec(R_S))`` each (``dd/dp_S = +-n``, ``dd/dR[i, j] = +-n_i
        r_j``)."""
        P = poses.reshape(-1, POSE_SIZE)
        out = []
        for side, src, pts, sign in (("a", self._pair_sa, w.p1, -1.0),
                                     ("b", self._pair_sb, w.p2, 1.0)):
            mask = src >= 0
            if not mask.any():
                continue
            s = src[mask]
            n = sign * w.n[mask]
            p_S = P[s, :3]
            R_S = P[s, 3:].reshape(-1, 3, 3).transpose(0, 2, 1)  # rows of vec -> columns
            r = np.einsum("kji,kj->ki", R_S, pts[mask] - p_S)  # r = R_S^T (p - p_S)
            vals = np.empty((s.size, POSE_SIZE))
            vals[:, :3] = n
            # dd/dR[i, j] = n_i r_j at vec index 3 + i + 3 j  ->  block [j, i] row-major
            vals[:, 3:] = np.einsum("ki,kj->kji", n, r).reshape(-1, 9)
            out.append((side, mask, s, vals))
        return out

    def _fill_jacobian(self, poses: np.ndarray, w: Witnesses, out: np.ndarray) -> None:
        """Write the witness-point Jacobian nonzeros into ``out`` (see module doc)."""
        self._ensure_jacobian_pattern()
        for side, _, _, vals in self.pose_gradients(poses, w):
            out[self._pos_a_flat if side == "a" else self._pos_b_flat] = vals.ravel()


class DistanceWorkspace:
    """Mutable coal objects of one ``DistanceModel`` (Data side): one ``ComputeDistance``
    functor, ``DistanceRequest`` and ``DistanceResult`` per pair, one ``Transform3s`` per
    geometry, and the last evaluation (re-used when the same poses come again, e.g. the
    Jacobian callback right after the distance callback at one IPOPT iterate).

    Pairs of two capsules (every arm link against every other arm's, most of the pairs of
    a two-arm keyframe) are computed in closed form, vectorised (``capsule_distances``:
    the closest points of the two axis segments, then the radii), not one coal call each;
    a pair whose axes (nearly) intersect, where the normal is undefined, goes to coal.
    Measured: one coal call with its result read back costs 2-3 us from Python, the
    vectorised form about 0.1 us a pair."""

    def __init__(self, model: DistanceModel):
        self.model = model
        m = model
        self._T = [coal.Transform3s() for _ in m.geometries]
        for i, g in enumerate(m.geometries):
            if g.source is None:
                self._T[i].setRotation(np.asarray(g.X_SG.rotation))
                self._T[i].setTranslation(np.asarray(g.X_SG.translation))
        self._items = []
        for ia, ib in zip(m._pair_ga, m._pair_gb, strict=True):
            req = coal.DistanceRequest()
            req.enable_signed_distance = True
            req.gjk_tolerance = m.gjk_tolerance
            req.epa_tolerance = m.epa_tolerance
            res = coal.DistanceResult()
            fn = coal.ComputeDistance(m._coal[ia], m._coal[ib])
            # bound methods: saves the attribute look-ups in the hot loop
            self._items.append((fn, self._T[ia], self._T[ib], req, res, res.clear,
                                res.getNearestPoint1, res.getNearestPoint2))
        capsule = np.array([isinstance(g, coal.Capsule) for g in m._coal], dtype=bool)
        cc = capsule[m._pair_ga] & capsule[m._pair_gb] if m.npairs else np.zeros(0, bool)
        self._cc = np.flatnonzero(cc)  # pairs in closed form
        self._by_coal = np.flatnonzero(~cc)  # pairs by coal
        self._radius = np.array([g.radius if c else 0.0 for g, c in zip(m._coal, capsule,
                                                                          strict=True)])
        self._half = np.array([g.halfLength if c else 0.0 for g, c in zip(m._coal, capsule,
                                                                           strict=True)])
        used = np.zeros(len(m.geometries), dtype=bool)
        used[m._pair_ga[self._by_coal]] = used[m._pair_gb[self._by_coal]] = True
        self._moving = np.flatnonzero(m._geom_src >= 0)
        self._coal_moving = np.flatnonzero((m._geom_src >= 0) & used)
        self._R_WG = m._R_SG.copy()  # a world-fixed geometry's X_SG is its pose in W
        self._p_WG = m._p_SG.copy()
        n = m.npairs
        self._last_poses: np.ndarray | None = None
        self._w = Witnesses(np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)))
        self.n_evaluations = 0  # distance batches actually computed (cache misses)

    def evaluate(self, poses: np.ndarray) -> Witnesses:
        """Every pair's distance and witnesses at ``poses`` (cached: same poses -> same
        arrays, no copy)."""
        m = self.model
        poses = np.asarray(poses, dtype=float).ravel()
        if poses.size != m.npose:
            raise ValueError(f"pose vector has {poses.size} entries, expected {m.npose}")
        if self._last_poses is not None and np.array_equal(poses, self._last_poses):
            return self._w
        P = poses.reshape(-1, POSE_SIZE)
        mv = self._moving
        R_WG, p_WG = self._R_WG, self._p_WG
        if mv.size:
            s = m._geom_src[mv]
            R_WS = P[s, 3:].reshape(-1, 3, 3).transpose(0, 2, 1)
            R_WG[mv] = R_WS @ m._R_SG[mv]
            p_WG[mv] = P[s, :3] + np.einsum("kij,kj->ki", R_WS, m._p_SG[mv])
            for g in self._coal_moving.tolist():
                T = self._T[g]
                T.setRotation(R_WG[g])
                T.setTranslation(p_WG[g])
        w = self._w
        rest = self._by_coal
        if self._cc.size:
            k = self._cc
            ga, gb = m._pair_ga[k], m._pair_gb[k]
            d, p1, p2, n, ok = capsule_distances(
                p_WG[ga], R_WG[ga, :, 2], self._half[ga], self._radius[ga],
                p_WG[gb], R_WG[gb, :, 2], self._half[gb], self._radius[gb])
            w.d[k], w.p1[k], w.p2[k], w.n[k] = d, p1, p2, n
            if not ok.all():  # axes (nearly) meet: coal decides the normal
                rest = np.sort(np.concatenate([rest, k[~ok]]))
        if rest.size:
            items = self._items
            ds, a, b = [], [], []
            for i in rest.tolist():
                fn, Ta, Tb, req, res, clear, near1, near2 = items[i]
                clear()  # coal keeps the running minimum otherwise
                ds.append(fn(Ta, Tb, req, res))
                a.append(near1())
                b.append(near2())
            w.d[rest] = ds
            w.p1[rest] = a
            w.p2[rest] = b
            # coal: p2 - p1 = d n (separated and penetrating); read res.normal only where
            # |d| is too small to divide by
            d = w.d[rest]
            small = np.abs(d) < _NORMAL_FROM_POINTS_MIN_D
            big = rest[~small]
            w.n[big] = (w.p2[big] - w.p1[big]) / w.d[big, None]
            for i in rest[small].tolist():
                w.n[i] = items[i][4].normal
        self._last_poses = poses.copy()
        self.n_evaluations += 1
        return w


#: below this distance [m] of two capsule axes their normal is left to coal
_AXES_MEET = 1e-9


def capsule_distances(c_a, u_a, h_a, r_a, c_b, u_b, h_b, r_b):
    """Signed distances of capsule pairs in closed form, vectorised over the pairs.

    Capsule a: the points within ``r_a`` of the segment ``c_a + t u_a``, ``t`` in
    ``[-h_a, h_a]`` (``u_a`` unit, world frame; coal's capsule: axis z, ``halfLength``);
    likewise b. The closest points ``s_a``, ``s_b`` of the two segments (Ericson,
    *Real-Time Collision Detection*, 5.1.9: the unconstrained closest parameters clamped,
    then the other recomputed and clamped), ``e = |s_b - s_a|``, ``n = (s_b - s_a) / e``;
    ``d = e - r_a - r_b`` (negative when they overlap), witness points ``p1 = s_a + r_a
    n``, ``p2 = s_b - r_b n`` (so ``p2 - p1 = d n``, as coal). Returns (d, p1, p2, n, ok)
    with ``ok`` false where the axes (nearly) meet (``e`` below ``_AXES_MEET``: no normal).
    """
    d1, d2 = 2.0 * h_a[:, None] * u_a, 2.0 * h_b[:, None] * u_b
    pa, pb = c_a - 0.5 * d1, c_b - 0.5 * d2  # segment starts
    r = pa - pb
    a = np.einsum("ij,ij->i", d1, d1)
    e2 = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e2 - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12 * np.maximum(a * e2, 1e-30),
                     np.clip((b * f - c * e2) / denom, 0.0, 1.0), 0.0)
        s = np.where(a > 0.0, s, 0.0)
        t = np.where(e2 > 0.0, (b * s + f) / np.where(e2 > 0.0, e2, 1.0), 0.0)
        below, above = t < 0.0, t > 1.0
        t = np.clip(t, 0.0, 1.0)
        safe_a = np.where(a > 0.0, a, 1.0)
        s = np.where(below & (a > 0.0), np.clip(-c / safe_a, 0.0, 1.0), s)
        s = np.where(above & (a > 0.0), np.clip((b - c) / safe_a, 0.0, 1.0), s)
    s_a = pa + s[:, None] * d1
    s_b = pb + t[:, None] * d2
    v = s_b - s_a
    e = np.linalg.norm(v, axis=1)
    ok = e > _AXES_MEET
    n = np.zeros_like(v)
    n[ok] = v[ok] / e[ok, None]
    dist = e - r_a - r_b
    return dist, s_a + r_a[:, None] * n, s_b - r_b[:, None] * n, n, ok


# ---------------------------------------------------------------------- callbacks
# CasADi Callback derivative API relied on (casadi 3.8; docs/examples/python/callback.py,
# "Derivates OPTION 4: Supply full Jacobian", and the Callback wiki L_oh):
#   * has_jacobian() -> True, get_jacobian(name, inames, onames, opts) returns a Function
#     with inputs [nominal inputs..., nominal outputs...] and one output per
#     (output, input) pair, jac_<o>_<i> of size numel(o) x numel(i); a nominal output that
#     is not used is declared with an empty sparsity, e.g. Sparsity(npairs, 1);
#   * the returned Callback must be kept alive by Python ("You are required to keep a
#     reference alive to the returned Callback object");
#   * has_jac_sparsity/get_jac_sparsity(oind, iind, symmetric) give the structural pattern
#     used by CasADi's sparsity propagation (casadi issue #1847: the pattern is otherwise
#     lost / dense);
#   * has_eval_buffer()/eval_buffer(arg, res): copy-free memoryviews over the structural
#     nonzeros (column-major), return 0.
# Applied twice: the Jacobian callback's own Jacobian is an all-zero-sparsity Function, so
# CasADi's Hessian of the Lagrangian drops the distance curvature structurally.


def _buffer(view, n: int) -> np.ndarray:
    return np.zeros(n) if view is None else np.frombuffer(view, dtype=np.float64, count=n)


class _ZeroJacobian:
    """Mixin for Jacobian callbacks: their own Jacobian is structurally zero (pattern and
    value), so CasADi's Hessian of the Lagrangian drops the distance curvature."""

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return ca.Sparsity(self.sparsity_out(oind).numel(), self.sparsity_in(iind).numel())

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        f = zero_jacobian(self, name, inames, onames)
        self._keep.append(f)
        return f


class DistanceJacobianCallback(_ZeroJacobian, ca.Callback):
    """``(poses, out_d) -> dd/dposes`` (sparse, witness points), created by
    ``DistanceCallback``; its own Jacobian is declared structurally zero."""

    def __init__(self, name: str, model: DistanceModel, ws: DistanceWorkspace, opts=None):
        ca.Callback.__init__(self)
        self.model = model
        self.workspace = ws
        self._keep: list[ca.Function] = []
        self.construct(name, dict(opts or {}))

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        if i == 0:
            return ca.Sparsity.dense(self.model.npose, 1)
        return ca.Sparsity(self.model.npairs, 1)  # nominal output d: not used

    def get_sparsity_out(self, i):
        return self.model.jacobian_sparsity

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        m = self.model
        poses = _buffer(arg[0], m.npose)
        out = np.frombuffer(res[0], dtype=np.float64, count=m.jacobian_sparsity.nnz())
        w = self.workspace.evaluate(poses)
        m._fill_jacobian(poses, w, out)
        return 0



def zero_jacobian(cb: ca.Callback, name, inames, onames) -> ca.Function:
    """The structurally zero Jacobian of a Jacobian callback ``cb``.

    Inputs [cb's inputs..., cb's outputs...], one output per (output, input) pair with
    sparsity ``Sparsity(numel(output), numel(input))``: CasADi's Hessian of the Lagrangian
    then drops the distance curvature structurally (DESIGN section 5).
    """
    nin = cb.n_in()
    ins = [ca.MX.sym(inames[i], cb.sparsity_in(i)) for i in range(nin)]
    ins += [ca.MX.sym(inames[nin + j], cb.sparsity_out(j)) for j in range(cb.n_out())]
    outs = []
    for j in range(cb.n_out()):
        for i in range(nin):
            # ca.MX(nrow, ncol) is all structural zeros (ca.MX(Sparsity) would be ones)
            outs.append(ca.MX(cb.sparsity_out(j).numel(), cb.sparsity_in(i).numel()))
    return ca.Function(name, ins, outs, list(inames), list(onames))


class DistanceCallback(ca.Callback):
    """All coal distances of one NLP as one Callback: ``poses (12 nsources) -> d (npairs)``.

    Its Jacobian is a ``DistanceJacobianCallback`` (witness points, exact sparsity: row k
    has the 12 columns of each moving source of pair k) sharing this callback's workspace,
    so the Jacobian at the iterate just evaluated re-uses the coal results.

    Usage in an NLP (keep ``cb`` alive as long as the solver)::

        cb = DistanceCallback(model)
        d = cb(ca.vertcat(pose_vector(kin_l, left, q_l), pose_vector(kin_r, right, q_r),
                          symbolic_pose_vector(p_obj, R_obj)))
    """

    def __init__(self, model: DistanceModel, name: str = "coal_distances", opts=None):
        ca.Callback.__init__(self)
        self.model = model
        self.workspace = model.workspace()
        self.jacobian_callbacks: list[DistanceJacobianCallback] = []
        self.construct(name, dict(opts or {}))

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return "poses"

    def get_name_out(self, i):
        return "d"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.model.npose, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.model.npairs, 1)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        m = self.model
        poses = _buffer(arg[0], m.npose)
        out = np.frombuffer(res[0], dtype=np.float64, count=m.npairs)
        out[:] = self.workspace.evaluate(poses).d
        return 0

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.model.jacobian_sparsity

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        jac = DistanceJacobianCallback(name, self.model, self.workspace)
        self.jacobian_callbacks.append(jac)  # CasADi does not own Python callbacks
        return jac

    @property
    def jacobian_callback(self) -> DistanceJacobianCallback:
        """The (first) Jacobian callback, created on demand."""
        if not self.jacobian_callbacks:
            self.jacobian()
        return self.jacobian_callbacks[0]


class DecisionDistanceCallback(ca.Callback):
    """All coal distances of an NLP as a function of the decision vector: ``(x[, p]) -> d``.

    ``d = D(poses(x, p))`` with ``poses`` the SX source-pose function (``p``: the NLP's
    parameters, e.g. the objects' start poses of a template; a ``pose_fn`` of one input
    gives a callback of one input). The Jacobian is the witness-point Jacobian composed
    with the SX pose Jacobian (chain rule, ``dd/dq = n^T (J_p2 - J_p1)``, DESIGN section 5)
    and is itself declared to have a structurally zero Jacobian, so IPOPT's exact Hessian
    of the Lagrangian contains only the smooth SX terms (the distance curvature is dropped
    -- as in rai/KOMO's Gauss-Newton treatment of collision features). Composing at the x
    level (instead of calling a pose-level Callback inside the MX graph) keeps CasADi from
    building the second derivatives of the forward kinematics of every collision source,
    which made solver construction ~3x slower (measured: 3.4 s of a 5.3 s plan spent in
    ``nlpsol``).

    Evaluation goes through numpy buffers (``eval_buffer``, ``BufferedFunction``): no DM
    is built per call. The Jacobian ``dd/dx`` is ``sum_sides v_side . dposes_side/dx`` per
    pair (``DistanceModel.pose_gradients``), the pose Jacobian's nonzeros scattered into a
    dense (12 nsources x nx) array once per evaluation.
    """

    def __init__(self, model: DistanceModel, pose_fn: ca.Function, nx: int,
                 jac_pose_fn: ca.Function | None = None):
        ca.Callback.__init__(self)
        self.model = model
        # the model's own workspace: its NLP's numeric distances (``compile_nlp``'s
        # ``eval_d``) evaluate there too, so a solver built adds no coal objects (measured:
        # 1-3 % of a warm plan); every caller reads the results before the next evaluation
        self.ws = model.shared_workspace()
        self.nx = nx
        self.n_args = pose_fn.n_in()
        self.n_p = pose_fn.numel_in(1) if self.n_args > 1 else 0
        if jac_pose_fn is None:  # d poses / dx; callers that recompile pass it in
            syms = [ca.SX.sym(pose_fn.name_in(i), pose_fn.sparsity_in(i))
                    for i in range(self.n_args)]
            jac_pose_fn = ca.Function("jac_poses", syms,
                                      [ca.jacobian(pose_fn(*syms), syms[0])])
        self.pose_fn = pose_fn
        self.jac_pose_fn = jac_pose_fn
        self._poses = BufferedFunction(pose_fn, dense=True)
        self._jac_poses = BufferedFunction(jac_pose_fn)
        sp_pose = jac_pose_fn.sparsity_out(0)
        ones = ca.DM(model.jacobian_sparsity, 1.0) @ ca.DM(sp_pose, 1.0)
        self.jac_sparsity = ones.sparsity()
        self._product = _product_plan(model.jacobian_sparsity, sp_pose, self.jac_sparsity)
        self._n_out = self.jac_sparsity.nnz()
        self._keep: list = []
        self.construct("coal_distances_x", {})

    def get_n_in(self):
        return self.n_args

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.nx if i == 0 else self.n_p, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.model.npairs, 1)

    def has_eval_buffer(self):
        return True

    def _args(self, arg) -> list[np.ndarray]:
        return [_buffer(arg[0], self.nx)] + ([_buffer(arg[1], self.n_p)]
                                             if self.n_args > 1 else [])

    def eval_buffer(self, arg, res):
        out = np.frombuffer(res[0], dtype=np.float64, count=self.model.npairs)
        out[:] = self.distances(*self._args(arg))
        return 0

    def distances(self, *args) -> np.ndarray:
        """The signed distances [m] at ``(x[, p])`` (a view, valid until the next call)."""
        return self.ws.evaluate(self._poses(*args)[0]).d

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        # without it CasADi assumes a dense Jacobian and IPOPT's KKT system fills in
        # (casadi issue #1847; measured: 10 s of a 12 s motion solve in linear algebra)
        if iind > 0:
            return ca.Sparsity(self.model.npairs, self.n_p)
        return self.jac_sparsity

    def jacobian_nonzeros(self, *args) -> np.ndarray:
        """Nonzeros of dd/dx at ``(x[, p])`` in the CCS order of ``jac_sparsity``."""
        m = self.model
        poses = self._poses(*args)[0]
        J_cb = m.jacobian_nonzeros(poses, self.ws.evaluate(poses))
        J_pose = self._jac_poses(*args)[0]
        a, b, out = self._product
        return np.bincount(out, weights=J_cb[a] * J_pose[b], minlength=self._n_out)

    def jacobian_value(self, *args) -> ca.DM:
        """dd/dx at ``(x[, p])`` as a sparse DM (checks and tests)."""
        return ca.DM(self.jac_sparsity, self.jacobian_nonzeros(
            *(np.asarray(a, float).ravel() for a in args)))

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        cb = DistanceJacobianX(name, self)
        self._keep.append(cb)
        return cb


def _product_plan(sp_a: ca.Sparsity, sp_b: ca.Sparsity, sp_ab: ca.Sparsity):
    """The sparse product ``A B`` as index arrays: nonzero ``k`` of ``A B`` (CCS order of
    ``sp_ab``) is ``sum(A_nz[a] * B_nz[b])`` over the entries with ``out == k``, so one
    multiply and one ``np.bincount`` evaluate it (the distance Jacobian ``dd/dx = dd/dposes
    dposes/dx`` at every iterate, no dense intermediate).

    The entries run over A's nonzeros in CCS order, each with B's nonzeros of row = its
    column in CCS order (the order ``np.bincount`` sums them in), vectorised: measured
    30-60 ms of Python loops per keyframe solver built (the two-arm nut)."""
    ra, ca_ = triplets(sp_a)
    rb, cb = triplets(sp_b)
    rab, cab = triplets(sp_ab)
    by_row = np.argsort(rb, kind="stable")  # B's nonzeros grouped by row, CCS order within
    count = np.bincount(rb, minlength=sp_b.size1())
    first = np.cumsum(count) - count  # where each row's group starts in ``by_row``
    n_i = count[ca_]  # B entries per A nonzero
    a_idx = np.repeat(np.arange(ra.size), n_i)
    within = np.arange(a_idx.size) - np.repeat(np.cumsum(n_i) - n_i, n_i)
    b_idx = by_row[np.repeat(first[ca_], n_i) + within]
    # AB's nonzeros in CCS order: (column, row) keys increasing
    nrow = max(sp_ab.size1(), 1)
    keys = cab * nrow + rab
    want = cb[b_idx] * nrow + ra[a_idx]
    out = np.searchsorted(keys, want)
    if out.size and (out.max() >= keys.size or np.any(keys[out] != want)):
        raise ValueError("the product's sparsity misses an entry of A B")
    return (a_idx.astype(int), b_idx.astype(int), out.astype(int))


class DistanceJacobianX(_ZeroJacobian, ca.Callback):
    """``(x[, p], out_d) -> dd/dx[, dd/dp = 0]``; its own Jacobian is structurally zero."""

    def __init__(self, name: str, parent: DecisionDistanceCallback):
        ca.Callback.__init__(self)
        self.parent = parent
        self._keep: list = []
        self.construct(name, {})

    def get_n_in(self):
        return self.parent.n_args + 1

    def get_n_out(self):
        return self.parent.n_args

    def get_sparsity_in(self, i):
        par = self.parent
        if i == 0:
            return ca.Sparsity.dense(par.nx, 1)
        if i < par.n_args:
            return ca.Sparsity.dense(par.n_p, 1)
        return ca.Sparsity(par.model.npairs, 1)  # nominal output d: not used

    def get_sparsity_out(self, i):
        par = self.parent
        return par.jac_sparsity if i == 0 else ca.Sparsity(par.model.npairs, par.n_p)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        par = self.parent
        out = np.frombuffer(res[0], dtype=np.float64, count=par.jac_sparsity.nnz())
        out[:] = par.jacobian_nonzeros(*par._args(arg))
        return 0


# ------------------------------------------------------------------- robot helpers
def _robot_frames(robot: RobotModel) -> list[str]:
    """Capsule frames of ``robot`` in capsule order (unique)."""
    frames: list[str] = []
    for c in robot.capsules:
        if c.frame not in frames:
            frames.append(c.frame)
    return frames


def _frame_is_fixed(robot: RobotModel, frame: str) -> bool:
    return robot.model.frames[robot.frame_id(frame)].parentJoint == 0


def source_name(robot: RobotModel, frame: str) -> str:
    return f"{robot.name}/{frame}"


def robot_source_frames(robot: RobotModel) -> tuple[str, ...]:
    """Moving frames carrying capsules (universe-attached frames such as ``panda_link0``
    are world-fixed and not sources), in the order of ``robot_sources``."""
    return tuple(f for f in _robot_frames(robot) if not _frame_is_fixed(robot, f))


def robot_sources(robot: RobotModel) -> tuple[str, ...]:
    """Source names ``f"{robot.name}/{frame}"`` of ``robot_source_frames(robot)``."""
    return tuple(source_name(robot, f) for f in robot_source_frames(robot))


def robot_geometries(robot: RobotModel) -> tuple[CollisionObject, ...]:
    """The robot's capsules as ``CollisionObject``s (names = capsule names).

    A capsule on a moving frame F has source ``f"{robot.name}/{F}"`` and ``X_SG = X_FC``;
    one on a universe-attached frame is world-fixed with ``X_SG = X_WF X_FC``.
    """
    out = []
    for c in robot.capsules:
        if _frame_is_fixed(robot, c.frame):
            X_WF = robot.model.frames[robot.frame_id(c.frame)].placement
            out.append(CollisionObject(c.name, c.coal_geometry(), None, X_WF * c.X_FC))
        else:
            out.append(
                CollisionObject(c.name, c.coal_geometry(), source_name(robot, c.frame), c.X_FC)
            )
    return tuple(out)


def pose_vector_function(kin: SymbolicKinematics, robot: RobotModel | None = None) -> ca.Function:
    """``Function('poses_<robot>', [q], [poses])`` stacking ``[p_WF; vec(R_WF)]`` of
    ``robot_source_frames(robot)`` (SX, world frame)."""
    robot = kin.robot if robot is None else robot
    if robot is not kin.robot and robot.name != kin.robot.name:
        raise ValueError(f"kinematics of {kin.robot.name!r} given for robot {robot.name!r}")
    parts = []
    for f in robot_source_frames(robot):
        p, R = kin.frame_pose_sx(f)
        parts.append(symbolic_pose_vector(p, R))
    return ca.Function(f"poses_{robot.name}", [kin.q], [ca.vertcat(*parts)], ["q"], ["poses"])


def pose_vector(kin: SymbolicKinematics, robot: RobotModel, q):
    """Stacked source poses of ``robot`` as an SX/MX expression of ``q`` (layout: module doc).

    >>> # d = cb(ca.vertcat(pose_vector(kin_l, left, q_l), pose_vector(kin_r, right, q_r)))
    """
    return pose_vector_function(kin, robot)(q)


def numeric_pose_vector(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Numeric counterpart of ``pose_vector`` from ``pin.framesForwardKinematics``."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    return np.concatenate(
        [se3_to_vector(data.oMf[robot.frame_id(f)]) for f in robot_source_frames(robot)]
    )


# -------------------------------------------------------------------- pair helpers
def _is_allowed(a: str, b: str, allowed_names: set[str], allowed_pairs: set[frozenset]) -> bool:
    return a in allowed_names or b in allowed_names or frozenset((a, b)) in allowed_pairs


def _split_allowed(allowed: Allowed) -> tuple[set[str], set[frozenset]]:
    names: set[str] = set()
    pairs: set[frozenset] = set()
    for e in allowed:
        if isinstance(e, str):
            names.add(e)
        else:
            pairs.add(frozenset(e))
    return names, pairs


def cross_pairs(
    geoms_a: Sequence[CollisionObject], geoms_b: Sequence[CollisionObject], allowed: Allowed = ()
) -> list[tuple[str, str]]:
    """Every (a, b), a in ``geoms_a``, b in ``geoms_b``, except world-fixed/world-fixed,
    same-source pairs and those in ``allowed`` (declared contacts)."""
    names, pairs = _split_allowed(allowed)
    out = []
    for a in geoms_a:
        for b in geoms_b:
            if a.name == b.name or (a.source is None and b.source is None):
                continue
            if a.source is not None and a.source == b.source:
                continue
            if not _is_allowed(a.name, b.name, names, pairs):
                out.append((a.name, b.name))
    return out


def robot_body_pairs(
    robot: RobotModel, bodies: Sequence[CollisionObject], allowed: Allowed = ()
) -> list[tuple[str, str]]:
    """All robot-capsule vs body pairs (capsule first), minus ``allowed``."""
    return cross_pairs(robot_geometries(robot), bodies, allowed)


def robot_robot_pairs(
    robot_a: RobotModel, robot_b: RobotModel, allowed: Allowed = ()
) -> list[tuple[str, str]]:
    """Capsule pairs between two different robots (a's capsule first), minus ``allowed``.

    For one robot with itself use ``self_collision_pairs``.
    """
    if robot_a.name == robot_b.name:
        raise ValueError("robot_robot_pairs needs two robots; use self_collision_pairs")
    return cross_pairs(robot_geometries(robot_a), robot_geometries(robot_b), allowed)


def self_collision_pairs(robot: RobotModel, allowed: Allowed = ()) -> list[tuple[str, str]]:
    """Capsule pairs within one robot, skipping capsules on the same or adjacent joints
    (parent/child in the kinematic tree) and ``allowed``. Not used by the planner yet."""
    model = robot.model
    caps = robot.capsules
    geoms = robot_geometries(robot)
    joint = [model.frames[robot.frame_id(c.frame)].parentJoint for c in caps]
    names, pairs = _split_allowed(allowed)
    out = []
    for i in range(len(caps)):
        for j in range(i + 1, len(caps)):
            ji, jj = joint[i], joint[j]
            if ji == jj or model.parents[ji] == jj or model.parents[jj] == ji:
                continue
            if geoms[i].source is None and geoms[j].source is None:
                continue
            if not _is_allowed(caps[i].name, caps[j].name, names, pairs):
                out.append((caps[i].name, caps[j].name))
    return out
