"""One input contract behind the command line and the API (issue 26, item 5).

A property test draws malformed inputs -- option values, parameter overrides, settings,
removed elements, domains, the checker's step, and corrupted plan JSON files -- and gives
each to BOTH doors: the API (``solve``, ``enumerate_strategies``, a domain's ``problem``,
``make_problem``, ``check_plan`` / ``check.load_plan``, the replay's ``load_plan_json`` /
``write_html``) must raise ``InputError`` with a one-line message naming the value; the
command line (``cli.main`` in process) must exit 2 with one stderr line, never a
traceback. Then the command line's own behaviours: files written before anything is
printed, a closed pipe ending quietly, SIGTERM ending a live meshcat server, ``replay``
without ``--open`` writing the HTML, ``strategies`` using the domain's depth, a key given
twice, the checker's step.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import domains.bottle as bottle
import lgp_force
from lgp_force.check import plan_check as check
from lgp_force.errors import InputError
from lgp_force.model import plan_schema
from lgp_force.output import cli, viz

ROOT = Path(__file__).resolve().parents[1]


@functools.cache
def _problem():
    return bottle.problem("fixturing", seed=0)


@pytest.fixture(scope="module")
def plan_json(two_arm_plan):
    return json.loads(json.dumps(two_arm_plan.to_json(), default=lambda o: o.tolist()))


# --------------------------------------------------------------- the cases
# a case: (API call -> raises, API needle, CLI argv, CLI needle); the argv may name the
# file "{plan}" that the test writes first

def _solve(**kw):
    return lambda: lgp_force.solve(_problem(), **kw)


def _strategies(**kw):
    return lambda: lgp_force.enumerate_strategies(_problem(), **kw)


def _problem_call(**kw):
    return lambda: bottle.problem(**kw)


BAD_INT = st.sampled_from([-1, -7, -(2 ** 40)])
NAME = st.from_regex(r"[a-z][a-z_]{0,10}", fullmatch=True)


def _option_cases():
    return st.one_of(
        BAD_INT.map(lambda v: (_solve(seed=v), f"seed={v}", ["solve", "bottle", "--seed",
                                                             str(v)], f"--seed={v}")),
        st.sampled_from([-1.0, -0.25, math.nan, math.inf]).map(lambda v: (
            _solve(time_limit_s=v), "time_limit_s=", ["solve", "bottle", "--time-limit",
                                                      str(v)], "--time-limit=")),
        st.sampled_from([0, -3]).map(lambda v: (
            _solve(max_depth=v), f"max_depth={v}", ["solve", "bottle", "--max-depth", str(v)],
            f"--max-depth={v}")),
        st.sampled_from([0, -1]).map(lambda v: (
            _strategies(limit=v), f"limit={v}", ["strategies", "bottle", "--limit", str(v)],
            f"--limit={v}")),
        st.sampled_from([0.0, 1.0, 1.5, -0.2, math.nan]).map(lambda v: (
            _solve(min_success=v), "min_success=", ["solve", "bottle", "--min-success", str(v)],
            "--min-success=")),
        st.sampled_from([-1, -4]).map(lambda v: (
            _problem_call(distractors=v), f"distractors={v}",
            ["solve", "bottle", "--distractors", str(v)], f"--distractors={v}")),
        st.just((_problem_call(distractors=5000), "cannot place 5000 distractor boxes",
                 ["solve", "bottle", "--distractors", "5000"], "cannot place 5000")),
        NAME.filter(lambda n: n not in bottle.REMOVABLE).map(lambda n: (
            _problem_call(without=f"second_arm,{n}"), f"'{n}'",
            ["solve", "bottle", "--without", f"second_arm,{n}"], f"'{n}'")),
        NAME.filter(lambda n: n not in bottle.SETTINGS).map(lambda n: (
            _problem_call(setting=n), f"unknown setting '{n}'",
            ["solve", "bottle", "--setting", n], f"unknown setting '{n}'")),
        NAME.filter(lambda n: n not in lgp_force.available_domains()).map(lambda n: (
            lambda: lgp_force.make_problem(n), f"unknown domain '{n}'", ["solve", n],
            f"unknown domain '{n}'")),
        st.sampled_from([("mass.unicorn", "1"), ("mass.bottle", "nan"),
                         ("mass.bottle", "1e6"), ("radius.cap", "abc"),
                         ("friction.pad.cap", "normal(0.5,-1)")]).map(lambda kv: (
                             _problem_call(overrides={kv[0]: kv[1]}), kv[0],
                             ["solve", "bottle", "--set", f"{kv[0]}={kv[1]}"], kv[0])),
        st.sampled_from([0.0, -0.02, 10.0, math.nan]).map(lambda v: (
            lambda: lgp_force.check_plan(_PLAN["plan"], step_rad=v), "step_rad=",
            ["check", "{plan}", "--step", str(v)], "--step=")),
    )


_PLAN: dict = {}  # the solved plan JSON the step cases check (set by the test)

# JSON values of the wrong type for any typed leaf
WRONG = st.sampled_from(["x", "12", None, True, [], {}, [1, 2], -1, 0.5, "nan"])


@st.composite
def _corruptions(draw, plan):
    """(corrupted JSON text, the field it names) of a solved plan: one typed leaf given a
    value the schema's type for it excludes, or a required part removed, or the text cut."""
    kind = draw(st.sampled_from(["leaf", "leaf", "leaf", "remove", "cut", "status"]))
    d = copy.deepcopy(plan)
    if kind == "leaf":
        leaves = list(plan_schema.typed_leaves(plan))
        path, t = leaves[draw(st.integers(0, len(leaves) - 1))]
        v = draw(WRONG.filter(lambda v: not plan_schema.accepts(t, v)))
        node = d
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = v
        return json.dumps(d), plan_schema._path(path)
    if kind == "remove":
        i = draw(st.integers(0, len(plan["actions"]) - 1))
        key = draw(st.sampled_from(["q", "bodies"]))
        del d["actions"][i]["keyframe"][key]
        return json.dumps(d), f"actions[{i}].keyframe.{key}"
    if kind == "status":
        d["status"] = draw(st.sampled_from(["infeasible", "timeout"]))
        d["reason"] = "table friction"
        return json.dumps(d), d["status"]
    text = json.dumps(d)
    return text[:draw(st.integers(1, len(text) - 1))], "not"  # "not a JSON file"


def _cli(argv) -> tuple[int, list[str], str]:
    """``cli.main(argv)`` in process: (exit code, stderr lines, stdout). argparse's own
    errors end in SystemExit(2); any other exception fails the test (a traceback)."""
    import contextlib
    import io

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, [x for x in err.getvalue().splitlines() if x.strip()], out.getvalue()


def _assert_cli_rejects(argv, needle):
    code, lines, out = _cli(argv)
    assert code == 2, (argv, code, lines)
    assert len(lines) == 1 and re.match(r"lgp-force( check)?: error: ", lines[0]), lines
    assert needle in lines[0], (needle, lines[0])
    assert "Traceback" not in out and out == ""


def _assert_api_rejects(call, needle):
    with pytest.raises(InputError) as ei:
        call()
    msg = str(ei.value)
    assert "\n" not in msg and needle in msg, (needle, msg)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=_option_cases())
def test_the_same_bad_options_fail_the_same_way_at_both_doors(case, plan_json):
    call, api_needle, argv, cli_needle = case
    _PLAN["plan"] = plan_json
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "plan.json")
        Path(path).write_text(json.dumps(plan_json))
        _assert_api_rejects(call, api_needle)
        _assert_cli_rejects([a.replace("{plan}", path) for a in argv], cli_needle)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_a_corrupted_plan_fails_the_same_way_at_both_doors(data, plan_json):
    text, needle = data.draw(_corruptions(plan_json))
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "plan.json")
        Path(path).write_text(text)
        html = os.path.join(d, "replay.html")
        _assert_api_rejects(lambda: check.load_plan(path), needle)
        _assert_api_rejects(lambda: viz.load_plan_json(path), needle)
        if needle != "not":  # a dict: the API's checks on the plan itself
            _assert_api_rejects(lambda: lgp_force.check_plan(json.loads(text)), needle)
            _assert_api_rejects(lambda: viz.write_html(json.loads(text), html), needle)
        _assert_cli_rejects(["check", path], needle)
        _assert_cli_rejects(["replay", path, "--html", html], needle)
        _assert_cli_rejects(["check", path, "--mc", "100"], needle)
        assert not os.path.exists(html)


# --------------------------------------------------------------- the issue's examples


def test_the_issues_examples(plan_json, tmp_path):
    p = bottle.problem("fixturing", without="second_arm")
    assert [r.name for r in p.scene.robots] == ["left"]
    _assert_api_rejects(lambda: lgp_force.solve(p, seed=-1), "seed=-1 must be a non-negative")
    _assert_api_rejects(lambda: lgp_force.solve(p, time_limit_s=-1), "time_limit_s=-1")
    _assert_api_rejects(lambda: lgp_force.solve(p, max_depth=0), "max_depth=0 must be >= 1")
    _assert_api_rejects(lambda: lgp_force.solve("bottle"), "problem='bottle' is not a Problem")
    bad = copy.deepcopy(plan_json)
    bad["execution_time_s"] = "12.0"
    path = tmp_path / "p.json"
    path.write_text(json.dumps(bad))
    _assert_cli_rejects(["check", str(path)], "execution_time_s is '12.0', expected a finite")
    bad = copy.deepcopy(plan_json)
    link = next(ln for a in bad["actions"] for ch in a["keyframe"].get("chains") or []
                for ln in ch["links"])
    link["w"][2] = "x"
    path.write_text(json.dumps(bad))
    _assert_cli_rejects(["check", str(path)], ".w[2] is 'x', expected a finite number")
    for mutate, needle in ((lambda d: d.update(status="infeasible"), "status is infeasible"),
                           (lambda d: d["actions"][0]["keyframe"].pop("q"),
                            "actions[0].keyframe.q is missing")):
        bad = copy.deepcopy(plan_json)
        mutate(bad)
        path.write_text(json.dumps(bad))
        _assert_cli_rejects(["replay", str(path), "--html", str(tmp_path / "r.html")], needle)
        assert not (tmp_path / "r.html").exists()
    path.write_text(json.dumps(plan_json))
    _assert_cli_rejects(["check", str(path), "--step", "10"], "--step=10 must be in (0, pi]")
    _assert_cli_rejects(["solve", "bottle", "--set", "mass.bottle=0.3", "--set",
                         "mass.bottle=0.4"], "--set mass.bottle is given twice (0.3 and 0.4)")


def test_the_command_line_never_shows_a_traceback(tmp_path):
    """Real processes: a corrupted plan to check and replay, bad options, an unknown
    domain -- one line each, exit 2."""
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "lgp-force/plan@2", "status": "solved", "scene": {"robots": 3}}')
    for argv in (["check", str(bad)], ["replay", str(bad)], ["solve", "kettle"],
                 ["strategies", "bottle", "--limit", "0"], ["check", str(bad), "--step", "nan"]):
        r = subprocess.run([sys.executable, "-m", "lgp_force", *argv], capture_output=True,
                           text=True, timeout=120, cwd=ROOT)
        lines = [x for x in r.stderr.splitlines() if x.strip()]
        assert r.returncode == 2 and len(lines) == 1, (argv, r.stderr)
        assert "Traceback" not in r.stderr and r.stdout == ""


# --------------------------------------------------------------- the command line


def test_files_first_then_a_closed_pipe_ends_quietly(tmp_path):
    """``solve ... --json X | head -1``: the JSON is written before the summary is printed;
    the closed pipe ends the command with 141, no traceback."""
    out = tmp_path / "plan.json"
    p = subprocess.Popen([sys.executable, "-m", "lgp_force", "solve", "bottle", "--without",
                          "second_arm,mats,vise", "--max-depth", "1", "--json", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    p.stdout.close()  # the reader is gone before anything is printed
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert json.loads(out.read_text())["status"] == "infeasible"
    r = subprocess.run(f"{sys.executable} -m lgp_force params bottle | head -1", shell=True,
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.stdout.startswith("mass.bottle 0.3 kg") and "Traceback" not in r.stderr


def _port_free(port: int) -> bool:
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


@pytest.mark.parametrize("sig,codes", [(signal.SIGTERM, (128 + signal.SIGTERM,)),
                                       (signal.SIGINT, (0, 128 + signal.SIGINT))])
def test_a_signal_ends_a_live_meshcat_server(plan_json, tmp_path, sig, codes):
    """SIGTERM (143) and Ctrl-C (the documented stop: 0, or 130 when it lands outside the
    viewer's wait) end the server the replay started: its port is free."""
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_json))
    p = subprocess.Popen([sys.executable, "-m", "lgp_force", "replay", str(path), "--open"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        port, t0 = None, time.monotonic()
        while port is None and time.monotonic() - t0 < 90:
            line = p.stdout.readline()
            m = re.search(r"open http://[\d.]+:(\d+)/", line)
            port = int(m.group(1)) if m else None
            assert line or p.poll() is None, p.stderr.read()
        assert port is not None and not _port_free(port)  # the viewer serves it
        p.send_signal(sig)
        assert p.wait(timeout=30) in codes
        assert _port_free(port), "the meshcat server kept its port"
    finally:
        if p.poll() is None:
            p.kill()


def test_replay_without_open_writes_the_html_and_says_so(plan_json, tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_json))
    code, lines, out = _cli(["replay", str(path)])
    html = tmp_path / "plan.html"
    assert code == 0 and lines == []
    assert out.strip() == (f"replay written to {html} (open it in a browser; --open serves a "
                           "live meshcat viewer)")
    assert html.read_text().startswith("<!DOCTYPE html>")
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "plan.json").write_text(json.dumps(plan_json))
    if os.geteuid() != 0:  # root writes anywhere
        ro.chmod(0o500)
        _assert_cli_rejects(["replay", str(ro / "plan.json")], "is not writable")


def test_strategies_enumerates_to_the_domains_depth():
    """``strategies nut``: its strategies need 3 actions (pick the spanner, hold the beam,
    twist); the domain's MAX_DEPTH (4) reaches them, the old default of 2 listed none."""
    code, lines, out = _cli(["strategies", "nut", "--limit", "1", "--quiet", "--seed", "0"])
    assert code == 0, lines
    first = out.splitlines()
    assert first[0] == "1 feasible strategies (up to 4 actions), ranked:"
    assert "3 actions]" in first[1] and "twist_nut_tool" in first[1]
