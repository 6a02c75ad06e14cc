"""``lgp-force`` command line.

    lgp-force solve bottle --setting fixturing [--without second_arm,mats,vise,tool]
              [--set KEY=VALUE ...] [--seed N] [--time-limit S] [--json PATH] [--html PATH]
              [--open] [--quiet]
    lgp-force strategies bottle --setting push-twist [--max-depth N] [--json PATH]
    lgp-force params bottle
    lgp-force replay PLAN.json [--html PATH] [--open]

Exit codes: 0 solved, 1 no feasible plan (infeasible / timeout), 2 bad input (one line
naming the offending value).
"""

from __future__ import annotations

import argparse
import json
import sys

DOMAINS = ("bottle",)


class InputError(Exception):
    pass


def _domain_module(name: str):
    if name not in DOMAINS:
        raise InputError(f"unknown domain {name!r}; available: {', '.join(DOMAINS)}")
    import domains.bottle as mod

    return mod


def _problem(args):
    from lgp_force.params import parse_overrides

    mod = _domain_module(args.domain)
    without = [w for w in (args.without or "").split(",") if w.strip()]
    overrides = parse_overrides(args.set or [])
    return mod.problem(args.setting, without=without, overrides=overrides, seed=args.seed)


def _write_outputs(plan, args):
    if getattr(args, "json", None):
        plan.dump(args.json)
        print(f"plan written to {args.json}")
    if getattr(args, "html", None) or getattr(args, "open", False):
        from lgp_force import viz

        if args.html:
            viz.write_html(plan, args.html)
            print(f"replay written to {args.html}")
        if args.open:
            viz.replay(plan)


def cmd_solve(args) -> int:
    import lgp_force

    problem = _problem(args)
    plan = lgp_force.solve(problem, seed=args.seed, time_limit_s=args.time_limit,
                           max_depth=args.max_depth, progress=not args.quiet)
    print(plan.summary())
    if plan.solved:
        _write_outputs(plan, args)
        return 0
    if args.json:
        plan.dump(args.json)
    return 1


def cmd_strategies(args) -> int:
    import lgp_force
    from lgp_force.plan import _json_default

    problem = _problem(args)
    plans = lgp_force.enumerate_strategies(problem, max_depth=args.max_depth, seed=args.seed,
                                           limit=args.limit, time_limit_s=args.time_limit,
                                           progress=not args.quiet)
    print(f"{len(plans)} feasible strategies (up to {args.max_depth} actions), ranked:")
    for i, p in enumerate(plans):
        forceful = [a for a in p.data["actions"] if a.get("contact")]
        band = forceful[-1].get("push_band") if forceful else None
        extra = f"  push band {band[0]:.1f}-{band[1]:.1f} N" if band else ""
        c = forceful[-1]["contact"] if forceful else "-"
        print(f"  {i + 1}. [{c}, {len(p.strategy)} actions] {' ; '.join(p.strategy)}{extra}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"plans": [p.to_json() for p in plans]}, f, indent=1,
                      default=_json_default)
        print(f"strategies written to {args.json}")
    return 0 if plans else 1


def cmd_params(args) -> int:
    mod = _domain_module(args.domain)
    for p in mod.scene.default_params():
        print(f"{p.key} {p.value:g} {p.unit}")
    return 0


def cmd_replay(args) -> int:
    from lgp_force import viz

    try:
        plan = viz.load_plan_json(args.plan)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read plan {args.plan!r}: {exc}") from exc
    if args.html:
        viz.write_html(plan, args.html)
        print(f"replay written to {args.html}")
    if args.open or not args.html:
        viz.replay(plan)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="lgp-force", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p, default_setting):
        p.add_argument("domain")
        p.add_argument("--setting", default=default_setting)
        p.add_argument("--without", default="", help="comma-separated: second_arm,mats,...")
        p.add_argument("--set", action="append", metavar="KEY=VALUE")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--time-limit", type=float, default=120.0)
        p.add_argument("--json", metavar="PATH")
        p.add_argument("--quiet", action="store_true", help="no progress output")

    s = sub.add_parser("solve", help="plan one strategy")
    common(s, "fixturing")
    s.add_argument("--max-depth", type=int, default=4)
    s.add_argument("--html", metavar="PATH")
    s.add_argument("--open", action="store_true", help="start the live meshcat viewer")
    s.set_defaults(fn=cmd_solve)
    e = sub.add_parser("strategies", help="enumerate all feasible strategies, ranked")
    common(e, "push-twist")
    e.add_argument("--max-depth", type=int, default=2)
    e.add_argument("--limit", type=int, default=20)
    e.set_defaults(fn=cmd_strategies)
    p = sub.add_parser("params", help="list overridable parameters: KEY VALUE UNIT")
    p.add_argument("domain")
    p.set_defaults(fn=cmd_params)
    r = sub.add_parser("replay", help="replay a saved plan JSON")
    r.add_argument("plan")
    r.add_argument("--html", metavar="PATH")
    r.add_argument("--open", action="store_true")
    r.set_defaults(fn=cmd_replay)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from domains.bottle.problems import ProblemError
    from lgp_force.params import ParameterError

    try:
        return args.fn(args)
    except (InputError, ProblemError, ParameterError, KeyError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
        print(f"lgp-force: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
