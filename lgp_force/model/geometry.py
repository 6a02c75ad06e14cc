"""Primitive shapes shared by the scene, the collision model and playback.

Dims convention (also the plan JSON's): box = full sizes (x, y, z); cylinder =
(radius, length) along the local z axis; sphere = (radius,); capsule = (radius, length of
the segment) along local z. Metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import coal
import numpy as np


class ShapeKind(StrEnum):
    BOX = "box"
    CYLINDER = "cylinder"
    SPHERE = "sphere"
    CAPSULE = "capsule"


_NDIMS = {ShapeKind.BOX: 3, ShapeKind.CYLINDER: 2, ShapeKind.SPHERE: 1, ShapeKind.CAPSULE: 2}


@dataclass(frozen=True)
class Shape:
    """A primitive shape centred on its own frame origin."""

    kind: ShapeKind
    dims: tuple[float, ...]

    def __post_init__(self):
        kind = ShapeKind(self.kind)
        object.__setattr__(self, "kind", kind)
        dims = tuple(float(d) for d in self.dims)
        if len(dims) != _NDIMS[kind]:
            raise ValueError(f"{kind.value} needs {_NDIMS[kind]} dims, got {dims}")
        if any(d <= 0 for d in dims):
            raise ValueError(f"{kind.value} dims must be positive, got {dims}")
        object.__setattr__(self, "dims", dims)

    def to_coal(self) -> coal.CollisionGeometry:
        d = self.dims
        if self.kind is ShapeKind.BOX:
            return coal.Box(np.array(d))
        if self.kind is ShapeKind.CYLINDER:
            return coal.Cylinder(d[0], d[1])
        if self.kind is ShapeKind.SPHERE:
            return coal.Sphere(d[0])
        return coal.Capsule(d[0], d[1])

    @property
    def half_height(self) -> float:
        """Half extent along local z (for resting a shape on a surface)."""
        d = self.dims
        if self.kind is ShapeKind.BOX:
            return d[2] / 2
        if self.kind is ShapeKind.SPHERE:
            return d[0]
        if self.kind is ShapeKind.CAPSULE:
            return d[1] / 2 + d[0]
        return d[1] / 2
