"""Nut-twisting domain: a beam on the table with a bolt and a nut to tighten, fingers or a
spanner, fixtured by a second arm, a weight or the beam's own friction.

A domain plug-in (``lgp_force.model.domain.Domain``), registered as ``nut`` under the entry
point group ``lgp_force.domains``.
"""

from domains.nut.problems import MAX_DEPTH, NAME, REMOVABLE, SETTINGS, ProblemError, problem
from domains.nut.scene import default_params

__all__ = ["MAX_DEPTH", "NAME", "REMOVABLE", "SETTINGS", "ProblemError", "default_params",
           "problem"]
