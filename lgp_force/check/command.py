"""``lgp-force check PLAN.json [--step RAD] [--quiet] [--mc [N]] [--seed S]``: the
independent check (``plan_check``) and, with ``--mc``, the Monte-Carlo success estimate
(``montecarlo``) of a saved plan, from the command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from lgp_force import inputs
from lgp_force.check import plan_check
from lgp_force.check.montecarlo import monte_carlo
from lgp_force.check.plan_check import PLAN_FORMAT, check_plan, load_plan
from lgp_force.errors import InputError


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan", help="plan JSON (lgp-force/plan@3, status solved)")
    p.add_argument("--step", type=float, default=0.02, metavar="RAD",
                   help="max joint step between collision samples [rad] (default 0.02, at "
                        "most pi)")
    p.add_argument("--quiet", action="store_true", help="print the summary line only")
    p.add_argument("--mc", type=int, nargs="?", const=10_000, default=None, metavar="N",
                   help="also estimate, with N friction samples (10000 if N is left out) "
                        "from the plan's friction map, the probability that every chain "
                        "holds (lgp_force.check.montecarlo)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the Monte-Carlo samples (default 0)")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``check`` subcommand (``fn=run``) on an argparse subparsers object."""
    p = subparsers.add_parser("check", help="independently verify a solved plan JSON")
    _add_arguments(p)
    p.set_defaults(fn=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``check`` for parsed arguments: 0 clean, 1 violations, 2 unreadable input
    (with ``--mc``: a plan without a usable friction map too). The Monte-Carlo estimate is
    printed after the summary; it does not change the exit code."""
    mc, n_mc, seed = None, getattr(args, "mc", None), getattr(args, "seed", 0)
    try:  # the same checks as the API's (lgp_force.inputs): one line, exit 2
        inputs.step_rad(args.step, "--step")
        if n_mc is not None:
            inputs.at_least_one(n_mc, "--mc")
        inputs.non_negative_int(seed, "--seed")
        plan = load_plan(args.plan)
        if n_mc is not None:
            mc = monte_carlo(plan, n=n_mc, seed=seed)
    except InputError as exc:
        print(f"lgp-force check: error: {exc}", file=sys.stderr)
        return 2
    try:
        report = check_plan(plan, step_rad=args.step)
    except InputError as exc:
        print(f"lgp-force check: error: {args.plan!r} is not a solved {PLAN_FORMAT} plan: {exc}",
              file=sys.stderr)
        return 2
    if not args.quiet:
        for v in report.violations:
            print(v)
    print(report.summary())
    if mc is not None:
        print(mc.summary())
    return 0 if report.ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """``lgp-force check PLAN.json [--step RAD] [--quiet] [--mc [N]] [--seed S]``."""
    ap = argparse.ArgumentParser(prog="lgp-force check",
                                 description=plan_check.__doc__.split("\n\n")[0])
    _add_arguments(ap)
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
