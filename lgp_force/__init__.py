"""lgp-force: LGP planner for multi-stage forceful manipulation.

>>> import lgp_force
>>> problem = lgp_force.make_problem("bottle", "fixturing", seed=0)  # a registered domain
>>> plan = lgp_force.solve(problem, seed=0)  # doctest: +SKIP
>>> print(plan.summary())  # doctest: +SKIP

Bad input to any of these raises ``lgp_force.InputError`` (``lgp_force.errors``) with one
line naming the value.

The package reads as the pipeline (each subpackage's docstring says what it owns and what
it may import; ``tests/test_layout.py`` enforces the rules): ``model`` (what a problem is
and what a solve returns) -> ``check`` (the independent check) -> ``nlp`` (workspace,
solver, collision model) -> ``physics`` (contacts, chains, relaxation) -> ``translate``
(skeleton -> terms) -> ``motion`` (motions and timing) -> ``planners`` (the LGP planner,
the sampling baseline) -> ``output`` (CLI, replay, sweeps); ``sim`` (a plan executed in
MuJoCo from the plan JSON alone, like the check; the optional extra ``[sim]``) runs after
the planner, for ``output`` and ``lgp_force.simulate``; the discrete search is the
top-level ``skeletons`` package.

The names below are imported on first use (PEP 562): ``import lgp_force`` (and a command
that needs only part of the package, such as ``lgp-force check`` or ``--help``) does not
pay for the planner's imports (casadi, coal, pinocchio, scipy: about 0.4 s here).
"""

from importlib import import_module

#: public name -> the module that defines it
_EXPORTS = {
    "InputError": "lgp_force.errors",
    "Plan": "lgp_force.model.plan",
    "Planner": "lgp_force.planners.lgp",
    "Status": "lgp_force.model.plan",
    "available_domains": "lgp_force.model.domain",
    "check": "lgp_force.check",
    "check_plan": "lgp_force.check",
    "enumerate_strategies": "lgp_force.planners.lgp",
    "load_domain": "lgp_force.model.domain",
    "make_problem": "lgp_force.model.domain",
    "simulate": "lgp_force.sim",  # needs the optional extra [sim] (MuJoCo)
    "solve": "lgp_force.planners.lgp",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lgp_force' has no attribute {name!r}")
    if name == "check":  # the submodule itself
        return import_module(module)
    return getattr(import_module(module), name)


def __dir__():
    return sorted(set(globals()) | set(__all__))
