"""Vegetable-cutting domain: move the blocker out of the vise, fixture the vegetable (vise,
a second arm or the board's friction), pick the knife with a grasp that holds, press then
slice."""

from domains.cutting.problems import MAX_DEPTH, REMOVABLE, SETTINGS, ProblemError, problem

__all__ = ["MAX_DEPTH", "REMOVABLE", "SETTINGS", "ProblemError", "problem"]
