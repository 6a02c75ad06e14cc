"""Childproof push-and-twist bottle domain: scene data, symbolic schemas, settings."""

from domains.bottle.problems import REMOVABLE, SETTINGS, ProblemError, problem

__all__ = ["REMOVABLE", "SETTINGS", "ProblemError", "problem"]
