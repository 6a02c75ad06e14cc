"""The shared work cell: two Pandas on steel pedestals at one table (every shipped domain).

Frames and units (m, rad): the world W has the table top at z = 0, x pointing away from
the robots. The arms stand at ``ROBOT_BASES`` (``left`` at y = +0.30, ``right`` at y =
-0.30), facing +x, each bolted to a 0.24 x 0.24 x 0.70 m steel pedestal whose top is
level with the table top (its link0 and link1 may touch it). The table (material
``table``) is the region x in [0.2, 0.9], y in [-0.6, 0.6], 0.04 m thick.

A domain builds its scene from these (``table()``, ``robot_specs(robots)``,
``pedestals(robots)``) and adds its own surfaces, fixtures and objects.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from lgp_force.model.geometry import Shape
from lgp_force.model.scene import Part, RobotSpec, SurfaceRegion

#: the arms' base positions (x, y) in W [m]
ROBOT_BASES = {"left": (0.0, 0.30), "right": (0.0, -0.30)}
#: the table region: centre (x, y) and full size (x, y) [m]
TABLE_SIZE = ((0.55, 0.0), (0.7, 1.2))
#: table thickness [m] (its top at z = 0)
TABLE_THICKNESS = 0.04
#: each arm's pedestal: full size (x, y, z) [m], top at z = 0
PEDESTAL_SIZE = (0.24, 0.24, 0.70)
#: material of the pedestals
PEDESTAL_MATERIAL = "steel"


def _at(x: float, y: float, z: float) -> pin.SE3:
    return pin.SE3(np.eye(3), np.array([x, y, z], dtype=float))


def table() -> SurfaceRegion:
    """The table (``table``, material ``table``), top at z = 0."""
    return SurfaceRegion("table", "table", *TABLE_SIZE, top_z=0.0, thickness=TABLE_THICKNESS)


def robot_specs(robots: tuple[str, ...]) -> tuple[RobotSpec, ...]:
    """The arms named in ``robots`` (a subset of ``ROBOT_BASES``) at their bases, each
    bolted to its pedestal ``pedestal_<name>``."""
    unknown = [r for r in robots if r not in ROBOT_BASES]
    if unknown:
        raise ValueError(f"unknown arm {unknown[0]!r}; the work cell has {', '.join(ROBOT_BASES)}")
    return tuple(RobotSpec(r, _at(*ROBOT_BASES[r], 0.0), f"pedestal_{r}") for r in robots)


def pedestals(robots: tuple[str, ...]) -> tuple[Part, ...]:
    """The steel pedestals (``pedestal_<name>``) the arms in ``robots`` stand on."""
    return tuple(Part(f"pedestal_{r}", Shape("box", PEDESTAL_SIZE),
                      _at(*ROBOT_BASES[r], -PEDESTAL_SIZE[2] / 2), PEDESTAL_MATERIAL)
                 for r in robots)


__all__ = ["PEDESTAL_SIZE", "ROBOT_BASES", "TABLE_SIZE", "pedestals", "robot_specs", "table"]
