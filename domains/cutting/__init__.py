"""Vegetable-cutting domain: move the blocker out of the vise, fixture the vegetable (vise,
a second arm or the board's friction), pick the knife with a grasp that holds, press then
slice.

A domain plug-in (``lgp_force.model.domain.Domain``), registered as ``cutting`` under the entry
point group ``lgp_force.domains``.
"""

from domains.cutting.problems import MAX_DEPTH, NAME, REMOVABLE, SETTINGS, ProblemError, problem
from domains.cutting.scene import default_params

__all__ = ["MAX_DEPTH", "NAME", "REMOVABLE", "SETTINGS", "ProblemError", "default_params",
           "problem"]
