"""The feasible band of each forceful action's band parameter (the bottle's push),
verified with the plan's NLP at both ends of the statics band (``verify_bands``); run when
the plan is first read (``band_verification``, ``Plan.pending``)."""

from __future__ import annotations

import time

import numpy as np

from lgp_force.model.plan import Plan
from lgp_force.planners.chance import tighten_needed_friction
from lgp_force.planners.keyframes import _seed_approach
from lgp_force.planners.stage import FEAS_TOL, Context, KeyframeSolution, x_slices


def _holds(nlp, x, p) -> bool:
    """Every term of ``nlp`` holds at ``x`` (normalised margins >= -FEAS_TOL)."""
    if not np.all(np.isfinite(x)):
        return False
    return min((float(np.min(m)) for _, m in nlp.term_margins(x, p)), default=0.0) >= -FEAS_TOL


def _within(nlp, x, p, lbx, ubx) -> bool:
    """Every term holds at ``x`` and ``x`` is within the bounds."""
    return _holds(nlp, x, p) and bool(np.all(x >= lbx - 1e-6) and np.all(x <= ubx + 1e-6))


def verify_bands(ctx: Context, kf: KeyframeSolution, statics: dict, *,
               deadline: float = np.inf) -> dict[int, list | None]:
    """Feasible band of each forceful keyframe's band parameter (the bottle's push),
    verified with the full keyframe NLP.

    The statics band (relaxation, kinematics dropped) is an outer bound of the true band;
    each of its ends (0.1 % inside) is checked with the whole keyframe NLP (kinematics,
    torques, collisions): first the plan itself with F moved there (and every grip force at
    its maximum, which no grasp term penalises), else a point built from phase 1's NLP
    (``_band_end_by_phase1``), else the NLP re-solved with F fixed there, warm-started at
    the plan. Both ends
    feasible -> the band holds for the full model; otherwise ``None`` (not verified).
    """
    out = {}
    roles = kf.nlp.ws.x_roles
    for rec in kf.records:
        if rec.band_var is None:
            continue
        k, sl = rec.index, kf.nlp.x_slices[rec.band_var]
        band = statics.get(k)
        if band is None:
            out[k] = None
            continue
        # ends nudged 0.1 % of the band inward: at the exact end a friction term is active
        # with zero slack for every remaining variable (degenerate for an interior point)
        inset = 1e-3 * (band[1] - band[0])
        ends = [band[0] + inset, band[1] - inset]
        ok_all = True
        for F in ends:
            lbx, ubx = kf.nlp.lbx.copy(), kf.nlp.ubx.copy()
            lbx[sl] = ubx[sl] = F / kf.nlp.x_scale[sl]
            x0 = kf.x.copy()
            x0[sl] = F / kf.nlp.x_scale[sl]
            for name, gsl in kf.nlp.x_slices.items():  # a firmer grip never hurts a grasp
                if roles.get(name) == "grip":
                    x0[gsl] = kf.nlp.ubx[gsl]
            if _holds(kf.nlp, x0, kf.p):  # the plan itself still holds with F moved there
                continue
            if ctx.chance is not None and _holds(
                    kf.nlp, tighten_needed_friction(kf.nlp, x0, kf.p), kf.p):
                # ... with the needed frictions (and a hull's friction split) re-solved
                # for the moved F, a chance row among their rows: robustly the plan's needs
                # are tight, so moving F fails a friction term (measured: the band's
                # re-solves took 0.3 of the most robust cutting plan's 0.67 s, and up to
                # 0.73 s at bottle P 0.99)
                continue
            if _band_end_by_phase1(ctx, kf, rec.band_var, x0, lbx, ubx, deadline):
                continue
            x, _ = kf.nlp.solve_warm(x0, kf.p, lbx=lbx, ubx=ubx, deadline=deadline)
            if not _within(kf.nlp, x, kf.p, lbx, ubx) and time.perf_counter() < deadline:
                # the warm start's 40 iterations were not enough (measured on a cutting
                # strategy whose 20 N end needs the arm to move): a full solve from there
                x, _ = kf.nlp.solve(x, kf.p, lbx=lbx, ubx=ubx, deadline=deadline)
            ok_all &= _within(kf.nlp, x, kf.p, lbx, ubx)
        out[k] = ends if ok_all else None
    return out


def band_verification(ctx: Context, kf: KeyframeSolution, statics: dict,
                      time_limit_s: float):
    """The pending work of a plan (``Plan.pending``) that verifies its feasible bands
    (``verify_bands``, within ``time_limit_s`` from when it runs) and writes each forceful
    action's ``band.verified`` into the plan's body; its time goes to the plan's
    ``timing["bands_s"]`` (and ``nlp_solve_s``, ``total_s``)."""

    def run(plan: Plan) -> None:
        t0 = time.perf_counter()
        full = verify_bands(ctx, kf, statics, deadline=t0 + time_limit_s)
        timing = plan.timing
        for rec, action in zip(kf.records, plan.body.get("actions", []), strict=False):
            if "band" in action:
                action["band"]["verified"] = full.get(rec.index)
        dt = time.perf_counter() - t0
        timing["bands_s"] = timing.get("bands_s", 0.0) + dt
        timing["nlp_solve_s"] = timing.get("nlp_solve_s", 0.0) + dt
        timing["nlps_solved"] = timing.get("nlps_solved", 0) + 2 * len(full)

    return run


def _band_end_by_phase1(ctx, kf: KeyframeSolution, band_var: str, x0, lbx, ubx,
                        deadline) -> bool:
    """A point of the plan's NLP with the band parameter at its value in ``x0`` (fixed by
    ``lbx`` / ``ubx``), built without that NLP's
    solver: phase 1's NLP (its solver already built) re-solved warm with it fixed, then the
    approach / retreat poses by IK from its keyframes (``_seed_approach``). True when every
    term of the plan's NLP, every candidate distance pair and every bound (F fixed) holds
    there: a feasible point proves the end as a full solve would. Measured: on the cutting
    board the re-solve of the plan's NLP built its solver for 0.2 s."""
    ph = kf.phase1
    if ph is None or time.perf_counter() >= deadline:
        return False
    s1, s2 = x_slices(ph.ws), kf.nlp.x_slices
    if band_var not in s1:
        return False
    x1 = np.concatenate(ph.ws.x0)
    for name, sl in s1.items():
        x1[sl] = x0[s2[name]]
    lb1, ub1 = ph.nlp.lbx.copy(), ph.nlp.ubx.copy()
    lb1[s1[band_var]] = ub1[s1[band_var]] = x0[s2[band_var]]
    x1, _ = ph.nlp.solve_warm(x1, ph.p, lbx=lb1, ubx=ub1, deadline=deadline,
                              feasible_only=True)
    if not _within(ph.nlp, x1, ph.p, lb1, ub1):
        return False
    x2, _ = _seed_approach(ctx, ph.ws, x1, ph.ws2, kf.records)
    ph.screen2.bind(ph.p2)
    return bool(kf.nlp.holds(x2, kf.p, tol=1e-7) and _within(kf.nlp, x2, kf.p, lbx, ubx)
                and not ph.screen2.violated_indices(x2).size)
