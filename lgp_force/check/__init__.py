"""The independent check: a plan JSON verified from first principles.

Owns: ``check_plan`` and ``lgp-force check`` (``plan_check``: every link against every
body densely along the executed trajectories, torques by RNEA, the chains' contact models
recomputed from the plan's numbers, the format), and the Monte-Carlo success estimate
over the plan's friction distributions (``montecarlo``).

May import: ``lgp_force.errors``, ``lgp_force.inputs`` and ``lgp_force.model`` only --
never the planner's NLP, physics, translation or motion code, so that it cannot share the
planner's assumptions (``tests/test_layout.py`` enforces it).
"""

from lgp_force.check.plan_check import (
    CheckReport,
    Clearance,
    LinkTerm,
    PandaDescription,
    check_plan,
    link_terms,
    load_plan,
)
from lgp_force.errors import PlanFormatError

__all__ = ["CheckReport", "Clearance", "LinkTerm", "PandaDescription", "PlanFormatError",
           "check_plan", "link_terms", "load_plan"]
