"""Test helpers: every plan a test produces goes through the independent checker."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pinocchio as pin

from lgp_force.check.plan_check import check_plan
from lgp_force.model.robot import load_panda


def assert_executable(plan) -> None:
    """``lgp_force.check`` on the plan's JSON finds no violation (densely, every link)."""
    d = plan.to_json() if hasattr(plan, "to_json") else plan
    report = check_plan(d)
    assert report.ok, "\n".join(report.violations[:20])


def tcp(plan_json: dict, robot: str, q) -> pin.SE3:
    """TCP pose of ``robot`` at ``q`` (Pinocchio FK of the Panda at the plan's base pose)."""
    spec = next(r for r in plan_json["scene"]["robots"] if r["name"] == robot)
    arm = load_panda(robot, pin.XYZQUATToSE3(np.array(spec["X_W_base"])))
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, np.asarray(q, float))
    return data.oMf[arm.frame_id(arm.ee_frame)]


def run_cli(*args, timeout: float = 300, env: dict | None = None):
    """``python -m lgp_force.output.cli ARGS`` in a subprocess (exit code, stdout, stderr); ``env``
    adds to the environment."""
    return subprocess.run([sys.executable, "-m", "lgp_force", *args], capture_output=True,
                          text=True, timeout=timeout,
                          env=None if env is None else {**os.environ, **env})
