"""Problem (Model side): a scene, its symbolic task, the domain's contact data, options."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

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
