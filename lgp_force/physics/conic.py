"""Small second-order-cone programs from named workspace terms, solved by Clarabel.

The statics relaxation (``relaxation.py``) writes its terms with the same functions as the
keyframe NLP: every limit surface multiplied out, ``g(x) = t(x)^2 - ||u(x)||^2 >= 0`` with
``t`` and ``u`` affine (a grasp ellipsoid: ``t = 2 mu N``), or affine (``g = a^T x + a0 >=
0``). Such a term is recognised from its exact quadratic expansion ``g = x^T Q x / 2 + q^T x
+ q0`` (checked at random points): with ``Q = V diag(lambda) V^T``, one positive eigenvalue
gives ``t``, the negative ones give ``u`` (a constant ``t`` when none is positive, e.g. a
vise's fixed jaw force), and ``t >= 0`` is the branch that holds at the start point (the
physical one: ``N >= 0``). Any other shape raises ``NotConicError``.

Clarabel (an interior-point solver for conic programs) returns either a certified optimum
or a certificate of primal infeasibility; unlike IPOPT's ``Infeasible_Problem_Detected``
(a local statement) the latter proves that no point satisfies the constraints.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import casadi as ca
import numpy as np


class NotConicError(ValueError):
    """A term is not affine or a Lorentz-cone quadratic (the message names it)."""


class ConicStatus(StrEnum):
    OPTIMAL = "optimal"  # certified optimum (primal-dual gap within tolerance)
    INFEASIBLE = "infeasible"  # certificate of primal infeasibility: a proof
    UNKNOWN = "unknown"  # neither: proves nothing


@dataclass(frozen=True)
class ConicResult:
    status: ConicStatus
    x: np.ndarray
    objective: float
    solver_status: str


def _quadratics(G: ca.SX, x: ca.SX, x0: np.ndarray, names: list[str]):
    """Per row i of ``G``: (Q_i, q_i, q0_i) with G_i(x) = x^T Q_i x / 2 + q_i^T x + q0_i
    exactly (checked at three points), or a reason naming the row where it is not. One
    Function for all rows: values, Jacobian and the stacked row Hessians."""
    m, n = G.numel(), x.numel()
    J = ca.jacobian(G, x)
    fn = ca.Function("quadratic", [x], [G, J, ca.jacobian(ca.vec(J), x)])
    g0, J0, H0 = (np.array(v) for v in fn(np.zeros(n)))
    g0 = g0.ravel()
    Hs = [H0[i::m][:n] for i in range(m)]  # rows i + m j of d vec(J) / dx: Hessian of G_i
    rng = np.random.default_rng(0)
    exact_rows = np.ones(m, dtype=bool)
    for z in (x0, x0 + rng.normal(size=n), 3.0 * rng.normal(size=n)):
        exact = np.array(fn(z)[0]).ravel()
        for i in range(m):
            model = 0.5 * z @ Hs[i] @ z + J0[i] @ z + g0[i]
            if abs(exact[i] - model) > 1e-7 * max(1.0, abs(exact[i])):
                exact_rows[i] = False
    return [(Hs[i], J0[i], float(g0[i])) if exact_rows[i] else
            f"term {names[i]} is not quadratic in the variables" for i in range(m)]


def _cone_rows(Q, q, q0, x0, name):
    """Rows (A, b) with s = b - A x in the cone: [] for affine ('lin'), else SOC [t; u]."""
    if np.allclose(Q, 0.0, atol=1e-12):
        return "lin", -q[None, :], np.array([q0])
    lam, V = np.linalg.eigh(Q)
    scale = max(1.0, float(np.max(np.abs(lam))))
    pos = lam > 1e-10 * scale
    neg = lam < -1e-10 * scale
    c = V.T @ q
    flat = ~(pos | neg)
    if np.any(np.abs(c[flat]) > 1e-9 * max(1.0, float(np.max(np.abs(c))))):
        raise NotConicError(f"term {name} has a linear part outside its quadratic form")
    if pos.sum() > 1:
        raise NotConicError(f"term {name} is not a Lorentz cone (several positive directions)")
    shift = np.where(pos | neg, c / np.where(pos | neg, lam, 1.0), 0.0)  # y + c / lambda
    K = q0 - float(np.sum(np.where(pos | neg, c * c / (2 * np.where(pos | neg, lam, 1.0)),
                                   0.0)))
    rows_u = [np.sqrt(-lam[i] / 2.0) * V[:, i] for i in np.flatnonzero(neg)]
    off_u = [np.sqrt(-lam[i] / 2.0) * shift[i] for i in np.flatnonzero(neg)]
    if pos.any():
        i = int(np.flatnonzero(pos)[0])
        if K > 1e-7 * max(1.0, abs(q0)):
            raise NotConicError(f"term {name}: t^2 - |u|^2 + {K:.3g} is not a cone")
        if K < 0:  # a part of u that no variable moves (e.g. a weight): a constant row
            rows_u.append(np.zeros_like(q))
            off_u.append(np.sqrt(-K))
        a = np.sqrt(lam[i] / 2.0) * V[:, i]
        a0 = np.sqrt(lam[i] / 2.0) * shift[i]
        if a @ x0 + a0 < 0:  # the physical branch holds at the start point
            a, a0 = -a, -a0
    else:
        if K < 0:
            raise NotConicError(f"term {name} can never hold (constant {K:.3g} < 0)")
        a, a0 = np.zeros_like(q), np.sqrt(K)
    A = -np.vstack([a, *rows_u])  # s = b - A x = [t; u]
    b = np.array([a0, *off_u])
    return "soc", A, b


@dataclass(frozen=True)
class ConicRow:
    """One analysed row: ``kind`` "eq" (``b - A x = 0``), "lin" (``b - A x >= 0``) or
    "soc" (``b - A x`` in a Lorentz cone), or ``error`` (why it is none of them)."""

    name: str
    kind: str
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    error: str = ""


def conic_rows(x: ca.SX, x0, terms: list[tuple]) -> list[list[ConicRow]]:
    """Analyse every row of ``terms`` once (``(name, SX rows[, is_equality])``, parameters
    already substituted): per term, its rows. A row that is not conic records why
    instead of raising, so one analysis serves programs over any subset of the terms."""
    x0 = np.asarray(x0, float)
    terms = [(t[0], ca.vec(t[1]), len(t) > 2 and bool(t[2])) for t in terms]
    names = [f"{name}[{r}]" for name, v, _ in terms for r in range(v.numel())]
    flat = _quadratics(ca.vertcat(*(v for _, v, _ in terms)), x, x0, names) if names else []
    out, i = [], 0
    for _, v, eq in terms:
        rows = []
        for _ in range(v.numel()):
            name, quad = names[i], flat[i]
            i += 1
            if isinstance(quad, str):
                rows.append(ConicRow(name, "", error=quad))
                continue
            Q, q, q0 = quad
            if eq:
                rows.append(ConicRow(name, "eq", -q[None, :], np.array([q0])) if np.allclose(
                    Q, 0.0, atol=1e-12) else ConicRow(name, "", error=f"equality {name} is "
                                                                    "not affine"))
                continue
            try:
                kind, A, b = _cone_rows(Q, q, q0, x0, name)
            except NotConicError as exc:
                rows.append(ConicRow(name, "", error=str(exc)))
                continue
            rows.append(ConicRow(name, kind, A, b))
        out.append(rows)
    return out


def solve_conic(c: np.ndarray, lbx, ubx, rows: list[ConicRow]) -> ConicResult:
    """minimise ``c^T x`` within bounds (a fixed bound ``lb = ub`` as an equality row)
    subject to analysed ``rows`` (``conic_rows``); raises ``NotConicError`` with the first
    row that is not conic."""
    import clarabel
    import scipy.sparse as sp

    bad = next((r for r in rows if r.error), None)
    if bad is not None:
        raise NotConicError(bad.error)
    n = c.size
    lin_A = [r.A for r in rows if r.kind == "lin"]
    lin_b = [r.b for r in rows if r.kind == "lin"]
    socs = [(r.A, r.b) for r in rows if r.kind == "soc"]
    eq_A = [r.A for r in rows if r.kind == "eq"]
    eq_b = [r.b for r in rows if r.kind == "eq"]
    eye = np.eye(n)
    for i in range(n):  # bounds as non-negative rows: x - lb >= 0, ub - x >= 0
        if np.isfinite(lbx[i]) and lbx[i] == ubx[i]:
            eq_A.append(eye[i:i + 1])
            eq_b.append(np.array([ubx[i]]))
            continue
        if np.isfinite(lbx[i]):
            lin_A.append(-eye[i:i + 1])
            lin_b.append(np.array([-lbx[i]]))
        if np.isfinite(ubx[i]):
            lin_A.append(eye[i:i + 1])
            lin_b.append(np.array([ubx[i]]))
    blocks_A = [np.vstack(lin_A)] + [A for A, _ in socs]
    blocks_b = [np.concatenate(lin_b)] + [b for _, b in socs]
    cones = [clarabel.NonnegativeConeT(int(blocks_A[0].shape[0]))] + [
        clarabel.SecondOrderConeT(int(A.shape[0])) for A, _ in socs]
    if eq_A:  # q^T x + q0 = 0  <=>  s = b - A x = 0 with A = -q, b = q0
        blocks_A.insert(0, np.vstack(eq_A))
        blocks_b.insert(0, np.concatenate(eq_b))
        cones.insert(0, clarabel.ZeroConeT(len(eq_A)))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(sp.csc_matrix((n, n)), np.asarray(c, float),
                                    sp.csc_matrix(np.vstack(blocks_A)),
                                    np.concatenate(blocks_b), cones, settings)
    sol = solver.solve()
    st = str(sol.status)
    if sol.status == clarabel.SolverStatus.Solved:
        status = ConicStatus.OPTIMAL
    elif sol.status == clarabel.SolverStatus.PrimalInfeasible:
        status = ConicStatus.INFEASIBLE
    else:
        status = ConicStatus.UNKNOWN
    xs = np.array(sol.x, float)
    return ConicResult(status, xs, float(c @ xs) if xs.size else np.nan, st)


def linear_cost(objective: ca.SX, x: ca.SX) -> np.ndarray:
    """The coefficients of a linear ``objective`` in ``x``."""
    return np.array(ca.Function("c", [x], [ca.gradient(objective, x)])(
        np.zeros(x.numel()))).ravel()


def solve_socp(objective: ca.SX, x: ca.SX, lbx, ubx, x0, terms: list[tuple[str, ca.SX]]
               ) -> ConicResult:
    """minimise the linear ``objective`` over ``x`` within bounds s.t. every term >= 0
    (or = 0 for a term given as ``(name, rows, True)``): ``conic_rows`` then
    ``solve_conic``.

    ``terms``: (name, SX vector of rows[, is_equality]), each inequality row affine or a
    Lorentz-cone quadratic in ``x``, each equality row affine (parameters already
    substituted).
    """
    rows = [r for per_term in conic_rows(x, x0, terms) for r in per_term]
    return solve_conic(linear_cost(objective, x), lbx, ubx, rows)
