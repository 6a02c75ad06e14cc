"""Benchmark sweeps on Dask: one task per case, results streamed to a JSON file.

``run_sweep(fn, cases, out=..., scheduler=None, workers=2)`` submits ``fn(case)`` for
every case (a JSON-ready dict with a unique ``"key"``) to a Dask cluster -- a
``distributed.LocalCluster`` of ``workers`` single-threaded worker processes on this
machine, or the existing cluster at ``scheduler`` (``tcp://HOST:PORT``) -- and writes
every result to ``out`` as soon as it finishes (the whole file rewritten atomically:
``{"meta": ..., "results": [...]}``). Cases whose key is already in ``out`` are not run
again, so an interrupted sweep resumes where it stopped -- but only results of the same
code (``code_version``: the git commit, and a hash of any uncommitted change, in the
file's meta): a file written by other code is set aside and the sweep starts afresh
(measured: a rerun after two commits printed the old tables unchanged). A tqdm bar shows
the progress.

Timings stay comparable: each worker runs one task at a time with one thread, and every
math library in it is pinned to one thread (``SINGLE_THREAD_ENV`` in the workers'
environment for a LocalCluster; ``pin_threads`` in the task itself for any cluster).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import subprocess
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from types import MappingProxyType

#: environment of a LocalCluster's workers: every BLAS / OpenMP pool with one thread
SINGLE_THREAD_ENV = MappingProxyType({
    "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"})


@dataclass(frozen=True)
class SweepInfo:
    """How a sweep ran: the cluster's address, its number of workers, threads each."""

    scheduler: str
    workers: int
    threads_per_worker: int
    ran: int  # cases run now (the others were in the file already)


def pin_threads() -> None:
    """Pin this process's math libraries to one thread (call at the start of a task; the
    variables also reach libraries that read them lazily)."""
    os.environ.update(SINGLE_THREAD_ENV)


def code_version(path: str | None = None) -> str | None:
    """The code a sweep runs: ``<commit>`` of the git tree at ``path`` (default: this
    package's), ``<commit>+<sha1 of git diff HEAD>`` with uncommitted changes; None
    outside git."""
    path = path or os.path.dirname(os.path.abspath(__file__))

    def git(*args):
        return subprocess.run(["git", "-C", path, *args], capture_output=True, text=True,
                              timeout=30, check=True).stdout

    try:
        head = git("rev-parse", "HEAD").strip()
        diff = git("diff", "HEAD")
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+" + hashlib.sha1(diff.encode()).hexdigest()[:12] if diff else "")


def load_results(out: str) -> dict:
    """The sweep file ``out`` (``{"meta", "results"}``), or an empty one."""
    if not os.path.exists(out):
        return {"meta": {}, "results": []}
    with open(out) as f:
        return json.load(f)


def _write(out: str, doc: dict) -> None:
    d = os.path.dirname(os.path.abspath(out))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".sweep-", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(tmp, out)


def run_sweep(fn: Callable[[dict], dict], cases: Iterable[dict], *, out: str,
              scheduler: str | None = None, workers: int = 2, meta: dict | None = None,
              progress: bool = True, warmup: Callable[[], object] | None = None
              ) -> tuple[list[dict], SweepInfo]:
    """Run ``fn`` on every case not yet in ``out`` (module docstring); returns every
    result of the file (old and new, in case order) and how the sweep ran. ``warmup``
    runs once on every worker before the first case (imports, model loading), so that
    no case's time includes them."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    cases = list(cases)
    keys = [c["key"] for c in cases]
    if len(set(keys)) != len(keys):
        raise ValueError("case keys must be unique")
    doc = load_results(out)
    code = code_version()
    if doc["results"] and doc["meta"].get("code") != code:
        logging.getLogger(__name__).warning(
            "%s holds results of code %s, this is %s: starting afresh", out,
            doc["meta"].get("code"), code)
        doc = {"meta": {}, "results": []}
    done = {r["key"]: r for r in doc["results"] if r.get("key") in set(keys)}
    todo = [c for c in cases if c["key"] not in done]
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, env=dict(SINGLE_THREAD_ENV))
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        info = client.scheduler_info()
        ws = info.get("workers", {})
        threads = max((w.get("nthreads", 1) for w in ws.values()), default=1)
        sweep = SweepInfo(client.scheduler.address, len(ws), threads, len(todo))
        doc["meta"] = {**(meta or {}), "scheduler": sweep.scheduler, "workers": sweep.workers,
                       "threads_per_worker": sweep.threads_per_worker, "code": code}
        _write(out, {"meta": doc["meta"], "results": list(done.values())})
        if warmup is not None and todo:
            client.run(warmup)
        futures = [client.submit(fn, c, key=f"case-{c['key']}", pure=False) for c in todo]
        bar = tqdm(total=len(cases), initial=len(done), disable=not progress,
                   desc=os.path.basename(out), unit="case")
        try:
            for fut in as_completed(futures):
                r = fut.result()
                done[r["key"]] = r
                _write(out, {"meta": doc["meta"], "results": list(done.values())})
                bar.update(1)
        finally:
            bar.close()
    finally:
        client.close()
        if cluster is not None:
            # every result is in: a worker slow to exit is killed without a warning
            logging.getLogger("distributed.nanny").setLevel(logging.ERROR)
            cluster.close()
    return [done[k] for k in keys if k in done], sweep


#: the source tree this module is in (its ``benchmarks/`` and git checkout)
TREE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
#: where every benchmark script publishes its table (``publish``), relative to the tree
RESULTS_DIR = os.path.join(TREE, "benchmarks", "results")


def worktree(commit: str) -> str:
    """A git worktree of ``commit`` next to the tree (``.ab-<commit>``, made on first use
    and reused), for benchmarks that time a base commit in the same run."""
    path = os.path.join(os.path.dirname(TREE), f".ab-{commit}")
    if not os.path.exists(path):
        subprocess.run(["git", "-C", TREE, "worktree", "add", "--detach", path, commit],
                       check=True, capture_output=True)
    return path


def cli_module(tree: str | os.PathLike) -> str:
    """The module that runs ``tree``'s command line with ``python -m``: ``lgp_force``, or
    ``lgp_force.cli`` in a tree from before the package layout."""
    main = os.path.join(os.fspath(tree), "lgp_force", "__main__.py")
    return "lgp_force" if os.path.exists(main) else "lgp_force.cli"


def publish(name: str, table: str, *, argv: list[str] | None = None,
            results_dir: str | None = None) -> str:
    """Write a benchmark's Markdown ``table`` to ``benchmarks/results/<name>.md`` under a
    header saying how it was measured: the command (``argv``, default ``sys.argv``), the
    code (``code_version``), the machine (platform, cpus, Python) and the date. The README
    links these files; a measurement lives where it is made. Returns the path."""
    import datetime
    import platform
    import shlex
    import sys

    argv = sys.argv if argv is None else argv
    script = os.path.relpath(os.path.abspath(argv[0])) if argv else "?"
    command = " ".join(["python", shlex.quote(script), *map(shlex.quote, argv[1:])])
    head = (f"# {name}\n\n`{command}`\n\n"
            f"- code: {code_version() or 'not a git tree'}\n"
            f"- machine: {platform.platform()}, {os.cpu_count()} cpus, Python "
            f"{platform.python_version()}\n"
            f"- date: {datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')}\n\n")
    d = results_dir or RESULTS_DIR
    os.makedirs(d, exist_ok=True)
    path = os.path.join(d, f"{name}.md")
    with open(path, "w") as f:
        f.write(head + table.rstrip() + "\n")
    return path
