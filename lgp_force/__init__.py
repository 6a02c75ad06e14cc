"""lgp-force: LGP planner for multi-stage forceful manipulation.

>>> import lgp_force, domains.bottle
>>> plan = lgp_force.solve(domains.bottle.problem("fixturing"), seed=0)  # doctest: +SKIP
>>> print(plan.summary())  # doctest: +SKIP
"""

from lgp_force import check
from lgp_force.check import check_plan
from lgp_force.plan import Plan, Status
from lgp_force.planner import enumerate_strategies, solve


def simulate(plan, **options):
    """Execute ``plan`` in the MuJoCo physics simulator with friction drawn from its
    distributions (``lgp_force.sim.simulate``: its options by keyword, e.g. ``trials=50,
    friction="nominal"``); needs the optional extra ``pip install -e ".[sim]"``."""
    from lgp_force.sim import simulate as _simulate

    return _simulate(plan, **options)


__all__ = ["Plan", "Status", "check", "check_plan", "enumerate_strategies", "simulate",
           "solve"]
