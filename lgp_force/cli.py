"""``lgp-force`` command line.

    lgp-force solve bottle --setting fixturing [--without second_arm,mats,vise,tool]
              [--set KEY=VALUE ...] [--seed N] [--distractors N] [--time-limit S]
              [--max-depth N] [--json PATH] [--html PATH] [--open] [--quiet]
              [--planner lgp|sampling] [--min-success P]
    lgp-force strategies bottle --setting push-twist [--max-depth N] [--limit N]
              [--distractors N] [--json PATH]
    lgp-force params bottle
    lgp-force replay PLAN.json [--html PATH] [--open]
    lgp-force check PLAN.json [--step RAD] [--quiet] [--mc [N]] [--seed S]
    lgp-force simulate PLAN.json [--trials N] [--seed S] [--friction sampled|nominal]
              [--set friction.A.B=V ...] [--json OUT] [--html OUT]

Exit codes: 0 solved, 1 no feasible plan (infeasible / timeout), 2 bad input (one line
naming the offending value). Every input -- option ranges, output paths (their directory
must exist and be writable), parameter overrides, the domain's problem construction -- is
checked by ``build_problem`` before any planning starts.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from contextlib import contextmanager

DOMAINS = ("bottle", "nut", "cutting")


class InputError(Exception):
    """Bad command-line input (the message names the option and its value)."""


class _Parser(argparse.ArgumentParser):
    """argparse's own errors (unknown option, not an int...) on one line, exit 2."""

    def error(self, message):
        self.exit(2, f"lgp-force: error: {message} (see `{self.prog} --help`)\n")


def _domain_module(name: str):
    if name not in DOMAINS:
        raise InputError(f"unknown domain {name!r}; available: {', '.join(DOMAINS)}")
    import importlib

    return importlib.import_module(f"domains.{name}")


def _shown(text: str) -> str:
    return text if text.isprintable() else repr(text)


def check_output_path(flag: str, path: str | None) -> None:
    """``path`` can be written: its directory exists and is writable, it is no directory."""
    if path is None:
        return
    if not path.strip():
        raise InputError(f"{flag} {path!r}: empty path")
    shown = _shown(path)
    if os.path.isdir(path):
        raise InputError(f"{flag} {shown}: is a directory")
    d = os.path.dirname(path) or "."
    if not os.path.isdir(d):
        what = "is not a directory" if os.path.exists(d) else "does not exist"
        raise InputError(f"{flag} {shown}: directory {_shown(d)} {what}")
    if not os.access(d, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {shown}: directory {_shown(d)} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{flag} {shown}: the file is not writable")


def validate_args(args) -> None:
    """Range and path checks of the parsed options (no domain needed); ``InputError``."""
    def at_least(name, lo, what):
        v = getattr(args, name.lstrip("-").replace("-", "_"), None)
        if v is not None and v < lo:
            raise InputError(f"{name}={v} must be {what}")

    at_least("--seed", 0, "a non-negative integer")
    at_least("--distractors", 0, "a non-negative integer")
    at_least("--max-depth", 1, ">= 1")
    at_least("--limit", 1, ">= 1")
    p = getattr(args, "min_success", None)
    if p is not None:
        if not (math.isfinite(p) and 0.0 < p < 1.0):
            raise InputError(f"--min-success={p:g} must lie strictly between 0 and 1")
        if getattr(args, "robust", False):
            raise InputError("--min-success and --robust exclude each other")
    if getattr(args, "robust", False) and getattr(args, "planner", "lgp") == "sampling":
        raise InputError("--robust is the LGP planner's (the sampling planner takes "
                         "--min-success)")
    t = getattr(args, "time_limit", None)
    if t is not None:
        if not math.isfinite(t):
            raise InputError(f"--time-limit={t:g} must be a finite number > 0 s")
        if t <= 0:
            raise InputError(f"--time-limit={t:g} must be > 0 s")
    outputs = [(f, getattr(args, f.lstrip("-"), None)) for f in ("--json", "--html")]
    for flag, path in outputs:
        check_output_path(flag, path)
    paths = [os.path.realpath(p) for _, p in outputs if p]
    if len(paths) == 2 and paths[0] == paths[1]:
        raise InputError(f"--json and --html name the same file {_shown(args.json)}")


def build_problem(args):
    """Validate every input of ``solve`` / ``strategies`` and build the problem.

    Raises ``InputError``, ``ParameterError`` or ``ProblemError`` (each naming the bad
    value); nothing is planned here, so the commands call it before planning.
    """
    from lgp_force.params import parse_overrides

    validate_args(args)
    mod = _domain_module(args.domain)
    without = [w for w in (args.without or "").split(",") if w.strip()]
    overrides = parse_overrides(args.set or [])
    setting = args.setting
    if setting is None:  # the command's default when the domain has it, else its first
        setting = args.default_setting if args.default_setting in mod.SETTINGS else \
            mod.SETTINGS[0]
    return mod.problem(setting, without=without, overrides=overrides, seed=args.seed,
                       distractors=getattr(args, "distractors", 0))


def _user_errors() -> tuple[type[Exception], ...]:
    from domains.common.clutter import ProblemError
    from lgp_force.params import ParameterError

    return (InputError, ProblemError, ParameterError)


@contextmanager
def _planning():
    """Past input validation a ParameterError / ProblemError is a bug, not bad input: let
    it surface with its traceback instead of being reported as exit 2."""
    try:
        yield
    except _user_errors() as exc:
        raise RuntimeError(f"internal error while planning: {exc}") from exc


def _write(flag: str, path: str, write) -> None:
    try:
        write(path)
    except OSError as exc:  # checked up front; the file system can still change under us
        raise InputError(f"{flag} {_shown(path)}: {exc.strerror or exc}") from exc


def _write_outputs(plan, args):
    if getattr(args, "json", None):
        _write("--json", args.json, plan.dump)
        print(f"plan written to {args.json}")
    if getattr(args, "html", None) or getattr(args, "open", False):
        from lgp_force import viz

        if args.html:
            _write("--html", args.html, lambda p: viz.write_html(plan, p))
            print(f"replay written to {args.html}")
        if args.open:
            viz.replay(plan)


def cmd_solve(args) -> int:
    import lgp_force

    problem = build_problem(args)
    sampling = None
    if args.planner == "sampling":
        from lgp_force.sampling import SamplingOptions

        sampling = SamplingOptions(min_success=args.min_success)
    with _planning():
        plan = lgp_force.solve(problem, seed=args.seed, time_limit_s=args.time_limit,
                               max_depth=_max_depth(args, 4), progress=not args.quiet,
                               planner=args.planner, sampling=sampling,
                               min_success=None if sampling else args.min_success,
                               robust=args.robust)
    print(plan.summary())
    if plan.solved:
        _write_outputs(plan, args)
        return 0
    if args.json:
        _write("--json", args.json, plan.dump)
    return 1


def cmd_strategies(args) -> int:
    import lgp_force
    from lgp_force.plan import _json_default

    problem = build_problem(args)
    with _planning():
        max_depth = _max_depth(args, 2)
        plans = lgp_force.enumerate_strategies(problem, max_depth=max_depth,
                                               seed=args.seed, limit=args.limit,
                                               time_limit_s=args.time_limit,
                                               progress=not args.quiet)
    print(f"{len(plans)} feasible strategies (up to {max_depth} actions), ranked:")
    for i, p in enumerate(plans):
        forceful = [a for a in p.data["actions"] if a.get("contact")]
        band = next((a["band"] for a in reversed(forceful) if a.get("band")), None)
        extra = ""
        if band and band.get("verified"):
            lo, hi = band["verified"]
            extra = f"  {band['param']} band {lo:.1f}-{hi:.1f} {band['unit']}"
        elif band and band.get("statics"):
            lo, hi = band["statics"]
            extra = (f"  {band['param']} band {lo:.1f}-{hi:.1f} {band['unit']} (statics "
                     "bound; its ends not verified by the full NLP)")
        c = forceful[-1]["contact"] if forceful else "-"
        print(f"  {i + 1}. [{c}, {len(p.strategy)} actions] {' ; '.join(p.strategy)}{extra}")
    if args.json:
        def dump(path):
            with open(path, "w") as f:
                json.dump({"plans": [p.to_json() for p in plans]}, f, indent=1,
                          default=_json_default)

        _write("--json", args.json, dump)
        print(f"strategies written to {args.json}")
    return 0 if plans else 1


def _max_depth(args, default: int) -> int:
    """``--max-depth``, else the domain's ``MAX_DEPTH`` (the skeleton length its settings
    need), else ``default``."""
    if args.max_depth is not None:
        return args.max_depth
    return max(default, getattr(_domain_module(args.domain), "MAX_DEPTH", default))


def cmd_params(args) -> int:
    """``KEY VALUE UNIT``, and a friction pair's distribution as a fourth column."""
    mod = _domain_module(args.domain)
    for p in mod.scene.default_params():
        dist = "" if p.dist is None else f" {p.dist}"
        print(f"{p.key} {p.value:g} {p.unit}{dist}")
    return 0


def cmd_replay(args) -> int:
    from lgp_force import viz

    check_output_path("--html", args.html)
    try:
        plan = viz.load_plan_json(args.plan)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read plan {args.plan!r}: {exc}") from exc
    if args.html:
        _write("--html", args.html, lambda p: viz.write_html(plan, p))
        print(f"replay written to {args.html}")
    if args.open or not args.html:
        viz.replay(plan)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="lgp-force", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p, default_setting):
        p.add_argument("domain")
        p.add_argument("--setting", default=None,
                       help=f"default {default_setting}, or the domain's first setting")
        p.set_defaults(default_setting=default_setting)
        p.add_argument("--without", default="", help="comma-separated: second_arm,mats,...")
        p.add_argument("--set", action="append", metavar="KEY=VALUE")
        p.add_argument("--seed", type=int, default=0, help="problem and planner seed (>= 0)")
        p.add_argument("--distractors", type=int, default=0, metavar="N",
                       help="N clutter boxes at seeded random spots of the free table (>= 0)")
        p.add_argument("--time-limit", type=float, default=120.0, metavar="S",
                       help="wall-clock budget [s] (> 0)")
        p.add_argument("--json", metavar="PATH")
        p.add_argument("--quiet", action="store_true", help="no progress output")

    s = sub.add_parser("solve", help="plan one strategy")
    common(s, "fixturing")
    s.add_argument("--max-depth", type=int, default=None,
                   help="longest skeleton (default 4, or the domain's MAX_DEPTH)")
    s.add_argument("--planner", choices=("lgp", "sampling"), default="lgp",
                   help="lgp (skeleton search + NLPs) or sampling (the PDDLStream-style "
                        "baseline: samplers, IK, OMPL RRT-Connect)")
    s.add_argument("--html", metavar="PATH")
    s.add_argument("--open", action="store_true", help="start the live meshcat viewer")
    s.add_argument("--min-success", type=float, metavar="P",
                   help="robust: a plan that succeeds with probability >= P (0 < P < 1) "
                        "under the friction distributions (LGP: chance constraints; "
                        "sampling: Monte-Carlo rejection)")
    s.add_argument("--robust", action="store_true",
                   help="robust: the strategy whose most robust plan succeeds most often")
    s.set_defaults(fn=cmd_solve)
    e = sub.add_parser("strategies", help="enumerate all feasible strategies, ranked")
    common(e, "push-twist")
    e.add_argument("--max-depth", type=int, default=None,
                   help="longest skeleton (default 2, or the domain's MAX_DEPTH)")
    e.add_argument("--limit", type=int, default=20)
    e.set_defaults(fn=cmd_strategies)
    p = sub.add_parser("params", help="list overridable parameters: KEY VALUE UNIT "
                                      "[friction distribution]")
    p.add_argument("domain")
    p.set_defaults(fn=cmd_params)
    r = sub.add_parser("replay", help="replay a saved plan JSON")
    r.add_argument("plan")
    r.add_argument("--html", metavar="PATH")
    r.add_argument("--open", action="store_true")
    r.set_defaults(fn=cmd_replay)
    from lgp_force import check, sim

    check.add_parser(sub)
    sim.add_parser(sub)  # lgp-force simulate (MuJoCo, the optional extra [sim])
    return ap


def main(argv=None) -> int:
    """Run the CLI; bad input (argparse's, ``InputError``, ``ParameterError``,
    ``ProblemError``) prints ONE line and returns 2. Anything else is a bug and raises."""
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except _user_errors() as exc:
        msg = str(exc.args[0]) if exc.args else type(exc).__name__
        print("lgp-force: error: " + " ".join(msg.splitlines()), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lgp-force: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
