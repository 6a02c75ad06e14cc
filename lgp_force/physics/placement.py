"""Where a load can stand on its fixture clear of the tool at its contact: a sound outer
box of the load's place for the statics relaxation (``relaxation.py``).

The relaxation lets a load (a weight on the nut's beam) stand anywhere in its place
(``scene.ObjectRegion``: position ``(u, v)`` in the region frame R of the fixture
object O, upright). The keyframe NLP also keeps the load ``COLLISION_MARGIN`` clear of
the tool in hand at the contact keyframe, and the tool's pose there is fixed by the
contact up to the free angle theta about the task axis (``translate.patch_on_face``: the
tool's joint frame J on the task face F, z_J = -z_F):

    X_OT(theta) = X_OF  flip  Rz(theta)  X_TJ^-1           (O: the fixture object)
    X_OL(u, v)  = X_OR  [I | (u, v, 0)]                     (L: the load, upright)

Where every theta brings some tool part nearer the load than the margin, no plan puts
the load there. This module certifies such sets by branch and bound over boxes
``[u] x [v] x [theta]``: with d_ij the signed distance (coal) of tool part i and load
part j at the box centre, every point of the box has

    d_ij(u, v, theta) <= d_ij(centre) + h + r_i delta

(h: half the box's (u, v) diagonal -- a translation moves d by at most its length;
delta: half its theta width, r_i: an upper bound on part i's distance from the
rotation axis -- no point of the part moves farther than r_i delta). A box is
certified when one pair's bound is below the margin; one with every pair at least the
margin at its centre holds a clear pose; a box smaller than ``TOL`` that is neither
counts as clear (nothing is claimed). Slabs of width ``SLAB`` are scanned inward from
each side of the place; the first slab not certified ends the scan, so the result is
an outer box of every clear placement (sound: the relaxation stays an outer bound).

Applies to a tool contact with a free angle about the task axis (or an aligned task,
theta = 0), no task offset and no stroke, and a load whose every part is a cylinder or
sphere centred on its z axis (its own yaw, free in the NLP, then changes nothing);
otherwise the whole place is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from lgp_force.model.geometry import ShapeKind
from lgp_force.nlp.clearance import COLLISION_MARGIN

#: width of the slabs scanned inward from each side of the place [m]
SLAB = 0.5e-3
#: a box whose (u, v) half-diagonal plus r_max delta is below this is not split [m]
TOL = 0.05e-3
#: boxes one scan may split (a bound on the work: past it, the slab counts as clear)
MAX_BOXES = 20000


@dataclass(frozen=True)
class ClearPlace:
    """The outer box ``lo <= (u, v) <= hi`` of the load's clear placements (None: no
    placement is clear), and a readable note when it is smaller than the place."""

    lo: tuple[float, float] | None
    hi: tuple[float, float] | None
    note: str

    @property
    def empty(self) -> bool:
        return self.lo is None


def _radius_bound(shape, X_JP: pin.SE3) -> float:
    """An upper bound on the distance of any point of ``shape`` (at ``X_JP`` in J) from
    the z_J axis."""
    d = shape.dims
    reach = {ShapeKind.BOX: 0.5 * float(np.linalg.norm(d)),
             ShapeKind.CYLINDER: math.hypot(d[0], d[1] / 2),
             ShapeKind.SPHERE: d[0], ShapeKind.CAPSULE: d[0] + d[1] / 2}[shape.kind]
    return float(np.hypot(*X_JP.translation[:2])) + reach


def _symmetric(load) -> bool:
    """Every part a cylinder or sphere on the load's z axis, upright."""
    for part in load.parts:
        X = part.X_OP
        if part.shape.kind not in (ShapeKind.CYLINDER, ShapeKind.SPHERE):
            return False
        if np.hypot(*X.translation[:2]) > 1e-12:
            return False
        if part.shape.kind is ShapeKind.CYLINDER and abs(X.rotation[2, 2]) < 1 - 1e-12:
            return False
    return True


class _Pairs:
    """Signed distances of the tool's parts (at angle theta) and the load's (at u, v)."""

    def __init__(self, obj, task, tool, tobj, load, region):
        flip = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))
        self.X_OJ0 = obj.frame(task.frame) * flip  # the tool joint frame at theta = 0
        X_JT = tool.X_OJ.inverse()  # tool object frame in J
        self.tool = [(p.shape.to_coal(), X_JT * p.X_OP) for p in tobj.parts]
        self.r = np.array([_radius_bound(p.shape, X_JT * p.X_OP) for p in tobj.parts])
        self.X_OR = obj.frame(region.frame)
        self.load = [(p.shape.to_coal(), p.X_OP) for p in load.parts]
        self.req = coal.DistanceRequest()
        self.req.enable_signed_distance = True
        self.res = coal.DistanceResult()

    def at(self, u: float, v: float, theta: float) -> np.ndarray:
        """d[i, j] at (u, v, theta) [m]."""
        X_OJ = self.X_OJ0 * pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, theta), np.zeros(3))
        X_OL = self.X_OR * pin.SE3(np.eye(3), np.array([u, v, 0.0]))
        d = np.empty((len(self.tool), len(self.load)))
        for j, (gl, X_LP) in enumerate(self.load):
            X = X_OL * X_LP
            tl = coal.Transform3s(X.rotation, X.translation)
            for i, (gt, X_JP) in enumerate(self.tool):
                Y = X_OJ * X_JP
                self.res.clear()
                d[i, j] = coal.distance(gt, coal.Transform3s(Y.rotation, Y.translation),
                                        gl, tl, self.req, self.res)
        return d


def _clear_in(pairs: _Pairs, box, margin: float) -> bool:
    """Whether ``box`` = ((u0, u1), (v0, v1), (t0, t1)) may hold a pose with every pair at
    least ``margin`` apart (False: certified that none does)."""
    stack, n = [box], 0
    r_max = float(pairs.r.max())
    while stack:
        (u0, u1), (v0, v1), (t0, t1) = stack.pop()
        n += 1
        if n > MAX_BOXES:
            return True
        h = 0.5 * math.hypot(u1 - u0, v1 - v0)
        delta = 0.5 * (t1 - t0)
        d = pairs.at(0.5 * (u0 + u1), 0.5 * (v0 + v1), 0.5 * (t0 + t1))
        if np.any(d + h + (pairs.r * delta)[:, None] < margin):
            continue  # certified: this box holds no clear pose
        if np.all(d >= margin):
            return True
        if h + r_max * delta < TOL:
            return True  # undecided: nothing is claimed
        if 2.0 * h >= r_max * 2.0 * delta:  # split the (u, v) extent
            if u1 - u0 >= v1 - v0:
                m = 0.5 * (u0 + u1)
                stack += [((u0, m), (v0, v1), (t0, t1)), ((m, u1), (v0, v1), (t0, t1))]
            else:
                m = 0.5 * (v0 + v1)
                stack += [((u0, u1), (v0, m), (t0, t1)), ((u0, u1), (m, v1), (t0, t1))]
        else:
            m = 0.5 * (t0 + t1)
            stack += [((u0, u1), (v0, v1), (t0, m)), ((u0, u1), (v0, v1), (m, t1))]
    return False


def _scan(pairs, lo, hi, axis: int, forward: bool, thetas, margin) -> float | None:
    """The innermost start of slabs certified from one side along ``axis``: the place's
    bound moved inward past every certified slab (None: every slab is certified). A
    certified slab doubles the next one's width, one not certified is halved down to
    ``SLAB`` (the last is where the scan ends)."""
    x = lo[axis] if forward else hi[axis]
    end = hi[axis] if forward else lo[axis]
    if x == end:  # a place of no width along the axis: one slab
        box = ((lo[0], hi[0]), (lo[1], hi[1]), thetas)
        return x if _clear_in(pairs, box, margin) else None
    w = 16 * SLAB
    while (x < end) if forward else (x > end):
        y = min(x + w, end) if forward else max(x - w, end)
        span = [(lo[0], hi[0]), (lo[1], hi[1])]
        span[axis] = (x, y) if forward else (y, x)
        if not _clear_in(pairs, (span[0], span[1], thetas), margin):
            x, w = y, 2 * w
        elif w <= SLAB:
            return x
        else:
            w = max(w / 2, SLAB)
    return None


def clear_place(problem, task, fixture: str, load: str, region) -> ClearPlace:
    """The outer box of the placements of ``load`` in ``region`` (on ``fixture``) that keep
    it ``COLLISION_MARGIN`` clear of the tool at its contact for some free angle (module
    docstring); the whole region where the module does not apply."""
    lo, hi = tuple(map(float, region.lo)), tuple(map(float, region.hi))
    whole = ClearPlace(lo, hi, "")
    tool = problem.data.tool
    scene = problem.scene
    lobj = scene.movable(load)
    if tool is None or task.offset_range is not None or task.stroke is not None or \
            not _symmetric(lobj):
        return whole
    pairs = _Pairs(scene.movable(fixture), task, tool, scene.movable(tool.name), lobj, region)
    thetas = (0.0, 0.0) if task.aligned else (-math.pi, math.pi)
    margin = COLLISION_MARGIN
    new_lo, new_hi = list(lo), list(hi)
    for axis in (0, 1):
        start = _scan(pairs, new_lo, new_hi, axis, True, thetas, margin)
        if start is None:
            return ClearPlace(None, None, f"{load} cannot stand on {region.name} "
                                          f"{margin * 1000:.0f} mm clear of the {tool.name} "
                                          "at its contact")
        new_lo[axis] = start
        new_hi[axis] = _scan(pairs, new_lo, new_hi, axis, False, thetas, margin)
    if new_lo == list(lo) and new_hi == list(hi):
        return whole
    return ClearPlace(tuple(new_lo), tuple(new_hi),
                      f"{load} stands at (u, v) in [{new_lo[0]:.4f}, {new_hi[0]:.4f}] x "
                      f"[{new_lo[1]:.4f}, {new_hi[1]:.4f}] m on {region.name}, the part of "
                      f"it {margin * 1000:.0f} mm clear of the {tool.name} at its contact")
