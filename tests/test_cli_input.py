"""Bad input never reaches planning: CLI validation, parameter overrides, distractor boxes.

* a property test (hypothesis) over random ``--set KEY=VALUE`` overrides, seeds, settings,
  removals and distractor counts through ``cli.build_problem`` (everything up to and
  including problem construction, nothing mocked): either a Problem is built, or an
  ``InputError`` / ``ParameterError`` / ``ProblemError`` naming the offending input;
* ``cli.main`` in process for each kind of bad option (exit 2, one stderr line), and three
  real ``python -m lgp_force.output.cli`` runs that must fail in < 10 s (no planning happened);
* the distractor boxes are where ``domains.common.clutter`` promises.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import domains.bottle as bottle
from domains.bottle import scene as bscene
from domains.bottle.problems import REMOVABLE, SETTINGS, ProblemError
from domains.common.clutter import Disc, Rect, distractor_boxes
from lgp_force.model.params import Param, ParameterError, ParamTable
from lgp_force.model.problem import Problem
from lgp_force.output import cli

ROOT = Path(__file__).resolve().parents[1]
P = bscene.default_params()
PARAMS = list(P)
USER_ERRORS = (cli.InputError, ParameterError, ProblemError)

# ------------------------------------------------------------------ property test

SPECIAL = ["nan", "NaN", "-nan", "inf", "-inf", "+inf", "Infinity", "1e400", "-1e400",
           "1e308", "-1e308", "-1", "-0.0", "0", "1e-320", " 0.3 ", "abc", "1,5", "0x10",
           "1_0", "--", "1e", ".", "½", "\u0661\u0662", "0.5\n", "NONE", "true"]


def _mostly(good, bad, one_in: int = 8):
    """Mostly ``good``, ``bad`` once in ``one_in`` draws (``one_of`` weighs branches equally)."""
    return st.integers(1, one_in).flatmap(lambda i: bad if i == one_in // 2 else good)


def _value(p: Param):
    inside = st.one_of(st.floats(p.lo, p.hi), st.sampled_from([p.lo, p.hi, p.value]))
    if p.lo > 0:  # lengths, masses: small values as often as large ones
        inside |= st.floats(math.log(p.lo), math.log(p.hi)).map(
            lambda t: min(max(math.exp(t), p.lo), p.hi))
    inside = inside.map(repr)
    above = st.floats(min_value=p.hi, exclude_min=True, allow_infinity=False).map(repr)
    below = st.floats(max_value=p.lo, exclude_max=True, allow_infinity=False).map(repr)
    return _mostly(inside, st.one_of(above, below, st.sampled_from(SPECIAL), st.text(max_size=8)),
                   3)


@st.composite
def overrides(draw):
    items = []
    for _ in range(draw(st.integers(0, 4))):
        if draw(st.integers(0, 9)) == 0:  # an unknown (or malformed) key
            key = draw(st.one_of(
                st.from_regex(r"[a-z_][a-z0-9_.]{0,24}", fullmatch=True),
                st.text(st.characters(exclude_characters="=", exclude_categories=("Cs",)),
                        max_size=12)).filter(lambda k: k.strip() not in P))
            value = draw(st.one_of(st.sampled_from(SPECIAL), st.floats().map(repr)))
        else:
            p = draw(st.sampled_from(PARAMS))
            key, value = p.key, draw(_value(p))
        items.append((key, value))
    return items


def _problems(items):
    """Needles naming each bad override (the oracle), and the overrides that survive."""
    bad, final = [], {}
    for key, value in items:
        if not key.strip() or not value.strip():
            bad.append((repr(f"{key}={value}"),))  # parse_overrides names the item
        elif key.strip() in final:  # a key given twice: which value was meant?
            bad.append((f"--set {key.strip()} is given twice",))
        else:
            final[key.strip()] = value.strip()
    for key, value in final.items():
        if key not in P:
            bad.append((repr(key),))
            continue
        p = P.param(key)
        try:
            v = float(value)
        except ValueError:
            bad.append((f"{key}={value!r}",))
            continue
        if not (math.isfinite(v) and p.lo <= v <= p.hi):
            bad.append((f"{key}={value}", f"{key}={value!r}"))
    return bad, final


def _check(items, setting="fixturing", without=(), seed=0, distractors=0) -> str:
    """Run the CLI's validation and problem construction on one input; check the outcome
    against the oracle. Returns "built" or the exception's class name."""
    argv = ["solve", "bottle", "--setting", setting, "--without", ",".join(without),
            f"--seed={seed}", f"--distractors={distractors}",
            *[f"--set={k}={v}" for k, v in items]]
    args = cli.build_parser().parse_args(argv)
    bad, final = _problems(items)
    if seed < 0:
        bad.append((f"--seed={seed}",))
    if distractors < 0:
        bad.append((f"--distractors={distractors}",))
    if setting == "push-twist" and "mats" in without:
        bad.append(("red mat",))
    try:
        problem = cli.build_problem(args)
    except USER_ERRORS as exc:
        msg = str(exc)
        assert "\n" not in msg, msg
        if bad:
            assert any(n in msg for needles in bad for n in needles), (msg, bad)
        else:  # only a cross-parameter check (push_min > push_max, ...) may still fail
            assert isinstance(exc, ParameterError), msg
            assert any(k in msg for k in final), (msg, final)
        return type(exc).__name__
    assert not bad, f"accepted bad input {bad}"
    assert isinstance(problem, Problem)
    for key, value in final.items():
        assert problem.scene.params[key] == float(value)
    boxes = [s for s in problem.scene.static_parts if s.name.startswith("box_")]
    assert len(boxes) == distractors
    return "built"


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(items=overrides(), setting=st.sampled_from(SETTINGS),
       without=st.lists(st.sampled_from(REMOVABLE), unique=True, max_size=3),
       seed=_mostly(st.integers(0, 2**64), st.integers(-5, -1)),
       distractors=_mostly(st.integers(0, 20), st.integers(-3, -1)))
def test_any_input_builds_a_problem_or_names_the_bad_value(items, setting, without, seed,
                                                          distractors):
    event(_check(items, setting, without, seed, distractors))


def test_every_key_at_its_edges():
    """The sweep the random test may miss: each key alone at and beyond its range ends."""
    outcomes = set()
    for p in PARAMS:
        span = p.hi - p.lo
        values = [p.lo, p.hi, p.value, p.lo + 1e-3 * span, p.hi - 1e-3 * span,
                  p.lo - 1e-3 * span, p.hi + 1e-3 * span, -p.hi, 10 * p.hi + 1]
        for v in [*map(repr, values), *SPECIAL]:
            for setting in SETTINGS:
                outcomes.add(_check([(p.key, v)], setting))
    assert outcomes == {"built", "ParameterError"}


def test_nan_and_inf_rejected_by_the_table_itself():
    with pytest.raises(ParameterError, match=r"x\.len=nan m is not a finite number"):
        ParamTable([Param("x.len", math.nan, "m")])
    for v in ("inf", "-inf", float("nan")):
        with pytest.raises(ParameterError, match=r"mass\.bottle=.* is not a finite number"):
            P.with_overrides({"mass.bottle": v})
    with pytest.raises(ParameterError, match="not a finite number"):
        ParamTable([Param("free", 0.0, "m")]).with_overrides({"free": "inf"})


# ------------------------------------------------------------------ CLI main(), in process


@pytest.mark.parametrize("argv,line", [
    (["solve", "bottle", "--seed", "-3"], "--seed=-3 must be a non-negative integer"),
    (["solve", "bottle", "--set", "mass.bottle=nan"], "mass.bottle=nan kg is not a finite number"),
    (["solve", "bottle", "--set", "friction.pad.cap=inf"], "friction.pad.cap=inf is not a finite"),
    (["solve", "bottle", "--time-limit", "-1"], "--time-limit=-1 must be > 0 s"),
    (["solve", "bottle", "--time-limit", "0"], "--time-limit=0 must be > 0 s"),
    (["solve", "bottle", "--time-limit", "nan"], "--time-limit=nan must be a finite"),
    (["solve", "bottle", "--max-depth", "0"], "--max-depth=0 must be >= 1"),
    (["strategies", "bottle", "--limit", "0"], "--limit=0 must be >= 1"),
    (["strategies", "bottle", "--max-depth", "-2"], "--max-depth=-2 must be >= 1"),
    (["solve", "bottle", "--distractors", "-1"], "--distractors=-1 must be a non-negative"),
    (["strategies", "bottle", "--distractors", "-4"], "--distractors=-4 must be a non-negative"),
    (["solve", "bottle", "--distractors", "500"], "cannot place 500 distractor boxes"),
    (["solve", "bottle", "--seed", "abc"], "invalid int value: 'abc'"),
    (["solve", "kettle"], "unknown domain 'kettle'"),
    (["solve", "bottle", "--setting", "upside-down"], "unknown setting 'upside-down'"),
    (["solve", "bottle", "--without", "second_arm,third_arm"], "'third_arm'"),
    (["strategies", "bottle", "--set", "mass.unicorn=1"], "unknown parameter 'mass.unicorn'"),
    (["solve", "bottle", "--set", "task.push_min=50"], "task.push_min=50.0 N exceeds"),
    (["solve", "bottle", "--set", "height.bottle_body=0.05"], "height.bottle_body=0.05 m"),
    (["params", "kettle"], "unknown domain 'kettle'"),
])
def test_bad_option_exit_2_one_line(argv, line, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out = capsys.readouterr()
    lines = [x for x in out.err.splitlines() if x.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("lgp-force: error: "), out.err
    assert line in lines[0]
    assert out.out == ""  # nothing was planned or printed


@pytest.mark.parametrize("flag", ["--json", "--html"])
def test_output_paths_checked_before_planning(flag, tmp_path, capsys):
    missing = tmp_path / "no" / "such" / "p.out"
    assert cli.main(["solve", "bottle", flag, str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"lgp-force: error: {flag} {missing}: directory {missing.parent} "
                   "does not exist")
    assert cli.main(["solve", "bottle", flag, str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("")
    assert cli.main(["solve", "bottle", flag, str(f / "p.out")]) == 2
    assert f"directory {f} is not a directory" in capsys.readouterr().err
    if os.geteuid() != 0:  # root may write anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        assert cli.main(["solve", "bottle", flag, str(ro / "p.out")]) == 2
        assert "is not writable" in capsys.readouterr().err


def test_same_file_for_json_and_html(tmp_path, capsys):
    p = str(tmp_path / "p")
    assert cli.main(["solve", "bottle", "--json", p, "--html", p]) == 2
    assert "same file" in capsys.readouterr().err


def test_replay_checks_html_path_first(tmp_path, capsys):
    assert cli.main(["replay", str(tmp_path / "plan.json"), "--html",
                     str(tmp_path / "x" / "r.html")]) == 2
    assert "--html" in capsys.readouterr().err


def test_errors_after_validation_are_not_reported_as_bad_input(monkeypatch):
    """A ParameterError raised by the planner is a bug: it surfaces, it is not exit 2."""
    import lgp_force

    def broken(*a, **k):
        raise ParameterError("no friction coefficient for material pair (x, y)")

    monkeypatch.setattr(lgp_force, "solve", broken)
    with pytest.raises(RuntimeError, match="internal error") as ei:
        cli.main(["solve", "bottle", "--quiet"])
    assert isinstance(ei.value.__cause__, ParameterError)

    def also_broken(*a, **k):
        raise KeyError("oops")

    monkeypatch.setattr(lgp_force, "solve", also_broken)
    with pytest.raises(KeyError):
        cli.main(["solve", "bottle", "--quiet"])


# ------------------------------------------------------------------ end to end (subprocess)


@pytest.mark.parametrize("args,needle", [
    (["--seed", "-3"], "--seed=-3"),
    (["--set", "mass.bottle=nan"], "mass.bottle=nan"),
    (["--json", "/no/such/dir/p.json"], "directory /no/such/dir does not exist"),
])
def test_cli_subprocess_rejects_before_planning(args, needle):
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "lgp_force", "solve", "bottle", *args],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    dt = time.perf_counter() - t
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert r.stdout == "" and dt < 10.0, (r.stdout, dt)


# ------------------------------------------------------------------ distractor boxes

TABLE_X = (0.2, 0.9)
TABLE_Y = (-0.6, 0.6)


def _boxes(p):
    return [s for s in p.scene.static_parts if s.name.startswith("box_")]


def _keep_out_rects(p):
    P = p.scene.params
    half_gap = max(P["radius.bottle_body"], P["vise.open_width"] / 2 if "vise.open_width" in P
                   else 0.0)
    return [(xy, bscene.MAT_SIZE) for xy in bscene.MATS.values()] + [
        (bscene.VISE_XY, (0.05, 2 * (half_gap + 0.02))),  # the jaws themselves (open/closed)
        (bscene.PUSHER_XY, (0.08, 0.08))]


@pytest.mark.parametrize("setting,n", [("fixturing", 32), ("push-twist", 16),
                                       ("fixturing", 8)])
def test_distractors_are_where_promised(setting, n):
    for seed in range(4):
        p = bottle.problem(setting, seed=seed, distractors=n)
        boxes = _boxes(p)
        assert [b.name for b in boxes] == [f"box_{i}" for i in range(n)]
        xy = np.array([b.X_OP.translation[:2] for b in boxes])
        for b in boxes:
            assert b.shape.kind.value == "box" and b.shape.dims == (0.04, 0.04, 0.06)
            assert b.material == "wood"
            assert np.allclose(b.X_OP.rotation, np.eye(3))
            assert b.X_OP.translation[2] == pytest.approx(0.03)  # standing on z = 0
        # on the table (whole footprint), within reach
        assert np.all((xy[:, 0] >= 0.25) & (xy[:, 0] <= 0.85))
        assert np.all((xy[:, 0] - 0.02 >= TABLE_X[0]) & (xy[:, 0] + 0.02 <= TABLE_X[1]))
        assert np.all((xy[:, 1] - 0.02 >= TABLE_Y[0]) & (xy[:, 1] + 0.02 <= TABLE_Y[1]))
        # 18 cm from the bottle's (and the pusher's) start, 15 cm from the arm bases
        assert {m.name for m in p.scene.movables} == (
            {"bottle", "pusher"} if setting == "push-twist" else {"bottle"})
        for m in p.scene.movables:
            assert np.all(np.linalg.norm(xy - m.X_W_init.translation[:2], axis=1) >= 0.18)
        for base in bscene.ROBOT_BASES.values():
            assert np.all(np.linalg.norm(xy - np.array(base), axis=1) >= 0.15)
        # off the mats, the vise and the tool rack, with a 2 cm gap
        for (cx, cy), (w, h) in _keep_out_rects(p):
            sep = ((np.abs(xy[:, 0] - cx) >= 0.02 + w / 2 + 0.02 - 1e-12)
                   | (np.abs(xy[:, 1] - cy) >= 0.02 + h / 2 + 0.02 - 1e-12))
            assert np.all(sep), ((cx, cy), xy[~sep])
        # no two boxes closer than 2 cm (axis-aligned footprints)
        d = np.abs(xy[:, None, :] - xy[None, :, :])
        apart = (d[..., 0] >= 0.06 - 1e-12) | (d[..., 1] >= 0.06 - 1e-12)
        np.fill_diagonal(apart, True)
        assert np.all(apart)


def test_distractors_deterministic_and_leave_the_bottle_alone():
    def poses(p):
        return np.array([b.X_OP.translation for b in _boxes(p)])

    for setting in SETTINGS:
        X0 = bottle.problem(setting, seed=5).scene.movable("bottle").X_W_init
        for n in (1, 8, 32):
            p = bottle.problem(setting, seed=5, distractors=n)
            assert p.scene.movable("bottle").X_W_init.isApprox(X0, 1e-12)
            assert np.array_equal(poses(p), poses(bottle.problem(setting, seed=5,
                                                                 distractors=n)))
        # more clutter only adds boxes; another seed gives other spots
        a, b = poses(bottle.problem(setting, seed=5, distractors=8)), poses(
            bottle.problem(setting, seed=5, distractors=32))
        assert np.array_equal(a, b[:8])
        assert not np.array_equal(a, poses(bottle.problem(setting, seed=6, distractors=8)))
    # the pedestals (and nothing else) are still there
    names = [s.name for s in bottle.problem("fixturing", distractors=3).scene.static_parts]
    assert names == ["pedestal_left", "pedestal_right", "box_0", "box_1", "box_2"]


def test_unplaceable_clutter_names_n():
    table = bottle.problem("fixturing").scene.table
    with pytest.raises(ProblemError, match="cannot place 300 distractor boxes"):
        distractor_boxes(300, seed=0, table=table, keep_clear=())
    # a keep-out disc covering the whole table: no candidate ever fits
    with pytest.raises(ProblemError, match="cannot place 2 distractor boxes"):
        distractor_boxes(2, seed=0, table=table, keep_clear=[Disc((0.55, 0.0), 2.0)],
                         max_tries=500)
    with pytest.raises(ProblemError, match="-1"):
        distractor_boxes(-1, seed=0, table=table, keep_clear=())
    assert distractor_boxes(0, seed=0, table=table, keep_clear=()) == ()
    # bare points get min_gap; Rect keeps the footprint gap
    boxes = distractor_boxes(20, seed=1, table=table, min_gap=0.3,
                             keep_clear=[(0.5, 0.0), Rect((0.6, 0.3), (0.2, 0.2))])
    xy = np.array([b.X_OP.translation[:2] for b in boxes])
    assert np.all(np.linalg.norm(xy - [0.5, 0.0], axis=1) >= 0.3)
    assert np.all((np.abs(xy[:, 0] - 0.6) >= 0.14) | (np.abs(xy[:, 1] - 0.3) >= 0.14))
