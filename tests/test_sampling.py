"""The sampling planner (lgp_force.planners.sampling) and the Dask comparison benchmark."""

import importlib.util
import json
import pathlib

import numpy as np
import pytest

import domains.bottle as bottle
import domains.nut as nut
import lgp_force
from lgp_force.check.montecarlo import monte_carlo
from lgp_force.model.plan import Status
from lgp_force.planners.sampling import SamplingOptions
from tests.checking import assert_executable, run_cli

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bottle_plan():
    return lgp_force.solve(bottle.problem("fixturing", seed=0), seed=0, planner="sampling",
                           time_limit_s=60)


def test_bottle_fixturing_solved_and_checked(bottle_plan):
    plan = bottle_plan
    assert plan.status is Status.SOLVED, plan.reason
    js = plan.to_json()
    assert js["planner"] == "sampling" and js["check"]["ok"]
    # the same skeleton order as the LGP search: the table-friction skeletons come first
    # and fail their friction test in every sample (no statics relaxation here)
    assert plan.strategy[0].startswith("hold(") and "left)" in plan.strategy[-1]
    assert plan.timing["failures"].get("table_friction", 0) > 0
    assert_executable(plan)
    # every motion is timed and the approach / retreat lines are there
    phases = {m["phase"] for m in js["motions"]}
    assert {"transit", "approach", "retreat"} <= phases


def test_nut_fixturing_solved_and_checked():
    plan = lgp_force.solve(nut.problem("fixturing", seed=0), seed=0, planner="sampling",
                           time_limit_s=90)
    assert plan.status is Status.SOLVED, plan.reason
    assert any(s.startswith("twist_nut") for s in plan.strategy)
    assert_executable(plan)


def test_deterministic_for_a_seed(bottle_plan):
    again = lgp_force.solve(bottle.problem("fixturing", seed=0), seed=0, planner="sampling",
                            time_limit_s=60)
    a, b = bottle_plan.to_json(), again.to_json()
    assert a["strategy"] == b["strategy"]
    for ma, mb in zip(a["motions"], b["motions"], strict=True):
        np.testing.assert_allclose(ma["q"], mb["q"])


def test_robust_threshold_met_by_the_returned_plan():
    # the blue mat's friction is uncertain: with one arm the plan stands on a mat or in the
    # vise; its Monte-Carlo success probability must reach the threshold
    P = bottle.problem("fixturing", without=("second_arm",), seed=0)
    plan = lgp_force.solve(P, seed=0, planner="sampling", time_limit_s=90,
                           sampling=SamplingOptions(min_success=0.99))
    assert plan.status is Status.SOLVED, plan.reason
    js = plan.to_json()
    assert js["success_probability"]["monte_carlo"] >= 0.99
    assert monte_carlo(js, 10_000, seed=1).fraction >= 0.97
    assert_executable(plan)


def test_options_validated():
    with pytest.raises(ValueError, match="standoff"):
        SamplingOptions(standoff=(0.01, 0.05))
    with pytest.raises(ValueError, match="probability"):
        SamplingOptions(min_success=1.2)


def test_unknown_planner_rejected():
    with pytest.raises(ValueError, match="unknown planner"):
        lgp_force.solve(bottle.problem("push-twist"), planner="rrt")


def test_cli_sampling_plan_passes_lgp_force_check(tmp_path):
    out = tmp_path / "plan.json"
    r = run_cli("solve", "bottle", "--setting", "push-twist", "--planner", "sampling",
                "--seed", "1", "--json", str(out), "--quiet")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "sampling planner" in r.stdout and "independent check: passed" in r.stdout
    assert "nanobind" not in r.stderr  # OMPL's exit-time leak report is kept out
    c = run_cli("check", str(out), "--mc", "2000")
    assert c.returncode == 0, c.stdout + c.stderr
    assert json.loads(out.read_text())["planner"] == "sampling"


def test_cli_robust_options_of_the_sampling_planner_are_checked():
    r = run_cli("solve", "bottle", "--planner", "sampling", "--robust")
    assert r.returncode == 2 and "--robust is the LGP planner's" in r.stderr
    r = run_cli("solve", "bottle", "--planner", "sampling", "--min-success", "1.5")
    assert r.returncode == 2 and "strictly between 0 and 1" in r.stderr


def _compare_module():
    spec = importlib.util.spec_from_file_location("compare", ROOT / "benchmarks" / "compare.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_compare_end_to_end_on_a_local_cluster(tmp_path):
    """Two cases (push-twist nominal, both planners, one seed) through a Dask
    LocalCluster: the JSON streams both results, the table and the plot are written, a
    rerun resumes (runs nothing again)."""
    compare = _compare_module()
    out = tmp_path / "cmp.json"
    args = ["--seeds", "1", "--problems", "bottle/push-twist", "--budget", "60",
            "--workers", "2", "--settings", "nominal", "--out", str(out), "--quiet"]
    compare.main(args)
    doc = json.loads(out.read_text())
    res = doc["results"]
    assert len(res) == 2 and doc["meta"]["workers"] == 2
    assert all(r["ok"] and r["check_ok"] for r in res), [r.get("reason") for r in res]
    assert {r["planner"] for r in res} == {"lgp", "sampling"}
    md = (tmp_path / "cmp.md").read_text()
    assert "| bottle/push-twist | nominal | lgp | 1/1 |" in md
    assert "2 Dask workers" in md and (tmp_path / "cmp_times.png").stat().st_size > 0
    # resume: nothing left to run, the same results
    compare.main(args)
    assert json.loads(out.read_text())["results"] == res


def test_one_arm_nut_weight_strategy_solved_and_checked():
    """The one-arm nut through the sampler: the weight strategies (a weight carried onto
    the beam, the spanner picked from its rack). Its skeletons that put a weight on the
    rack, too small for the weight's footprint (0.05 m square, a 0.035 m disc), fail
    their placement samples instead of raising (numpy's ``high - low < 0``)."""
    plan = lgp_force.solve(nut.problem("fixturing", without=("second_arm",), seed=0), seed=0,
                           planner="sampling", time_limit_s=120)
    assert plan.status is Status.SOLVED, plan.reason
    assert any(s.startswith("place(") and "beam_top" in s for s in plan.strategy)
    assert plan.strategy[-1].startswith("twist_nut_tool(")
    assert any("placement" in t.reason for t in plan.tried if "rack)" in " ".join(t.strategy))
    assert_executable(plan)


def test_placement_on_a_surface_without_room_is_a_failed_sample():
    from lgp_force.planners.sampling.streams import sample_placement

    problem = nut.problem("fixturing", without=("second_arm",), seed=0)
    scene = problem.scene
    weight = scene.movable("weight_light")
    rng = np.random.default_rng(0)
    assert sample_placement(scene, "rack", None, weight, weight.X_W_init, {}, rng) is None
    X = sample_placement(scene, "table", None, weight, weight.X_W_init, {}, rng)
    assert X is not None and abs(X.translation[2] - scene.surface("table").top_z) < 1e-12
