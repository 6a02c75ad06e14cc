"""Childproof push-and-twist bottle domain: scene data, symbolic schemas, settings.

A domain plug-in (``lgp_force.model.domain.Domain``), registered as ``bottle`` under the entry
point group ``lgp_force.domains``.
"""

from domains.bottle.problems import MAX_DEPTH, NAME, REMOVABLE, SETTINGS, ProblemError, problem
from domains.bottle.scene import default_params

__all__ = ["MAX_DEPTH", "NAME", "REMOVABLE", "SETTINGS", "ProblemError", "default_params",
           "problem"]
