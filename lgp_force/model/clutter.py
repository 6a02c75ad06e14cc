"""Distractor boxes: seeded random clutter on the free table area (``ProblemArgs.clutter``).

``distractor_boxes(n, seed=..., table=..., keep_clear=...)`` places ``n`` small upright
boxes (default 4 x 4 x 6 cm, axis-aligned, standing on the table top) uniformly at random
by rejection sampling, such that every box

* lies on the table and within the arms' reach band ``x_range`` (box centre),
* keeps ``base_clearance`` (0.15 m) from every arm base (xy, centre distance),
* keeps clear of every ``keep_clear`` item: a ``Disc`` (a task object's start position;
  centre distance >= its radius, ``min_gap`` = 18 cm when it has none; a bare ``(x, y)``
  is a ``Disc`` with ``min_gap``) and a ``Rect`` (a footprint: mat, vise, tool rack; the
  box's footprint stays ``gap`` away from it),
* keeps ``gap`` (2 cm) from every other box (footprint to footprint).

Candidates come from ``numpy.random.default_rng(seed)`` in fixed-size batches and are
accepted in order, so the first ``k`` boxes of ``n > k`` are the ``k`` boxes of ``n = k``
(more clutter only adds boxes). When ``n`` boxes cannot be placed (more than the free
area can hold, or no success within ``max_tries`` candidates) ``ProblemError`` names ``n``.
Units: m.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from lgp_force.errors import ProblemError
from lgp_force.model.geometry import Shape
from lgp_force.model.scene import Part, SurfaceRegion


@dataclass(frozen=True)
class Disc:
    """Keep box centres at least ``radius`` from ``center`` (``None``: ``min_gap``)."""

    center: tuple[float, float]
    radius: float | None = None


@dataclass(frozen=True)
class Rect:
    """An axis-aligned footprint (``center``, full ``size``) boxes keep ``gap`` away from."""

    center: tuple[float, float]
    size: tuple[float, float]


#: xy of the arm bases of the two-arm table layout (``lgp_force.model.workcell``)
ARM_BASES = ((0.0, 0.30), (0.0, -0.30))
_BATCH = 256  # candidates drawn per round (fixed, so placements do not depend on n)


def distractor_boxes(n: int, *, seed, table: SurfaceRegion,
                     keep_clear: Iterable[Disc | Rect | Sequence[float]],
                     min_gap: float = 0.18, size: tuple[float, float, float] = (0.04, 0.04, 0.06),
                     gap: float = 0.02, x_range: tuple[float, float] = (0.25, 0.85),
                     arm_bases: Iterable[Sequence[float]] = ARM_BASES,
                     base_clearance: float = 0.15, max_tries: int | None = None,
                     material: str = "wood") -> tuple[Part, ...]:
    """``n`` boxes ``box_0 ... box_{n-1}`` (world-fixed ``Part``s, pose in W) on ``table``.

    ``seed`` is anything ``numpy.random.default_rng`` takes (an int, a list of ints).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ProblemError(f"distractors={n!r} must be a non-negative integer")
    n = int(n)
    if n == 0:
        return ()
    sx, sy, sz = (float(s) for s in size)
    discs, rects = _keep_clear(keep_clear, min_gap)
    discs += [(float(b[0]), float(b[1]), float(base_clearance)) for b in arm_bases]
    (tx, ty), (tw, th) = table.center_xy, table.size_xy
    lo = np.array([max(x_range[0], tx - tw / 2 + sx / 2), ty - th / 2 + sy / 2])
    hi = np.array([min(x_range[1], tx + tw / 2 - sx / 2), ty + th / 2 - sy / 2])
    if np.any(hi <= lo):
        raise ProblemError(f"cannot place {n} distractor boxes: the table {table.name!r} has "
                           f"no area within reach x in [{x_range[0]:g}, {x_range[1]:g}] m")
    # boxes' footprints grown by gap/2 are disjoint and lie in the grown sampling rectangle
    cap = math.floor((hi[0] - lo[0] + sx + gap) * (hi[1] - lo[1] + sy + gap)
                     / ((sx + gap) * (sy + gap)))
    if n > cap:
        raise ProblemError(f"cannot place {n} distractor boxes of {sx:g} x {sy:g} m with "
                           f"{gap:g} m gaps: the table area within reach holds at most {cap}")
    max_tries = 2000 + 500 * n if max_tries is None else int(max_tries)
    rng = np.random.default_rng(seed)
    placed = np.empty((0, 2))
    tries = 0
    while len(placed) < n:
        if tries >= max_tries:
            raise ProblemError(f"cannot place {n} distractor boxes on the free table area "
                               f"(placed {len(placed)} in {tries} tries); use fewer")
        cand = rng.uniform(lo, hi, size=(_BATCH, 2))
        ok = np.ones(_BATCH, dtype=bool)
        for cx, cy, r in discs:
            ok &= np.hypot(cand[:, 0] - cx, cand[:, 1] - cy) >= r
        for (rx, ry), (rw, rh) in rects:
            ok &= ((np.abs(cand[:, 0] - rx) >= (sx + rw) / 2 + gap)
                   | (np.abs(cand[:, 1] - ry) >= (sy + rh) / 2 + gap))
        for c, good in zip(cand, ok, strict=True):
            if tries >= max_tries or len(placed) == n:
                break
            tries += 1
            if not good:
                continue
            d = np.abs(placed - c)
            if np.all((d[:, 0] >= sx + gap) | (d[:, 1] >= sy + gap)):
                placed = np.vstack([placed, c])
    shape = Shape("box", (sx, sy, sz))
    z = table.top_z + sz / 2
    return tuple(Part(f"box_{i}", shape, pin.SE3(np.eye(3), np.array([x, y, z])), material)
                 for i, (x, y) in enumerate(placed))


def _keep_clear(items, min_gap):
    discs: list[tuple[float, float, float]] = []
    rects: list[tuple[tuple[float, float], tuple[float, float]]] = []
    for it in items:
        if isinstance(it, Rect):
            rects.append(((float(it.center[0]), float(it.center[1])),
                          (float(it.size[0]), float(it.size[1]))))
        elif isinstance(it, Disc):
            r = min_gap if it.radius is None else it.radius
            discs.append((float(it.center[0]), float(it.center[1]), float(r)))
        else:
            x, y = it
            discs.append((float(x), float(y), float(min_gap)))
    return discs, rects
