"""``lgp-force simulate PLAN.json [--trials N] [--seed S] [--friction sampled|nominal]
[--set friction.A.B=V ...] [--json OUT] [--html OUT]``: a saved plan executed in MuJoCo
(``lgp_force.sim``) from the command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from lgp_force import inputs
from lgp_force.check import PlanFormatError, load_plan
from lgp_force.errors import InputError
from lgp_force.sim import FrictionMode, SimOptions, simulate


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``simulate`` subcommand (``fn=run``) on an argparse subparsers object."""
    p = subparsers.add_parser("simulate", help="execute a plan in MuJoCo with sampled "
                                               "friction: success rate and failure causes")
    p.add_argument("plan")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--seed", type=int, default=0, help="seed of the friction draws (>= 0)")
    p.add_argument("--friction", choices=[m.value for m in FrictionMode], default="sampled")
    p.add_argument("--set", action="append", default=[], metavar="friction.A.B=V")
    p.add_argument("--json", metavar="OUT")
    p.add_argument("--html", metavar="OUT", help="replay the first trial in meshcat (HTML)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(fn=run)
    return p


def parse_overrides(items: Sequence[str]) -> dict[str, str]:
    """``friction.A.B=V`` items -> ``{"A.B": "V"}`` (``ValueError`` naming a bad one)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.startswith("friction.") or not value.strip():
            raise ValueError(f"--set {item!r}: expected friction.A.B=VALUE")
        out[key[len("friction."):]] = value.strip()
    return out


def run(args: argparse.Namespace) -> int:
    """``lgp-force simulate``: exit 0 when the trials ran (whatever they show), 2 on bad
    input (one line)."""
    try:
        inputs.at_least_one(args.trials, "--trials")
        inputs.non_negative_int(args.seed, "--seed")
        inputs.output_path("--json", args.json)
        inputs.output_path("--html", args.html)
        overrides = parse_overrides(args.set)
        plan = load_plan(args.plan)
        if plan.get("status") != "solved":
            raise PlanFormatError(f"{args.plan}: status {plan.get('status')!r}, not solved")
    except (InputError, ValueError, PlanFormatError) as exc:
        print(f"lgp-force: error: {exc}", file=sys.stderr)
        return 2
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("lgp-force: error: simulate needs MuJoCo: pip install -e \".[sim]\"",
              file=sys.stderr)
        return 2

    def progress(i, n):
        if not args.quiet:
            print(f"  simulation {i} done ({n} trials)", file=sys.stderr)

    try:
        report = simulate(plan, options=SimOptions(
            trials=args.trials, seed=args.seed, friction=FrictionMode(args.friction),
            overrides=overrides, record=bool(args.html)), progress=progress)
    except (ValueError, PlanFormatError) as exc:
        print(f"lgp-force: error: {exc}", file=sys.stderr)
        return 2
    print(report.summary())
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report.to_json(), f, indent=1)
    if args.html:
        from lgp_force.output.sim_replay import write_html

        write_html(plan, report.results[0], args.html)
        print(f"replay of trial 0 written to {args.html}")
    return 0
