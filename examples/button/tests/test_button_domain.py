"""The example domain's outcomes (docs/new_domain.md), through the API and the command line.

Hand calculations (``lgp_button/scene.py``): the table's friction holds at most mu m g =
0.4 x 0.5 x 9.81 = 1.962 N of the horizontal press (10 N needed); with the slide switch's
3 N sideways force the box tips and twists first (the conic solver's 0.765 N); a second
arm's grasp across the box holds every press of the band 10-25 N.

Runs when the example is installed (``pip install -e examples/button``; ``.ci/run`` does).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import replace
from importlib import metadata

import pytest

lgp_button = pytest.importorskip(
    "lgp_button", reason="the example domain is not installed: pip install -e examples/button")

import lgp_force  # noqa: E402
from lgp_force.errors import ProblemError  # noqa: E402
from lgp_force.model.plan import Status  # noqa: E402
from lgp_force.physics import relaxation  # noqa: E402
from lgp_force.physics.chain import FixtureState  # noqa: E402

G = 9.81


def _capacity(reason: str) -> float:
    return float(re.search(r"resists at most ([0-9.]+) N", reason).group(1))


@pytest.fixture(scope="module")
def two_arm_plans():
    return {s: lgp_force.solve(lgp_button.problem(s, seed=0), seed=0) for s in ("press", "slide")}


def test_registered_through_the_entry_point():
    eps = metadata.distribution("lgp-force-button").entry_points
    assert [(e.group, e.name, e.value) for e in eps] == [("lgp_force.domains", "button",
                                                          "lgp_button")]
    assert "button" in lgp_force.available_domains()
    assert lgp_force.load_domain("button") is lgp_button
    p = lgp_force.make_problem("button", "slide", without="second_arm", seed=2)
    assert p.domain == "button" and [r.name for r in p.scene.robots] == ["left"]


def test_friction_alone_is_certified_infeasible():
    plan = lgp_force.solve(lgp_button.problem("press", without=("second_arm",), seed=0), seed=0)
    assert plan.status is Status.INFEASIBLE
    assert plan.timing["nlps_solved"] == 0  # every skeleton pruned by the relaxation
    (t,) = plan.tried
    assert t.status is Status.INFEASIBLE and "certified by a conic solver" in t.reason
    assert "table friction" in t.reason and "friction.box.table = 0.4" in t.reason
    assert _capacity(t.reason) == pytest.approx(0.4 * 0.5 * G, abs=1e-3)  # < 10 N


def test_second_arm_holds_with_the_band_verified(two_arm_plans):
    plan = two_arm_plans["press"]
    assert plan.solved, plan.reason
    assert [s.split("(")[0] for s in plan.strategy] == ["hold", "press"]
    press = plan.data["actions"][1]
    assert press["contact"] == "fingertips" and press["fixture"] == "second_arm"
    band = press["band"]
    assert band["unit"] == "N" and band["statics"] == pytest.approx([10.0, 25.0], abs=1e-6)
    lo, hi = band["verified"]  # each end 0.1 % inside, proved by the full keyframe NLP
    assert lo == pytest.approx(10.015, abs=1e-3) and hi == pytest.approx(24.985, abs=1e-3)
    assert plan.data["check"]["ok"]
    assert lgp_force.check_plan(plan.to_json()).ok
    # the table-friction skeletons were pruned with their certificate, not tried as NLPs
    assert sum("certified" in t.reason for t in plan.tried) == 2


def test_slide_switch_pruned_by_the_relaxation_with_a_certificate():
    p = lgp_button.problem("slide", without="second_arm", seed=0)
    res = relaxation.check_action(p, "fingertips", FixtureState("table"))
    assert res.proven and not res.feasible  # not abstained: the stage is not symmetric
    assert "sideways force" in res.reason and "certified by a conic solver" in res.reason
    assert _capacity(res.reason) < 0.4 * 0.5 * G < 3.0  # tipping and twist come first
    plan = lgp_force.solve(p, seed=0)
    assert plan.status is Status.INFEASIBLE and plan.timing["nlps_solved"] == 0
    assert all("certified" in t.reason for t in plan.tried)


def test_slide_switch_with_a_second_arm_keeps_its_band(two_arm_plans):
    plan = two_arm_plans["slide"]
    assert plan.solved, plan.reason
    press = plan.data["actions"][1]
    assert press["fixture"] == "second_arm"
    f_side = press["keyframe"]["task_wrench_W"][:3]
    assert (f_side[0] ** 2 + f_side[1] ** 2) ** 0.5 == pytest.approx(
        (press["forces"]["press"] ** 2 + 3.0 ** 2) ** 0.5, rel=1e-6)
    assert press["band"]["verified"] == pytest.approx([10.015, 24.985], abs=1e-3)
    assert lgp_force.check_plan(plan.to_json()).ok


def test_plans_through_the_command_line(tmp_path):
    out = tmp_path / "button.json"
    r = subprocess.run([sys.executable, "-m", "lgp_force", "solve", "button", "--quiet",
                        "--json", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "feasible press 10.0-25.0 N" in r.stdout
    assert json.loads(out.read_text())["domain"] == "button"
    r = subprocess.run([sys.executable, "-m", "lgp_force", "check", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.startswith("plan check: OK"), r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-m", "lgp_force", "solve", "button", "--setting",
                        "slide", "--without", "second_arm", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "status: infeasible" in r.stdout
    assert "certified by a conic solver" in r.stdout


def test_a_missing_friction_pair_fails_when_the_problem_is_built(monkeypatch):
    from lgp_button import scene

    table = scene.default_params()
    kept = [p for p in table if p.key != "friction.fingertip.button"]
    monkeypatch.setattr(scene, "default_params", lambda: type(table)(kept))
    with pytest.raises(ProblemError) as ei:
        lgp_button.problem("press")
    msg = str(ei.value)
    assert "\n" not in msg and "friction.fingertip.button" in msg
    assert "friction.pad.box, friction.box.table" in msg  # the keys that exist


def test_a_contact_the_data_lacks_fails_before_planning():
    p = lgp_force.make_problem("button")
    bad = replace(p, data=replace(p.data, patches={}))
    with pytest.raises(ProblemError, match="'fingertips' of press is no contact"):
        lgp_force.solve(bad)
