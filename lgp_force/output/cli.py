"""``lgp-force`` command line.

    lgp-force solve bottle --setting fixturing [--without second_arm,mats,vise,tool]
              [--set KEY=VALUE ...] [--seed N] [--distractors N] [--time-limit S]
              [--max-depth N] [--json PATH] [--html PATH] [--open] [--quiet]
              [--planner lgp|sampling] [--min-success P | --robust]
    lgp-force strategies bottle --setting push-twist [--max-depth N] [--limit N]
              [--distractors N] [--json PATH]
    lgp-force params bottle
    lgp-force replay PLAN.json [--html PATH] [--open]
    lgp-force check PLAN.json [--step RAD] [--quiet] [--mc [N]] [--seed S]
    lgp-force simulate PLAN.json [--trials N] [--seed S] [--friction sampled|nominal]
              [--set friction.A.B=V ...] [--json OUT] [--html OUT]

Exit codes: 0 solved, 1 no feasible plan (infeasible / timeout), 2 bad input (one line
naming the offending value), 141 when stdout is a closed pipe (``| head -1``: the files
asked for are written first, then the command ends quietly), 143 after SIGTERM (a live
meshcat server is ended first, as on Ctrl-C). Every input -- option ranges, output paths
(their directory must exist and be writable), parameter overrides, the domain's problem
construction and its names -- is checked by ``build_problem`` before any planning starts,
with the same checks as the API (``lgp_force.inputs``; ``lgp_force.errors.InputError``).
Domains are plug-ins found through the ``lgp_force.domains`` entry points
(``lgp_force.model.domain``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from contextlib import contextmanager
from pathlib import Path

from lgp_force import inputs
from lgp_force.errors import InputError

#: ``solve`` searches skeletons of at least this length (or the domain's ``MAX_DEPTH``)
SOLVE_DEPTH = 4

__all__ = ["InputError", "build_parser", "build_problem", "check_output_path", "main",
           "validate_args"]


class _Parser(argparse.ArgumentParser):
    """argparse's own errors (unknown option, not an int...) on one line, exit 2."""

    def error(self, message):
        self.exit(2, f"lgp-force: error: {' '.join(message.splitlines())} (see "
                     f"`{self.prog} --help`)\n")


def _domain_module(name: str):
    """The registered domain ``name`` (``lgp_force.model.domain.load_domain``: ``DomainError``
    listing the available ones for an unknown name)."""
    from lgp_force.model.domain import load_domain

    return load_domain(name)


def _shown(text: str) -> str:
    return inputs.shown(text)


def check_output_path(flag: str, path: str | None) -> None:
    """``path`` can be written: its directory exists and is writable, it is no directory."""
    inputs.output_path(flag, path)


def validate_args(args) -> None:
    """Range and path checks of the parsed options (no domain needed); ``InputError``."""
    def check(name, fn):
        v = getattr(args, name.lstrip("-").replace("-", "_"), None)
        if v is not None:
            fn(v, f"--{name.lstrip('-')}")

    check("--seed", inputs.non_negative_int)
    check("--distractors", inputs.non_negative_int)
    check("--max-depth", inputs.at_least_one)
    check("--limit", inputs.at_least_one)
    check("--min-success", inputs.probability)
    if getattr(args, "min_success", None) is not None and getattr(args, "robust", False):
        raise InputError("--min-success and --robust exclude each other")
    if getattr(args, "robust", False) and getattr(args, "planner", "lgp") == "sampling":
        raise InputError("--robust is the LGP planner's (the sampling planner takes "
                         "--min-success)")
    check("--time-limit", inputs.time_limit)
    outputs = [(f, getattr(args, f.lstrip("-"), None)) for f in ("--json", "--html")]
    for flag, path in outputs:
        check_output_path(flag, path)
    paths = [os.path.realpath(p) for _, p in outputs if p]
    if len(paths) == 2 and paths[0] == paths[1]:
        raise InputError(f"--json and --html name the same file {_shown(args.json)}")


def build_problem(args):
    """Validate every input of ``solve`` / ``strategies`` and build the problem.

    Raises ``InputError`` (``ParameterError``, ``ProblemError`` and ``DomainError`` are
    kinds of it), naming the bad value; nothing is planned here, so the commands call it
    before planning. ``--without`` goes to the domain as given: the problem builder
    splits it on commas, as it does a string given through the API."""
    from lgp_force.model.domain import default_setting
    from lgp_force.model.params import parse_overrides

    validate_args(args)
    mod = _domain_module(args.domain)
    overrides = parse_overrides(args.set or [])
    setting = args.setting
    if setting is None:  # the command's default when the domain has it, else its first
        setting = default_setting(mod, args.default_setting)
    return mod.problem(setting, without=args.without or "", overrides=overrides,
                       seed=args.seed, distractors=getattr(args, "distractors", 0))


def _user_errors() -> tuple[type[Exception], ...]:
    return (InputError,)


@contextmanager
def _planning():
    """Past input validation an ``InputError`` is a bug, not bad input: let it surface
    with its traceback instead of being reported as exit 2."""
    try:
        yield
    except _user_errors() as exc:
        raise RuntimeError(f"internal error while planning: {exc}") from exc


def _write(flag: str, path: str, write) -> None:
    try:
        write(path)
    except OSError as exc:  # checked up front; the file system can still change under us
        raise InputError(f"{flag} {_shown(path)}: {exc.strerror or exc}") from exc


def _write_files(plan, args) -> list[str]:
    """Write the files asked for (before anything is printed, so a closed stdout cannot
    cost them); returns the lines that say so."""
    said = []
    if getattr(args, "json", None):
        _write("--json", args.json, plan.dump)
        said.append(f"plan written to {args.json}")
    if plan.solved and getattr(args, "html", None):
        from lgp_force.output import viz

        _write("--html", args.html, lambda p: viz.write_html(plan, p))
        said.append(f"replay written to {args.html}")
    return said


def cmd_solve(args) -> int:
    import lgp_force

    problem = build_problem(args)
    sampling = None
    if args.planner == "sampling":
        from lgp_force.planners.sampling import SamplingOptions

        sampling = SamplingOptions(min_success=args.min_success)
    with _planning():
        plan = lgp_force.solve(problem, seed=args.seed, time_limit_s=args.time_limit,
                               max_depth=_max_depth(args, problem, "solve"),
                               progress=not args.quiet, planner=args.planner,
                               sampling=sampling,
                               min_success=None if sampling else args.min_success,
                               robust=args.robust)
    said = _write_files(plan, args)
    print(plan.summary())
    for line in said:
        print(line)
    if plan.solved and args.open:
        from lgp_force.output import viz

        sys.stdout.flush()
        viz.replay(plan)
    return 0 if plan.solved else 1


def cmd_strategies(args) -> int:
    import lgp_force
    from lgp_force.model.plan import json_default

    problem = build_problem(args)
    max_depth = _max_depth(args, problem, "strategies")
    with _planning():
        plans = lgp_force.enumerate_strategies(problem, max_depth=max_depth,
                                               seed=args.seed, limit=args.limit,
                                               time_limit_s=args.time_limit,
                                               progress=not args.quiet)
    if args.json:
        def dump(path):
            with open(path, "w") as f:
                json.dump({"plans": [p.to_json() for p in plans]}, f, indent=1,
                          default=json_default)

        _write("--json", args.json, dump)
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
        print(f"strategies written to {args.json}")
    return 0 if plans else 1


def _max_depth(args, problem, command: str) -> int:
    """``--max-depth``, else the domain's depth for the problem's setting (``MAX_DEPTH``,
    the skeleton length its strategies need): ``strategies`` enumerates to it, ``solve``
    searches to at least ``SOLVE_DEPTH``."""
    from lgp_force.model.domain import depth_of

    if args.max_depth is not None:
        return args.max_depth
    depth = depth_of(_domain_module(args.domain), problem.setting)
    return max(SOLVE_DEPTH, depth) if command == "solve" else depth


def cmd_params(args) -> int:
    """``KEY VALUE UNIT``, and a friction pair's distribution as a fourth column."""
    mod = _domain_module(args.domain)
    for p in mod.default_params():
        dist = "" if p.dist is None else f" {p.dist}"
        print(f"{p.key} {p.value:g} {p.unit}{dist}")
    return 0


def _replay_html_path(plan_path: str) -> str:
    """Where ``replay PLAN.json`` writes its HTML without ``--html``: ``PLAN.html``."""
    p = Path(plan_path)
    out = p.with_suffix(".html")
    return str(out if out != p else p.with_name(p.name + ".replay.html"))


def cmd_replay(args) -> int:
    """Without ``--html`` and ``--open``: write ``PLAN.html`` next to the plan (and say
    so); ``--html PATH`` writes there; ``--open`` serves a live meshcat viewer (until the
    animation has played with a browser connected, Ctrl-C or SIGTERM; its server is
    always ended)."""
    from lgp_force.output import viz

    html = args.html
    if html is None and not args.open:
        html = _replay_html_path(args.plan)
    check_output_path("--html", html)
    try:
        plan = viz.load_plan_json(args.plan)
    except InputError:
        raise
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read plan {args.plan!r}: {exc}") from exc
    if html:
        _write("--html", html, lambda p: viz.write_html(plan, p))
        how = "" if args.html or args.open else (" (open it in a browser; --open serves a "
                                                 "live meshcat viewer)")
        print(f"replay written to {html}{how}")
    if args.open:
        sys.stdout.flush()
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
                   help="longest skeleton (default 4, or the domain's MAX_DEPTH if longer)")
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
                   help="longest skeleton (default: the domain's MAX_DEPTH for the setting)")
    e.add_argument("--limit", type=int, default=20)
    e.set_defaults(fn=cmd_strategies)
    p = sub.add_parser("params", help="list overridable parameters: KEY VALUE UNIT "
                                      "[friction distribution]")
    p.add_argument("domain")
    p.set_defaults(fn=cmd_params)
    r = sub.add_parser("replay", help="replay a saved plan JSON")
    r.add_argument("plan")
    r.add_argument("--html", metavar="PATH",
                   help="write the replay here (default without --open: PLAN.html)")
    r.add_argument("--open", action="store_true",
                   help="serve a live meshcat viewer (Ctrl-C or SIGTERM ends its server)")
    r.set_defaults(fn=cmd_replay)
    from lgp_force.check import command as check_command
    from lgp_force.output import simulate_command

    check_command.add_parser(sub)
    simulate_command.add_parser(sub)  # lgp-force simulate (MuJoCo, the optional extra [sim])
    return ap


@contextmanager
def _terminable():
    """SIGTERM raises ``KeyboardInterrupt`` in the main thread, as Ctrl-C does, so every
    ``finally`` runs (a live meshcat server is ended, its port freed); yields the list the
    signals received are appended to. Outside the main thread nothing is installed."""
    received: list[int] = []

    def interrupt(signum, frame):
        received.append(signum)
        raise KeyboardInterrupt

    try:
        old = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread
        yield received
        return
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, old)


def _quiet_stdout() -> None:
    """Point stdout at /dev/null (after a closed pipe, so the exit flush cannot fail)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real stdout (captured)
        pass


def main(argv=None) -> int:
    """Run the CLI; bad input (argparse's, any ``InputError``: ``ParameterError``,
    ``ProblemError``, ``DomainError``, ``PlanFormatError``) prints ONE line and returns 2.
    A closed stdout ends the command quietly (141); SIGTERM ends it as Ctrl-C does (143).
    Anything else is a bug and raises."""
    args = build_parser().parse_args(argv)
    with _terminable() as received:
        try:
            code = args.fn(args)
            sys.stdout.flush()
        except BrokenPipeError:
            _quiet_stdout()
            return 141
        except _user_errors() as exc:
            msg = str(exc.args[0]) if exc.args else type(exc).__name__
            print("lgp-force: error: " + " ".join(msg.splitlines()), file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("lgp-force: interrupted", file=sys.stderr)
            return 128 + (received[0] if received else signal.SIGINT)
    return 128 + received[0] if received else code


if __name__ == "__main__":
    sys.exit(main())
