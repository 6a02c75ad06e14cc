"""Nut-twisting domain: a beam on the table with a bolt and a nut to tighten, fingers or a
spanner, fixtured by a second arm, a weight or the beam's own friction."""

from domains.nut.problems import REMOVABLE, SETTINGS, ProblemError, problem

__all__ = ["REMOVABLE", "SETTINGS", "ProblemError", "problem"]
