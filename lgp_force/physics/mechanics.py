"""Wrench algebra and the stability models of the forceful kinematic chain (DESIGN section 3).

This module implements DESIGN section 3 / the reference paper (Holladay et al., *Robust
planning for multi-stage forceful manipulation*, sections 4-5): the SE(3) transport of
wrenches, the two-pad grasp limit surface (3a), the circular patch contact (3b), the
generalised friction-cone hull of a polygonal patch with its beam load model (3c) and the
joint torque limits (3d).

One implementation, two back ends
---------------------------------
Every model is written with plain arithmetic and indexing only, so the same function
accepts numpy values (and returns numpy floats / 1-D arrays) or CasADi symbols ``SX`` /
``MX`` / ``DM`` (and returns CasADi expressions). The NLP and the numeric checker
(validation, the sampling baseline) therefore evaluate the *same* physics. If any argument
is a CasADi type, numeric arguments are converted to ``DM`` and the result is CasADi;
vectors are then column vectors.

Conventions
-----------
* A wrench is ``w = (f, tau)``, a 6-vector, force first (Pinocchio ``Force`` order).
  Units: newtons and newton metres; lengths in metres.
* Every model returns signed *margins*: a ``dict[str, expr]`` whose values are ``>= 0``
  exactly when the constraint holds. The names are stable (used in plan reports):

  ==============================  =================================================
  model                           margins
  ==============================  =================================================
  grasp limit surface (3a)        ``"ellipsoid"`` [N^2], ``"tilt"`` [N^2 m^2]
  patch contact (3b)              ``"unilateral"`` [N], ``"friction"`` [N^2],
                                  ``"cop"`` [N^2 m^2]
  friction-cone hull (3c)         ``"lambda"``, ``"lambda_sum"`` [-], ``"normal"`` [N]
                                  (+ three equality residuals, [N, N, N m])
  beam load placement (3c)        ``"load_start"``, ``"load_end"`` [m]
  joint torques (3d)              ``"tau_upper"``, ``"tau_lower"`` [N m]
  ==============================  =================================================

  Margins are written *multiplied out* (no division by decision variables such as the
  grip force), so they stay smooth and defined at zero force. For readable reports the
  numeric helpers :func:`grasp_utilisation` / :func:`patch_utilisation` give the
  normalised utilisation ``u`` (``<= 1`` holds) and ``1 - u``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np

#: Torsion factor of a uniform-pressure disc: max friction torque = c * r * (friction force).
C_DISC = 0.6

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

Expr = Any  # numpy float / ndarray or casadi SX / MX / DM

__all__ = [
    "C_DISC",
    "Utilisation",
    "beam_corner_normal_forces",
    "beam_corners",
    "beam_load_margins",
    "beam_support_reactions",
    "cone_generators",
    "cone_hull_contains",
    "cone_hull_residuals",
    "grasp_force_capacity",
    "grasp_margins",
    "grasp_tilt_capacity",
    "grasp_tilt_excess",
    "grasp_torsion_capacity",
    "grasp_twist_capacity",
    "grasp_utilisation",
    "joint_torque_margins",
    "joint_torques",
    "patch_margins",
    "patch_shear_capacity",
    "patch_tilt_capacity",
    "patch_torsion_capacity",
    "patch_utilisation",
    "tilt_axes",
    "transport_wrench",
]


# --------------------------------------------------------------------------- helpers
def _is_ca(x: object) -> bool:
    return isinstance(x, _CASADI_TYPES)


def _any_ca(*xs: object) -> bool:
    return any(_is_ca(x) for x in xs)


def _vec(x: Expr, casadi_mode: bool) -> Expr:
    """A vector argument as a casadi column (casadi mode) or a flat float ndarray."""
    if casadi_mode:
        return x if _is_ca(x) else ca.DM(np.asarray(x, dtype=float).ravel())
    return np.asarray(x, dtype=float).ravel()


def _mat(x: Expr, casadi_mode: bool) -> Expr:
    """A matrix argument as casadi (casadi mode) or a 2-D float ndarray."""
    if casadi_mode:
        return x if _is_ca(x) else ca.DM(np.atleast_2d(np.asarray(x, dtype=float)))
    return np.atleast_2d(np.asarray(x, dtype=float))


def _scalar(x: Expr, casadi_mode: bool) -> Expr:
    if _is_ca(x):
        return x
    return float(x) if not casadi_mode else ca.DM(float(x))


def _vcat(*xs: Expr, casadi_mode: bool = False) -> Expr:
    """Stack scalars / vectors: ``ca.vertcat`` for casadi inputs (or ``casadi_mode``), a
    flat float ndarray otherwise."""
    if casadi_mode or _any_ca(*xs):
        return ca.vertcat(*xs)
    return np.hstack([np.atleast_1d(np.asarray(x, dtype=float)).ravel() for x in xs])


def _matvec3(R: Expr, v: Expr) -> list[Expr]:
    """``R @ v`` for a 3x3 ``R`` and 3-vector ``v``, component-wise (list of 3 scalars)."""
    return [R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2] for i in range(3)]


def _cross(a: Sequence[Expr], b: Sequence[Expr]) -> list[Expr]:
    """``a x b`` component-wise (list of 3 scalars); works on numpy and casadi entries."""
    return [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]


def _check_len(name: str, x: Expr, n: int) -> None:
    size = x.numel() if _is_ca(x) else x.size
    if size != n:
        raise ValueError(f"{name} must have {n} entries, got {size}")


# ------------------------------------------------------------------ wrench transport
def transport_wrench(w_B: Expr, R_AB: Expr, p_AB: Expr) -> Expr:
    """Express a wrench known in frame B in frame A (SE(3) dual adjoint, DESIGN section 3).

    With ``X_AB = (R_AB, p_AB)`` the pose of B in A (``p_AB`` = position of B's origin in
    A, metres) and ``w_B = (f_B, tau_B)`` [N, N m] with the torque taken about B's origin::

        f_A   = R_AB f_B
        tau_A = R_AB tau_B + p_AB x f_A

    i.e. the same physical wrench, in A's axes and about A's origin. This equals
    ``pin.SE3(R_AB, p_AB).act(pin.Force(w_B))``.

    Returns the 6-vector ``w_A`` (force first).
    """
    cm = _any_ca(w_B, R_AB, p_AB)
    w = _vec(w_B, cm)
    R = _mat(R_AB, cm)
    p = _vec(p_AB, cm)
    _check_len("w_B", w, 6)
    _check_len("p_AB", p, 3)
    if cm:  # whole-matrix operations: one casadi call each instead of 30 scalar ones
        f = ca.mtimes(R, w[0:3])
        return ca.vertcat(f, ca.mtimes(R, w[3:6]) + ca.cross(p, f))
    f_A = _matvec3(R, [w[0], w[1], w[2]])
    t_rot = _matvec3(R, [w[3], w[4], w[5]])
    pxf = _cross([p[0], p[1], p[2]], f_A)
    return _vcat(*f_A, *(t_rot[i] + pxf[i] for i in range(3)))


# ------------------------------------------------------------------ utilisation record
@dataclass(frozen=True)
class Utilisation:
    """Normalised use of a limit surface: ``u = lhs / capacity`` (``u <= 1`` holds).

    ``margin = 1 - u`` (>= 0 holds), dimensionless, for human-readable reports.
    """

    u: float
    margin: float


def _utilisation(lhs: float, capacity: float) -> Utilisation:
    if capacity <= 0.0:
        u = 0.0 if lhs <= 0.0 else float("inf")
    else:
        u = lhs / capacity
    return Utilisation(u=float(u), margin=float(1.0 - u))


# --------------------------------------------------------------- (a) grasp limit surface
RoundAxis = Literal["x", "z"]


def grasp_force_capacity(mu: Expr, N: Expr) -> Expr:
    """Largest in-plane force (f_x, f_z) a two-pad grasp holds: ``2 mu N`` [N]."""
    return 2.0 * mu * N


def grasp_torsion_capacity(mu: Expr, N: Expr, r: Expr, c: Expr = C_DISC) -> Expr:
    """Largest torque about the pad normal (tau_y) a two-pad grasp holds: ``2 mu N c r`` [N m]."""
    return 2.0 * mu * N * c * r


def grasp_twist_capacity(mu: Expr, N: Expr, part_radius: Expr) -> Expr:
    """Largest twist about a round part's axis a two-pad grasp holds: ``2 mu N R`` [N m]."""
    return 2.0 * mu * N * part_radius


def grasp_tilt_capacity(N: Expr, r: Expr) -> Expr:
    """Largest tilting torque about an in-plane axis of a flat grasp that the pads'
    pressure holds: ``2 N r`` [N m] (each pad's centre of pressure at its edge)."""
    return 2.0 * N * r


def tilt_axes(round_axis: RoundAxis | None) -> tuple[int, ...]:
    """Indices in ``w_G`` of the in-plane torques the pads' pressure resists: tau_x (3) and
    tau_z (5), but not the torque about the axis the part is round about (DESIGN 3(a))."""
    return tuple(i for i, a in ((3, "x"), (5, "z")) if a != round_axis)


def grasp_tilt_excess(w_G, N: float, r: float, round_axis: RoundAxis | None = None) -> float:
    """Numeric: the part of the tilting torque the pads' pressure cannot hold,
    ``max(0, |tau_t| - 2 N r)`` [N m], with ``tau_t`` the torques about the non-round
    in-plane axes (:func:`tilt_axes`). It is the least friction couple a grasp needs: the
    pressure parts ``p`` with ``|p| <= 2 N r`` that leave the smallest ``|tau_t - p|`` are
    ``tau_t`` projected onto that disc (:func:`grasp_margins`)."""
    w = np.asarray(w_G, dtype=float).ravel()
    t = float(np.linalg.norm([w[i] for i in tilt_axes(round_axis)]))
    return max(0.0, t - 2.0 * float(N) * float(r))


def _grasp_terms(w_G, N, mu, r, c, round_axis, part_radius, pad_gap=None, tilt=None):
    if round_axis not in (None, "x", "z"):
        raise ValueError(f"round_axis must be None, 'x' or 'z', got {round_axis!r}")
    if round_axis is not None and part_radius is None:
        raise ValueError("round_axis needs part_radius (the round part's radius R [m])")
    axes = tilt_axes(round_axis)
    cm = _any_ca(w_G, N, mu, r, c, part_radius, pad_gap, tilt)
    w = _vec(w_G, cm)
    _check_len("w_G", w, 6)
    lhs = w[0] ** 2 + w[2] ** 2 + w[4] ** 2 / (c * r) ** 2
    if round_axis is not None:
        tau_a = w[3] if round_axis == "x" else w[5]
        lhs = lhs + tau_a**2 / part_radius**2
    if tilt is None:  # the pads' pressure carries the whole tilt: no friction couple
        p = [w[i] for i in axes]
    else:
        if pad_gap is None:
            raise ValueError("a tilt split needs pad_gap (the distance between the pads [m])")
        p = [tilt[j] for j in range(len(axes))]
        for j, i in enumerate(axes):  # the rest of each tilt torque: a friction couple
            lhs = lhs + (w[i] - p[j]) ** 2 / (0.5 * pad_gap) ** 2
    cap = (2.0 * mu * N) ** 2
    tilt_lhs = sum((pj ** 2 for pj in p), 0.0 * N)
    return lhs, cap, tilt_lhs, (2.0 * N * r) ** 2


def grasp_margins(
    w_G: Expr,
    N: Expr,
    *,
    mu: Expr,
    r: Expr,
    c: Expr = C_DISC,
    round_axis: RoundAxis | None = None,
    part_radius: Expr | None = None,
    pad_gap: Expr | None = None,
    tilt: Expr | None = None,
) -> dict[str, Expr]:
    """Two-pad parallel-jaw grasp limit surface (DESIGN section 3(a), paper section 5.1).

    Frame G at the grasp centre: y = pad normal (closing direction), z = approach, x =
    y x z. ``w_G = (f, tau)`` is the wrench the grasp must transmit, in G's axes, torque
    about G's origin [N, N m]. ``N`` [N] is the grip (normal) force of *each* pad (a
    decision variable, or fixed for a vise), ``mu`` the pad friction coefficient, ``r`` [m]
    the effective pad contact radius, ``c`` = 0.6 for a uniform-pressure disc.

    Both pads together resist in-plane force up to ``2 mu N`` and torsion about y up to
    ``2 mu N c r``; the frictional wrench must lie in the ellipsoid::

        (f_x^2 + f_z^2)/(2 mu N)^2 + tau_y^2/(2 mu N c r)^2 [+ tau_a^2/(2 mu N R)^2]
            [+ sum_t (tau_t - p_t)^2/(2 mu N w/2)^2] <= 1

    f_y is resisted by the fingers' geometry. About a round part's axis ``round_axis`` a
    in {"x", "z"} of radius ``part_radius`` R [m] (cap / nut from above: "z"; bottle from
    the side: "x") a twist slides the pads: the friction couple of the two pads R from
    the axis, the first bracket. The torques tau_t about the other in-plane axes
    (:func:`tilt_axes`) tilt the part between the pads: each pad's pressure shifts toward
    one edge, and the two pads' centres of pressure, each within r of its pad's centre,
    resist a tilt p with ``|p| <= 2 N r`` (the set of ``N (c_1 - c_2)`` over two points of
    a disc of radius r is the disc of radius 2 N r; :func:`grasp_tilt_capacity`). What
    the pressure does not carry, ``tau_t - p``, the pads carry as a friction couple across
    the gap ``pad_gap`` w between them (tangential forces +-f on the two pads, w apart,
    sharing the friction of the ellipsoid like the round part's twist, whose couple is
    the same with w = 2 R): the second bracket. ``tilt`` = p (one entry per axis of
    :func:`tilt_axes`, e.g. decision variables); None: the pressure carries the whole
    tilt (p = tau_t, no couple) -- a sufficient condition, since p = tau_t is one split.

    Written multiplied out (no division by N), margins [N^2] and [N^2 m^2]::

        "ellipsoid" = (2 mu N)^2 - (f_x^2 + f_z^2) - tau_y^2/(c r)^2 [- tau_a^2/R^2]
                      [- sum_t (tau_t - p_t)^2/(w/2)^2]
        "tilt"      = (2 N r)^2 - sum_t p_t^2
    """
    lhs, cap, tilt_lhs, tilt_cap = _grasp_terms(w_G, N, mu, r, c, round_axis, part_radius,
                                                pad_gap, tilt)
    return {"ellipsoid": cap - lhs, "tilt": tilt_cap - tilt_lhs}


def grasp_utilisation(
    w_G: Expr,
    N: float,
    *,
    mu: float,
    r: float,
    c: float = C_DISC,
    round_axis: RoundAxis | None = None,
    part_radius: float | None = None,
    pad_gap: float | None = None,
) -> Utilisation:
    """Numeric grasp utilisation ``u`` = left side of the 3(a) ellipsoid (``<= 1`` holds).

    With ``pad_gap`` w: at the best split of the tilt (:func:`grasp_tilt_excess`), the
    pads' pressure carrying as much of it as it can and the rest e a friction couple,
    ``u = [(f_x^2 + f_z^2) + tau_y^2/(c r)^2 (+ tau_a^2/R^2) + e^2/(w/2)^2] / (2 mu N)^2``
    -- the whole model, which holds when ``u <= 1``. Without it: the ellipsoid of
    :func:`grasp_margins` with ``tilt=None`` (the pressure carrying the whole tilt, which
    its ``"tilt"`` margin bounds separately). Margin ``1 - u``; same arguments as
    :func:`grasp_margins`. ``u = inf`` for a nonzero frictional wrench at ``N = 0``.
    """
    w = np.asarray(w_G, dtype=float).ravel()
    lhs, cap, _, _ = _grasp_terms(
        w, float(N), float(mu), float(r), float(c), round_axis,
        None if part_radius is None else float(part_radius),
    )
    if pad_gap is not None:
        lhs = float(lhs) + grasp_tilt_excess(w, N, r, round_axis) ** 2 / (0.5 * pad_gap) ** 2
    return _utilisation(float(lhs), float(cap))


# ----------------------------------------------------------------- (b) patch contact
def patch_shear_capacity(mu: Expr, N: Expr) -> Expr:
    """Largest tangential force a circular patch pressed with ``N`` holds: ``mu N`` [N]."""
    return mu * N


def patch_torsion_capacity(mu: Expr, N: Expr, r: Expr, c: Expr = C_DISC) -> Expr:
    """Largest torque about the patch normal: ``mu N c r`` [N m] (one patch, not two pads)."""
    return mu * N * c * r


def patch_tilt_capacity(N: Expr, r: Expr) -> Expr:
    """Largest tilting torque before the centre of pressure leaves the patch: ``r N`` [N m]."""
    return r * N


def _patch_terms(w_C, mu, r, c):
    cm = _any_ca(w_C, mu, r, c)
    w = _vec(w_C, cm)
    _check_len("w_C", w, 6)
    fz = w[2]
    fric_lhs = w[0] ** 2 + w[1] ** 2 + w[5] ** 2 / (c * r) ** 2
    fric_cap = (mu * fz) ** 2
    cop_lhs = w[3] ** 2 + w[4] ** 2
    cop_cap = (r * fz) ** 2
    return fz, fric_lhs, fric_cap, cop_lhs, cop_cap


def patch_margins(
    w_C: Expr, *, mu: Expr, r: Expr, c: Expr = C_DISC
) -> dict[str, Expr]:
    """Circular patch contact pressed on a face (DESIGN section 3(b), paper section 5.1).

    Contact frame C at the patch centre, z = contact normal pointing INTO the object.
    ``w_C = (f, tau)`` is the wrench applied TO the object through the patch, in C's axes,
    torque about the patch centre [N, N m]; the normal force is ``N = f_z``. ``mu`` is the
    friction coefficient, ``r`` [m] the patch radius (the smaller of the two faces),
    ``c`` = 0.6 (uniform-pressure disc). The contact holds when::

        f_z >= 0                                             (push only)
        (f_x^2 + f_y^2)/(mu N)^2 + tau_z^2/(mu N c r)^2 <= 1 (friction limit surface)
        tau_x^2 + tau_y^2 <= (r N)^2                         (centre of pressure in patch)

    Margins (multiplied out, no division by N):

    * ``"unilateral"`` = f_z [N];
    * ``"friction"``   = (mu f_z)^2 - (f_x^2 + f_y^2) - tau_z^2/(c r)^2 [N^2];
    * ``"cop"``        = (r f_z)^2 - (tau_x^2 + tau_y^2) [N^2 m^2].

    ``"friction"`` and ``"cop"`` are even in f_z: they only mean "holds" together with
    ``"unilateral" >= 0`` (a pulling patch would otherwise pass them). Impose all three.
    """
    fz, fric_lhs, fric_cap, cop_lhs, cop_cap = _patch_terms(w_C, mu, r, c)
    return {"unilateral": fz, "friction": fric_cap - fric_lhs, "cop": cop_cap - cop_lhs}


def patch_utilisation(
    w_C: Expr, *, mu: float, r: float, c: float = C_DISC
) -> dict[str, Utilisation]:
    """Numeric patch utilisations ``{"friction": .., "cop": ..}`` (``u <= 1`` holds).

    ``u_friction = [(f_x^2 + f_y^2) + tau_z^2/(c r)^2] / (mu f_z)^2`` and
    ``u_cop = (tau_x^2 + tau_y^2) / (r f_z)^2``. A pulling patch (f_z < 0) gets
    ``u = inf`` for both (it transmits nothing).
    """
    fz, fric_lhs, fric_cap, cop_lhs, cop_cap = _patch_terms(
        np.asarray(w_C, dtype=float), float(mu), float(r), float(c)
    )
    if fz < 0.0:
        inf = Utilisation(u=float("inf"), margin=float("-inf"))
        return {"friction": inf, "cop": inf}
    return {
        "friction": _utilisation(float(fric_lhs), float(fric_cap)),
        "cop": _utilisation(float(cop_lhs), float(cop_cap)),
    }


# ------------------------------------------------- (c) generalised friction-cone hull
def cone_generators(generators: int = 8) -> np.ndarray:
    """Unit friction-disc generators ``d_j = (cos a_j, sin a_j)``, ``a_j = 2 pi j / m`` (m x 2)."""
    m = int(generators)
    if m != generators or m < 4:
        raise ValueError(f"generators must be an integer >= 4, got {generators!r}")
    a = 2.0 * np.pi * np.arange(m) / m
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def _lam_getter(lam: Expr, k: int, m: int):
    """Access ``lambda_ij``; ``lam`` is k x m or flattened corner-major (index i*m + j)."""
    if _is_ca(lam):
        rows, cols = lam.shape
        if (rows, cols) == (k, m):
            return lambda i, j: lam[i, j]
        if lam.numel() == k * m and 1 in (rows, cols):
            return lambda i, j: lam[i * m + j]
        raise ValueError(f"lam must be {k} x {m} or have {k * m} entries, got {lam.shape}")
    arr = np.asarray(lam, dtype=float)
    if arr.size != k * m:
        raise ValueError(f"lam must be {k} x {m} or have {k * m} entries, got {arr.shape}")
    arr = arr.reshape(k, m)
    return lambda i, j: arr[i, j]


def cone_hull_residuals(
    corners: Expr,
    N: Expr,
    mu: Expr,
    lam: Expr,
    f_t: Expr,
    tau_n: Expr,
    *,
    generators: int = 8,
) -> tuple[Expr, dict[str, Expr]]:
    """Generalised friction-cone hull of a polygonal patch, NLP form (DESIGN section 3(c)).

    Paper section 5.2 (Erdmann 1994): point contacts at the patch corners, each with a
    polygonal friction disc of ``m = generators`` (>= 4) generators. Patch frame P: z =
    patch normal (into the body that is held), corners ``p_i = corners[i]`` (k x 2, metres)
    in P's x-y plane; the in-plane wrench to resist, ``f_t = (f_x, f_y)`` [N] and ``tau_n``
    [N m] about P's z axis through P's origin, is the wrench the support must apply TO the
    body. Corner normal forces ``N_i`` [N] come from a load model (e.g.
    :func:`beam_corner_normal_forces`). With multipliers ``lambda_ij`` (``lam``: k x m, or
    flattened corner-major, index ``i*m + j``)::

        f_i = mu N_i sum_j lambda_ij d_j,     d_j = (cos a_j, sin a_j), a_j = 2 pi j / m
        sum_i f_i = f_t,     sum_i (p_i x f_i)_z = tau_n
        lambda_ij >= 0,      sum_j lambda_ij <= 1,      N_i >= 0

    (The discs are inscribed in the Coulomb circles, so the model is conservative.) Linear
    in ``lam`` for given ``N``, ``mu``.

    Returns ``(eq, margins)``: ``eq`` = the 3 equality residuals
    ``(sum f_ix - f_x, sum f_iy - f_y, sum tau_i - tau_n)`` [N, N, N m] (= 0 holds) and
    ``margins`` = ``{"lambda": lambda_ij (k*m, corner-major), "lambda_sum":
    1 - sum_j lambda_ij (k), "normal": N_i (k)}`` (>= 0 holds; "normal" < 0 means the
    load model lifts a corner off, e.g. the beam tips).
    """
    d = cone_generators(generators)
    m = d.shape[0]
    cm = _any_ca(corners, N, mu, lam, f_t, tau_n)
    P = _mat(corners, cm)
    k = int(P.shape[0])
    if int(P.shape[1]) != 2:
        raise ValueError(f"corners must be k x 2, got {P.shape}")
    Nv = _vec(N, cm)
    ft = _vec(f_t, cm)
    _check_len("N", Nv, k)
    _check_len("f_t", ft, 2)
    tn = _scalar(tau_n, cm)
    mu_ = _scalar(mu, cm)
    lam_ij = _lam_getter(lam, k, m)  # also checks lam's shape
    if cm:
        return _hull_residuals_casadi(P, Nv, mu_, lam, ft, tn, d)
    return _hull_residuals_numpy(P, Nv, mu_, lam_ij, ft, tn, d)


def _hull_residuals_casadi(P, Nv, mu_, lam, ft, tn, d: np.ndarray) -> tuple[Expr, dict]:
    """:func:`cone_hull_residuals` with casadi operands, by whole-matrix operations (one
    casadi call each): ``L`` = lambda as k x m (``lam`` k x m or flattened corner-major),
    ``S = L d`` (``sum_j lambda_ij d_j`` per corner, k x 2), ``f_i = mu N_i S_i``; the
    torque ``(p_i x f_i)_z = x_i f_iy - y_i f_ix`` [N m]."""
    k, m = int(P.shape[0]), d.shape[0]
    lam_ = lam if _is_ca(lam) else ca.DM(np.asarray(lam, dtype=float))
    L = lam_ if lam_.shape == (k, m) else ca.reshape(ca.vec(lam_), m, k).T
    S = ca.mtimes(L, ca.DM(d))  # (sum_j lambda_ij d_j) per corner, k x 2
    fx, fy = mu_ * Nv * S[:, 0], mu_ * Nv * S[:, 1]
    eq = ca.vertcat(ca.sum1(fx) - ft[0], ca.sum1(fy) - ft[1],
                    ca.sum1(P[:, 0] * fy - P[:, 1] * fx) - tn)
    return eq, {"lambda": ca.vec(L.T), "lambda_sum": 1.0 - ca.sum2(L), "normal": Nv}


def _hull_residuals_numpy(P, Nv, mu_, lam_ij, ft, tn, d: np.ndarray) -> tuple[Expr, dict]:
    """:func:`cone_hull_residuals` with numeric operands, corner by corner: ``f_i = mu N_i
    sum_j lambda_ij d_j`` (``lam_ij(i, j)``, :func:`_lam_getter`), summed into the force
    [N] and the torque ``sum_i x_i f_iy - y_i f_ix`` [N m] about P's z axis."""
    k, m = int(P.shape[0]), d.shape[0]
    fx_sum: Expr = 0.0
    fy_sum: Expr = 0.0
    tz_sum: Expr = 0.0
    lam_flat: list[Expr] = []
    lam_sum: list[Expr] = []
    for i in range(k):
        sx: Expr = 0.0
        sy: Expr = 0.0
        s: Expr = 0.0
        for j in range(m):
            lij = lam_ij(i, j)
            lam_flat.append(lij)
            sx = sx + lij * float(d[j, 0])
            sy = sy + lij * float(d[j, 1])
            s = s + lij
        fx_i = mu_ * Nv[i] * sx
        fy_i = mu_ * Nv[i] * sy
        fx_sum = fx_sum + fx_i
        fy_sum = fy_sum + fy_i
        tz_sum = tz_sum + P[i, 0] * fy_i - P[i, 1] * fx_i
        lam_sum.append(1.0 - s)
    eq = _vcat(fx_sum - ft[0], fy_sum - ft[1], tz_sum - tn, casadi_mode=False)
    margins = {
        "lambda": _vcat(*lam_flat, casadi_mode=False),
        "lambda_sum": _vcat(*lam_sum, casadi_mode=False),
        "normal": _vcat(*(Nv[i] for i in range(k)), casadi_mode=False),
    }
    return eq, margins


def cone_hull_contains(
    corners: Expr,
    N: Expr,
    mu: float,
    f_t: Expr,
    tau_n: float,
    *,
    generators: int = 8,
    max_scale: float = 10.0,
) -> tuple[bool, float]:
    """Numeric membership of ``(f_t, tau_n)`` in the 3(c) friction-cone hull.

    Same model and frames as :func:`cone_hull_residuals`. Computes the largest scale
    ``s`` in ``[0, max_scale]`` such that ``s * (f_x, f_y, tau_n)`` is transmissible::

        max_{lambda, s}  s   s.t.  sum_ij mu N_i lambda_ij (d_j, p_i x d_j) = s (f_t, tau_n),
                                   lambda_ij >= 0,  sum_j lambda_ij <= 1,  0 <= s <= max_scale

    an LP solved with ProxQP (``proxsuite.proxqp.dense``, zero Hessian; rows scaled by
    ``mu sum N`` and the patch size for conditioning). Since the hull is convex and
    contains 0, the wrench is inside iff ``s >= 1``. Returns ``(s >= 1, s - 1)``: the
    margin is the relative headroom (0.2 = the wrench could grow by 20 %), saturating at
    ``max_scale - 1`` (e.g. for a zero wrench). Negative ``N_i`` (a lifted corner) are
    treated as 0: a corner off the table transmits no friction (check the "normal" margin).

    Raises ``RuntimeError`` if ProxQP does not converge.
    """
    d = cone_generators(generators)
    P = np.atleast_2d(np.asarray(corners, dtype=float))
    k = P.shape[0]
    if P.shape[1] != 2:
        raise ValueError(f"corners must be k x 2, got {P.shape}")
    Nv = np.clip(np.asarray(N, dtype=float).ravel(), 0.0, None)
    if Nv.size != k:
        raise ValueError(f"N must have {k} entries, got {Nv.size}")
    target = np.array([*np.asarray(f_t, dtype=float).ravel(), float(tau_n)])
    if target.size != 3:
        raise ValueError("f_t must have 2 entries")
    s_cap = float(max_scale)
    if s_cap < 1.0:
        raise ValueError(f"max_scale must be >= 1, got {max_scale}")

    if not np.any(target):  # the zero wrench is always transmissible (any scale)
        return True, s_cap - 1.0
    F = float(mu) * float(Nv.sum())
    if F <= 0.0:  # no friction capacity at all: only the zero wrench is transmissible
        return False, -1.0
    A, C = _hull_lp_rows(P, Nv, float(mu), d, target, F)
    s = _proxqp_max_scale(A, C, s_cap)
    return bool(s >= 1.0), s - 1.0


def _hull_lp_rows(P: np.ndarray, Nv: np.ndarray, mu: float, d: np.ndarray,
                  target: np.ndarray, F: float) -> tuple[np.ndarray, np.ndarray]:
    """The constraint rows of :func:`cone_hull_contains`'s LP over ``(lambda (k m,
    corner-major), s)``: ``A`` (3 x (k m + 1)), the columns ``mu N_i (d_j, p_i x d_j)``
    and ``-target``, each row scaled by ``1 / F`` (force rows, ``F = mu sum N`` [N]) or
    ``1 / (F ell)`` (the torque row, ``ell`` = the farthest corner's distance [m], 1 if
    all sit at the origin); ``C`` (k x (k m + 1)), the per-corner sums ``sum_j
    lambda_ij``."""
    k, m = P.shape[0], d.shape[0]
    ell = float(np.max(np.linalg.norm(P, axis=1)))
    ell = ell if ell > 0.0 else 1.0
    row_scale = np.array([1.0 / F, 1.0 / F, 1.0 / (F * ell)])

    n = k * m + 1  # variables: lambda (corner-major), then s
    A = np.zeros((3, n))
    for i in range(k):
        for j in range(m):
            fx, fy = mu * Nv[i] * d[j]
            A[:, i * m + j] = (fx, fy, P[i, 0] * fy - P[i, 1] * fx)
    A[:, -1] = -target
    A *= row_scale[:, None]
    C = np.zeros((k, n))
    for i in range(k):
        C[i, i * m:(i + 1) * m] = 1.0
    return A, C


def _proxqp_max_scale(A: np.ndarray, C: np.ndarray, s_cap: float) -> float:
    """``max s`` over ``x = (lambda, s)`` s.t. ``A x = 0``, ``0 <= C x <= 1``, ``0 <=
    lambda <= 1``, ``0 <= s <= s_cap``: ProxQP (``proxsuite.proxqp.dense``, zero
    Hessian, eps_abs 1e-10); s clipped to [0, s_cap]. ``RuntimeError`` if it does not
    converge."""
    from proxsuite import proxqp

    k, n = C.shape
    g = np.zeros(n)
    g[-1] = -1.0
    qp = proxqp.dense.QP(n, 3, k, True)
    qp.settings.eps_abs = 1e-10
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 10_000
    qp.settings.verbose = False
    qp.init(
        np.zeros((n, n)), g, A, np.zeros(3), C, np.zeros(k), np.ones(k),
        np.zeros(n), np.concatenate([np.ones(n - 1), [s_cap]]),
    )
    qp.solve()
    if qp.results.info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
        raise RuntimeError(f"cone_hull_contains: ProxQP failed ({qp.results.info.status})")
    return float(np.clip(qp.results.x[-1], 0.0, s_cap))


# ------------------------------------------------------------- (c) beam load model
def beam_corners(L: float, width: float, *, centred: bool = False) -> np.ndarray:
    """Footprint corners of a beam lying on the table (4 x 2, metres), in its patch frame.

    x along the beam, y across it, z up (the patch normal into the beam). Ordered
    ``[(0, -w/2), (0, +w/2), (L, -w/2), (L, +w/2)]``: corners 0, 1 at the x = 0 end,
    corners 2, 3 at the x = L end -- the order of :func:`beam_corner_normal_forces`.
    ``centred=True`` shifts x by -L/2 (origin at the beam's centre, like a centred box).
    """
    x0 = -0.5 * L if centred else 0.0
    h = 0.5 * width
    return np.array([[x0, -h], [x0, h], [x0 + L, -h], [x0 + L, h]], dtype=float)


def beam_support_reactions(
    L: Expr,
    beam_weight: Expr,
    load_weight: Expr,
    x_c: Expr,
    load_length: Expr,
    *,
    point_loads: Sequence[tuple[Expr, Expr]] = (),
) -> tuple[Expr, Expr]:
    """End reactions ``(R_0, R_L)`` [N] of a simply supported beam (paper section 5.2).

    The beam (length ``L`` [m], own weight ``beam_weight`` [N], uniform) rests on the table
    at its two short ends x = 0 and x = L. A weight ``load_weight`` W [N] is a uniform load
    spread over ``[x_c - l/2, x_c + l/2]`` (``l = load_length`` [m], ``x_c`` [m] measured
    from the x = 0 end, typically a decision variable); ``point_loads`` are extra vertical
    forces ``(P, x_p)`` (P [N], positive downward, e.g. a task push; negative = lift).
    Statics (force and moment balance about x = 0)::

        R_L = beam_weight/2 + W x_c / L + sum P x_p / L
        R_0 = beam_weight/2 + W (1 - x_c/L) + sum P (1 - x_p/L)

    A partially distributed uniform load acts on the supports through its resultant at its
    centre, so ``l`` does not enter the reactions (it matters for bending, not support);
    it is part of the signature so callers state the load geometry, and
    :func:`beam_load_margins` keeps the load on the beam. Affine (smooth) in ``x_c``;
    works on casadi symbols. A negative reaction means that end lifts (the beam tips).
    """
    if not _any_ca(L, load_length) and (float(L) <= 0.0 or float(load_length) < 0.0):
        raise ValueError(f"need L > 0 and load_length >= 0, got L={L}, load_length={load_length}")
    R_L = 0.5 * beam_weight + load_weight * x_c / L
    R_0 = 0.5 * beam_weight + load_weight - load_weight * x_c / L
    for P, x_p in point_loads:
        R_L = R_L + P * x_p / L
        R_0 = R_0 + P - P * x_p / L
    return R_0, R_L


def beam_load_margins(L: Expr, x_c: Expr, load_length: Expr) -> dict[str, Expr]:
    """The distributed load lies on the beam: ``"load_start"`` = x_c - l/2,
    ``"load_end"`` = L - (x_c + l/2) [m], both >= 0 hold (see :func:`beam_support_reactions`).
    """
    return {"load_start": x_c - 0.5 * load_length, "load_end": L - x_c - 0.5 * load_length}


def beam_corner_normal_forces(
    L: Expr,
    beam_weight: Expr,
    load_weight: Expr,
    x_c: Expr,
    load_length: Expr,
    *,
    point_loads: Sequence[tuple[Expr, Expr]] = (),
) -> Expr:
    """Corner normal forces ``N_i`` [N] (4-vector) of a beam on the table (paper section 5.2).

    Each end reaction of :func:`beam_support_reactions` is split equally over that end's
    two corners: ``(R_0/2, R_0/2, R_L/2, R_L/2)``, in the order of :func:`beam_corners`.
    Feed to :func:`cone_hull_residuals` / :func:`cone_hull_contains` as ``N``.
    """
    R_0, R_L = beam_support_reactions(
        L, beam_weight, load_weight, x_c, load_length, point_loads=point_loads
    )
    return _vcat(0.5 * R_0, 0.5 * R_0, 0.5 * R_L, 0.5 * R_L)


def beam_corner_forces_from_wrench(L: Expr, f_z: Expr, tau_y: Expr) -> Expr:
    """Corner normal forces ``N_i`` [N] of a simply supported beam from the wrench its
    support must supply (paper section 5.2; the same statics as
    :func:`beam_corner_normal_forces`, written from the resultant).

    Frame P at the footprint's centre (z up into the beam, x along it), supports at x =
    -L/2 (end 0) and x = +L/2 (end L). ``f_z`` [N] and ``tau_y`` [N m] are the normal
    force and the moment about P's y axis that the two end reactions must supply (a
    normal force N at (x, y) gives the torque (y N, -x N, 0))::

        R_0 + R_L = f_z,      (L/2) (R_0 - R_L) = tau_y
        R_0 = f_z/2 + tau_y/L,      R_L = f_z/2 - tau_y/L

    Each end's reaction is split equally over its two corners (order of
    :meth:`lgp_force.model.scene.Footprint.corners` with the end at -L/2 first):
    ``(R_0/2, R_0/2, R_L/2, R_L/2)``. Loads that the beam carries (its own weight, a
    weight resting on it at x_c, a vertical task force) enter through the resultant, so
    for them this equals :func:`beam_corner_normal_forces`. Affine in (f_z, tau_y).
    """
    R_0 = 0.5 * f_z + tau_y / L
    R_L = 0.5 * f_z - tau_y / L
    return _vcat(0.5 * R_0, 0.5 * R_0, 0.5 * R_L, 0.5 * R_L, casadi_mode=_any_ca(f_z, tau_y))


# -------------------------------------------------------------- (d) joint torque limits
def joint_torques(g: Expr, J: Expr, w: Expr) -> Expr:
    """Motor torques holding the arm still while it exerts a wrench (DESIGN section 3(d)).

    ``tau = g(q) + J(q)^T w`` [N m], nq-vector, where

    * ``g`` (nq) is the generalised gravity torque (``pin.computeGeneralizedGravity``);
    * ``J`` (6 x nq) is the end-effector frame Jacobian in ``pin.LOCAL_WORLD_ALIGNED``
      (linear rows first): world axes, reference point = the ee-frame origin;
    * ``w = (f, tau)`` (6) is the wrench the hand EXERTS ON what it touches, in world axes,
      torque about the ee-frame origin [N, N m].

    Sign convention: the environment pushes back on the robot with ``f_ext = -w``; the
    quasi-static dynamics ``M a + b = tau + J^T f_ext`` at zero velocity/acceleration give
    ``tau = g - J^T f_ext = g + J^T w``.
    """
    cm = _any_ca(g, J, w)
    gv = _vec(g, cm)
    Jm = _mat(J, cm)
    wv = _vec(w, cm)
    _check_len("w", wv, 6)
    if int(Jm.shape[0]) != 6:
        raise ValueError(f"J must be 6 x nq, got {Jm.shape}")
    return gv + Jm.T @ wv


def joint_torque_margins(g: Expr, J: Expr, w: Expr, tau_max: Expr) -> dict[str, Expr]:
    """Joint torque limits ``|tau_i| <= tau_max_i`` (DESIGN section 3(d)), nq each [N m].

    ``tau = g + J^T w`` as in :func:`joint_torques` (same frames and sign convention);
    ``"tau_upper"`` = tau_max - tau, ``"tau_lower"`` = tau_max + tau (>= 0 hold).
    Panda: tau_max = (87, 87, 87, 87, 12, 12, 12) N m (URDF effort limits).
    """
    tau = joint_torques(g, J, w)
    tm = _vec(tau_max, _is_ca(tau))
    return {"tau_upper": tm - tau, "tau_lower": tm + tau}
