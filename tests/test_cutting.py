"""Cutting domain outcomes through the command line; every plan through ``lgp_force.check``.

The physical facts asserted are the hand calculations of ``domains/cutting/scene.py``:
the top grasp's pivot limit 2 mu N c r = 0.576 N m (too small for the cucumber's 12 N
press, enough for the banana's 3 N), the board's friction mu (m g + F_down) against the
slice, the blade drawn along its edge between press and slice.
"""

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from domains.cutting import scene as cscene
from tests.checking import assert_executable, run_cli


def _solve(tmp_path, name, *args):
    path = tmp_path / f"{name}.json"
    r = run_cli("solve", "cutting", *args, "--json", str(path), "--quiet")
    return r, (json.loads(path.read_text()) if path.exists() else None)


def _pose(x) -> pin.SE3:
    return pin.XYZQUATToSE3(np.asarray(x, float))


def _body(kf, name) -> pin.SE3:
    return _pose(next(b for b in kf["bodies"] if b["name"] == name)["X_W"])


def _action(d, name):
    return next(a for a in d["actions"] if a["name"] == name)


@pytest.fixture(scope="module")
def vise_run(tmp_path_factory):
    return _solve(tmp_path_factory.mktemp("cut"), "vise", "--setting", "vise")


def test_vise_hard_cut_moves_the_blocker_and_only_the_side_grasp_holds(vise_run):
    """The paper's scene, cucumber: the blocker leaves the vise first; the top grasp is
    pruned with a certified reason naming the pivot torque (12 N at a lever of at least
    0.09 m is 1.08 N m or more against 2 mu N c r = 0.576 N m); the side grasp presses at
    least 12 N into the vise-clamped cucumber."""
    r, d = vise_run
    assert r.returncode == 0, r.stdout + r.stderr
    assert [a["name"] for a in d["actions"]] == [
        "pick_from_vise", "place", "pick", "place_in_vise", "close_vise", "pick_knife",
        "press", "slice"]
    assert d["actions"][0]["args"][1] == "blocker" and d["actions"][2]["args"][1] == "cucumber"
    assert _action(d, "pick_knife")["args"][2] == "side"
    top = [t for t in d["tried"] if "pick_knife(left, knife, top)" in " ".join(t["strategy"])]
    assert top and all(t["status"] == "infeasible" for t in top)
    reason = top[0]["reason"]
    assert "pivot torque" in reason and "tau_y" in reason and "0.576 N m" in reason
    assert "12.000 N of press is required" in reason and "certified" in reason
    press = _action(d, "press")
    assert press["fixture"] == "vise" and press["forces"]["press"] >= 12.0 - 1e-6
    lo, hi = press["band"]["verified"]
    assert lo == pytest.approx(12.0, abs=0.05) and hi == pytest.approx(20.0, abs=0.05)
    assert_executable(d)


def test_press_then_slice_draws_the_blade_along_its_edge(vise_run):
    """Between the keyframes the knife keeps its orientation and moves 0.05-0.07 m along
    its edge (x of the blade); the cut stays where it was pressed, inside the part that
    may be cut; the slice applies (-3, 0, -1.5) N in the cut frame (along the edge plus
    down) and the press -F along the cut frame's normal."""
    _, d = vise_run
    press, slc = _action(d, "press")["keyframe"], _action(d, "slice")["keyframe"]
    Xp, Xs = _body(press, "knife/blade"), _body(slc, "knife/blade")
    assert np.degrees(np.linalg.norm(pin.log3(Xp.rotation.T @ Xs.rotation))) < 0.1
    step = Xs.translation - Xp.translation
    along = float(step @ Xp.rotation[:, 0])
    assert 0.05 - 1e-4 <= -along <= 0.07 + 1e-4  # drawn back toward the handle
    assert np.linalg.norm(step - along * Xp.rotation[:, 0]) < 1e-4
    F_p, F_s = _pose(press["task_frame_W"]), _pose(slc["task_frame_W"])
    assert np.allclose(F_p.translation, F_s.translation, atol=1e-6)
    X_veg = _body(press, "cucumber/body")
    u = float(X_veg.actInv(F_p.translation)[0])
    assert cscene.CUT_RANGE[0] - 1e-6 <= u <= cscene.CUT_RANGE[1] + 1e-6
    w = np.asarray(slc["task_wrench_W"])
    w_F = np.concatenate([F_s.rotation.T @ w[:3], F_s.rotation.T @ w[3:]])
    assert np.allclose(w_F, [-3.0, 0, -1.5, 0, 0, 0], atol=1e-6)
    wp = np.asarray(press["task_wrench_W"])
    assert np.allclose(F_p.rotation.T @ wp[:3], [0, 0, -_action(d, "press")["forces"]["press"]],
                       atol=1e-6)
    # the press goes through the edge on the skin (a patch), the slice through the blade
    # in the cut (a rigid pair)
    assert [ln["model"] for ln in press["chains"][0]["links"]][0] == "patch"
    assert [ln["model"] for ln in slc["chains"][0]["links"]][0] == "rigid"


def test_check_command_and_replay(vise_run, tmp_path):
    """``lgp-force check`` passes the plan; the replay writes one HTML file."""
    _, d = vise_run
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(d))
    r = run_cli("check", str(path), "--quiet")
    assert r.returncode == 0, r.stdout
    html = tmp_path / "replay.html"
    r = run_cli("replay", str(path), "--html", str(html))
    assert r.returncode == 0, r.stderr
    assert html.stat().st_size > 10_000


def test_replay_presses_and_slices_with_force_arrows(vise_run):
    """The replay's timeline: at the press and the slice keyframes an arrow for the task
    force (tail at the cut) and one for the hand; between them the blade slides along its
    edge (the stroke is the approach motion into the slice)."""
    from lgp_force.output import viz

    _, d = vise_run
    arms = viz._arms(d)
    tl = viz._Builder(d, arms, 1.0).build()
    names = [a["name"] for a in d["actions"]]
    for name in ("press", "slice"):
        k = names.index(name)
        kinds = {a.kind for a in tl.arrows if a.key == f"k{k}"}
        assert {"task", "hand:left"} <= kinds
        task = next(a for a in tl.arrows if a.key == f"k{k}" and a.kind == "task")
        assert task.force[2] < 0.0  # pressing down on the vegetable
    blade = np.array([X.translation for X in tl.X["knife/blade"]])
    Xp = _body(d["actions"][names.index("press")]["keyframe"], "knife/blade")
    Xs = _body(d["actions"][names.index("slice")]["keyframe"], "knife/blade")
    for X in (Xp, Xs):  # the replay passes through both keyframe poses
        assert np.min(np.linalg.norm(blade - X.translation, axis=1)) < 1e-6


def test_board_soft_cut_held_by_friction(tmp_path):
    """One arm, the banana on the board: the board's friction holds the slice (0.4 x 1.57
    N = 0.63 N >= 0.5 N); the top grasp holds the 3 N press (band up to the pivot limit,
    about 6.7 N: 0.576 N m at the shortest lever)."""
    r, d = _solve(tmp_path, "board", "--setting", "board")
    assert r.returncode == 0, r.stdout + r.stderr
    assert [a["name"] for a in d["actions"]] == ["pick_knife", "press", "slice"]
    slc = _action(d, "slice")
    assert slc["fixture"] == "surface:board"
    fix = next(c for c in slc["keyframe"]["chains"] if c["name"] == "fixturing")
    hull = fix["links"][-1]
    assert hull["model"] == "cone_hull" and hull["params"]["mu"] == pytest.approx(0.4)
    press = _action(d, "press")
    if _action(d, "pick_knife")["args"][2] == "top":
        assert press["band"]["statics"][1] < 6.9
    assert press["forces"]["press"] >= 3.0 - 1e-6
    assert_executable(d)


def test_board_hard_cut_infeasible_board_friction():
    """The cucumber on the board with one arm: the slice needs 3 N along the edge but the
    board's friction gives at most 0.4 (2.94 + 1.5 s) N at scale s: certified infeasible."""
    r = run_cli("solve", "cutting", "--setting", "board", "--set", "vegetable=cucumber",
                "--quiet")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "board friction resists at most" in r.stdout
    assert "friction.vegetable.board = 0.4" in r.stdout and "certified" in r.stdout


def test_two_arms_hold_the_hard_cut(tmp_path):
    """With the second arm the cucumber is held by a hand (its grasp takes the slice along
    the pads' normal by geometry) and cut with the side grasp."""
    r, d = _solve(tmp_path, "two", "--setting", "board-two-arm")
    assert r.returncode == 0, r.stdout + r.stderr
    names = [a["name"] for a in d["actions"]]
    assert names[0] == "hold" and names[-2:] == ["press", "slice"]
    assert _action(d, "pick_knife")["args"][2] == "side"
    assert {_action(d, "press")["fixture"], _action(d, "slice")["fixture"]} == {"second_arm"}
    assert _action(d, "press")["robot"] != d["actions"][0]["robot"]
    assert_executable(d)


def test_params_and_bad_vegetable():
    r = run_cli("params", "cutting")
    assert r.returncode == 0
    lines = dict(ln.split(" ", 1) for ln in r.stdout.splitlines())
    assert lines["friction.pad.knife"].startswith("0.6 -")
    assert lines["grip.max"] == "40 N" and lines["radius.pad"] == "0.02 m"
    assert lines["mass.knife"] == "0.048 kg"
    r = run_cli("solve", "cutting", "--setting", "vise", "--set", "vegetable=carrot")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "carrot" in r.stderr


@pytest.mark.slow
def test_strategies_list_grasp_kinds_with_their_press_bands():
    """``strategies cutting --setting vise``: the cucumber only with the side grasp; the
    banana with both grasps, the top grasp's band ending at its pivot limit below the
    side grasp's (the controller's 8 N)."""
    r = run_cli("strategies", "cutting", "--setting", "vise", "--quiet", timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = [ln for ln in r.stdout.splitlines() if "pick_knife" in ln]
    # every strategy shows its band: verified by the full NLP, or (not every strategy's
    # ends are reached from its plan) the statics bound, said so
    assert rows and all("side" in ln and "press band 12.0-20.0 N" in ln for ln in rows)
    assert any("not verified" not in ln for ln in rows)
    r = run_cli("strategies", "cutting", "--setting", "vise", "--set", "vegetable=banana",
                "--quiet", timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = [ln for ln in r.stdout.splitlines() if "pick_knife" in ln]
    kinds = {("top" if "knife, top" in ln else "side") for ln in rows}
    assert kinds == {"top", "side"}
    for ln in rows:
        hi = float(ln.split("press band ")[1].split("-")[1].split(" ")[0])
        assert (hi < 6.9) if "knife, top" in ln else hi == pytest.approx(8.0, abs=0.05)


def test_the_side_grasp_holds_the_press_by_its_pads_tilt_limit(vise_run):
    """Issue 25: the side grasp meets the press's lever as a tilt about its approach axis,
    held by the pads' pressure up to 2 N r = 2 x 40 x 0.02 = 1.6 N m and the rest by their
    friction couple across the 0.022 m handle (at most mu N w = 0.6 x 40 x 0.022 = 0.53 N
    m): recomputed from the plan's own link, its tilt stays within 2.13 N m, and a 12 N
    press at the 0.09 m lever is inside it."""
    _, d = vise_run
    press = _action(d, "press")
    grasp = next(ln for ch in press["keyframe"]["chains"] for ln in ch["links"]
                 if ln["model"] == "grasp" and ln["between"][0] == press["robot"])
    prm, w = grasp["params"], grasp["w"]
    assert prm["round_axis"] is None and prm["gap"] == pytest.approx(0.022, abs=1e-6)
    tilt = math.hypot(w[3], w[5])
    assert tilt <= 2 * prm["N"] * prm["r"] + prm["mu"] * prm["N"] * prm["gap"] + 1e-6
    assert 12.0 * 0.09 < 2 * 40 * 0.02 + 0.6 * 40 * 0.022
    # the support carrying the cucumber is the vise's bed, its frame on the bed's top
    support = next(ln for ch in press["keyframe"]["chains"] for ln in ch["links"]
                   if ln["model"] == "support")
    assert support["between"] == ["vise_bed", "cucumber"]
