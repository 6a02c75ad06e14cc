"""Robust planning's bounds and needs (DESIGN section 6): the friction a plan needs,
tightened after a solve (``tighten_needed_friction``), the success-probability bounds of a
skeleton before any NLP (``skeleton_success_bound``, ``carry_bound``), and the plan's
``robust`` summary."""

from __future__ import annotations

import casadi as ca
import numpy as np

from lgp_force.model.tasks import GraspKind
from lgp_force.nlp.kinematics import GRAVITY_W
from lgp_force.nlp.solver import FEASIBLE_ABS
from lgp_force.physics.relaxation import (
    SUCCESS_BISECTIONS,
    success_bound,
)
from lgp_force.physics.robust import log_success_expr
from lgp_force.planners.stage import (
    Context,
    KeyframeSolution,
    action_str,
    fixture_of,
    forceful_contact,
    tool_grasp_of,
)
from lgp_force.translate.translator import PAYLOAD_SLACK
from skeletons import ModeKind

#: IPOPT's iteration limit in ``tighten_needed_friction``
TIGHTEN_MAX_ITER = 50


def tighten_needed_friction(nlp, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``x`` with the needed frictions m_k (role ``needed_mu``) at the plan's real needs:
    with every other variable fixed at ``x`` except the friction models' own split
    variables (role ``friction_split``: a cone hull's friction components), a small NLP
    maximises ``sum_k log P(mu_k >= m_k)`` over them, subject to every constraint row they
    enter (built by evaluating the NLP's rows at ``x`` with those entries symbolic). Its
    solution is taken only when each of those rows then holds to
    ``nlp.FEASIBLE_ABS`` (or as well as at ``x``); else ``x`` is returned. So the
    reported P(mu >= m_k) is the plan's own: every term is monotone in mu
    (``chain.Friction``), the plan holds for mu >= m_k and, at the least such m_k, for no
    smaller mu. Measured: a phase 1 stopped at its stall reported P 0.9507 for the
    medium nut weight where the Monte-Carlo estimate was 0.9898."""
    roles = nlp.ws.x_roles
    pairs = nlp.ws.chance_pairs
    if not pairs:
        return x
    free = np.zeros(x.size, dtype=bool)
    for name, sl in nlp.x_slices.items():
        if roles.get(name) in ("needed_mu", "friction_split"):
            free[sl] = True
    cols = np.flatnonzero(free)
    rows = np.unique(nlp.jac_rows[np.isin(nlp.jac_cols, cols)])
    rows = rows[rows < nlp.n_smooth]  # distance rows do not depend on friction
    z = ca.SX.sym("z", cols.size)
    x_sx = ca.SX(ca.DM(x))
    for i, c in enumerate(cols):
        x_sx[int(c)] = z[i]
    g = nlp.eval_g(x_sx, p)[0][rows.tolist()]
    if "log_p" not in nlp.ws.cache:  # once per workspace: x -> sum_k log P_k
        nlp.ws.cache["log_p"] = ca.Function("log_p", [ca.vertcat(*nlp.ws.x)], [sum(
            (log_success_expr(spec, m) for spec, m in pairs.values()), ca.SX(0))])
    f = -nlp.ws.cache["log_p"](x_sx)
    lbg, ubg = nlp.lbg[rows], nlp.ubg[rows]
    solver = ca.nlpsol("tighten", "ipopt", {"x": z, "f": f, "g": g},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.max_iter": TIGHTEN_MAX_ITER, "ipopt.tol": 1e-10,
                        "ipopt.constr_viol_tol": 1e-9, "ipopt.bound_relax_factor": 0.0})
    sol = solver(x0=x[cols], lbx=nlp.lbx[cols], ubx=nlp.ubx[cols], lbg=lbg, ubg=ubg)
    z_opt = np.array(sol["x"]).ravel()
    x_new = x.copy()
    x_new[cols] = np.clip(z_opt, nlp.lbx[cols], nlp.ubx[cols])

    def violation(xv):
        gv = np.array(nlp.eval_g(xv, p)[0]).ravel()[rows]
        return np.where(np.isfinite(gv), np.maximum(lbg - gv, gv - ubg), np.inf)

    allowed = np.maximum(violation(x), FEASIBLE_ABS)
    return x_new if np.all(violation(x_new) <= allowed) else x


def carry_needs(problem, skeleton) -> dict[str, float]:
    """The least friction each pad pair needs to lift what the skeleton picks (table key ->
    m): for a grasp family with the approach against the part frame's z (TOP, BAR: z_T =
    -z_F, the pads' normal y_T across it), the weight's component along z_T lies in the
    pads' plane, |f| >= m g |z_F . z_W|, with the object at its start pose or upright
    (every place stands it upright, any yaw): the pick keyframe's payload ellipsoid,
    (2 mu' N)^2 >= |f|^2 with N <= grip_max and a robust keyframe's mu' = m (1 - 2
    PAYLOAD_SLACK) (``translate.payload_terms``), needs m >= m g |z_F . z_W| / (2 grip_max
    (1 - 2 PAYLOAD_SLACK)). Other grasp families: no claim (their pads may carry the
    weight along their normal)."""
    data, scene = problem.data, problem.scene
    gr = data.gripper
    g = float(np.linalg.norm(GRAVITY_W))
    needs: dict[str, float] = {}
    for a in skeleton:
        for m in a.modes:
            if m.kind not in (ModeKind.GRASP, ModeKind.GRASP_AS):
                continue
            o = m.arg("obj")
            spec = data.grasp_option(o, m.arg("grasp")) if m.kind is ModeKind.GRASP_AS \
                else data.grasps[o]
            if spec.kind not in (GraspKind.TOP, GraspKind.BAR):
                continue
            obj = scene.movable(o)
            z_F = obj.frame(spec.frame).rotation[:, 2]
            c = min(abs(float((obj.X_W_init.rotation @ z_F)[2])), abs(float(z_F[2])))
            key = scene.params.friction_key(gr.pad_material, spec.material)
            need = obj.mass * g * c / (2.0 * gr.grip_max * (1.0 - 2.0 * PAYLOAD_SLACK))
            needs[key] = max(needs.get(key, 0.0), need)
    return needs


def _carry_factors(problem, skeleton) -> dict[str, tuple[float, float]]:
    """Per uncertain pad pair of ``carry_needs``: (need, P(mu >= need))."""
    params = problem.scene.params
    out = {}
    for key, need in carry_needs(problem, skeleton).items():
        spec = params.param(key).dist
        if spec is not None and spec.model.value != "fixed":
            out[key] = (need, spec.survival(need))
    return out


def carry_bound(problem, skeleton) -> tuple[float, str]:
    """``prod P(mu >= need)`` over the uncertain pad pairs of ``carry_needs`` (a bound on
    the plan's success probability: its other factors are at most 1), and the needs."""
    factors = _carry_factors(problem, skeleton)
    return float(np.prod([p for _, p in factors.values()])), ", ".join(
        f"{key} >= {need:.3f}: P {p:.4f}" for key, (need, p) in factors.items())

#: the most robust plan's branch and bound orders (and first tries to dominate) its
#: candidates by bounds bisected this far (``relaxation.success_bound``: 1 - S within a
#: factor exp(20.7 / 2^6) = 1.38), and bisects on to ``SUCCESS_BISECTIONS`` only a bound
#: that does not decide (measured on the one-arm nut: the three bounds took 0.24 s)
COARSE_BISECTIONS = 6


def skeleton_success_bound(ctx: Context, skeleton, *, steps: int = SUCCESS_BISECTIONS
                           ) -> tuple[float, str]:
    """An upper bound on the success probability of any plan of ``skeleton`` and what
    sets it: per forceful action its relaxation's bound (``relaxation.success_bound``,
    over that action's uncertain pairs, bisected ``steps`` steps: fewer give a looser
    bound, as sound; a later call with more goes on from the cached bracket; the least
    over the actions bounds the product over their union, each factor being at least the
    product), times the lifting bound ``P(mu >= need)`` of every carried pair outside that
    union (``carry_needs``; one inside it lowers the forceful bound instead). The pairs
    are independent and every factor is at most 1, so the product over disjoint groups
    bounds the plan's."""
    p_forceful, pairs, why = 1.0, frozenset(), []
    for i, a in enumerate(skeleton):
        f = forceful_contact(a)
        if f is None:
            continue
        state = fixture_of(ctx.problem, skeleton, i)
        tg = tool_grasp_of(ctx.problem, skeleton, i) if f[0] == "tool" else None
        task = ctx.problem.data.task_for(a.schema_name)
        key = (f[0], state, task, tg)
        if key not in ctx.bounds or ctx.bounds[key].steps < steps:
            ctx.bounds[key] = success_bound(ctx.problem, f[0], state, task=task,
                                            tool_grasp=tg, steps=steps,
                                            start=ctx.bounds.get(key), places=ctx.places)
        b = ctx.bounds[key]
        pairs = pairs | b.pairs
        p_forceful = min(p_forceful, b.p_max)
        if b.p_max < 1.0:
            why.append(f"{action_str(a)}: statics at most {b.p_max:.4f} over "
                       f"{', '.join(sorted(k.split('.', 1)[1] for k in b.pairs))}")
    p_carry = 1.0
    for key, (need, p) in _carry_factors(ctx.problem, skeleton).items():
        if p < 1.0:
            why.append(f"lifting needs {key.split('.', 1)[1]} >= {need:.3f} (P {p:.4f})")
        if key in pairs:
            p_forceful = min(p_forceful, p)
        else:
            p_carry *= p
    return p_forceful * p_carry, "; ".join(why) or "no uncertain friction bounds it below 1"


def needed_friction(kf: KeyframeSolution) -> dict[str, float]:
    """The friction each chance-constrained pair needs in the solved plan (table key ->
    m_k); empty for a nominal plan."""
    ws = kf.nlp.ws
    pairs = ws.chance_pairs
    if not pairs:
        return {}
    if "needed" not in ws.cache:  # once per workspace
        ws.cache["needed"] = ca.Function("needed", [ca.vertcat(*ws.x)],
                                         [ca.vertcat(*(m for _, m in pairs.values()))])
    vals = ws.cache["needed"](kf.x)
    return dict(zip(pairs, np.array(vals).ravel().tolist(), strict=True))


def robust_json(ctx: Context, kf: KeyframeSolution) -> dict | None:
    """``data["robust"]``: per uncertain pair its distribution, the friction the plan
    needs and P(mu >= needed); the plan's success probability (their product: the pairs
    are independent and every term is monotone in mu)."""
    if ctx.chance is None:
        return None
    params = ctx.problem.scene.params
    pairs = []
    for key, m in needed_friction(kf).items():
        spec = params.param(key).dist
        pairs.append({"pair": key.split(".", 1)[1], "dist": spec.to_json(),
                      "needed_mu": m, "p": spec.survival(m)})
    mode = "min_success" if ctx.chance.min_success is not None else "max_success"
    return {"mode": mode, "min_success": ctx.chance.min_success, "pairs": pairs,
            "p_success": float(np.prod([q["p"] for q in pairs])) if pairs else 1.0}
