"""Distractor boxes: moved to ``lgp_force.clutter`` (the problem builder's clutter step);
these names stay importable from here."""

from lgp_force.clutter import ARM_BASES, Disc, Rect, distractor_boxes
from lgp_force.errors import ProblemError

__all__ = ["ARM_BASES", "Disc", "ProblemError", "Rect", "distractor_boxes"]
