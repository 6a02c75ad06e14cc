"""lgp-force: LGP planner for multi-stage forceful manipulation.

>>> import lgp_force, domains.bottle
>>> plan = lgp_force.solve(domains.bottle.problem("fixturing"), seed=0)  # doctest: +SKIP
>>> print(plan.summary())  # doctest: +SKIP
"""

from lgp_force import check
from lgp_force.check import check_plan
from lgp_force.plan import Plan, Status
from lgp_force.planner import Planner, enumerate_strategies, solve

__all__ = ["Plan", "Planner", "Status", "check", "check_plan", "enumerate_strategies", "solve"]
