"""Problem (Model side): a scene, its symbolic task, the domain's contact data, options."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from lgp_force.scene import Scene
from lgp_force.tasks import ForcefulTask, GraspSpec, GripperSpec, HandPatch, ToolSpec


@dataclass(frozen=True)
class DomainData:
    """What the translator needs from a domain besides the scene (all physical data)."""

    gripper: GripperSpec
    patches: Mapping[str, HandPatch]
    task: ForcefulTask
    grasps: Mapping[str, GraspSpec]
    tool: ToolSpec | None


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
