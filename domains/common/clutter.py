"""Distractor boxes: moved to ``lgp_force.model.clutter`` (the problem builder's clutter step);
these names stay importable from here."""

from lgp_force.errors import ProblemError
from lgp_force.model.clutter import ARM_BASES, Disc, Rect, distractor_boxes

__all__ = ["ARM_BASES", "Disc", "ProblemError", "Rect", "distractor_boxes"]
