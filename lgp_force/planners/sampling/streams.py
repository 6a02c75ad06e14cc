"""Samplers (PDDLStream streams) of the sampling planner: grasps, placements, contacts.

Each stream turns a domain's declarative description (``tasks.GraspSpec``, the hand
patches, the tool, ``scene.SurfaceRegion`` / ``scene.ObjectRegion`` / the vise) into a
random TCP target in the world W that the keyframe NLP's equality terms accept exactly
(``translate.KeyframeTranslator.grasp_geometry``, ``place_mode``, ``patch_on_face``):

* grasp (``GraspSpec``): the offset ``h`` uniform in ``h_range`` [m] and the free angle
  (TOP: yaw about z_F uniform in (-pi, pi]; SIDE: the approach direction within
  ``SIDE_SPREAD`` rad of the line from the arm's base to the object, either sign of
  x_T = +-z_F, the wrist-up sign preferred; BAR: either way round);
* patch / tool contact on the task face F: the patch (tool contact) frame's z = -z_F, its
  yaw about the face normal uniform;
* placement: the base centre uniform in the region (inset by the footprint's radius on
  a table surface; an ``ObjectRegion`` is already inset), the object upright, its yaw
  turned by a uniform angle about z_W; in a vise, the vise centre.

Frames: T the TCP (z approach, y closing), O an object's frame, F a named object frame.
Units: metres, radians. All randomness comes from the caller's ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from lgp_force.model.tasks import GraspKind, GraspSpec

#: a side grasp approaches within this angle of the base-to-object direction [rad]
SIDE_SPREAD = 0.8
#: probability of the wrist-down sign (x_T = +z_F) of a side grasp (the wrist-up one,
#: x_T = -z_F, keeps link6 above the hand rather than between the hand and the table)
SIDE_FLIP_P = 0.15
_FLIP = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))


def _rz(a: float) -> np.ndarray:
    return pin.rpy.rpyToMatrix(0.0, 0.0, a)


@dataclass(frozen=True)
class GraspSample:
    """A sampled member of a grasp family: the TCP target in W and its offset h [m]."""

    X_WT: pin.SE3
    h: float


def sample_grasp(spec: GraspSpec, X_WO: pin.SE3, X_OF: pin.SE3, base_W: np.ndarray,
                 rng: np.random.Generator) -> GraspSample:
    """A grasp of ``spec`` on an object at ``X_WO`` (``X_OF``: its grasp frame F);
    ``base_W``: the grasping arm's base position (orients side grasps)."""
    X_WF = X_WO * X_OF
    h = float(rng.uniform(*spec.h_range))
    if spec.kind is GraspKind.BAR:  # z_T = -z_F, x_T = +-x_F, TCP at X_WF (h, 0, 0)
        flip = np.pi if rng.uniform() < 0.5 else 0.0
        R = X_WF.rotation @ pin.rpy.rpyToMatrix(np.pi, 0.0, flip)
        return GraspSample(pin.SE3(R, X_WF.act(np.array([h, 0.0, 0.0]))), h)
    p = X_WF.act(np.array([0.0, 0.0, h]))
    if spec.kind is GraspKind.TOP:  # z_T = -z_F, TCP on the axis, yaw free
        R = X_WF.rotation @ pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0) @ _rz(rng.uniform(-np.pi,
                                                                                  np.pi))
        return GraspSample(pin.SE3(R, p), h)
    # SIDE: x_T = +-z_F, z_T horizontal towards the axis, the axis `depth` beyond the TCP
    d = p - base_W
    d[2] = 0.0
    d /= max(np.linalg.norm(d), 1e-9)
    ang = rng.uniform(-SIDE_SPREAD, SIDE_SPREAD)
    z_T = _rz(ang) @ d
    x_T = X_WF.rotation[:, 2] * (1.0 if rng.uniform() < SIDE_FLIP_P else -1.0)
    y_T = np.cross(z_T, x_T)
    return GraspSample(pin.SE3(np.column_stack([x_T, y_T, z_T]), p - spec.depth * z_T), h)


def sample_face_contact(X_WF: pin.SE3, X_CT: pin.SE3, rng: np.random.Generator) -> pin.SE3:
    """TCP target for a contact frame C pressed on face F (z_C = -z_F, centres coincide,
    yaw about the normal uniform); ``X_CT``: the TCP in C (a hand patch: ``X_TH^-1``; a
    tool: ``(X_TO X_OJ)^-1``)."""
    X_WC = X_WF * _FLIP * pin.SE3(_rz(rng.uniform(-np.pi, np.pi)), np.zeros(3))
    return X_WC * X_CT


def sample_placement(scene, mode_surface: str | None, vise: str | None, obj,
                     X_WO_now: pin.SE3, poses: dict[str, pin.SE3],
                     rng: np.random.Generator) -> pin.SE3 | None:
    """A resting pose of movable ``obj`` (carried now at ``X_WO_now``, upright): on table
    surface / object region ``mode_surface``, or in ``vise``. None when the surface has no
    room for the footprint (its disc of ``Footprint.radius`` inside the surface, as the
    keyframe NLP's ``in_<surface>`` term requires: e.g. a 0.035 m weight on the 0.05 m
    rack)."""
    R = _rz(rng.uniform(-np.pi, np.pi)) @ X_WO_now.rotation
    if vise is not None:
        v = scene.vise(vise)
        return pin.SE3(R, np.array([*v.bed.center_xy, v.bed.top_z]))
    region = scene.region(mode_surface)
    if region is not None:  # on a movable: in the region's frame, already inset
        X_WR = poses[region.obj] * scene.movable(region.obj).frame(region.frame)
        uv = rng.uniform(np.asarray(region.lo), np.asarray(region.hi))
        return pin.SE3(R, X_WR.act(np.array([*uv, 0.0])))
    surf = scene.surface(mode_surface)
    r = obj.footprint.radius
    lo = np.asarray(surf.center_xy) - np.asarray(surf.size_xy) / 2 + r
    hi = np.asarray(surf.center_xy) + np.asarray(surf.size_xy) / 2 - r
    if np.any(lo > hi):
        return None
    return pin.SE3(R, np.array([*rng.uniform(lo, hi), surf.top_z]))
