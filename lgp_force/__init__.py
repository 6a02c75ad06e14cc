"""lgp-force: LGP planner for multi-stage forceful manipulation.

>>> import lgp_force
>>> problem = lgp_force.make_problem("bottle", "fixturing", seed=0)  # a registered domain
>>> plan = lgp_force.solve(problem, seed=0)  # doctest: +SKIP
>>> print(plan.summary())  # doctest: +SKIP

Bad input to any of these raises ``lgp_force.InputError`` (``lgp_force.errors``) with one
line naming the value.
"""

from lgp_force import check
from lgp_force.check import check_plan
from lgp_force.domain import available_domains, load_domain, make_problem
from lgp_force.errors import InputError
from lgp_force.plan import Plan, Status
from lgp_force.planner import Planner, enumerate_strategies, solve

__all__ = ["InputError", "Plan", "Planner", "Status", "available_domains", "check",
           "check_plan", "enumerate_strategies", "load_domain", "make_problem", "solve"]
