"""What both planners share: the solve's context, the forceful actions' fixtures and
their statics relaxation, and the skeleton filters (imported by name by
``lgp_force.planners.lgp`` and ``lgp_force.planners.sampling``)."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from lgp_force import inputs
from lgp_force.errors import InputError
from lgp_force.model.problem import Problem
from lgp_force.model.robot import load_panda
from lgp_force.nlp.kinematics import SymbolicKinematics
from lgp_force.nlp.solver import NLPWorkspace
from lgp_force.physics.chain import FixtureState
from lgp_force.physics.relaxation import (
    check_action,
)
from lgp_force.translate.translator import Chance
from skeletons import ModeKind, simulate

FEAS_TOL = 1e-5  # normalised margin tolerance for "holds"


@dataclass
class Family:
    """What the solves of one problem family share (``Planner``; ``problem.family_key``:
    problems that differ only in the movables' start poses, with one robust setting):
    relaxation results, success bounds, the IK seeds' solves and the keyframe templates.
    Per family, not per problem: none of them depends on a start pose (the relaxation
    works on object-relative frames; an IK memo entry is keyed by its target)."""

    relax: dict = field(default_factory=dict)
    bounds: dict = field(default_factory=dict)  # forceful action -> ``SuccessBound``
    #: the IK seeds' solves (``best_ik(memo=)``): a restart's draws repeat many (measured
    #: on the two-arm cutting board: 24 of 62)
    ik: dict = field(default_factory=dict)
    #: actions whose exertion chain alone is infeasible, for every fixture
    #: (``check_action(exertion=)``)
    exertion: dict = field(default_factory=dict)
    #: the loads' places clear of the tool (``check_action(places=)``)
    places: dict = field(default_factory=dict)
    #: skeleton -> its ``KeyframeTemplate``
    templates: dict = field(default_factory=dict)


@dataclass
class Context:
    """One solve's view (Data side): the problem, the robots and their kinematics, and the
    caches of its family (``Family``, shared by a ``Planner``'s solves)."""

    problem: object
    robots: dict
    kin: dict
    progress: object
    chance: Chance | None = None  # robust planning (``translate.Chance``)
    family: Family = field(default_factory=Family)

    @property
    def relax(self) -> dict:
        return self.family.relax

    @property
    def bounds(self) -> dict:
        return self.family.bounds

    @property
    def ik(self) -> dict:
        return self.family.ik

    @property
    def exertion(self) -> dict:
        return self.family.exertion

    @property
    def places(self) -> dict:
        return self.family.places


def make_context(problem, progress, chance=None) -> Context:
    """A context of its own (no ``Planner``): robots and kinematics built for it."""
    robots = {r.name: load_panda(r.name, r.X_W_base) for r in problem.scene.robots}
    kin = {n: SymbolicKinematics(m) for n, m in robots.items()}
    return Context(problem, robots, kin, progress, chance)


def say(ctx, msg):
    if ctx.progress:
        print(msg, file=sys.stderr, flush=True)


def action_str(a) -> str:
    return f"{a.schema_name}({', '.join(a.args)})"


def forceful_contact(a):
    for m in a.modes:
        if m.kind is ModeKind.EXERT_WRENCH:
            return m.arg("contact"), m.arg("fixture")
        if m.kind is ModeKind.TOOL_WRENCH:
            return "tool", m.arg("fixture")
    return None


def fixture_of(problem, skeleton, i: int) -> FixtureState:
    """The fixture of action ``i``'s object from the skeleton's modes alone (the same
    resolution the translator makes from the object's state, ``chain.FixtureState``): held
    by an arm that took hold of it, clamped in a vise closed on it, else its own footprint
    on what it stands on; bodies put down on it earlier (and not picked up again) press
    on it whatever the fixture."""
    scene = problem.scene
    obj = problem.data.task_for(skeleton[i].schema_name).obj
    support, held, vise = scene.movable(obj).support, None, None
    loads: list[str] = []
    for a in skeleton[:i]:
        for m in a.modes:
            o = m.arg("obj")
            region = scene.region(m.arg("surface")) if m.kind is ModeKind.PLACE_ON else None
            if region is not None and region.obj == obj:
                loads.append(o)
            elif m.kind in (ModeKind.GRASP, ModeKind.GRASP_AS) and o in loads:
                loads.remove(o)
            if o != obj:
                continue
            if m.kind is ModeKind.HOLD:
                held = m.arg("arm")
            elif m.kind is ModeKind.PLACE_ON:
                support = m.arg("surface")
            elif m.kind is ModeKind.PLACE_IN_VISE:
                support = scene.table.name
            elif m.kind is ModeKind.CLOSE_VISE:
                vise = m.arg("vise")
            elif m.kind is ModeKind.OPEN_VISE:
                vise = None
    return FixtureState(support, held, vise, tuple(sorted(loads)))


def x_slices(ws: NLPWorkspace) -> dict[str, slice]:
    slices, i = {}, 0
    for name, v in zip(ws.x_names, ws.x, strict=True):
        slices[name] = slice(i, i + v.numel())
        i += v.numel()
    return slices


def is_minimal(problem, skeleton) -> bool:
    """False when dropping one action still reaches the goal symbolically (the action is
    idle in the strategy, e.g. a hold that is not the fixture). ``enumerate_strategies``
    lists only minimal strategies; ``solve`` tries every skeleton."""
    goal = set(problem.symbolic_problem.goal)
    for i in range(len(skeleton)):
        sub = tuple(skeleton[:i]) + tuple(skeleton[i + 1:])
        try:
            states = simulate(problem.symbolic_domain, problem.symbolic_problem, sub)
        except ValueError:
            continue
        if goal <= set(states[-1]):
            return False
    return True


def tool_grasp_of(problem, skeleton, i: int):
    """The grasp the tool is carried with at action ``i``: the one a ``GRASP_AS`` pick
    named last before it (None: ``ToolSpec.grasp``)."""
    tool = problem.data.tool
    spec = None
    for a in skeleton[:i]:
        for m in a.modes:
            if tool is not None and m.arg("obj") == tool.name and m.kind in (
                    ModeKind.GRASP, ModeKind.GRASP_AS):
                spec = problem.data.grasp_option(tool.name, m.arg("grasp")) \
                    if m.kind is ModeKind.GRASP_AS else None
    return spec


def relax_action(ctx, contact: str, state: FixtureState, schema: str | None = None,
           tool_grasp=None):
    task = ctx.problem.data.task_for(schema) if schema else ctx.problem.data.task
    key = (contact, state, task, tool_grasp)
    if key not in ctx.relax:
        success = None if ctx.chance is None else (
            ctx.chance.min_success if ctx.chance.min_success is not None else 1e-9)
        ctx.relax[key] = check_action(ctx.problem, contact, state, task=task,
                                      tool_grasp=tool_grasp, success=success,
                                      exertion=ctx.exertion, places=ctx.places)
    return ctx.relax[key]


@dataclass
class KeyframeSolution:
    ok: bool
    x: np.ndarray
    p: np.ndarray
    nlp: object
    records: list
    margins: list
    reason: str
    build_s: float
    solve_s: float
    nlps: int
    compile_s: float = 0.0  # longest solver construction seen (estimates the motion NLP's)
    phase1: object = None  # _Phase1 of a two-phase solution (band verification reuses it)


def planning_arguments(problem, *, seed, time_limit_s, max_depth, progress,
                       min_success=None, robust=False, planner="lgp", planners=("lgp",),
                       limit=None) -> None:
    """The arguments of ``lgp_force.solve`` / ``enumerate_strategies`` (the command line's
    ``--seed``, ``--time-limit``, ``--max-depth``, ``--min-success``, ``--robust``,
    ``--planner``, ``--limit`` are the same checks): a ``Problem`` (its names checked,
    ``lgp_force.model.names``), a seed >= 0, a finite time limit >= 0 s, a depth >= 1, booleans,
    ``min_success`` None or in (0, 1) and not with ``robust``, a known planner."""
    from lgp_force.model.names import check_names

    if not isinstance(problem, Problem):
        given = repr(problem) if isinstance(problem, str) else f"a {type(problem).__name__}"
        raise InputError(f"problem={given} is not a Problem (build one with a domain's "
                         "problem(...) or lgp_force.make_problem)")
    inputs.non_negative_int(seed, "seed")
    inputs.time_limit(time_limit_s, "time_limit_s", zero=True)
    inputs.at_least_one(max_depth, "max_depth")
    if limit is not None:
        inputs.at_least_one(limit, "limit")
    inputs.flag(progress, "progress")
    inputs.flag(robust, "robust")
    if min_success is not None:
        inputs.probability(min_success, "min_success")
        if robust:
            raise InputError("min_success and robust exclude each other: choose one")
    inputs.choice(planner, "planner", planners)
    if planner == "sampling" and robust:
        raise InputError("robust=True is the LGP planner's; the sampling planner takes "
                         "SamplingOptions(min_success=...)")
    check_names(problem)
