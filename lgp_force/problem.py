"""Problem (Model side): a scene, its symbolic task, the domain's contact data, options."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from enum import Enum
from types import MappingProxyType

import numpy as np
import pinocchio as pin

from lgp_force.scene import Scene
from lgp_force.tasks import ForcefulTask, GraspSpec, GripperSpec, HandPatch, ToolSpec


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


def family_key(problem: Problem) -> str:
    """A fingerprint of everything about ``problem`` that its keyframe NLPs and statics
    relaxations depend on, except the movables' start poses (``Movable.X_W_init`` and
    the ``pose.*`` parameters): problems with equal keys differ only in those poses, so
    a keyframe NLP built with them as parameters (``translate.KeyframeTranslator(
    parametric=True)``) and every relaxation result hold for all of them
    (``planner.Planner``). Exact: floats by ``repr``, poses and arrays by their bytes;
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
