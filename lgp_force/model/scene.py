"""Scene description (immutable): robots, table, surface regions, vises, movable objects.

Frames: W is the world (table top at z = 0, z up). A movable object's frame O sits at the
centre of its base, z along its axis; its parts and named frames are given in O. A
surface region is an axis-aligned rectangle on the table top with a material. A vise is
a table-mounted two-jaw gripper whose grasp frame G_v follows the grasp convention of
DESIGN 3(a): y = jaw closing direction, z = approach. Units: m, kg, N, rad.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from lgp_force.model.geometry import Shape
from lgp_force.model.params import ParamTable


@dataclass(frozen=True)
class Part:
    """A rigid primitive of an object (or fixture) at ``X_OP`` in the owner's frame."""

    name: str
    shape: Shape
    X_OP: pin.SE3
    material: str


@dataclass(frozen=True)
class SurfaceRegion:
    """Rectangle on the table (``center_xy``, full ``size_xy``) with top at ``top_z``."""

    name: str
    material: str
    center_xy: tuple[float, float]
    size_xy: tuple[float, float]
    top_z: float
    thickness: float

    def part(self) -> Part:
        X = pin.SE3(np.eye(3), np.array([*self.center_xy, self.top_z - self.thickness / 2]))
        shape = Shape("box", (*self.size_xy, self.thickness))
        return Part(self.name, shape, X, self.material)


@dataclass(frozen=True)
class Footprint:
    """An object's base on its support, centred at O in O's x-y plane (z up, into the
    object). ``"disc"``: ``dims = (radius,)`` -- a round base, a patch contact (DESIGN
    3(b)); ``"rect"``: ``dims = (length along x_O, width along y_O)`` -- a polygonal base
    whose corners carry point contacts, the friction-cone hull with the simply supported
    beam load model (DESIGN 3(c), paper section 5.2). Metres."""

    kind: str
    dims: tuple[float, ...]

    def __post_init__(self) -> None:
        n = {"disc": 1, "rect": 2}.get(self.kind)
        if n is None or len(self.dims) != n or min(self.dims) <= 0:
            raise ValueError(f"footprint {self.kind!r} with dims {self.dims!r}: expected "
                             "('disc', (radius,)) or ('rect', (length, width)), positive")

    @property
    def radius(self) -> float:
        """Radius of the smallest disc about O that holds the footprint [m]."""
        if self.kind == "disc":
            return float(self.dims[0])
        return 0.5 * float(np.hypot(*self.dims))

    def corners(self) -> np.ndarray:
        """A rect's corners (4 x 2, in O): the two at x = -L/2 first (beam end 0), then
        the two at x = +L/2 (end L), each end -y before +y."""
        L, W = self.dims
        return np.array([[-L / 2, -W / 2], [-L / 2, W / 2], [L / 2, -W / 2], [L / 2, W / 2]])


@dataclass(frozen=True)
class Movable:
    """A movable rigid object: parts, mass [kg], centre of mass ``com_O`` [m], frames,
    its base (``footprint``, of ``base_material``) on the support it starts on."""

    name: str
    parts: tuple[Part, ...]
    mass: float
    com_O: tuple[float, float, float]
    base_material: str
    footprint: Footprint
    frames: Mapping[str, pin.SE3]
    X_W_init: pin.SE3
    support: str  # surface (or vise) the object initially rests on
    rests_also: tuple[str, ...] = ()  # other world bodies it initially stands on

    def frame(self, name: str) -> pin.SE3:
        if name not in self.frames:
            raise KeyError(f"object {self.name!r} has no frame {name!r}")
        return self.frames[name]


@dataclass(frozen=True)
class ObjectRegion:
    """A place ON a movable where other objects may be put down (weights on a beam).

    ``frame``: a named frame of ``obj`` with z out of its top face; a placed object's base
    centre lies on that face (frame z = 0) with its frame x-y coordinates in ``[lo, hi]``
    (already inset for what is placed there) [m]."""

    name: str
    obj: str
    frame: str
    lo: tuple[float, float]
    hi: tuple[float, float]
    material: str


@dataclass(frozen=True)
class Vise:
    """A table-mounted two-jaw vise: grasp frame ``X_WG``, jaw force [N] (fixed), jaws.

    The jaws stand open (``open_parts``: ``vise.open_width`` apart) until ``close_vise``,
    closed on the object (``closed_parts``) after it, open again after ``open_vise``.
    """

    name: str
    X_WG: pin.SE3
    jaw_force: float
    jaw_material: str
    closed_parts: tuple[Part, ...]
    open_parts: tuple[Part, ...]
    bed: SurfaceRegion

    def jaws(self, closed: bool) -> tuple[Part, ...]:
        return self.closed_parts if closed else self.open_parts


@dataclass(frozen=True)
class RobotSpec:
    """An arm at ``X_W_base``, bolted to the static part named ``pedestal`` (its link0 and
    link1 may touch that part, nothing else)."""

    name: str
    X_W_base: pin.SE3
    pedestal: str | None = None


@dataclass(frozen=True)
class Scene:
    """Everything physical of one problem instance (no per-solve state)."""

    robots: tuple[RobotSpec, ...]
    table: SurfaceRegion
    surfaces: tuple[SurfaceRegion, ...]  # table first, then mats
    vises: tuple[Vise, ...]
    movables: tuple[Movable, ...]
    params: ParamTable
    static_parts: tuple[Part, ...] = field(default=())  # extra world-fixed obstacles
    regions: tuple[ObjectRegion, ...] = field(default=())  # places on movables

    def region(self, name: str) -> ObjectRegion | None:
        """The place on a movable called ``name`` (None if ``name`` is not one)."""
        for r in self.regions:
            if r.name == name:
                return r
        return None

    def robot(self, name: str) -> RobotSpec:
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(f"unknown robot {name!r}; scene has {[r.name for r in self.robots]}")

    def movable(self, name: str) -> Movable:
        for m in self.movables:
            if m.name == name:
                return m
        raise KeyError(f"unknown object {name!r}; scene has {[m.name for m in self.movables]}")

    def surface(self, name: str) -> SurfaceRegion:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise KeyError(f"unknown surface {name!r}; scene has {[s.name for s in self.surfaces]}")

    def support_material(self, support: str) -> str:
        """Material of what an object rests on: a surface region, a place on a movable, or
        the table under a vise's bed."""
        region = self.region(support)
        if region is not None:
            return region.material
        for s in self.surfaces:
            if s.name == support:
                return s.material
        return self.table.material

    def vise(self, name: str) -> Vise:
        for v in self.vises:
            if v.name == name:
                return v
        raise KeyError(f"unknown vise {name!r}")

    def world_parts(self, closed_vises: frozenset[str] = frozenset()) -> tuple[Part, ...]:
        """World-fixed bodies (every one a collision body): table, mats, vise jaws (closed
        for the vises in ``closed_vises``, else open), pedestals and other static obstacles."""
        parts = [s.part() for s in self.surfaces]
        for v in self.vises:
            parts.extend(v.jaws(v.name in closed_vises))
        return tuple(parts) + self.static_parts
