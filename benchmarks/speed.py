"""Planning time of this tree against an earlier commit, seed by seed, in the same run.

    python benchmarks/speed.py [--seeds 10] [--baseline 5415f35] [--cold]
        [--case bottle:fixturing --case nut:weights --case cutting:board ...]
        [--out benchmarks/results/speed]

Warm (default): one long-lived worker process per tree and case. Each first solves a
warm-up problem (seed + 100: imports, robot models and, in this tree, the problem
family's keyframe templates, ``lgp_force.Planner``), then times ``solve`` on every seed:
this tree through one ``Planner`` kept across the seeds, the baseline (which has none)
through ``lgp_force.solve``. The two workers are driven alternately seed by seed, so a
change of the machine's load hits both alike; only the ratio of the medians counts.

``--cold``: what a command-line user sees -- a fresh ``python -m lgp_force.output.cli solve``
process per seed and tree (imports, robot models, every NLP built from scratch), timed
as the process's wall time, alternately.

Cases (``domain:setting``, as ``benchmarks/ab.py``): ``bottle:fixturing`` (two arms),
``bottle:fixturing:second_arm`` (one arm), ``nut:weights`` (two arms: the weights
removed), ``nut:second_arm`` (one arm), ``cutting:board``. Prints a Markdown table of the
medians, their ratio (this tree / baseline) and the machine; writes ``<out>.md`` and
``<out>.json`` (``<out>_cold`` with ``--cold``). Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from lgp_force.output.sweep import cli_module, worktree

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CASES = ["bottle:fixturing", "nut:weights", "cutting:board"]
BASELINE = "5415f35"

#: a worker: reads "domain setting seed" lines, answers "status seconds" (warm mode)
WORKER = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import lgp_force

planner = lgp_force.Planner() if hasattr(lgp_force, "Planner") else None
solve = planner.solve if planner is not None else lgp_force.solve


def make(domain, setting, seed):
    if domain == "cutting":
        import domains.cutting as d
        return d.problem(setting, seed=seed), {"max_depth": d.MAX_DEPTH}
    if domain == "nut":
        import domains.nut as d
        return d.problem("fixturing", without=tuple(w for w in setting.split(",") if w),
                         seed=seed), {}
    import domains.bottle as d
    name, _, removed = setting.partition(":")
    return d.problem(name, without=tuple(w for w in removed.split(",") if w), seed=seed), {}


for line in sys.stdin:
    domain, setting, seed = line.split()
    problem, kw = make(domain, setting, int(seed))
    t = time.perf_counter()
    plan = solve(problem, seed=int(seed), **kw)
    print(plan.status.value, time.perf_counter() - t, flush=True)
"""


class Worker:
    """A warm worker process of one tree (``WORKER``)."""

    def __init__(self, tree: Path):
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, str(tree)], cwd=tree,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)

    def solve(self, domain: str, setting: str, seed: int) -> tuple[str, float]:
        self.proc.stdin.write(f"{domain} {setting} {seed}\n")
        self.proc.stdin.flush()
        out = self.proc.stdout.readline().split()
        if len(out) != 2:
            raise RuntimeError(f"worker died on {domain}:{setting} seed {seed}")
        return out[0], float(out[1])

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def cli_args(domain: str, setting: str, seed: int) -> list[str]:
    """``lgp-force solve`` arguments of a case."""
    if domain == "cutting":
        return ["solve", "cutting", "--setting", setting, "--seed", str(seed), "--quiet"]
    if domain == "nut":
        extra = ["--without", setting] if setting else []
        return ["solve", "nut", "--setting", "fixturing", *extra, "--seed", str(seed),
                "--quiet"]
    name, _, removed = setting.partition(":")
    extra = ["--without", removed] if removed else []
    return ["solve", "bottle", "--setting", name, *extra, "--seed", str(seed), "--quiet"]


def cold(tree: Path, domain: str, setting: str, seed: int) -> tuple[str, float]:
    """One fresh CLI process: its exit status and wall time [s]."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", cli_module(tree), *cli_args(domain, setting,
                                                                          seed)],
                       cwd=tree, env=env, capture_output=True, text=True, timeout=600)
    dt = time.perf_counter() - t
    return ("solved" if r.returncode == 0 else f"exit {r.returncode}"), dt


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--baseline", default=BASELINE, help="the commit to compare against")
    ap.add_argument("--case", action="append", help="domain:setting (repeatable)")
    ap.add_argument("--cold", action="store_true", help="a fresh CLI process per solve")
    ap.add_argument("--out", default="benchmarks/results/speed")
    args = ap.parse_args(argv)
    base = Path(worktree(args.baseline))
    rows = []
    for case in args.case or DEFAULT_CASES:
        domain, _, setting = case.partition(":")
        if domain not in ("cutting", "nut", "bottle"):
            raise SystemExit(f"--case {case!r}: the domain must be cutting, nut or bottle")
        times = {"baseline": [], "here": []}
        solved = {"baseline": 0, "here": 0}
        trees = (("baseline", base), ("here", ROOT))
        workers = {} if args.cold else {k: Worker(t) for k, t in trees}
        try:
            if workers:  # the warm-up solves: another seed of the same family
                for k in workers:
                    workers[k].solve(domain, setting, 100)
            for seed in range(args.seeds):
                for k, tree in trees:
                    status, dt = (cold(tree, domain, setting, seed) if args.cold
                                  else workers[k].solve(domain, setting, seed))
                    times[k].append(dt)
                    solved[k] += status == "solved"
                print(f"    {case} seed {seed}: {times['baseline'][-1]:.3f} s -> "
                      f"{times['here'][-1]:.3f} s", flush=True)
        finally:
            for w in workers.values():
                w.close()
        rows.append({"case": case, "baseline_s": times["baseline"], "here_s": times["here"],
                     "solved_here": solved["here"], "solved_baseline": solved["baseline"],
                     "median_baseline_s": statistics.median(times["baseline"]),
                     "median_here_s": statistics.median(times["here"])})
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "-uno"],
                           capture_output=True, text=True).stdout.strip()
    mode = ("cold: a fresh `python -m lgp_force solve` process per seed (wall time)"
            if args.cold else "warm: one worker per tree, after one solve of seed + 100; "
            "this tree through one lgp_force.Planner")
    head = (f"`python benchmarks/speed.py --seeds {args.seeds}{' --cold' if args.cold else ''}`"
            f" at {commit}{' (+ uncommitted changes)' if dirty else ''} against "
            f"{args.baseline}; {mode}; machine: {platform.platform()}, {os.cpu_count()} cpus, "
            f"python {platform.python_version()}")
    lines = [head, "", "| case | solved (baseline / here) | baseline median [s] | "
             "this tree median [s] | speed-up |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['solved_baseline']} / {r['solved_here']} of "
                     f"{args.seeds} | {r['median_baseline_s']:.3f} | {r['median_here_s']:.3f} "
                     f"| {r['median_baseline_s'] / r['median_here_s']:.2f}x |")
    text = "\n".join(lines)
    print(text)
    out = Path(args.out + ("_cold" if args.cold else ""))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(text + "\n")
    from lgp_force.output.sweep import publish

    print("published:", publish("speed_cold" if args.cold else "speed", text))
    out.with_suffix(".json").write_text(json.dumps({"head": head, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
