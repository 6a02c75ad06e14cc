"""Same-run comparison of planning time against an earlier commit, seed by seed.

    python benchmarks/ab.py --baseline COMMIT [--seeds 10]
        [--case cutting:vise --case nut:second_arm ...] [--out benchmarks/out/ab]

The baseline commit is checked out in a git worktree (``.ab-<commit>`` next to the
repository, reused when present; ``git worktree remove ../.ab-<commit>`` deletes it).
For each case and seed the two trees are run alternately, each in a fresh process that
first solves a warm-up problem (seed + 100: imports, robot models) and then times
``lgp_force.solve`` on the seed. Alternating keeps
the machine's drift out of the ratio. Cases: ``cutting:<setting>`` (vise, board,
board-two-arm), ``nut:<removed>`` (``second_arm`` for one arm, ``weights`` for two; as
``--without``) and ``bottle:<setting>[:<removed>,...]`` (e.g. ``bottle:fixturing:second_arm``;
the baseline commit must know the setting). A case may end in ``@robust`` (the most
robust plan) or ``@P`` (``min_success=P``), e.g. ``nut:second_arm@0.95``. Prints a
Markdown table of the medians and
their ratio (this tree / baseline) with the machine, and writes ``<out>.json`` /
``<out>.md``. Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

from lgp_force.output.sweep import worktree

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CASES = ["cutting:vise", "cutting:board-two-arm", "cutting:board", "nut:second_arm",
                 "nut:weights"]

#: one timed solve in a fresh process: ``python -c RUN tree domain setting seed``
RUN = """
import sys, time
sys.path.insert(0, sys.argv[1])
import lgp_force
domain, setting, seed, mode = sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
robust = {} if not mode else {"robust": True} if mode == "robust" else {
    "min_success": float(mode)}
if domain == "cutting":
    import domains.cutting as d
    make = lambda s: (d.problem(setting, seed=s), {"max_depth": d.MAX_DEPTH})
elif domain == "nut":
    import domains.nut as d
    make = lambda s: (d.problem("fixturing", without=tuple(w for w in setting.split(",") if w),
                                seed=s), {})
else:
    import domains.bottle as d
    name, _, removed = setting.partition(":")
    make = lambda s: (d.problem(name, without=tuple(w for w in removed.split(",") if w),
                                seed=s), {})
problem, kw = make(seed + 100)
lgp_force.solve(problem, seed=seed + 100, **kw)
problem, kw = make(seed)
t = time.perf_counter()
plan = lgp_force.solve(problem, seed=seed, **kw, **robust)
print(plan.status.value, time.perf_counter() - t)
"""


def timed(tree: Path, domain: str, setting: str, seed: int, mode: str = ""
          ) -> tuple[str, float]:
    r = subprocess.run([sys.executable, "-c", RUN, str(tree), domain, setting, str(seed),
                        mode],
                       capture_output=True, text=True, cwd=tree, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"{tree} {domain}:{setting} seed {seed}: {r.stderr[-2000:]}")
    status, seconds = r.stdout.split()[-2:]
    return status, float(seconds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="the commit to compare against")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--case", action="append", help="domain:setting (repeatable)")
    ap.add_argument("--out", default="benchmarks/out/ab")
    args = ap.parse_args()
    base = Path(worktree(args.baseline))
    rows = []
    for case in args.case or DEFAULT_CASES:
        where, _, mode = case.partition("@")
        domain, setting = where.split(":", 1)
        if domain not in ("cutting", "nut", "bottle"):
            raise SystemExit(f"--case {case!r}: the domain must be cutting, nut or bottle")
        t_base, t_here, solved = [], [], 0
        for seed in range(args.seeds):
            for tree, out in ((base, t_base), (ROOT, t_here)):
                status, seconds = timed(tree, domain, setting, seed, mode)
                out.append(seconds)
                solved += status == "solved" and tree == ROOT
            print(f"    {case} seed {seed}: {t_base[-1]:.2f} s -> {t_here[-1]:.2f} s",
                  flush=True)
        rows.append({"case": case, "baseline_s": t_base, "here_s": t_here, "solved": solved,
                     "median_baseline_s": statistics.median(t_base),
                     "median_here_s": statistics.median(t_here)})
    head = (f"machine: {platform.platform()}, {os.cpu_count()} cpus, python "
            f"{platform.python_version()}; baseline {args.baseline}, {args.seeds} seeds, "
            "alternating fresh processes")
    lines = [head, "", "| case | solved | baseline median [s] | this tree median [s] | ratio |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['solved']}/{args.seeds} | "
                     f"{r['median_baseline_s']:.2f} | {r['median_here_s']:.2f} | "
                     f"{r['median_here_s'] / r['median_baseline_s']:.2f} |")
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(text + "\n")
    from lgp_force.output.sweep import publish

    print("published:", publish("ab", text))
    out.with_suffix(".json").write_text(json.dumps({"machine": head, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
