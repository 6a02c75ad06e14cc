"""``lgp-force simulate``: plans executed in MuJoCo, judged by what the task's mechanism
does (``lgp_force/sim``, ``docs/simulation.md``), through the CLI.

At nominal friction nothing in a trial is random, so the 50 trials of a test are one
simulation (the report says how many distinct simulations ran)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from lgp_force.sim import wilson  # noqa: E402
from tests.checking import run_cli  # noqa: E402


def _solve(path, domain: str, *args) -> dict:
    res = run_cli("solve", domain, "--quiet", "--json", str(path), *args)
    assert res.returncode == 0, res.stdout + res.stderr
    return json.loads(path.read_text())


def _simulate(plan_path, out_path, *args) -> dict:
    res = run_cli("simulate", str(plan_path), "--quiet", "--json", str(out_path), *args)
    assert res.returncode == 0, res.stdout + res.stderr
    return json.loads(out_path.read_text())


@pytest.fixture(scope="module")
def bottle_two_arms(tmp_path_factory):
    """The two-arm bottle plan (seed 0): the left arm holds the bottle, the right grasps
    the cap, pushes 25 N and twists 0.25 N m."""
    path = tmp_path_factory.mktemp("bottle") / "plan.json"
    return path, _solve(path, "bottle", "--setting", "fixturing", "--seed", "0")


def test_two_arm_bottle_opens_at_nominal_friction(bottle_two_arms, tmp_path):
    path, plan = bottle_two_arms
    rep = _simulate(path, tmp_path / "sim.json", "--trials", "50", "--friction", "nominal")
    assert rep["trials"] == 50 and rep["simulations"] == 1
    assert rep["rate"] >= 0.95, rep["causes"]
    # every trial turned the cap its 30 degrees (the task's mechanism, its own record)
    push = next(i for i, a in enumerate(plan["actions"]) if a.get("task"))
    for r in rep["results"]:
        assert r["travel"][str(push)] >= math.radians(30.0)


def test_a_fifth_of_the_grip_slips(bottle_two_arms, tmp_path):
    """Every grip force in the JSON scaled by 0.2: the cap's pads (about 14 N each) hold at
    most 2 mu N R = 2 x 0.6 x 14 x 0.02 = 0.34 N m and push 2 mu N = 17 N of the planned
    25 N; the holding hand's 14 N no longer holds the bottle against the twist."""
    path, plan = bottle_two_arms
    weak = json.loads(json.dumps(plan))
    for a in weak["actions"]:
        for k in a.get("forces") or {}:
            if k.startswith("grip_"):
                a["forces"][k] *= 0.2
    for m in weak["motions"]:
        if m.get("payload"):
            m["payload"]["grip_N"] *= 0.2
    wpath = tmp_path / "weak.json"
    wpath.write_text(json.dumps(weak))
    rep = _simulate(wpath, tmp_path / "sim.json", "--trials", "50", "--friction", "nominal")
    assert rep["causes"].get("grasp slipped", 0) >= 0.9 * rep["trials"], rep["causes"]


def test_a_table_plan_slips_on_a_slippery_table(tmp_path):
    """Solved with friction.bottle.table = 0.3 (one arm, no mats, no vise: the table is the
    fixture; the push at the band's end, 31.8 N, holds 0.6 x 0.04 x 0.3 x 34.7 N = 0.25 N m),
    simulated at 0.1 the bottle's base holds at most (2/3) x 0.04 x 0.1 x 34.7 N = 0.093 N
    m of the 0.25 N m twist: the bottle turns on the table."""
    path = tmp_path / "plan.json"
    plan = _solve(path, "bottle", "--setting", "fixturing", "--without",
                  "second_arm,mats,vise", "--set", "friction.bottle.table=0.3")
    act = next(a for a in plan["actions"] if a.get("task"))
    assert act["fixture"] == "surface:table"
    rep = _simulate(path, tmp_path / "sim.json", "--trials", "5", "--friction", "nominal",
                    "--set", "friction.bottle.table=0.1")
    assert rep["causes"] == {"fixture slipped": 5}, rep["causes"]
    assert all(r["friction"]["bottle.table"] == 0.1 for r in rep["results"])


def test_the_one_arm_nut_with_the_heaviest_weight(tmp_path):
    """The light and medium weights made 0.5 kg (0.655 N m < 1.2 N m: they cannot fixture
    the beam), the plan carries the 4.4 kg weight onto the beam and turns the nut with the
    spanner: at nominal friction the nut turns its 30 degrees."""
    path = tmp_path / "plan.json"
    plan = _solve(path, "nut", "--setting", "fixturing", "--without", "second_arm",
                  "--set", "mass.weight_light=0.5", "--set", "mass.weight_medium=0.5")
    act = next(a for a in plan["actions"] if a.get("task"))
    assert act["fixture"] == "weight:weight_heavy"
    rep = _simulate(path, tmp_path / "sim.json", "--trials", "1", "--friction", "nominal")
    assert rep["successes"] == 1, rep["results"][0]["detail"]
    assert rep["results"][0]["travel"][str(plan["actions"].index(act))] >= math.radians(30)


def test_a_twisted_base_slips_at_the_uniform_pads_torsion(bottle_two_arms):
    """The contact model itself: the bottle's base (a disc of r = 0.04 m, its 15 points on
    springs) standing on the table at mu = 0.25, twisted by a slowly rising torque about
    its axis, slips at mu m g (2/3) r -- the uniform-pressure disc's torsion (the points'
    mean radius) --, not at the rim's mu m g r, where MuJoCo's solver put rigid points'
    load (measured 0.98)."""
    import mujoco
    import pinocchio as pin

    from lgp_force.check.montecarlo import friction_map
    from lgp_force.sim.model import build_model

    _, plan = bottle_two_arms
    sm = build_model(plan)
    fm = friction_map(plan)
    fr = {k: (0.5 * (p[0] + p[1]) if d == "uniform" else p[0]) for k, (d, p) in fm.items()}
    sm.set_friction({**fr, "bottle.table": 0.25}, sm.params.incidental_friction)
    m, d = sm.model, mujoco.MjData(sm.model)
    arms = {r: np.asarray(plan["initial"]["q"][r], float) for r in sm.robots}
    for r, q in arms.items():
        d.qpos[sm.arm_qpos[r]] = q
    mujoco.mj_forward(m, d)
    b = sm.object_body["bottle"]
    r_base = next(o for o in plan["scene"]["objects"]
                  if o["name"] == "bottle")["footprint"]["dims"][0]
    limit = 0.25 * float(m.body_subtreemass[b]) * 9.81 * r_base  # mu m g r [N m]
    R0, slip = None, None
    for step in range(int(7.0 / m.opt.timestep)):
        t = step * m.opt.timestep
        tau = max(t - 0.5, 0.0) * 0.15 * limit  # 0.15 of the rim's limit per second
        d.xfrc_applied[b, 5] = tau
        for r, q in arms.items():  # the arms hold still, away
            qi, vi = sm.arm_qpos[r], sm.arm_dof[r]
            d.qfrc_applied[vi] = d.qfrc_bias[vi] + 200.0 * (q - d.qpos[qi]) - 20.0 * d.qvel[vi]
        mujoco.mj_step(m, d)
        R = d.xmat[b].reshape(3, 3).copy()
        R0 = R if R0 is None else R0
        if abs(pin.log3(R0.T @ R)[2]) > math.radians(0.5):
            slip = tau / limit
            break
    assert slip is not None and 0.62 <= slip <= 0.76, slip


def test_sampled_friction_is_drawn_per_trial_and_seeded(bottle_two_arms, tmp_path):
    path, _ = bottle_two_arms
    a = _simulate(path, tmp_path / "a.json", "--trials", "2", "--seed", "3")
    b = _simulate(path, tmp_path / "b.json", "--trials", "2", "--seed", "3")
    fa = [r["friction"] for r in a["results"]]
    assert fa == [r["friction"] for r in b["results"]]  # deterministic for a seed
    assert fa[0]["bottle.table"] != fa[1]["bottle.table"]  # normal(0.15, 0.03): drawn
    assert fa[0]["pad.cap"] == fa[1]["pad.cap"] == 0.6  # fixed
    assert a["simulations"] == 2 and a["successes"] == b["successes"]


def test_html_replays_the_trial(bottle_two_arms, tmp_path):
    """``--html``: one self-contained meshcat page of the first trial (no browser opened
    here), its overlay naming the trial's outcome."""
    path, _ = bottle_two_arms
    page = tmp_path / "replay.html"
    rep = _simulate(path, tmp_path / "sim.json", "--trials", "1", "--friction", "nominal",
                    "--html", str(page))
    text = page.read_text()
    assert text.startswith("<!DOCTYPE html>") and "lgp-force-info" in text
    outcome = "succeeded" if rep["successes"] == 1 else rep["results"][0]["cause"]
    assert f"trial 0: {outcome}" in text


def test_bad_input_is_one_line_and_exit_2(bottle_two_arms, tmp_path):
    path, _ = bottle_two_arms
    for args, what in ((["--trials", "0"], "--trials=0"),
                       (["--set", "friction.bottle.glass=0.2"], "bottle.glass"),
                       (["--set", "mass.bottle=0.2"], "friction.A.B"),
                       (["--set", "friction.bottle.table=banana(1)"], "banana"),
                       (["--json", str(tmp_path / "no" / "x.json")], "does not exist")):
        res = run_cli("simulate", str(path), *args)
        assert res.returncode == 2, (args, res.stdout, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and what in lines[0], (args, res.stderr)
    res = run_cli("simulate", str(tmp_path / "missing.json"))
    assert res.returncode == 2 and "missing.json" in res.stderr


def test_wilson_interval_by_hand():
    # n = 10: p = 0.5 -> 0.5 +- 1.96 sqrt(0.025 + 0.0096) / 1.384 = 0.237 .. 0.763
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    # all successes: the upper end is 1, the lower n / (n + z^2) = 10 / 13.84
    lo, hi = wilson(10, 10)
    assert hi == pytest.approx(1.0)
    assert lo == pytest.approx(10 / (10 + 1.959964 ** 2), abs=1e-6)
    lo, hi = wilson(0, 50)
    assert lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(0.0713, abs=1e-4)
    assert np.isclose(sum(wilson(3, 7)), 2 * (3 / 7 + 1.959964 ** 2 / 14) /
                      (1 + 1.959964 ** 2 / 7))
