"""The forceful chain: contact models behind one interface, and the chain walker.

DESIGN section 3, paper sections 4-5; the equations and units are in ``docs/chain.md``.
A forceful action applies a *task wrench* (``tasks.WrenchStage``) to an object at its task
frame. Two chains must hold it:

* the **exertion chain**: the effector's contact on the object (a grasp, a hand patch, or
  a tool's patch / rigid jaw), then -- for a tool -- the hand's grasp on the tool, which
  also carries the tool's weight; the hand's wrench at its TCP loads the arm's joints;
* the **fixturing chain**: the object's balance -- task wrench, its weight, the weight of
  every body resting on it -- closed by its fixture, resolved from the object's state
  (``FixtureState``): an arm's grasp or a closed vise (with the support carrying a
  compressive normal load), or else its own footprint on its support (a patch for a round
  base, the friction-cone hull with the beam load model for a rectangular one).

Every joint is a ``Joint``: a contact model between two bodies at a frame. A model has one
interface, ``add(ws, k, label, w) -> params``: given the wrench ``w`` that body a exerts
on body b (in the joint frame's axes, about its origin) it adds its named terms to the
workspace and returns the numbers the plan records (``keyframe.chains``), so the checker
can recompute every margin. The walker is the same for the keyframe NLP (frames from the
kinematics) and the statics relaxation (nominal frames).

Friction enters only through ``Friction`` (one factory; the robust variants replace the
NLP parameters it makes by decision variables).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from lgp_force.model.params import mu_param_name
from lgp_force.model.scene import Movable
from lgp_force.nlp.kinematics import GRAVITY_W
from lgp_force.nlp.solver import NLPWorkspace
from lgp_force.physics import mechanics as mech
from lgp_force.physics.frames import Pose, in_frame, move_wrench

#: upward unit weight per kilogram [N/kg]
G_UP = -np.asarray(GRAVITY_W, float)


# ------------------------------------------------------------------------- friction
class Friction:
    """The friction coefficient of a material pair in a program.

    Nominal: the NLP parameter ``mu_<a>_<b>`` (named after its ``friction.<a>.<b>`` table
    key; ``params.mu_param_name``), set to the distribution's nominal value. With
    ``chance=True`` (the robust variants, DESIGN section 6) every pair with an uncertain
    distribution gets ONE decision variable ``needed_mu_<a>_<b>`` per program, the
    friction the plan *needs*, replacing mu in all of that pair's terms in every keyframe:
    the plan holds for every realisation mu >= m (each term is monotone in mu), with
    probability ``P(mu >= m)`` (``robust.success_probability_expr``). Fixed pairs stay
    parameters. The variables are kept in ``ws.chance_pairs``."""

    def __init__(self, ws: NLPWorkspace, params, *, chance: bool = False):
        self.ws = ws
        self.params = params
        self.chance = chance

    def key(self, a: str, b: str) -> str:
        return self.params.friction_key(a, b)

    def nominal(self, a: str, b: str) -> float:
        """The pair's nominal coefficient (a scale, whatever the program's mu is)."""
        return float(self.params.friction(a, b).nominal)

    def __call__(self, a: str, b: str) -> ca.SX:
        key = self.key(a, b)
        spec = self.params.friction(a, b)
        if not self.chance or spec is None or spec.model.value == "fixed":
            return self.ws.param(mu_param_name(key))
        if key not in self.ws.chance_pairs:
            lo = max(1e-3, 0.01 * spec.nominal)
            hi = max(spec.upper(), lo + 1e-3)
            m = self.ws.var(f"needed_{mu_param_name(key)}", 1, lo, hi,
                            min(max(spec.nominal, lo), hi), role="needed_mu")
            self.ws.chance_pairs[key] = (spec, m)
        return self.ws.chance_pairs[key][1]


# --------------------------------------------------------------------------- models
#: weight of the cost that moves a grasp's tilt split toward the pads' pressure (its
#: friction couple toward the least the tilt needs): small beside the stage's centring
TILT_SPLIT_WEIGHT = 0.02


@dataclass(frozen=True)
class GraspModel:
    """Two-pad grasp limit surface (DESIGN 3(a)); frame G: y pad normal, z approach.

    Terms (``mechanics.grasp_margins``, its derivation in ``docs/chain.md``):
    ``<label>_ellipsoid`` = (2 mu N)^2 - (f_x^2 + f_z^2) - tau_y^2/(c r)^2 [- tau_a^2/R^2]
    - sum_t (tau_t - p_t)^2/(w/2)^2 >= 0 [N^2], scaled by (2 mu N)^2, and ``<label>_tilt``
    = (2 r N)^2 - |p|^2 >= 0 [N^2 m^2]: the tilting torques tau_t about the in-plane axes
    the part is not round about are split into the pads' pressure part p (a variable per
    axis, ``tilt_<label>``, role ``friction_split``: it moves with mu like a cone hull's
    friction components) and a friction couple across the pad gap ``gap`` w [m].
    ``tilt_scale`` [N m]: the largest tilt the pressure holds, 2 r at the largest grip (the
    variables' bound and scale).
    ``couple=False``: the pressure alone holds the tilt (p = tau_t, no variables; a
    sufficient condition): a carried payload's grasp, as along its motions (``motion.paths``),
    so that a carry that holds at its keyframes holds at its waypoints' first steps too."""

    mu: object
    N: object
    r: float
    c: float
    round_axis: str | None
    R: float | None
    pair: tuple[str, str]
    gap: float = 0.0
    tilt_scale: float = 1.0
    couple: bool = True
    name: str = "grasp"

    def add(self, ws, k, label, w) -> dict:
        params = {"mu": self.mu, "N": self.N, "r": self.r, "c": self.c,
                  "round_axis": self.round_axis, "R": self.R, "gap": self.gap,
                  "pair": list(self.pair)}
        if not self.couple:
            m = mech.grasp_margins(w, self.N, mu=self.mu, r=self.r, c=self.c,
                                   round_axis=self.round_axis, part_radius=self.R)
            ws.ineq(f"{label}_ellipsoid", m["ellipsoid"], k, scale=(2 * self.mu * self.N) ** 2)
            ws.ineq(f"{label}_tilt", m["tilt"], k, scale=(2 * self.r * self.N) ** 2)
            return params
        axes = mech.tilt_axes(self.round_axis)
        # |p| <= 2 r N <= tilt_scale: bounds the tilt row implies (finite for the sampling
        # planner's QP, which an unbounded variable left to 1e20 stalled for seconds)
        name = f"tilt_{label.replace('/', '_')}"
        p = ws.var(name, len(axes), -self.tilt_scale,
                   self.tilt_scale, 0.0, scale=self.tilt_scale, role="friction_split")
        m = mech.grasp_margins(w, self.N, mu=self.mu, r=self.r, c=self.c,
                               round_axis=self.round_axis, part_radius=self.R,
                               pad_gap=self.gap, tilt=p)
        ws.ineq(f"{label}_ellipsoid", m["ellipsoid"], k, scale=(2 * self.mu * self.N) ** 2)
        ws.ineq(f"{label}_tilt", m["tilt"], k, scale=(2 * self.r * self.N) ** 2)
        # toward the split that leaves the least to friction (the checker's), so that the
        # ellipsoid's margin is the grasp's own rather than an arbitrary split's
        t = ca.vertcat(*(w[i] for i in axes))
        ws.add_cost(f"{label}/tilt_couple", (t - p) / self.tilt_scale, TILT_SPLIT_WEIGHT)
        # that split in closed form, t projected onto the disc |p| <= 2 r N: the sampling
        # planner sets the variables to it instead of searching for them
        rho, size = 2.0 * self.r * self.N, ca.norm_2(t)
        ws.cache.setdefault("tilt_split", []).append(
            (name, ca.if_else(size <= rho, t, t * rho / ca.fmax(size, 1e-12))))
        return params


@dataclass(frozen=True)
class PatchModel:
    """Circular patch pressed on a face (DESIGN 3(b)); frame C: z into b. Terms
    ``<label>_unilateral`` f_z >= 0 [N], ``_friction`` (mu f_z)^2 - (f_x^2 + f_y^2) -
    tau_z^2/(c r)^2 >= 0 [N^2], ``_cop`` (r f_z)^2 - (tau_x^2 + tau_y^2) >= 0."""

    mu: object
    r: float
    c: float
    pair: tuple[str, str]
    scale: float  # a typical normal force [N], for the unilateral term's scaling
    name: str = "patch"

    def add(self, ws, k, label, w) -> dict:
        m = mech.patch_margins(w, mu=self.mu, r=self.r, c=self.c)
        ws.ineq(f"{label}_unilateral", m["unilateral"], k, scale=self.scale)
        ws.ineq(f"{label}_friction", m["friction"], k, scale=(self.mu * w[2]) ** 2 + 1e-9)
        ws.ineq(f"{label}_cop", m["cop"], k, scale=(self.r * w[2]) ** 2 + 1e-12)
        return {"mu": self.mu, "r": self.r, "c": self.c, "pair": list(self.pair)}


@dataclass(frozen=True)
class ConeHullModel:
    """A rectangular footprint on its support: the generalised friction-cone hull at its
    corners (DESIGN 3(c), paper section 5.2, Erdmann 1994) with the simply supported beam
    load model. Frame P at the footprint's centre, z up into the body, x along its length
    L, width W.

    Corner normal forces from the beam model (``mechanics.beam_corner_forces_from_wrench``,
    from the f_z and tau_y the support must supply); each corner i has a friction disc of
    ``generators`` directions d_j, with friction components phi_ij = mu N_i lambda_ij >= 0
    [N] (decision variables, so every term is linear -- a convex program on fixed frames)::

        "<label>_hull"    (f_x, f_y, tau_z) = sum_ij phi_ij (d_j, p_i x d_j)      [eq]
        "<label>_corner"  mu N_i - sum_j phi_ij >= 0                               [N]
        "<label>_tipping" (W/2) f_z -+ tau_x >= 0 (the beam does not roll over a long
                          edge; the equal split per end carries no tau_x)         [N m]

    N_i >= 0 follows from the corner terms (phi >= 0).

    mu enters the corner rows alone, linearly, so a needed-friction variable (robust
    planning) multiplies no other variable: with mu on the hull rows instead (mu phi), the
    product kept the hull's equality rows 1e-5..1e-3 off for 100 IPOPT iterations on the
    nut's P >= 0.95 keyframes (its scaling m -> c m, phi -> phi / c left free).
    ``mu_scale`` (the pair's nominal mu) scales phi and divides the corner rows, so that
    at the nominal mu the scaled program is the one with mu on the hull rows (measured on
    the one-arm nut without it: phase 1 stopped elsewhere, and two of eight nominal
    plans needed a phase-2 solve their approach poses had not, 0.5 -> 0.8 s)."""

    mu: object
    corners: np.ndarray
    length: float
    width: float
    pair: tuple[str, str]
    scale: float  # a typical normal force [N]
    generators: int = 8
    mu_scale: float = 1.0  # a typical mu (the pair's nominal): phi's scale
    name: str = "cone_hull"

    def add(self, ws, k, label, w) -> dict:
        n, m = len(self.corners), self.generators
        phi_scale = self.mu_scale * self.scale / n
        phi = ws.var(f"phi_{label.replace('/', '_')}", n * m, 0.0, np.inf, phi_scale / m,
                     scale=phi_scale, role="friction_split")
        N = mech.beam_corner_forces_from_wrench(self.length, w[2], w[4])
        # phi_ij = mu N_i lambda_ij: the hull of mechanics.cone_hull_residuals with mu N_i = 1
        eq, _ = mech.cone_hull_residuals(ca.DM(self.corners), ca.DM.ones(n), ca.DM(1.0), phi,
                                         ca.vertcat(w[0], w[1]), w[5], generators=m)
        ws.eq(f"{label}_hull", eq, k, scale=self.scale * ca.DM([1.0, 1.0, self.length]))
        used = ca.vertcat(*(ca.sum1(phi[i * m:(i + 1) * m]) for i in range(n)))
        ws.ineq(f"{label}_corner", (self.mu * N - used) / self.mu_scale, k,
                scale=self.scale / n)
        half_w = 0.5 * self.width
        ws.ineq(f"{label}_tipping", ca.vertcat(half_w * w[2] - w[3], half_w * w[2] + w[3]), k,
                scale=half_w * self.scale)
        return {"mu": self.mu, "pair": list(self.pair), "corners": self.corners.tolist(),
                "normal_forces": N, "generators": m, "load_model": "simply_supported_beam",
                "length": self.length, "width": self.width}


@dataclass(frozen=True)
class SupportModel:
    """A surface (or a body resting on b) pressing along z of the joint frame: only a
    compressive normal force, f_z >= 0 (a bounded variable, or a known weight)."""

    name: str = "support"

    def add(self, ws, k, label, w) -> dict:
        return {}


@dataclass(frozen=True)
class RigidModel:
    """A kinematic pair (a spanner's jaw on a hex): it transmits any wrench; no limit.
    ``pair``: the materials, for the record."""

    pair: tuple[str, str]
    name: str = "rigid"

    def add(self, ws, k, label, w) -> dict:
        return {"pair": list(self.pair)}


@dataclass(frozen=True)
class Joint:
    """One joint of a chain: ``between[0]`` exerts a wrench on ``between[1]`` through
    ``model`` at frame ``X_W``; ``label`` names its terms, ``what`` describes it in
    messages (e.g. "table friction")."""

    model: object
    between: tuple[str, str]
    X_W: Pose
    label: str
    what: str


@dataclass(frozen=True)
class ChainLink:
    """One joint as recorded for the plan JSON (``keyframe.chains``): ``a`` exerts ``w``
    on ``b``, in the axes of ``X_W`` and about its origin; ``params`` its model's numbers
    (SX or float)."""

    chain: str  # "exertion" | "fixturing"
    model: str
    between: tuple[str, str]
    X_W: Pose
    w: ca.SX
    params: dict


@dataclass(frozen=True)
class Body:
    """A body whose balance a chain closes: mass [kg], centre of mass in W (SX)."""

    name: str
    mass: float
    com_W: object


@dataclass
class ChainRecord:
    """What the walker wrote: every link and the bodies it balances."""

    links: list[ChainLink] = field(default_factory=list)
    bodies: list[Body] = field(default_factory=list)
    what: dict[str, str] = field(default_factory=dict)  # term label -> description
    chain_of: dict[str, str] = field(default_factory=dict)  # term label -> its chain


def weight(body: Body) -> ca.SX:
    """Gravity on ``body``: (0, 0, -m g, 0, 0, 0) about its centre of mass [N]."""
    return ca.vertcat(ca.DM(-body.mass * G_UP), ca.DM.zeros(3))


def hold(ws, k, joint: Joint, w_W, p_W, rec: ChainRecord, chain: str) -> ca.SX:
    """Joint ``joint`` transmits the wrench ``w_W`` (world axes, about ``p_W``) from
    ``between[0]`` to ``between[1]``: its model's terms are added and the link recorded.
    Returns the wrench in the joint frame."""
    w_J = in_frame(move_wrench(w_W, p_W, joint.X_W[0]), joint.X_W)
    with ws.statics():
        params = joint.model.add(ws, k, joint.label, w_J)
    rec.links.append(ChainLink(chain, joint.model.name, joint.between, joint.X_W, w_J, params))
    rec.what[joint.label] = joint.what
    rec.chain_of[joint.label] = chain
    return w_J


# ------------------------------------------------------------------------ the stage
def stage_wrench(ws: NLPWorkspace, k: int, stage, *, scale=1.0) -> tuple[ca.SX, dict]:
    """The stage's wrench in the task frame's axes, ``w_F = scale w0 + sum_i F_i b_i``,
    with a variable ``<param>_k<k>`` (role "stage") per parameter within its bounds.
    ``scale``: 1 in the keyframe NLP; the statics relaxation makes it a variable to
    maximise. Returns ``(w_F, {param: SX})``."""
    w = scale * ca.DM(stage.w0)
    forces = {}
    for name, b, (lo, hi) in zip(stage.params, stage.basis, stage.bounds, strict=True):
        mid = 0.5 * (lo + hi)
        F = ws.var(f"{name}_k{k}", 1, lo, hi, mid, scale=max(abs(lo), abs(hi), 1.0),
                   role="stage")
        ws.add_cost(f"k{k}/{name}_mid", (F - mid) / max(hi - lo, 1.0), 0.01)
        w = w + F * ca.DM(b)
        forces[name] = F
    return w, forces


# ------------------------------------------------------------------------ the chains
def exertion_chain(ws, k, *, w_task_W, p_task, contact: Joint, X_WT: Pose,
                   tool: Body | None, tool_grasp: Joint | None, rec: ChainRecord) -> ca.SX:
    """The effector's contact delivers the task wrench to the object; through a tool, the
    hand's grasp on it carries the task wrench plus the tool's weight. Returns the wrench
    the hand exerts at its TCP (world axes, about p_T) -- what loads the arm's joints."""
    hold(ws, k, contact, w_task_W, p_task, rec, "exertion")
    pT = X_WT[0]
    w_hand = move_wrench(w_task_W, p_task, pT)
    if tool is None:
        return w_hand
    w_hand = w_hand - move_wrench(weight(tool), tool.com_W, pT)
    hold(ws, k, tool_grasp, w_hand, pT, rec, "exertion")
    rec.bodies.append(tool)
    return w_hand


def fixturing_chain(ws, k, *, obj: Body, w_task_W, p_task, loads: list[tuple[Body, Joint]],
                    supports: list[tuple[Joint, object]], closing: Joint,
                    rec: ChainRecord) -> ca.SX:
    """The object's balance: the task wrench, its weight, each resting body's weight
    (a ``support`` link from that body, which is balanced too) and each support's normal
    force ``N`` (along z of its frame) -- the closing joint supplies the rest. Returns the
    closing joint's wrench in world axes about its origin (a holding hand's TCP wrench)."""
    p = obj.com_W
    w_ext = move_wrench(w_task_W, p_task, p) + weight(obj)
    rec.bodies.append(obj)
    for body, joint in loads:
        w_b = move_wrench(weight(body), body.com_W, p)
        hold(ws, k, joint, w_b, p, rec, "fixturing")
        rec.bodies.append(body)
        w_ext = w_ext + w_b
    for joint, N in supports:
        pJ, RJ = joint.X_W
        w_s = ca.vertcat(RJ @ ca.vertcat(0, 0, N), ca.DM.zeros(3))
        rec.links.append(ChainLink("fixturing", joint.model.name, joint.between, joint.X_W,
                                   ca.vertcat(0, 0, N, 0, 0, 0), {}))
        w_ext = w_ext + move_wrench(w_s, pJ, p)
    w_fix = -w_ext
    hold(ws, k, closing, w_fix, p, rec, "fixturing")
    return move_wrench(w_fix, p, closing.X_W[0])


# ------------------------------------------------------------------- the fixture
@dataclass(frozen=True)
class FixtureState:
    """How an object is fixtured while a wrench acts on it, from its state: grasped by
    an arm (``held_by``), clamped in a closed vise (``vise``), or neither -- then its own
    footprint on ``support`` holds it, pressed down by the bodies resting on it
    (``loads``). ``label`` is the plan's fixture string."""

    support: str
    held_by: str | None = None
    vise: str | None = None
    loads: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        if self.held_by is not None:
            return "second_arm"
        if self.vise is not None:
            return "vise"
        if self.loads:
            return "weight:" + "+".join(self.loads)
        return f"surface:{self.support}"

    def names(self, fixture: str) -> bool:
        """Does a skeleton's fixture argument name what this state says holds the object?
        (A skeleton naming another one -- the table under a held bottle -- duplicates the
        skeleton that names the real fixture.)"""
        if self.held_by is not None:
            return fixture == self.held_by
        if self.vise is not None:
            return fixture == self.vise
        if self.loads:
            return fixture in self.loads
        return fixture == self.support


def support_body(scene, state: FixtureState) -> str:
    """The body that carries a held or clamped object's normal load, on whose surface the
    object's base frame lies: the surface it stands on, or in a vise the vise's bed when
    that is a body of the scene (the cutting vise's column ``vise_bed``), else the table
    between the jaws (the bottle's vise is mounted on the table top). Never the vise
    itself: its jaws only clamp."""
    if state.vise is None:
        return state.support
    bed = scene.vise(state.vise).bed.name
    return bed if any(p.name == bed for p in scene.world_parts()) else scene.table.name


def grasp_joint(fr: Friction, gripper, spec, holder: str, obj: str, X_WG: Pose, N, label: str,
                *, material: str | None = None, what: str = "", jaws: bool = False) -> Joint:
    """A two-pad grasp on ``spec``'s part by ``holder`` (pads of ``material``, default the
    gripper's; a vise passes its jaws' material and ``jaws=True``) with grip ``N`` per pad.
    The pads' gap: the hand's opening on the part (``GraspSpec.width``); a vise's jaws
    close on its full width, ``2 round_radius``."""
    mat = material or gripper.pad_material
    gap = 2.0 * spec.round_radius if jaws else spec.width
    n_max = N if isinstance(N, float | int) else gripper.grip_max
    model = GraspModel(fr(mat, spec.material), N, gripper.pad_radius, gripper.c_disc,
                       spec.round_axis, spec.round_radius if spec.round_axis else None,
                       (mat, spec.material), gap, 2.0 * gripper.pad_radius * float(n_max))
    return Joint(model, (holder, obj), X_WG, label, what or f"{holder}'s grasp on {obj}")


def footprint_joint(fr: Friction, scene, obj: Movable, support: str, X_WO: Pose, label: str,
                    *, c: float, scale: float) -> Joint:
    """``obj``'s base on ``support``: a patch (round base) or the cone hull (rect)."""
    mat = scene.support_material(support)
    mu = fr(obj.base_material, mat)
    pair = (obj.base_material, mat)
    fp = obj.footprint
    if fp.kind == "disc":
        model = PatchModel(mu, fp.radius, c, pair, scale)
    else:
        model = ConeHullModel(mu, fp.corners(), fp.dims[0], fp.dims[1], pair, scale,
                              mu_scale=fr.nominal(obj.base_material, mat))
    return Joint(model, (support, obj.name), X_WO, label, f"{support} friction")


def fixture_joints(fr: Friction, problem, state: FixtureState, obj: Movable, *, X_WO: Pose,
                   X_WT_holder: Pose | None, grip_holder, N_support, name: str, scale: float
                   ) -> tuple[list, Joint]:
    """The fixture's joints for ``state``: ``(supports, closing)``. Held by an arm or
    clamped in a vise, the support carries a compressive normal load ``N_support`` at O
    and the grasp closes the chain; else the footprint closes it alone."""
    scene, data = problem.scene, problem.data
    if state.held_by is None and state.vise is None:
        return [], footprint_joint(fr, scene, obj, state.support, X_WO, f"{name}/{state.support}",
                                   c=data.gripper.c_disc, scale=scale)
    below = support_body(scene, state)
    supports = [(Joint(SupportModel(), (below, obj.name), X_WO, f"{name}/{below}_support",
                       f"{below}'s support"), N_support)]
    spec = data.grasps[obj.name]
    if state.held_by is not None:
        closing = grasp_joint(fr, data.gripper, spec, state.held_by, obj.name, X_WT_holder,
                              grip_holder, f"{name}/{state.held_by}_hold",
                              what=f"{state.held_by}'s hold on {obj.name}")
    else:
        vise = scene.vise(state.vise)
        closing = grasp_joint(fr, data.gripper, spec, vise.name, obj.name, X_WT_holder,
                              vise.jaw_force, f"{name}/{vise.name}", material=vise.jaw_material,
                              what=f"{vise.name}'s jaws", jaws=True)
    return supports, closing


def exertion_joint(fr: Friction, problem, contact: str, robot: str, obj: str, frames: dict,
                   grip, name: str, *, task=None) -> Joint:
    """The effector's contact on ``task`` (default ``DomainData.task``): ``"grasp"`` (pads
    on the task's grasp part, frame ``T``), a hand patch (frame ``H``) or ``"tool"`` (the
    tool's contact frame ``J``: a patch or a rigid jaw; ``task.tool_contact`` overrides
    the tool's own kind)."""
    data = problem.data
    task = task or data.task
    gr = data.gripper
    scale = max(max((abs(b) for bd in task.stage.bounds for b in bd), default=1.0), 1.0)
    if contact == "grasp":
        return grasp_joint(fr, gr, task.grasp, robot, obj, frames["T"], grip, f"{name}/grasp",
                           what="the grasp on the " + task.grasp.part.split("/")[-1])
    if contact in data.patches:
        patch = data.patches[contact]
        model = PatchModel(fr(patch.material, task.face_material),
                           min(patch.radius, task.face_radius), gr.c_disc,
                           (patch.material, task.face_material), scale)
        return Joint(model, (robot, obj), frames["H"], f"{name}/{contact}", f"the {contact}")
    if contact == "tool":
        tool = data.tool
        pair = (tool.material, task.face_material)
        if (task.tool_contact or tool.contact) == "rigid":
            return Joint(RigidModel(pair), (tool.name, obj), frames["J"], f"{name}/{tool.name}",
                         f"the {tool.name}")
        model = PatchModel(fr(*pair), min(tool.radius, task.face_radius), gr.c_disc, pair, scale)
        return Joint(model, (tool.name, obj), frames["J"], f"{name}/tool_tip",
                     f"the {tool.name}'s tip")
    raise ValueError(f"unknown contact {contact!r}; the domain offers grasp, tool and "
                     f"{', '.join(data.patches)}")
