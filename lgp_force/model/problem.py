"""Problem (Model side): a scene, its symbolic task, the domain's contact data, options."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from enum import Enum
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from lgp_force.model.scene import Scene
from lgp_force.model.tasks import ForcefulTask, GraspSpec, GripperSpec, HandPatch, ToolSpec


@dataclass(frozen=True)
class DomainData:
    """What the translator needs from a domain besides the scene (all physical data).

    ``task`` is the forceful task of every forceful schema unless ``tasks`` names one for
    a schema (a domain with several forceful actions: ``task_for``). ``grasp_options``:
    alternative grasps of an object by name (a symbolic object of the pick that chooses
    it, mode ``GRASP_AS``); ``grasps[obj]`` stays its grasp for every other mode."""

    gripper: GripperSpec
    patches: Mapping[str, HandPatch]
    task: ForcefulTask
    grasps: Mapping[str, GraspSpec]
    tool: ToolSpec | None
    tasks: Mapping[str, ForcefulTask] = field(default_factory=lambda: MappingProxyType({}))
    grasp_options: Mapping[str, Mapping[str, GraspSpec]] = field(
        default_factory=lambda: MappingProxyType({}))

    def task_for(self, schema: str) -> ForcefulTask:
        """The task of forceful schema ``schema`` (``tasks[schema]``, else ``task``)."""
        return self.tasks.get(schema, self.task)

    def grasp_option(self, obj: str, name: str) -> GraspSpec:
        """The grasp called ``name`` of ``obj`` (``KeyError`` naming the options)."""
        options = self.grasp_options.get(obj, {})
        if name not in options:
            raise KeyError(f"{obj} has no grasp {name!r}; options: {', '.join(options)}")
        return options[name]


@dataclass(frozen=True)
class Problem:
    """One planning problem: build it with a domain's ``problem(...)`` function."""

    domain: str
    setting: str
    scene: Scene
    symbolic_domain: object  # skeletons.Domain
    symbolic_problem: object  # skeletons.SymbolicProblem
    data: DomainData
    without: tuple[str, ...] = ()
    overrides: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    pose_seed: int = 0


# ------------------------------------------------------------------ the problem builder
#: the distractor boxes' random stream: ``default_rng([seed, CLUTTER_STREAM])`` (its own
#: stream, so an object's random start pose for a seed does not depend on the clutter)
CLUTTER_STREAM = 7


@dataclass(frozen=True)
class ProblemArgs:
    """The common arguments of every domain's ``problem(setting, *, without, overrides,
    seed, distractors)``, checked (``checked``), and the steps every domain takes with
    them: the parameters with the seeded random start pose and the overrides
    (``parameters``), the distractor boxes (``clutter``), and the ``Problem`` itself with its
    names checked (``problem``). The same checks stand behind the command line and the API
    (``lgp_force.inputs``): bad input raises ``ProblemError`` / ``ParameterError`` (both
    ``InputError``) with one line naming it.

    ``without``: the removed elements (a comma-separated string, as on the command line, or
    names); ``overrides``: parameter key -> number or distribution string; ``seed`` (>= 0)
    draws the random start poses (``numpy.random.default_rng(seed)``); ``distractors``:
    clutter boxes (>= 0, from ``default_rng([seed, CLUTTER_STREAM])``).
    """

    domain: str
    setting: str
    without: tuple[str, ...] = ()
    overrides: Mapping[str, float | str] = field(default_factory=lambda: MappingProxyType({}))
    seed: int = 0
    distractors: int = 0

    @classmethod
    def checked(cls, domain: str, setting, *, without=(), overrides=None, seed=0,
                distractors=0, settings: tuple[str, ...], removable: tuple[str, ...],
                hint: str = "") -> ProblemArgs:
        """Check the arguments: ``setting`` one of ``settings``; every element of
        ``without`` one of ``removable`` (``hint`` is appended to that message);
        ``overrides`` a mapping of keys to numbers or strings; ``seed`` and ``distractors``
        non-negative integers. Keys are checked against the parameters by ``parameters``."""
        from lgp_force import inputs
        from lgp_force.errors import InputError, ProblemError

        def as_problem_error(fn, *a):
            try:
                return fn(*a)
            except ProblemError:
                raise
            except InputError as exc:
                raise ProblemError(str(exc)) from None

        if not isinstance(setting, str) or setting not in settings:
            raise ProblemError(f"unknown setting {setting!r}; choose one of "
                               f"{', '.join(settings)}")
        names = as_problem_error(inputs.names, without, "without")
        for w in names:
            if w not in removable:
                raise ProblemError(f"unknown element to remove {w!r}; choose from "
                                   f"{', '.join(removable) or 'nothing'}{hint}")
        ov = as_problem_error(inputs.overrides, overrides, "overrides")
        seed = as_problem_error(inputs.non_negative_int, seed, "seed")
        distractors = as_problem_error(inputs.non_negative_int, distractors, "distractors")
        return cls(domain, setting, names, MappingProxyType(ov), seed, distractors)

    def rng(self):
        """The problem's random stream: ``numpy.random.default_rng(seed)``."""
        import numpy as np

        return np.random.default_rng(self.seed)

    @staticmethod
    def draw_pose(rng, ranges: Mapping[str, tuple[float, float]]) -> dict[str, float]:
        """One uniform draw per key of ``ranges`` (in its order) from ``rng``: a random
        start pose, ``{"pose.box.x": ..., ...}`` [m, rad]."""
        return {k: rng.uniform(*r) for k, r in ranges.items()}

    def check_keys(self, defaults) -> None:
        """Every override key is a parameter of ``defaults`` (``ParameterError`` naming the
        first that is not)."""
        for key in self.overrides:
            defaults.param(key)  # unknown keys fail here, naming the key

    def parameters(self, defaults, pose: Mapping[str, float] | None = None):
        """``defaults`` (a ``ParamTable``) with the random ``pose`` and then the
        overrides over it (an override of a pose key wins). Every override key is checked
        first (``check_keys``), then the values (``ParameterError`` naming the key)."""
        self.check_keys(defaults)
        return defaults.with_overrides({**(pose or {}), **self.overrides})

    def clutter(self, scene, keep_clear):
        """``scene`` with ``distractors`` boxes on its table (``lgp_force.model.clutter``), clear
        of ``keep_clear`` (discs and rects: start poses, mats, fixtures)."""
        from dataclasses import replace

        from lgp_force.model.clutter import distractor_boxes

        if not self.distractors:
            return scene
        boxes = distractor_boxes(self.distractors, seed=[self.seed, CLUTTER_STREAM],
                                 table=scene.table, keep_clear=keep_clear)
        return replace(scene, static_parts=scene.static_parts + boxes)

    def problem(self, scene, symbolic_domain, symbolic_problem, data: DomainData, *,
                overrides: Mapping[str, float | str] | None = None) -> Problem:
        """The ``Problem``, its names checked (``lgp_force.model.names.check_names``: every
        contact, grasp, frame, part and friction pair the domain's actions can use exists).
        ``overrides``: what the problem records as its overrides (default: the given
        ones)."""
        from lgp_force.model.names import check_names

        ov = self.overrides if overrides is None else overrides
        p = Problem(self.domain, self.setting, scene, symbolic_domain, symbolic_problem, data,
                    self.without, MappingProxyType(dict(ov)), self.seed)
        check_names(p)
        return p


def family_key(problem: Problem) -> str:
    """A fingerprint of everything about ``problem`` that its keyframe NLPs and statics
    relaxations depend on, except the movables' start poses (``Movable.X_W_init`` and
    the ``pose.*`` parameters): problems with equal keys differ only in those poses, so
    a keyframe NLP built with them as parameters (``translate.KeyframeTranslator(
    parametric=True)``) and every relaxation result hold for all of them
    (``planners.lgp.Planner``). Exact: floats by ``repr``, poses and arrays by their bytes;
    a SHA-256 hex digest."""
    scene = problem.scene
    movables = tuple(replace(m, X_W_init=pin.SE3.Identity()) for m in scene.movables)
    params = tuple((k, scene.params.param(k)) for k in scene.params.keys()
                   if not k.startswith("pose."))
    parts = (problem.domain, problem.setting, problem.without,
             replace(scene, movables=movables, params=None), params, problem.data)
    return hashlib.sha256(repr(_canonical(parts)).encode()).hexdigest()


def _canonical(o):
    """A nested tuple of builtins standing for ``o`` exactly (``family_key``)."""
    if isinstance(o, pin.SE3):
        return ("SE3", o.homogeneous.tobytes())
    if isinstance(o, np.ndarray):
        return ("array", o.dtype.str, o.shape, o.tobytes())
    if isinstance(o, Enum):
        return (type(o).__qualname__, o.name)
    if is_dataclass(o) and not isinstance(o, type):
        return (type(o).__qualname__,
                tuple((f.name, _canonical(getattr(o, f.name))) for f in fields(o)))
    if isinstance(o, Mapping):
        return ("map", tuple(sorted((repr(_canonical(k)), _canonical(v))
                                    for k, v in o.items())))
    if isinstance(o, set | frozenset):
        return ("set", tuple(sorted(repr(_canonical(v)) for v in o)))
    if isinstance(o, list | tuple):
        return tuple(_canonical(v) for v in o)
    if isinstance(o, float):
        return ("float", repr(o))
    if o is None or isinstance(o, bool | int | str):
        return o
    if isinstance(o, np.generic):
        return ("float", repr(float(o)))
    return (type(o).__qualname__, repr(o))
